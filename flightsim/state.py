"""Vehicle state as the world reports it: local NED about the home point, SI units."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


def _zeros3() -> np.ndarray:
    return np.zeros(3)


@dataclass(slots=True)
class VehicleState:
    """Truth state of one vehicle at ``time_s`` (simulated seconds since the world started).

    position_ned: metres from the home point (north, east, down).
    velocity_ned: m/s in the same frame.
    euler: roll, pitch, yaw in radians; yaw in [-pi, pi), 0 = north, positive clockwise seen from above.
    quaternion: body-to-NED rotation (w, x, y, z).
    body_rates: p, q, r in rad/s (body frame).
    accel_body: specific force in m/s^2 (body frame), what an accelerometer reads (about -9.81 z at rest).
    on_ground: true while a ground contact carries load.
    motor_outputs: the last motor commands applied, 0..1, ArduPilot Quad-X order.
    """

    time_s: float = 0.0
    position_ned: np.ndarray = field(default_factory=_zeros3)
    velocity_ned: np.ndarray = field(default_factory=_zeros3)
    euler: np.ndarray = field(default_factory=_zeros3)
    quaternion: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0, 0.0]))
    body_rates: np.ndarray = field(default_factory=_zeros3)
    accel_body: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, -9.80665]))
    on_ground: bool = True
    motor_outputs: np.ndarray = field(default_factory=lambda: np.zeros(4))

    @property
    def yaw(self) -> float:
        return float(self.euler[2])

    @property
    def altitude_m(self) -> float:
        """Height above home (positive up)."""
        return float(-self.position_ned[2])


@dataclass(frozen=True, slots=True)
class Pose:
    """Where a body is and how it is turned: enough to draw it or to place a vehicle."""

    position_ned: tuple[float, float, float]
    euler: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @classmethod
    def of(cls, state: VehicleState) -> "Pose":
        return cls(tuple(map(float, state.position_ned)), tuple(map(float, state.euler)))
