"""Yaw-only frame rotations shared by the observation and the action.

The "body" frame of the chaser's velocities is the heading frame ArduCopter uses for body-frame
velocity setpoints (MAV_FRAME_BODY_NED / BODY_OFFSET_NED): x forward along the current heading, y
right, z down, rotated from NED by yaw only (roll and pitch ignored), so the observation and the
command speak the same frame.
"""

from __future__ import annotations

import math

import numpy as np


def wrap_pi(angle: float) -> float:
    """Wrap an angle to [-pi, pi)."""
    return (float(angle) + math.pi) % (2.0 * math.pi) - math.pi


def ned_to_body(vel_ned: np.ndarray | tuple[float, float, float], yaw: float) -> np.ndarray:
    """NED vector -> (forward, right, down) in the heading frame of ``yaw`` (0 = north, clockwise)."""
    n, e, d = (float(v) for v in vel_ned)
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([c * n + s * e, -s * n + c * e, d])


def body_to_ned(vel_body: np.ndarray | tuple[float, float, float], yaw: float) -> np.ndarray:
    """(forward, right, down) in the heading frame of ``yaw`` -> NED. Inverse of ``ned_to_body``."""
    f, r, d = (float(v) for v in vel_body)
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([c * f - s * r, s * f + c * r, d])
