"""Rotations between the NED world, the FRD body frame and the OpenGL camera frame.

Conventions (see docs/ARCHITECTURE.md):
- world: local NED metres; body: x forward, y right, z down;
- euler (roll, pitch, yaw) is ZYX: R_world_body = Rz(yaw) @ Ry(pitch) @ Rx(roll);
- OpenGL camera frame (what pyrender expects): x right, y up, z backwards (the camera looks along -z).
The scene's vertices stay in NED: only the camera pose carries the NED -> OpenGL change of axes.
"""

from __future__ import annotations

import numpy as np

# Columns: the OpenGL camera axes (x right, y up, z back) expressed in the camera-mount FRD frame.
R_MOUNT_GL = np.array(
    [
        [0.0, 0.0, -1.0],
        [1.0, 0.0, 0.0],
        [0.0, -1.0, 0.0],
    ]
)


def rot_x(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def euler_to_matrix(euler: tuple[float, float, float] | np.ndarray) -> np.ndarray:
    """Body-to-NED rotation from (roll, pitch, yaw) in radians (aerospace ZYX order)."""
    roll, pitch, yaw = (float(v) for v in euler)
    return rot_z(yaw) @ rot_y(pitch) @ rot_x(roll)


def body_to_world(points_body: np.ndarray, position_ned, euler) -> np.ndarray:
    """(N, 3) body-frame points placed at a position (NED) and attitude (roll, pitch, yaw)."""
    return np.asarray(position_ned, dtype=float) + np.asarray(points_body, dtype=float) @ euler_to_matrix(euler).T


def pose_matrix(rotation: np.ndarray, position: np.ndarray) -> np.ndarray:
    """4x4 homogeneous transform from a 3x3 rotation and a translation."""
    m = np.eye(4)
    m[:3, :3] = rotation
    m[:3, 3] = position
    return m


def check_finite_pose(position: object, euler: object, what: str) -> tuple[np.ndarray, np.ndarray]:
    """Validate a pose (NaN/inf or wrong shape would silently poison the projection or the GL matrices)."""
    p = np.asarray(position, dtype=float)
    e = np.asarray(euler, dtype=float)
    if p.shape != (3,) or e.shape != (3,):
        raise ValueError(f"{what} pose needs 3 position and 3 euler values, got {p.shape} and {e.shape}")
    if not (np.all(np.isfinite(p)) and np.all(np.isfinite(e))):
        raise ValueError(f"{what} pose is not finite: position={p.tolist()} euler={e.tolist()}")
    return p, e
