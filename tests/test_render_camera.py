"""Camera model, frames and projection-only ground truth (no GL)."""

import math

import numpy as np
import pytest

from flightsim.render.camera import CameraConfig, camera_pose, project_world
from flightsim.render.intruder import hull_points, mesh_edges, quad_soup
from flightsim.render.scene import SceneConfig, build_scene
from flightsim.render.truth import IntruderProjector
from flightsim.state import Pose

CAM = CameraConfig(width=320, height=240, hfov_deg=90.0, mount_offset_m=(0.0, 0.0, 0.0))


@pytest.fixture(scope="module")
def projector() -> IntruderProjector:
    return IntruderProjector.iris()


def test_iris_projector_is_the_quad_mesh() -> None:
    soup = quad_soup()
    pts = hull_points(soup)
    assert np.array_equal(IntruderProjector.iris().points_body, pts)
    assert np.array_equal(IntruderProjector.iris().edges, mesh_edges(soup, pts))


def _px(chaser: Pose, point_ned, cam: CameraConfig = CAM) -> np.ndarray:
    uv, front = project_world(cam, camera_pose(cam, chaser), np.array([point_ned], dtype=float))
    assert front[0]
    return uv[0]


def test_intrinsics_from_resolution_and_fov() -> None:
    assert CAM.fx == pytest.approx(160.0) and CAM.fy == pytest.approx(160.0)
    assert (CAM.cx, CAM.cy) == (160.0, 120.0)
    assert CAM.vfov_deg == pytest.approx(2 * math.degrees(math.atan(120 / 160)))


def test_ned_axes_map_to_image_axes() -> None:
    level = Pose((0.0, 0.0, -10.0))
    assert _px(level, (10, 0, -10)) == pytest.approx([160, 120])
    right = _px(level, (10, 1, -10))  # east of the optical axis: to the right
    assert right[0] == pytest.approx(176.0) and right[1] == pytest.approx(120.0)
    above = _px(level, (10, 0, -11))  # up (smaller down): towards the top of the image
    assert above[1] == pytest.approx(104.0) and above[0] == pytest.approx(160.0)
    facing_east = Pose((0.0, 0.0, -10.0), (0.0, 0.0, math.pi / 2))
    assert _px(facing_east, (0, 10, -10)) == pytest.approx([160, 120])
    assert _px(facing_east, (-1, 10, -10))[0] == pytest.approx(176.0)  # north is on the left when facing east


def test_attitude_and_mount_pitch() -> None:
    nose_up = Pose((0.0, 0.0, -10.0), (0.0, math.radians(10), 0.0))
    # A point dead ahead on the horizon drops below the centre when the nose pitches up.
    assert _px(nose_up, (10, 0, -10))[1] == pytest.approx(120 + 160 * math.tan(math.radians(10)))
    tilted = CameraConfig(width=320, height=240, mount_offset_m=(0, 0, 0), mount_pitch_deg=10.0)
    assert _px(Pose((0.0, 0.0, -10.0)), (10, 0, -10), tilted)[1] == pytest.approx(120 + 160 * math.tan(math.radians(10)))
    rolled_right = Pose((0.0, 0.0, -10.0), (math.radians(30), 0.0, 0.0))
    # Rolling right turns the world anticlockwise in the image: a point up-ahead moves to the left.
    assert _px(rolled_right, (10, 0, -11))[0] < 160


def test_mount_offset_moves_the_optical_centre() -> None:
    cam = CameraConfig(mount_offset_m=(0.1, 0.0, 0.0))
    pose = camera_pose(cam, Pose((1.0, 2.0, -3.0), (0.0, 0.0, math.pi / 2)))
    assert pose.position_ned == pytest.approx([1.0, 2.1, -3.0])
    assert pose.forward_ned == pytest.approx([0.0, 1.0, 0.0], abs=1e-12)


def test_truth_in_view_centred(projector: IntruderProjector) -> None:
    t = projector.truth(CAM, Pose((0.0, 0.0, -10.0)), Pose((10.0, 0.0, -10.0)))
    assert t.in_view and t.visible_fraction == pytest.approx(1.0)
    x0, y0, x1, y1 = t.box_px
    assert x0 < 160 < x1 and y0 < 120 < y1
    assert x1 - x0 == pytest.approx(160 * 0.54 / 10, rel=0.15)  # ~0.54 m across at 10 m
    assert t.distance_m == pytest.approx(10.0)
    assert t.center_px == pytest.approx((160.0, 120.0))


