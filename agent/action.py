"""The chaser's action: 4 values in [-1, 1] -> body-frame velocity and yaw-rate command.

Encoding (index: meaning, unit after scaling, sign):
  0: forward velocity  m/s   + = along the heading
  1: lateral velocity  m/s   + = to the right
  2: vertical velocity m/s   + = DOWN (NED, as ArduCopter's body-frame velocity setpoint)
  3: yaw rate          rad/s + = clockwise seen from above (yaw right, as NED yaw)

Each value is clipped to [-1, 1] and multiplied by its limit in ``ActionScale`` (symmetric).

Presets:
- ``paper``: 1 m/s on each velocity axis (the paper clips every action component to (-1, 1) m/s) and
  1 rad/s yaw rate. The paper calls the 4th component "heading" but clips it with the same unit
  range; its ROS/ArduPilot stack commands velocity through a Twist whose angular.z is a yaw rate in
  rad/s, so a unit clip there is 1 rad/s (57 deg/s). We read it as a rate: an absolute heading in
  (-1, 1) rad could not turn the chaser round to follow an intruder behind it.
- ``default``: 8 m/s forward, 3 m/s lateral and vertical, 90 deg/s yaw rate: enough to close on a
  5 m/s intruder that speeds up when approached, and to turn faster than a close crossing target.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from agent.kinematics import body_to_ned
from agent.settings_arg import bounded_float

ACTION_DIM = 4


@dataclass(frozen=True)
class ActionScale:
    """Limits that one unit of normalised action means."""

    forward_mps: float = 8.0
    lateral_mps: float = 3.0
    vertical_mps: float = 3.0
    yaw_rate_rads: float = math.radians(90.0)

    def __post_init__(self) -> None:
        for name, value in asdict(self).items():
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"ActionScale.{name} must be finite and > 0, got {value!r}")

    @property
    def vector(self) -> np.ndarray:
        return np.array([self.forward_mps, self.lateral_mps, self.vertical_mps, self.yaw_rate_rads])

    @classmethod
    def preset(cls, name: str) -> "ActionScale":
        try:
            return ACTION_SCALES[name]
        except KeyError:
            raise ValueError(f"unknown action scale preset {name!r}; choose from {sorted(ACTION_SCALES)}") from None


ACTION_SCALES: dict[str, ActionScale] = {
    "paper": ActionScale(forward_mps=1.0, lateral_mps=1.0, vertical_mps=1.0, yaw_rate_rads=1.0),
    "default": ActionScale(),
}


@dataclass(frozen=True)
class VelocityCommand:
    """A body-frame velocity (forward, right, down; m/s) and yaw rate (rad/s, + clockwise)."""

    forward_mps: float
    right_mps: float
    down_mps: float
    yaw_rate_rads: float

    def velocity_ned(self, yaw: float) -> np.ndarray:
        """The same velocity in NED for a vehicle heading ``yaw`` (for LOCAL_NED setpoints)."""
        return body_to_ned((self.forward_mps, self.right_mps, self.down_mps), yaw)


def clip_action(action: np.ndarray | list[float]) -> np.ndarray:
    """Validate and clip a normalised action to [-1, 1]^4 (float32)."""
    a = np.asarray(action, dtype=np.float64).reshape(-1)
    if a.shape != (ACTION_DIM,):
        raise ValueError(f"action must have {ACTION_DIM} values, got shape {np.shape(action)}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"action must be finite, got {a.tolist()}")
    return np.clip(a, -1.0, 1.0).astype(np.float32)


def scale_action(action: np.ndarray | list[float], scale: ActionScale) -> VelocityCommand:
    """Normalised action -> physical command."""
    f, r, d, y = (float(v) for v in clip_action(action).astype(np.float64) * scale.vector)
    return VelocityCommand(f, r, d, y)


def unscale_action(command: VelocityCommand, scale: ActionScale) -> np.ndarray:
    """Physical command -> normalised action (clipped), e.g. to log a hand-flown command."""
    raw = np.array([command.forward_mps, command.right_mps, command.down_mps, command.yaw_rate_rads]) / scale.vector
    return clip_action(raw)


@dataclass(frozen=True)
class AltitudeFloor:
    """A height above home the chaser's own commands never take it below (a safety shield).

    A chaser following an intruder that lands (or dives) would otherwise follow it into the ground,
    where the autopilot's land detector disarms it. The descent allowed at ``room`` metres above the
    floor is sqrt(2 * decel * room): what the vehicle can still brake from at ``decel_mps2`` (half of
    ArduCopter's default WPNAV_ACCEL_Z of 1 m/s^2, leaving room for the control period and the jerk
    limit). Below the floor the vehicle climbs at ``recover_mps`` or faster. ``min_m`` 0 switches it
    off. Height is above home (GLOBAL_POSITION_INT relative_alt): over rising terrain a real flight
    needs its own margin.
    """

    min_m: float = 0.0
    decel_mps2: float = 0.5
    recover_mps: float = 1.0

    def __post_init__(self) -> None:
        for name in ("min_m", "decel_mps2", "recover_mps"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"AltitudeFloor.{name} must be finite and >= 0, got {value!r}")

    @property
    def active(self) -> bool:
        return self.min_m > 0.0

    def limit(self, command: VelocityCommand, height_m: float | None) -> VelocityCommand:
        """``command`` with its down velocity limited at height ``height_m`` (None: unknown, unchanged)."""
        if not self.active or height_m is None or not math.isfinite(height_m):
            return command
        room = height_m - self.min_m
        if room <= 0.0:
            down = min(command.down_mps, -self.recover_mps)
        else:
            down = min(command.down_mps, math.sqrt(2.0 * self.decel_mps2 * room))
        if down == command.down_mps:
            return command
        return VelocityCommand(command.forward_mps, command.right_mps, down, command.yaw_rate_rads)


min_altitude_arg = bounded_float("minimum altitude", 0.0, unit="metres")  # argparse type of --min-altitude
