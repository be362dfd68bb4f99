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


def ned_to_body_frd(vec_ned: np.ndarray | tuple[float, float, float], roll: float, pitch: float,
                    yaw: float) -> np.ndarray:
    """NED vector -> the body's own forward-right-down axes (full ZYX attitude, roll and pitch too):
    the frame of a camera fixed along the body's x axis."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    body_to_ned_matrix = np.array([
        [cp * cy, sr * sp * cy - cr * sy, cr * sp * cy + sr * sy],
        [cp * sy, sr * sp * sy + cr * cy, cr * sp * sy - sr * cy],
        [-sp, sr * cp, cr * cp],
    ])
    return body_to_ned_matrix.T @ np.asarray(vec_ned, dtype=np.float64).reshape(3)


def camera_frd(rel_ned: np.ndarray | tuple[float, float, float], attitude: np.ndarray | tuple[float, float, float],
               mount_pitch_rad: float = 0.0) -> tuple[float, float, float]:
    """NED vector -> the axes of a forward camera fixed to the body and tilted up by
    ``mount_pitch_rad`` about the body's right axis (the SITL camera's ``--camera-pitch``):
    (along the optical axis, right, down in the image)."""
    forward, right, down = ned_to_body_frd(rel_ned, *attitude)
    if mount_pitch_rad == 0.0:
        return float(forward), float(right), float(down)
    c, s = math.cos(mount_pitch_rad), math.sin(mount_pitch_rad)
    return float(c * forward - s * down), float(right), float(s * forward + c * down)


def in_camera_view(rel_ned: np.ndarray, attitude: np.ndarray | tuple[float, float, float], *,
                   hfov_rad: float = math.radians(90.0), aspect: float = 4.0 / 3.0,
                   max_range_m: float = 40.0, radius_m: float = 0.3, mount_pitch_rad: float = 0.0) -> bool:
    """Is any part of a ball of ``radius_m`` around ``rel_ned`` (metres from the chaser; the intruder
    is ~0.5 m across) inside the field of view of a forward camera fixed to the body (pinhole,
    tilted up by ``mount_pitch_rad``), and nearer than ``max_range_m`` (beyond ~40 m an intruder is
    under 2 px at 320x240)? Geometry only: no occlusion."""
    forward, right, down = camera_frd(rel_ned, attitude, mount_pitch_rad)
    if forward <= -radius_m or float(np.linalg.norm(rel_ned)) > max_range_m:
        return False
    half_h = hfov_rad / 2.0
    half_v = math.atan(math.tan(half_h) / aspect)
    # Distance of the centre outside each side plane of the view frustum, against the radius.
    outside_h = (abs(right) * math.cos(half_h) - forward * math.sin(half_h))
    outside_v = (abs(down) * math.cos(half_v) - forward * math.sin(half_v))
    return bool(outside_h <= radius_m and outside_v <= radius_m)


def image_position(rel_ned: np.ndarray, attitude: np.ndarray | tuple[float, float, float], *,
                   hfov_rad: float = math.radians(90.0), aspect: float = 4.0 / 3.0,
                   min_forward_m: float = 0.1, mount_pitch_rad: float = 0.0) -> tuple[float, float] | None:
    """Where the intruder's centre at ``rel_ned`` falls in the image of the body-fixed forward
    camera (pinhole, tilted up by ``mount_pitch_rad``): (u, v) normalised like the boxes, 0..1
    inside the frame and beyond it outside; None behind the camera. Ground truth for the logs (is
    the policy's box on the intruder?)."""
    forward, right, down = camera_frd(rel_ned, attitude, mount_pitch_rad)
    if forward < min_forward_m:
        return None
    tan_h = math.tan(hfov_rad / 2.0)
    tan_v = tan_h / aspect
    return 0.5 + 0.5 * right / (forward * tan_h), 0.5 + 0.5 * down / (forward * tan_v)
