"""The simulated world: two JSBSim quads (chaser and intruder) stepped together in one wind field."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from flightsim.geodesy import CMAC, GeoPoint
from flightsim.multirotor import Multirotor, MultirotorConfig
from flightsim.wind import Wind, WindConfig

VEHICLE_NAMES = ("chaser", "intruder")


@dataclass(frozen=True)
class WorldConfig:
    home: GeoPoint = CMAC
    physics_hz: float = 400.0
    wind: WindConfig = field(default_factory=WindConfig)
    seed: int = 0
    chaser: MultirotorConfig = field(default_factory=MultirotorConfig)
    intruder: MultirotorConfig = field(default_factory=MultirotorConfig)
    # Where reset() parks each vehicle on the ground (north, east metres; yaw rad).
    chaser_start: tuple[float, float, float] = (0.0, 0.0, 0.0)
    intruder_start: tuple[float, float, float] = (5.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.physics_hz) and 50.0 <= self.physics_hz <= 2000.0):
            raise ValueError(f"physics_hz must be in [50, 2000], got {self.physics_hz!r}")


class World:
    """Owns the vehicles and the clock. ``step`` advances every vehicle by one ``dt``.

    Each vehicle has its own JSBSim executive (they are independent; same inputs give bit-identical
    results). The wind is sampled at each vehicle's position at the start of the step.
    """

    def __init__(self, config: WorldConfig | None = None) -> None:
        self.config = config if config is not None else WorldConfig()
        self.dt = 1.0 / self.config.physics_hz
        cfgs = {"chaser": self.config.chaser, "intruder": self.config.intruder}
        self.vehicles: dict[str, Multirotor] = {
            name: Multirotor(cfgs[name], dt=self.dt, home=self.config.home) for name in VEHICLE_NAMES
        }
        self._steps = 0
        self.seed = self.config.seed
        self.wind = Wind(self.config.wind, np.random.default_rng(self.seed))
        self._idle = np.zeros(4)
        self.reset(self.config.seed)

    @property
    def time_s(self) -> float:
        # Counted in whole steps so that long runs do not accumulate float error.
        return self._steps * self.dt

    @property
    def steps(self) -> int:
        return self._steps

    def reset(self, seed: int | None = None) -> None:
        """Restart the clock, redraw the wind from ``seed`` and park both vehicles on the ground."""
        if seed is not None:
            self.seed = int(seed)
        self.wind = Wind(self.config.wind, np.random.default_rng(self.seed))
        self._steps = 0
        starts = {"chaser": self.config.chaser_start, "intruder": self.config.intruder_start}
        for name, vehicle in self.vehicles.items():
            north, east, yaw = starts[name]
            vehicle.reset((north, east, 0.0), yaw, airborne=False, time_s=0.0)

    def wind_at(self, name: str) -> np.ndarray | None:
        """The air velocity the named vehicle feels now (None when the wind is off)."""
        if not self.config.wind.enabled:
            return None
        return self.wind.sample(self.time_s, self.vehicles[name].state.position_ned)

    def step(self, commands: dict[str, np.ndarray]) -> None:
        """Advance both vehicles one ``dt``. A vehicle missing from ``commands`` gets motors off.

        Every command is validated before any vehicle moves, so a bad one leaves the world untouched.
        """
        unknown = set(commands) - set(self.vehicles)
        if unknown:
            raise ValueError(f"unknown vehicles {sorted(unknown)}; have {list(self.vehicles)}")
        for name, cmd in commands.items():
            _check_commands(name, cmd)
        for name, vehicle in self.vehicles.items():
            vehicle.step(commands.get(name, self._idle), self.wind_at(name))
        self._steps += 1


def _check_commands(name: str, cmd: np.ndarray) -> None:
    try:
        c0, c1, c2, c3 = cmd
        ok = 0.0 <= c0 <= 1.0 and 0.0 <= c1 <= 1.0 and 0.0 <= c2 <= 1.0 and 0.0 <= c3 <= 1.0  # False for NaN
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise ValueError(f"{name}: motor commands must be 4 finite values in [0, 1], got {cmd!r}")
