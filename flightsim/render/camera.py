"""The chaser's forward camera: configuration, pinhole intrinsics and the mount.

Image coordinates are continuous pixels: x right, y down, the image spans [0, width] x [0, height]
and pixel (i, j) covers [i, i+1) x [j, j+1) (OpenGL's rasterisation convention). The principal point
is the image centre and pixels are square, so fy = fx = (width / 2) / tan(hfov / 2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from flightsim.render.frames import R_MOUNT_GL, check_finite_pose, euler_to_matrix, rot_y
from flightsim.state import Pose


@dataclass(frozen=True)
class CameraConfig:
    """What the chaser's camera is. fps is simulated-time frames per second; the caller schedules frames."""

    width: int = 320
    height: int = 240
    hfov_deg: float = 90.0
    mount_offset_m: tuple[float, float, float] = (0.1, 0.0, 0.0)  # body FRD, from the vehicle's origin
    mount_pitch_deg: float = 0.0  # positive tilts the camera up
    fps: float = 15.0
    jpeg_quality: int = 80
    znear_m: float = 0.1
    zfar_m: float = 6000.0

    def __post_init__(self) -> None:
        if int(self.width) != self.width or int(self.height) != self.height or self.width < 1 or self.height < 1:
            raise ValueError(f"camera image size must be positive integers, got {self.width}x{self.height}")
        if not (1.0 <= self.hfov_deg <= 170.0):
            raise ValueError(f"hfov_deg must be in [1, 170], got {self.hfov_deg}")
        if not (self.fps > 0 and math.isfinite(self.fps)):
            raise ValueError(f"fps must be positive, got {self.fps}")
        if not (1 <= self.jpeg_quality <= 100):
            raise ValueError(f"jpeg_quality must be in 1..100, got {self.jpeg_quality}")
        if not (0 < self.znear_m < self.zfar_m):
            raise ValueError(f"need 0 < znear < zfar, got {self.znear_m}, {self.zfar_m}")
        if not all(math.isfinite(v) for v in (*self.mount_offset_m, self.mount_pitch_deg)):
            raise ValueError("camera mount offset and pitch must be finite")

    @property
    def period_s(self) -> float:
        """Simulated seconds between frames."""
        return 1.0 / self.fps

    @property
    def fx(self) -> float:
        return (self.width / 2.0) / math.tan(math.radians(self.hfov_deg) / 2.0)

    @property
    def fy(self) -> float:
        return self.fx

    @property
    def cx(self) -> float:
        return self.width / 2.0

    @property
    def cy(self) -> float:
        return self.height / 2.0

    @property
    def vfov_deg(self) -> float:
        return math.degrees(2.0 * math.atan((self.height / 2.0) / self.fy))

    @property
    def K(self) -> np.ndarray:
        """3x3 intrinsic matrix (OpenCV convention: x right, y down, z forward)."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def scaled_canvas(self, width: int, height: int) -> "CameraConfig":
        """Same focal length and mount on a bigger (or smaller) image: a wider view centred alike."""
        hfov = math.degrees(2.0 * math.atan((width / 2.0) / self.fx))
        return replace(self, width=width, height=height, hfov_deg=hfov)


@dataclass(frozen=True)
class CameraPose:
    """Where the camera is in the world: optical centre (NED) and the OpenGL camera axes as columns."""

    position_ned: np.ndarray
    R_world_gl: np.ndarray  # columns: camera x right, y up, z back, in NED

    @property
    def gl_matrix(self) -> np.ndarray:
        """4x4 camera-to-world pose, as pyrender wants it (world = NED)."""
        m = np.eye(4)
        m[:3, :3] = self.R_world_gl
        m[:3, 3] = self.position_ned
        return m

    @property
    def forward_ned(self) -> np.ndarray:
        return -self.R_world_gl[:, 2]

    def world_to_gl(self, points_ned: np.ndarray) -> np.ndarray:
        """(N, 3) NED points -> (N, 3) in the OpenGL camera frame (visible points have z < 0)."""
        return (np.asarray(points_ned, dtype=float) - self.position_ned) @ self.R_world_gl


def camera_pose(config: CameraConfig, chaser: Pose) -> CameraPose:
    """The camera's pose for a chaser pose: body attitude, then the mount offset and pitch."""
    pos, euler = check_finite_pose(chaser.position_ned, chaser.euler, "chaser")
    R_world_body = euler_to_matrix(euler)
    # Positive mount pitch tilts the optical axis up: a rotation about body +y (FRD pitch-up).
    R_body_mount = rot_y(math.radians(config.mount_pitch_deg))
    R_world_gl = R_world_body @ R_body_mount @ R_MOUNT_GL
    centre = pos + R_world_body @ np.asarray(config.mount_offset_m, dtype=float)
    return CameraPose(centre, R_world_gl)


def project_gl(config: CameraConfig, points_gl: np.ndarray) -> np.ndarray:
    """(N, 3) OpenGL-camera points with z < 0 -> (N, 2) continuous pixel coordinates."""
    p = np.asarray(points_gl, dtype=float)
    depth = -p[:, 2]
    u = config.cx + config.fx * p[:, 0] / depth
    v = config.cy - config.fy * p[:, 1] / depth
    return np.stack([u, v], axis=1)


def project_world(config: CameraConfig, cam: CameraPose, points_ned: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Project NED points: returns (N, 2) pixels and an (N,) mask of points in front of the near plane."""
    p = cam.world_to_gl(np.atleast_2d(points_ned))
    front = -p[:, 2] > config.znear_m
    uv = np.full((len(p), 2), np.nan)
    if front.any():
        uv[front] = project_gl(config, p[front])
    return uv, front
