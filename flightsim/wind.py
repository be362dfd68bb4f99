"""Wind: a steady component plus smooth gusts, as an air velocity in NED m/s (where the air moves to).

The gusts are a sum of sinusoids whose amplitudes follow a first-order (Dryden-like) spectrum
``S(w) ~ 1 / (1 + (w T)^2)`` with ``T = gust_time_scale_s``, scaled so that each horizontal axis has
RMS ``gust_amplitude_mps`` (vertical: ``gust_vertical_fraction`` of it). Each sinusoid is a frozen
wave (Taylor's hypothesis) advected at ``max(speed, 2 m/s)``, so two vehicles a few metres apart feel
gusts that agree at low frequency and differ at high frequency. ``sample`` is a pure function of
(time, position) once built: the same seed gives the same field whatever the sampling pattern.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

MIN_ADVECTION_MPS = 2.0
MAX_WIND_MPS = 40.0


@dataclass(frozen=True)
class WindConfig:
    """Off by default. Direction is where the wind comes FROM, degrees clockwise from north (SIM_WIND_DIR)."""

    speed_mps: float = 0.0
    direction_deg: float = 0.0
    vertical_mps: float = 0.0  # steady updraft, positive up
    gust_amplitude_mps: float = 0.0  # RMS of each horizontal gust component
    gust_time_scale_s: float = 2.0  # correlation time of the gusts
    gust_vertical_fraction: float = 0.5
    components: int = 24  # sinusoids per axis

    def __post_init__(self) -> None:
        for name in ("speed_mps", "direction_deg", "vertical_mps", "gust_amplitude_mps",
                     "gust_time_scale_s", "gust_vertical_fraction"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"{name} must be finite, got {getattr(self, name)!r}")
        if not 0.0 <= self.speed_mps <= MAX_WIND_MPS:
            raise ValueError(f"speed_mps must be in [0, {MAX_WIND_MPS}], got {self.speed_mps!r}")
        if abs(self.vertical_mps) > 10.0:
            raise ValueError(f"vertical_mps must be within +-10, got {self.vertical_mps!r}")
        if not 0.0 <= self.gust_amplitude_mps <= 10.0:
            raise ValueError(f"gust_amplitude_mps must be in [0, 10], got {self.gust_amplitude_mps!r}")
        if not self.gust_time_scale_s > 0.0:
            raise ValueError(f"gust_time_scale_s must be > 0, got {self.gust_time_scale_s!r}")
        if not 0.0 <= self.gust_vertical_fraction <= 1.0:
            raise ValueError(f"gust_vertical_fraction must be in [0, 1], got {self.gust_vertical_fraction!r}")
        if not 1 <= self.components <= 256:
            raise ValueError(f"components must be in [1, 256], got {self.components!r}")

    @property
    def enabled(self) -> bool:
        return self.speed_mps > 0.0 or self.vertical_mps != 0.0 or self.gust_amplitude_mps > 0.0

    @property
    def steady_ned(self) -> np.ndarray:
        """The steady air velocity, NED m/s: blowing from ``direction_deg``, i.e. towards the opposite."""
        d = math.radians(self.direction_deg)
        return np.array((-self.speed_mps * math.cos(d), -self.speed_mps * math.sin(d), -self.vertical_mps))


class Wind:
    """A wind field drawn once from ``rng`` (a numpy Generator or an int seed)."""

    def __init__(self, config: WindConfig | None = None, rng: np.random.Generator | int | None = 0) -> None:
        self.config = config if config is not None else WindConfig()
        rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        cfg = self.config
        self._steady = cfg.steady_ned
        self._gusty = cfg.gust_amplitude_mps > 0.0
        n = cfg.components
        # Frequencies log-spaced from corner/50 to 20 x corner (corner = 1/T), jittered within their
        # bin so the sum never repeats; amplitudes from the spectrum times the bin width. The upper
        # cut keeps gust accelerations bounded (a first-order spectrum's derivative has none).
        corner = 1.0 / cfg.gust_time_scale_s
        edges = np.geomspace(corner / 50.0, corner * 20.0, n + 1)
        omega = np.empty((3, n))
        amp = np.empty((3, n))
        for axis in range(3):
            w = edges[:-1] * (edges[1:] / edges[:-1]) ** rng.random(n)
            power = (edges[1:] - edges[:-1]) / (1.0 + (w / corner) ** 2)
            omega[axis] = w
            amp[axis] = np.sqrt(2.0 * power / power.sum())  # RMS of sum = 1
        rms = cfg.gust_amplitude_mps * np.array((1.0, 1.0, cfg.gust_vertical_fraction))
        phase = rng.uniform(0.0, 2.0 * math.pi, (3, n))
        heading = rng.uniform(0.0, 2.0 * math.pi, (3, n))
        k = omega / max(cfg.speed_mps, MIN_ADVECTION_MPS)  # wavenumber, rad/m
        # One matrix for all 3n phases: phase_i = [w, -kx, -ky, phi]_i . [t, north, east, 1], and one
        # block matrix summing the weighted sines per axis: two small matmuls per sample.
        self._phase_matrix = np.stack(
            (omega.ravel(), -(k * np.cos(heading)).ravel(), -(k * np.sin(heading)).ravel(), phase.ravel()), axis=1
        )
        self._amp_matrix = np.zeros((3, 3 * n))
        for axis in range(3):
            self._amp_matrix[axis, axis * n:(axis + 1) * n] = amp[axis] * rms[axis]

    def sample(self, time_s: float, position_ned: np.ndarray | tuple[float, float, float]) -> np.ndarray:
        """Air velocity (NED m/s) at ``time_s`` and ``position_ned`` (only north/east matter)."""
        if not self._gusty:
            return self._steady.copy()
        t = float(time_s)
        north, east = float(position_ned[0]), float(position_ned[1])
        if not (math.isfinite(t) and math.isfinite(north) and math.isfinite(east)):
            raise ValueError(f"wind sample needs finite time and position, got {time_s!r}, {position_ned!r}")
        return self._steady + self._amp_matrix @ np.sin(self._phase_matrix @ np.array((t, north, east, 1.0)))
