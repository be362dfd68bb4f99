"""Ground truth per frame: the intruder's bounding box from its projected mesh. Pure NumPy, no GL.

The box is the bounds of the projected mesh vertices; where the mesh crosses the near plane, the
points where its edges cross it are added, so the box stays exact for a partly-behind intruder.
Occlusion by terrain or trees is not considered (the box is where the intruder *would* be seen).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flightsim.render.camera import CameraConfig, CameraPose, camera_pose, project_gl
from flightsim.render.frames import body_to_world, check_finite_pose
from flightsim.state import Pose

Box = tuple[float, float, float, float]


@dataclass(frozen=True)
class TruthBox:
    """Where the intruder is in the image.

    in_view: some of its projected box lies inside the image (and in front of the camera).
    box_px: (x0, y0, x1, y1) continuous pixels, x right, y down, clipped to [0, W] x [0, H]; None when not in view.
    visible_fraction: area of the clipped box / area of the unclipped projected box (0 when not in view).
    distance_m: from the camera's optical centre to the intruder's origin.
    center_px: projection of the intruder's origin (may lie outside the image); None when behind the camera.
    """

    in_view: bool
    box_px: Box | None
    visible_fraction: float
    distance_m: float
    center_px: tuple[float, float] | None = None

    def normalised(self, width: int, height: int) -> tuple[float, float, float, float] | None:
        """YOLO form (cx, cy, w, h) in 0..1, or None."""
        if self.box_px is None:
            return None
        x0, y0, x1, y1 = self.box_px
        return ((x0 + x1) / 2 / width, (y0 + y1) / 2 / height, (x1 - x0) / width, (y1 - y0) / height)


class IntruderProjector:
    """Projects one rigid mesh (body-frame points + edges) into a camera."""

    def __init__(self, points_body: np.ndarray, edges: np.ndarray) -> None:
        self.points_body = np.asarray(points_body, dtype=float)
        self.edges = np.asarray(edges, dtype=np.int64)

    @classmethod
    def iris(cls) -> "IntruderProjector":
        """The projector for the rendered Iris-like quad (every palette shares its geometry)."""
        from flightsim.render.intruder import hull_points, mesh_edges, quad_soup

        soup = quad_soup()
        points = hull_points(soup)
        return cls(points, mesh_edges(soup, points))

    def silhouette_points(self, camera: CameraConfig, cam: CameraPose, intruder: Pose) -> np.ndarray:
        """(N, 2) pixel points whose bounds are the projected mesh's bounds (empty when all behind)."""
        pos, euler = check_finite_pose(intruder.position_ned, intruder.euler, "intruder")
        world = body_to_world(self.points_body, pos, euler)
        p = cam.world_to_gl(world)
        depth = -p[:, 2]
        front = depth > camera.znear_m
        if not front.any():
            return np.zeros((0, 2))
        pts = p[front]
        if not front.all():
            a, b = self.edges[:, 0], self.edges[:, 1]
            crossing = front[a] != front[b]
            if crossing.any():
                pa, pb = p[a[crossing]], p[b[crossing]]
                da, db = depth[a[crossing]], depth[b[crossing]]
                t = (camera.znear_m - da) / (db - da)
                pts = np.concatenate([pts, pa + (pb - pa) * t[:, None]])
        return project_gl(camera, pts)

    def truth(self, camera: CameraConfig, chaser: Pose, intruder: Pose) -> TruthBox:
        cam = camera_pose(camera, chaser)
        return self.truth_from_camera(camera, cam, intruder)

    def truth_from_camera(self, camera: CameraConfig, cam: CameraPose, intruder: Pose) -> TruthBox:
        uv = self.silhouette_points(camera, cam, intruder)
        centre_gl = cam.world_to_gl(np.asarray(intruder.position_ned, dtype=float)[None, :])
        distance = float(np.linalg.norm(centre_gl))
        centre = tuple(map(float, project_gl(camera, centre_gl)[0])) if -centre_gl[0, 2] > camera.znear_m else None
        return box_from_points(uv, camera.width, camera.height, distance, centre)


def box_from_points(uv: np.ndarray, width: int, height: int, distance_m: float,
                    center_px: tuple[float, float] | None = None) -> TruthBox:
    """TruthBox from projected silhouette points: bounds, clipped to the image."""
    if len(uv) == 0:
        return TruthBox(False, None, 0.0, distance_m, center_px)
    x0, y0 = uv.min(axis=0)
    x1, y1 = uv.max(axis=0)
    cx0, cy0 = max(x0, 0.0), max(y0, 0.0)
    cx1, cy1 = min(x1, float(width)), min(y1, float(height))
    if cx1 <= cx0 or cy1 <= cy0:
        return TruthBox(False, None, 0.0, distance_m, center_px)
    full = max((x1 - x0) * (y1 - y0), 1e-12)
    frac = float(min(1.0, (cx1 - cx0) * (cy1 - cy0) / full))
    return TruthBox(True, (float(cx0), float(cy0), float(cx1), float(cy1)), frac, distance_m, center_px)
