"""A mission's wind, drawn for one episode, and its hand-over to the world's wind model."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from missions.schema import WindSpec


@dataclass(frozen=True, slots=True)
class WindSettings:
    """Wind for one episode. ``steady_ned`` is the air's velocity (where it blows *to*), m/s."""

    speed_mps: float
    from_deg: float
    gust_mps: float
    gust_period_s: float
    vertical_mps: float
    seed: int  # for the gust process

    @property
    def steady_ned(self) -> np.ndarray:
        to = math.radians(self.from_deg) + math.pi
        return np.array([self.speed_mps * math.cos(to), self.speed_mps * math.sin(to), self.vertical_mps])

    @property
    def calm(self) -> bool:
        return self.speed_mps == 0 and self.gust_mps == 0 and self.vertical_mps == 0


def draw_wind(spec: WindSpec, rng: np.random.Generator) -> WindSettings:
    return WindSettings(
        speed_mps=spec.speed_mps.draw(rng),
        from_deg=spec.from_deg.draw(rng) % 360.0,
        gust_mps=spec.gust_mps.draw(rng),
        gust_period_s=spec.gust_period_s,
        vertical_mps=spec.vertical_mps,
        seed=int(rng.integers(0, 2**31 - 1)),
    )


def to_wind_config(settings: WindSettings) -> Any:
    """``flightsim.wind.WindConfig`` for these settings, or the settings themselves until it exists."""
    try:
        from flightsim.wind import WindConfig  # written alongside; optional until it lands
    except ImportError:
        return settings
    return _build_config(WindConfig, settings)


def _build_config(cls: Any, s: WindSettings) -> Any:
    # Filled in against the real WindConfig's fields once flightsim/wind.py is committed.
    return s
