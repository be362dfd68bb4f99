"""A leash for real flights: the chaser's own commands never take it farther than ``max_range_m``
horizontally from an anchor (where the chase began) nor higher than ``max_altitude_m`` above home.

An intruder that flies away would otherwise be followed across the field, over the trees, out of
radio range. ArduCopter's fence (FENCE_ENABLE) is the autopilot's own answer and should be set too;
the leash is the agent's, so it holds on any vehicle and never needs a mode change: like
``agent.action.AltitudeFloor``, it shapes each setpoint so the vehicle can still stop in time.

Towards a limit with ``room`` metres left the speed allowed is sqrt(2 * decel * room), what the
vehicle can brake from at ``decel_mps2`` (a fifth of ArduCopter's WPNAV_ACCEL of 2.5 m/s^2 by
default: it leaves room for the control period and the jerk limit); only the component towards
the limit is capped, so the chaser slides along the circle and keeps turning after the intruder.
Past a limit the outward component is replaced by ``recover_mps`` back in. Commands are body-frame
(forward, right, down) and the yaw turns them into north/east.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from agent.action import VelocityCommand
from agent.kinematics import body_to_ned, ned_to_body
from agent.settings_arg import bounded_float


@dataclass(frozen=True)
class Leash:
    max_range_m: float = 0.0  # 0: no horizontal limit
    max_altitude_m: float = 0.0  # above home; 0: no ceiling
    decel_mps2: float = 0.5
    recover_mps: float = 1.0

    def __post_init__(self) -> None:
        for name in ("max_range_m", "max_altitude_m", "decel_mps2", "recover_mps"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"Leash.{name} must be finite and >= 0, got {value!r}")

    @property
    def active(self) -> bool:
        return self.max_range_m > 0.0 or self.max_altitude_m > 0.0

    def allowed_speed(self, room_m: float) -> float:
        """The speed towards a limit ``room_m`` away the vehicle can still stop from (negative room:
        past it, so ``-recover_mps``, back)."""
        return math.sqrt(2.0 * self.decel_mps2 * room_m) if room_m > 0.0 else -self.recover_mps

    def limit(self, command: VelocityCommand, yaw_rad: float | None, offset_ne: np.ndarray | None,
              height_m: float | None) -> VelocityCommand:
        """``command`` shaped for a chaser ``offset_ne`` (north, east metres) from the anchor at
        ``height_m`` above home; an unknown yaw, offset or height leaves that part unchanged."""
        forward, right, down = command.forward_mps, command.right_mps, command.down_mps
        if self.max_altitude_m > 0.0 and height_m is not None and math.isfinite(height_m):
            up_allowed = self.allowed_speed(self.max_altitude_m - height_m)
            down = max(down, -up_allowed)  # up is -down
        if (self.max_range_m > 0.0 and yaw_rad is not None and math.isfinite(yaw_rad)
                and offset_ne is not None and np.all(np.isfinite(offset_ne))):
            distance = float(np.hypot(offset_ne[0], offset_ne[1]))
            if distance > 1e-6:
                out = np.array([offset_ne[0], offset_ne[1], 0.0]) / distance  # away from the anchor, level
                vel = body_to_ned((forward, right, down), yaw_rad)
                outward = float(vel @ out)
                allowed = self.allowed_speed(self.max_range_m - distance)
                if outward > allowed:
                    forward, right, _ = ned_to_body(vel + (allowed - outward) * out, yaw_rad)
        if (forward, right, down) == (command.forward_mps, command.right_mps, command.down_mps):
            return command
        return VelocityCommand(forward, right, down, command.yaw_rate_rads)


leash_range_arg = bounded_float("leash range", 0.0, unit="metres")  # argparse types of --leash / --max-altitude
max_altitude_arg = bounded_float("maximum altitude", 0.0, unit="metres")
