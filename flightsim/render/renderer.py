"""ChaseRenderer: what the chaser's camera sees, off screen with pyrender (EGL), plus ground truth.

All ChaseRenderers of a process share one EGL context that lives as long as the process (deleting
an EGL renderer tears down the display the others share); child processes that render must be
started with 'spawn' (a fork after a context exists hangs).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

from flightsim.render import gl  # selects EGL before pyrender/OpenGL load

import numpy as np  # noqa: E402
import pyrender  # noqa: E402
from pyrender.constants import RenderFlags  # noqa: E402

from flightsim.render.camera import CameraConfig, camera_pose  # noqa: E402
from flightsim.render.frames import check_finite_pose, euler_to_matrix, pose_matrix  # noqa: E402
from flightsim.render.geometry import Lighting, Soup, bake_soup, face_normals  # noqa: E402
from flightsim.render.intruder import hull_points, mesh_edges, quad_soup  # noqa: E402
from flightsim.render.scene import MeshArrays, Scene, SceneConfig, build_scene, car_soup  # noqa: E402
from flightsim.render.truth import IntruderProjector, TruthBox  # noqa: E402
from flightsim.state import Pose  # noqa: E402

log = logging.getLogger(__name__)

# The segmentation-only copy of the quad needs some colours; any fixed light will do.
_QUAD_LIGHT_BODY = np.array([0.35, 0.25, -0.90]) / np.linalg.norm([0.35, 0.25, -0.90])


@dataclass(frozen=True)
class RenderedFrame:
    rgb: np.ndarray  # (H, W, 3) uint8, row 0 at the top
    truth: TruthBox


def _mesh(arrays: MeshArrays) -> pyrender.Mesh:
    pos, col, idx = arrays
    # No normals: the FLAT shader does not need them (and without them the vertex shader skips
    # a per-vertex matrix inverse on llvmpipe).
    material = pyrender.MetallicRoughnessMaterial(baseColorFactor=[1.0, 1.0, 1.0, 1.0], doubleSided=False)
    return pyrender.Mesh([pyrender.Primitive(positions=pos, color_0=col, indices=idx, material=material)])


def _merge(parts: list[MeshArrays]) -> MeshArrays:
    offsets = np.cumsum([0] + [len(p[0]) for p in parts[:-1]])
    return (np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts]),
            np.concatenate([p[2] + np.uint32(o) for p, o in zip(parts, offsets)]))


class _Movers:
    """Cars and the intruder as one dynamic mesh, posed on the CPU each frame.

    The intruder's light is re-baked per frame from its attitude (a few hundred faces), so its
    shading follows the sun as it turns; each car keeps one heading, so its light is baked once."""

    def __init__(self, scene: Scene, quad: Soup) -> None:
        self.scene = scene
        self.quad = quad
        light = scene.lighting
        road_dir = scene.terrain.params.road.direction_ne
        car_local, car_colours = [], []
        for car in scene.cars:
            heading = math.atan2(road_dir[1], road_dir[0]) + (0.0 if car.speed >= 0 else math.pi)
            sun_car = euler_to_matrix((0.0, 0.0, heading)).T @ np.asarray(light.sun_dir_ned)
            pos, col, _ = bake_soup(car_soup(car.color), light, sun_dir=sun_car)
            car_local.append(pos.astype(np.float64))
            car_colours.append(col)
        self.car_local = car_local
        self.car_colours = np.concatenate(car_colours) if car_colours else np.zeros((0, 4), np.float32)
        self.quad_local = quad.tris.reshape(-1, 3)
        self.quad_normals = face_normals(quad.tris)
        self.light = light
        pos, col = self._arrays(np.eye(3), np.zeros(3), 0.0)
        self.dynamic = gl.DynamicMesh(pos, col)

    def _arrays(self, R: np.ndarray, t: np.ndarray, time_s: float) -> tuple[np.ndarray, np.ndarray]:
        cars = [local @ m[:3, :3].T + m[:3, 3] for local, m in zip(self.car_local, self.scene.car_matrices(time_s))]
        quad = self.quad_local @ R.T + t
        sun_body = R.T @ np.asarray(self.light.sun_dir_ned)
        rgb = self.light.shade(self.quad_normals, self.quad.albedo, sun_body)
        quad_col = np.concatenate([np.repeat(rgb, 3, axis=0), np.ones((len(quad), 1))], axis=1)
        pos = np.concatenate(cars + [quad]).astype(np.float32)
        return pos, np.concatenate([self.car_colours, quad_col.astype(np.float32)])

    def update(self, R: np.ndarray, t: np.ndarray, time_s: float) -> None:
        self.dynamic.update(*self._arrays(R, t, time_s))


class ChaseRenderer:
    """Renders the chaser's view of the intruder over a seeded scene."""

    def __init__(self, scene: SceneConfig | None = None, camera: CameraConfig | None = None) -> None:
        self.camera = camera or CameraConfig()
        self._scene_config = scene or SceneConfig()
        self._pr: pyrender.Scene | None = None
        self.scene: Scene
        self.set_scene(self._scene_config.seed)

    # -- scene -----------------------------------------------------------------------------------

    def set_scene(self, seed: int) -> None:
        """Rebuild the world for ``seed`` (terrain, forest, road, cars, light, the intruder's colours)."""
        cfg = SceneConfig(**{**self._scene_config.__dict__, "seed": int(seed)})
        self._scene_config = cfg
        self.scene = build_scene(cfg)
        light = self.scene.lighting
        pr = pyrender.Scene(bg_color=[*light.sky_horizon_rgb, 1.0], ambient_light=[0.0, 0.0, 0.0])
        # Draw calls cost Python and llvmpipe set-up: everything static is one mesh, the sky a
        # second (it follows the camera), everything that moves a third.
        static = _merge([self.scene.meshes[k] for k in ("terrain", "road", "forest")])
        pr.add(_mesh(static), name="static")
        log.debug("scene %d: %d static triangles, %d trees, %d cars", cfg.seed, len(static[2]),
                  len(self.scene.trees.height), len(self.scene.cars))
        self._sky = pr.add(_mesh(self.scene.meshes["sky"]), name="sky")
        self._movers = _Movers(self.scene, quad_soup(self.scene.palette))
        pr.add(self._movers.dynamic.mesh, name="movers")
        quad = self._movers.quad
        # The intruder alone, for the segmentation pass only.
        self._intruder_seg = pr.add(_mesh(bake_soup(quad, light, sun_dir=_QUAD_LIGHT_BODY)), name="intruder")
        self._intruder_seg.mesh.is_visible = False
        points = hull_points(quad)
        self._projector = IntruderProjector(points, mesh_edges(quad, points))
        c = self.camera
        cam = pyrender.IntrinsicsCamera(c.fx, c.fy, c.cx, c.cy, znear=c.znear_m, zfar=c.zfar_m)
        self._cam = pr.add(cam, name="camera")
        self._pr = pr

    @property
    def lighting(self) -> Lighting:
        return self.scene.lighting

    def terrain_height(self, n: float, e: float) -> float:
        return float(self.scene.terrain_height(n, e))

    # -- frames ----------------------------------------------------------------------------------

    def truth(self, chaser: Pose, intruder: Pose) -> TruthBox:
        """Ground truth by projection only (no GL)."""
        return self._projector.truth(self.camera, chaser, intruder)

    @property
    def projector(self) -> IntruderProjector:
        return self._projector

    def _pose_nodes(self, chaser: Pose, intruder: Pose, time_s: float) -> None:
        cam = camera_pose(self.camera, chaser)
        pos, euler = check_finite_pose(intruder.position_ned, intruder.euler, "intruder")
        if not math.isfinite(time_s):
            raise ValueError(f"time_s must be finite, got {time_s}")
        pr = self._pr
        pr.set_pose(self._cam, cam.gl_matrix)
        pr.set_pose(self._sky, pose_matrix(np.eye(3), cam.position_ned))
        R = euler_to_matrix(euler)
        pr.set_pose(self._intruder_seg, pose_matrix(R, pos))
        self._movers.update(R, pos, time_s)

    def render(self, chaser: Pose, intruder: Pose, time_s: float = 0.0) -> RenderedFrame:
        """The chaser's camera image at ``time_s`` (cars move with time) and the intruder's true box."""
        self._pose_nodes(chaser, intruder, time_s)
        rgb, _ = self._context().render_rgb(self._pr, RenderFlags.FLAT)
        return RenderedFrame(rgb, self.truth(chaser, intruder))

    def render_depth(self, chaser: Pose, intruder: Pose, time_s: float = 0.0, *, raw: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """Colour and depth: metres along the optical axis (0 where only sky), or with ``raw`` the
        depth buffer as stored (0..1, cheaper, same order)."""
        self._pose_nodes(chaser, intruder, time_s)
        rgb, z = self._context().render_rgb(self._pr, RenderFlags.FLAT, depth=True)
        return rgb, (z if raw else gl.linear_depth(z, self.camera.znear_m, self.camera.zfar_m))

    def segmentation(self, chaser: Pose, intruder: Pose) -> np.ndarray:
        """(H, W) bool: the pixels the intruder covers, drawn alone (no occlusion)."""
        return self.segmentation_depth(chaser, intruder, depth=False)[0]

    def segmentation_depth(self, chaser: Pose, intruder: Pose, depth: bool = True) -> tuple[np.ndarray, np.ndarray | None]:
        """The intruder drawn alone: (H, W) bool mask and, if asked, its raw depth buffer (0..1)."""
        self._pose_nodes(chaser, intruder, 0.0)
        self._intruder_seg.mesh.is_visible = True
        try:
            rgb, z = self._context().render_rgb(self._pr, RenderFlags.SEG, depth=depth,
                                                seg_node_map={self._intruder_seg: (255, 255, 255)})
        finally:
            self._intruder_seg.mesh.is_visible = False
        return rgb[..., 0] > 127, z

    def intruder_pixels(self, chaser: Pose, intruder: Pose, time_s: float,
                        scene_z: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(drawn, visible): (H, W) bool masks of the pixels the intruder covers when drawn alone, and
        of those not hidden behind terrain, trees or cars (what the camera image actually shows of it).

        ``scene_z``: the raw depth buffer of the full frame (``render_depth(..., raw=True)``) if at hand."""
        if scene_z is None:
            _, scene_z = self.render_depth(chaser, intruder, time_s, raw=True)
        drawn, own_z = self.segmentation_depth(chaser, intruder)
        visible = drawn.copy()
        if drawn.any():
            n, f = self.camera.znear_m, self.camera.zfar_m
            scene_m = gl.linear_depth(scene_z[drawn], n, f)
            own_m = gl.linear_depth(own_z[drawn], n, f)
            # something else in front of the intruder's surface there (5 cm: depth-buffer precision)
            visible[drawn] = ~(scene_m < own_m - 0.05)
        return drawn, visible

    def occluded_fraction(self, chaser: Pose, intruder: Pose, time_s: float, scene_z: np.ndarray | None = None) -> float:
        """Share of the intruder's pixels hidden behind terrain, trees or cars (0 when none drawn).

        ``scene_z``: the raw depth buffer of the full frame (``render_depth(..., raw=True)``) if at hand."""
        drawn, visible = self.intruder_pixels(chaser, intruder, time_s, scene_z)
        return occluded_share(drawn, visible)

    def _context(self) -> gl.FastOffscreenRenderer:
        return gl.shared_offscreen(self.camera.width, self.camera.height)


def occluded_share(drawn: np.ndarray, visible: np.ndarray) -> float:
    """Hidden share of the drawn intruder pixels (0 when none drawn)."""
    n = int(drawn.sum())
    return 0.0 if n == 0 else float((drawn & ~visible).sum()) / n
