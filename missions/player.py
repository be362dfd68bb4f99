"""Play a mission: start poses, then a setpoint per step for the intruder's autopilot.

The intruder follows a planned reference (``reference(t)``): position, velocity and acceleration of a
smooth path within ArduCopter-like limits. Fed to GUIDED as a position + velocity + acceleration
target (``set_destination_posvelaccel``), the autopilot's own position controller corrects the error
and the velocity/acceleration act as feed-forward; ``IntruderSetpoint.velocity_command`` gives the
velocity-only form (feed-forward plus a clipped position correction) for ``set_velaccel``.

Determinism: one ``numpy.random.SeedSequence(seed)`` is split into independent streams (start poses,
episode speed, path, evasion, wind), so adding a draw to one never shifts the others. Given the same
seed and the same ``update`` calls (lockstep), every output is identical.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
import numpy as np

from flightsim.geodesy import CMAC, GeoPoint
from flightsim.state import Pose, VehicleState
from flightsim.wind import WindConfig
from missions.builder import Obstacles, PathBuilder, limits_of
from missions.evasion import RATE_ACCEL_BUDGET_MPS2, EvasionController, TimeWarp
from missions.path import Hold, Trajectory
from missions.schema import Mission, SprintRule
from missions.start import draw_start
from missions.weather import draw_wind

log = logging.getLogger(__name__)

HORIZON_MARGIN_S = 60.0


@dataclass(frozen=True, slots=True)
class ReferencePoint:
    """Where the intruder should be at a time: the ideal path point."""

    position_ned: np.ndarray
    velocity_ned: np.ndarray
    accel_ned: np.ndarray
    yaw_rad: float | None
    leg_index: int  # top-level leg; -1 before the mission starts
    done: bool  # every leg flown (holding at the end)


@dataclass(frozen=True, slots=True)
class IntruderSetpoint:
    """One step's target for the intruder autopilot (NED about home, SI units).

    position_ned / velocity_ned / accel_ned: the reference point and its feed-forward (GUIDED
    ``set_destination_posvelaccel``). yaw_rad: None = face travel. evading: an evasion is running.
    leg_index: the top-level leg being flown (-1 while waiting for the trigger). done: all legs flown.
    """

    position_ned: np.ndarray | None
    velocity_ned: np.ndarray | None
    accel_ned: np.ndarray | None
    yaw_rad: float | None
    evading: bool
    leg_index: int
    done: bool

    def velocity_command(self, position_ned: np.ndarray, gain: float = 1.0,
                         max_correction_mps: float = 3.0) -> np.ndarray:
        """Velocity-only target: feed-forward plus a clipped proportional pull onto the path."""
        ff = np.zeros(3) if self.velocity_ned is None else np.asarray(self.velocity_ned, dtype=float)
        if self.position_ned is None:
            return ff
        correction = gain * (np.asarray(self.position_ned, dtype=float) - np.asarray(position_ned, dtype=float))
        n = float(np.linalg.norm(correction))
        if n > max_correction_mps:
            correction *= max_correction_mps / n
        return ff + correction


class MissionPlayer:
    """One episode of a mission. ``seed`` None: the mission's ``seed``, else 0. ``obstacles``: the trees
    of the scene (``flightsim.render.obstacles.TreeObstacles``) that random walks steer round."""

    def __init__(self, mission: Mission, seed: int | None = None, home: GeoPoint = CMAC,
                 obstacles: Obstacles | None = None) -> None:
        self.mission = mission
        self.home = home
        self.seed = seed if seed is not None else (mission.seed if mission.seed is not None else 0)
        streams = np.random.SeedSequence(self.seed).spawn(5)
        start_rng, speed_rng, path_rng, evasion_rng, wind_rng = (np.random.default_rng(s) for s in streams)

        self._chaser_start, self._intruder_start = draw_start(mission.start, start_rng)
        self.episode_speed = mission.intruder_speed_mps.draw(speed_rng)
        self._wind = draw_wind(mission.wind, wind_rng)

        sprint = max((r.speed_factor for r in mission.evasion if isinstance(r, SprintRule)), default=1.0)
        horizon = mission.duration_s * sprint + HORIZON_MARGIN_S
        builder = PathBuilder(mission, path_rng, self.episode_speed, home=home, horizon_s=horizon,
                              obstacles=obstacles)
        self.trajectory: Trajectory = builder.build(np.array(self._intruder_start.position_ned),
                                                    self._intruder_start.euler[2])
        vmax = max((t.vp for t in self.trajectory.timed if not isinstance(t.piece, Hold)), default=1.0)
        self._max_factor = max(1.0, limits_of(mission).max_speed / max(vmax, 1e-6))
        self._max_rate_change = RATE_ACCEL_BUDGET_MPS2 / max(vmax, 1.0)
        self._evasion_rng = evasion_rng
        self._t_start: float | None = None
        self._armed_at: float | None = None  # when the trigger condition was first met
        self.warp: TimeWarp | None = None
        self.evasion: EvasionController | None = None
        if mission.trigger.when == "immediate":
            self._begin(mission.trigger.delay_s)
        log.debug("mission %s seed %d: speed %.2f m/s, path %.1f s", mission.name, self.seed,
                  self.episode_speed, self.trajectory.duration)

    # --- set-up ----------------------------------------------------------------------------------

    def start_poses(self) -> tuple[Pose, Pose]:
        """(chaser, intruder) start poses, drawn from the mission's ranges with the seed."""
        return self._chaser_start, self._intruder_start

    def wind_config(self) -> WindConfig:
        """The episode's wind for ``flightsim.world.WorldConfig(wind=...)`` (gusts drawn by the world's seed)."""
        return self._wind

    @property
    def start_time(self) -> float | None:
        """World time the mission clock started (None while waiting for the trigger)."""
        return self._t_start

    def _begin(self, t: float) -> None:
        self._t_start = t
        self.warp = TimeWarp(t, self._max_rate_change)
        self.evasion = EvasionController(list(self.mission.evasion), self.warp, self._evasion_rng, self._max_factor)
        log.info("mission %s starts at t=%.2f s", self.mission.name, t)

    def _check_trigger(self, t: float, chaser: VehicleState) -> None:
        trig = self.mission.trigger
        if self._t_start is not None:
            return
        if self._armed_at is None:
            airborne = (not chaser.on_ground) and chaser.altitude_m >= trig.altitude_m
            timed_out = trig.timeout_s is not None and t >= trig.timeout_s
            if airborne or timed_out:
                self._armed_at = t
                if timed_out and not airborne:
                    log.warning("mission %s: chaser not airborne after %.0f s, starting anyway",
                                self.mission.name, trig.timeout_s)
        if self._armed_at is not None:
            self._begin(self._armed_at + trig.delay_s)

    # --- per step --------------------------------------------------------------------------------

    def update(self, time_s: float, intruder: VehicleState, chaser: VehicleState) -> IntruderSetpoint:
        self._check_trigger(time_s, chaser)
        evading = False
        if self.evasion is not None and self._t_start is not None and self._t_start <= time_s \
                and not self.finished(time_s):
            evading = self.evasion.update(time_s, intruder.position_ned, chaser.position_ned)
        ref = self.reference(time_s)
        return IntruderSetpoint(ref.position_ned, ref.velocity_ned, ref.accel_ned, ref.yaw_rad, evading,
                                ref.leg_index, ref.done)

    def mission_time(self, time_s: float) -> float:
        """Seconds since the mission clock started (negative or 0 before)."""
        return time_s - self._t_start if self._t_start is not None else 0.0

    def finished(self, time_s: float) -> bool:
        return self._t_start is not None and time_s - self._t_start >= self.mission.duration_s

    def reference(self, time_s: float) -> ReferencePoint:
        """The ideal path point at ``time_s`` (world time), including the evasions fired so far."""
        if self._t_start is None or time_s < self._t_start or self.warp is None:
            p = np.array(self._intruder_start.position_ned, dtype=float)
            return ReferencePoint(p, np.zeros(3), np.zeros(3), self._intruder_start.euler[2], -1, False)
        tau = self.warp.tau(time_s)
        rate, rate_dot = self.warp.rate(time_s), self.warp.rate_dot(time_s)
        s = self.trajectory.sample(tau)
        pos, vel, acc = s.position, rate * s.velocity, rate * rate * s.accel + rate_dot * s.velocity
        if self.evasion is not None and self.evasion.jinks:
            dp, dv, da = self.evasion.offset(time_s)
            pos, vel, acc = pos + dp, vel + dv, acc + da
        return ReferencePoint(pos, vel, acc, s.yaw, s.leg_index, s.done)

    def path_length_m(self) -> float:
        return float(sum(p.length for p in self.trajectory.pieces))