def test_truth_empty_behind_and_out_of_view(projector: IntruderProjector) -> None:
    chaser = Pose((0.0, 0.0, -10.0))
    behind = projector.truth(CAM, chaser, Pose((-5.0, 0.0, -10.0)))
    assert not behind.in_view and behind.box_px is None and behind.center_px is None
    aside = projector.truth(CAM, chaser, Pose((5.0, 8.0, -10.0)))  # 58 degrees off axis, hfov/2 = 45
    assert not aside.in_view and aside.box_px is None and aside.visible_fraction == 0.0
    above = projector.truth(CAM, chaser, Pose((5.0, 0.0, -20.0)))
    assert not above.in_view


def test_truth_clipped_at_the_edge(projector: IntruderProjector) -> None:
    chaser = Pose((0.0, 0.0, -10.0))
    # Centre exactly on the right edge: about half the box is inside.
    t = projector.truth(CAM, chaser, Pose((5.0, 5.0, -10.0)))
    assert t.in_view and t.box_px[2] == pytest.approx(320.0)
    assert 0.3 < t.visible_fraction < 0.7


def test_truth_when_the_mesh_crosses_the_near_plane(projector: IntruderProjector) -> None:
    cam = CameraConfig(mount_offset_m=(0.0, 0.0, 0.0), znear_m=0.1)
    t = projector.truth(cam, Pose((0.0, 0.0, -10.0)), Pose((0.1, 0.0, -10.0)))  # props reach behind the camera
    assert t.in_view and all(np.isfinite(t.box_px))
    x0, y0, x1, y1 = t.box_px
    # Props fill the width; the top is the canopy (6.5 cm up) seen at the near plane (0.1 m ahead).
    assert (x0, x1, y1) == pytest.approx((0.0, 320.0, 240.0))
    assert y0 == pytest.approx(120 - 160 * 0.065 / 0.1, abs=1.0)


@pytest.mark.parametrize("bad", [float("nan"), float("inf")])
def test_non_finite_poses_are_rejected(projector: IntruderProjector, bad: float) -> None:
    with pytest.raises(ValueError, match="intruder"):
        projector.truth(CAM, Pose((0.0, 0.0, -10.0)), Pose((bad, 0.0, -10.0)))
    with pytest.raises(ValueError, match="chaser"):
        projector.truth(CAM, Pose((0.0, 0.0, -10.0), (0.0, bad, 0.0)), Pose((5.0, 0.0, -10.0)))


@pytest.mark.parametrize("kwargs", [dict(width=0), dict(height=0), dict(width=-5), dict(hfov_deg=0.0),
                                    dict(fps=0.0), dict(jpeg_quality=0), dict(width=10.5)])
def test_bad_camera_configs_are_rejected(kwargs: dict) -> None:
    with pytest.raises(ValueError):
        CameraConfig(**kwargs)


def test_terrain_flat_at_home_and_hilly_elsewhere() -> None:
    scene = build_scene(SceneConfig(seed=3, n_trees=50))
    n, e = np.meshgrid(np.linspace(-59, 59, 25), np.linspace(-59, 59, 25))
    assert np.abs(scene.terrain_height(n, e)).max() < 1e-9
    far = np.linspace(-1500, 1500, 60)
    heights = scene.terrain_height(*np.meshgrid(far, far))
    assert heights.std() > 2.0 and heights.min() < -50.0  # hills and at least one mountain
    assert isinstance(scene.terrain_height(500.0, 200.0), float)


def test_terrain_alone_matches_the_scene() -> None:
    from flightsim.render.scene import scene_terrain

    cfg = SceneConfig(seed=4, n_trees=20)
    pts = np.random.default_rng(0).uniform(-2000, 2000, (2, 500))
    assert np.array_equal(scene_terrain(cfg).height_down(*pts), build_scene(cfg).terrain_height(*pts))


def test_scene_is_a_function_of_its_seed() -> None:
    a, b, c = (build_scene(SceneConfig(seed=s, n_trees=100)) for s in (5, 5, 6))
    for name in a.meshes:
        assert all(np.array_equal(x, y) for x, y in zip(a.meshes[name], b.meshes[name]))
    assert not np.array_equal(a.meshes["terrain"][0], c.meshes["terrain"][0])
    assert a.lighting == b.lighting and a.lighting != c.lighting


def test_cars_move_along_the_road() -> None:
    scene = build_scene(SceneConfig(seed=2, n_trees=10))
    m0, m1 = scene.car_matrices(0.0), scene.car_matrices(1.0)
    road = scene.terrain.params.road
    for a, b, car in zip(m0, m1, scene.cars):
        step = b[:2, 3] - a[:2, 3]
        assert np.linalg.norm(step) == pytest.approx(abs(car.speed), rel=1e-6)
        assert abs(np.dot(step, road.direction_ne)) == pytest.approx(abs(car.speed), rel=1e-6)
