"""The chaser's own rotation between two frames, as a pixel warp for the box filter.

A yawing chaser moves everything in the image: at 320 px / 90 deg, 1 rad/s of yaw shifts the
intruder ~16 px per 0.1 s step, far more than a small box's own motion. A constant-velocity
filter on raw pixels mistakes that for the intruder's velocity, coasts the wrong way when the yaw
rate changes, and gates out the intruder it should match. Rotating the track by the camera's
change of attitude first (pure rotation: the bearing to a distant intruder does not change when
the camera turns) leaves the filter only the intruder's own motion to model.

The attitude comes from CAMERA_IMAGE_CAPTURED's ``q`` (the camera's orientation at capture, what
the SITL camera sends), or else from the autopilot's latest ATTITUDE. Camera axes: x along the
optical axis, y right, z down (body FRD tilted up by the mount pitch); pinhole at the image
centre with square pixels, as ``flightsim.render.camera`` and most autopilot cameras.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class EgoMotionConfig:
    hfov_deg: float = 90.0  # the camera's horizontal field of view (``chase sitl --camera-hfov``)
    mount_pitch_deg: float = 0.0  # positive: the optical axis tilted up from the body's x axis

    def __post_init__(self) -> None:
        if not 1.0 <= self.hfov_deg <= 179.0:
            raise ValueError(f"camera hfov must be in 1..179 deg, got {self.hfov_deg}")
        if not math.isfinite(self.mount_pitch_deg) or abs(self.mount_pitch_deg) > 90.0:
            raise ValueError(f"camera mount pitch must be within +-90 deg, got {self.mount_pitch_deg}")


def matrix_from_quaternion(q: tuple[float, float, float, float] | list[float]) -> np.ndarray | None:
    """World-from-body rotation from a MAVLink quaternion (w, x, y, z); None if it is not one."""
    arr = np.asarray(q, dtype=np.float64)
    if arr.shape != (4,) or not np.all(np.isfinite(arr)):
        return None
    norm = float(np.linalg.norm(arr))
    if norm < 0.5 or norm > 1.5:  # zeros or garbage: not an attitude
        return None
    w, x, y, z = arr / norm
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def matrix_from_euler(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """World (NED) from body (FRD) for ZYX Euler angles in radians, as ATTITUDE reports them."""
    cr, sr, cp, sp, cy, sy = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch), math.cos(yaw), math.sin(yaw)
    return np.array([
        [cp * cy, sr * sp * cy - cr * sy, cr * sp * cy + sr * sy],
        [cp * sy, sr * sp * sy + cr * cy, cr * sp * sy - sr * cy],
        [-sp, sr * cp, cr * cp],
    ])


class PixelWarp:
    """Where a pixel of the earlier frame lies in the later one if only the camera turned."""

    def __init__(self, world_from_body_then: np.ndarray, world_from_body_now: np.ndarray,
                 width: float, height: float, config: EgoMotionConfig | None = None) -> None:
        config = config or EgoMotionConfig()
        p = math.radians(config.mount_pitch_deg)
        body_from_cam = np.array([[math.cos(p), 0.0, math.sin(p)], [0.0, 1.0, 0.0], [-math.sin(p), 0.0, math.cos(p)]])
        # now_from_then, in camera axes: a ray fixed in the world, seen from the new attitude
        self.rotation = body_from_cam.T @ world_from_body_now.T @ world_from_body_then @ body_from_cam
        self.f = (width / 2.0) / math.tan(math.radians(config.hfov_deg) / 2.0)
        self.cx, self.cy = width / 2.0, height / 2.0

    def __call__(self, u: float, v: float) -> tuple[float, float] | None:
        """The pixel (u, v) moved by the camera's rotation; None if it went behind the camera."""
        ray = self.rotation @ np.array([1.0, (u - self.cx) / self.f, (v - self.cy) / self.f])
        if ray[0] <= 1e-6:
            return None
        return float(self.cx + self.f * ray[1] / ray[0]), float(self.cy + self.f * ray[2] / ray[0])
