"""The real renderer (pyrender, EGL on llvmpipe): truth boxes against rendered pixels."""

import math
import os

import numpy as np
import pytest

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

from flightsim.render.camera import CameraConfig  # noqa: E402
from flightsim.render.scene import SceneConfig  # noqa: E402
from flightsim.state import Pose  # noqa: E402

renderer_module = pytest.importorskip("flightsim.render.renderer")

CAM = CameraConfig(width=160, height=120, hfov_deg=90.0)
CHASER = Pose((0.0, 0.0, -10.0), (0.0, 0.0, 0.0))


@pytest.fixture(scope="module")
def renderer():
    # Small scene, small image: the assertions are geometric, not visual.
    return renderer_module.ChaseRenderer(SceneConfig(seed=7, n_trees=300), CAM)


def _pixels(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    ys, xs = np.nonzero(mask)
    return xs + 0.5, ys + 0.5  # pixel centres in continuous coordinates


# Seen from a little above (an edge-on quad at 160 px is a couple of lines), near and far, turned.
POSES = [
    Pose((3.0, 0.0, -9.3), (0.0, 0.0, 0.0)),
    Pose((4.0, 1.0, -9.0), (0.3, -0.2, 1.0)),
    Pose((2.5, -1.0, -9.5), (-0.4, 0.25, -2.0)),
    Pose((8.0, 3.0, -8.5), (0.1, 0.1, 2.5)),
]


@pytest.mark.parametrize("intruder", POSES)
def test_true_box_contains_the_rendered_intruder(renderer, intruder: Pose) -> None:
    truth = renderer.truth(CHASER, intruder)
    mask = renderer.segmentation(CHASER, intruder)
    assert truth.in_view and mask.sum() >= 6
    xs, ys = _pixels(mask)
    x0, y0, x1, y1 = truth.box_px
    # A pixel is drawn when its centre is covered, so every lit centre lies inside the box.
    assert xs.min() >= x0 and xs.max() <= x1 and ys.min() >= y0 and ys.max() <= y1
    # ...and the box is tight: within 2 px of the drawn extent on every side (thin prop rims
    # far away can miss every pixel centre).
    assert xs.min() - x0 < 2.0 and x1 - xs.max() < 2.0 and ys.min() - y0 < 2.0 and y1 - ys.max() < 2.0


def test_projected_centre_matches_the_blob_centroid(renderer) -> None:
    for intruder in (Pose((4.0, 0.0, -9.3)), Pose((5.0, 1.5, -9.0), (0.0, 0.0, math.pi / 4))):
        truth = renderer.truth(CHASER, intruder)
        xs, ys = _pixels(renderer.segmentation(CHASER, intruder))
        # The quad is nearly symmetric about its origin, so its silhouette centroid sits on the centre.
        assert math.hypot(xs.mean() - truth.center_px[0], ys.mean() - truth.center_px[1]) < 1.5


@pytest.mark.parametrize("intruder", [Pose((-5.0, 0.0, -10.0)), Pose((3.0, 6.0, -10.0)), Pose((4.0, 0.0, -16.0))])
def test_nothing_drawn_and_no_box_out_of_view(renderer, intruder: Pose) -> None:
    truth = renderer.truth(CHASER, intruder)
    assert not truth.in_view and truth.box_px is None
    assert not renderer.segmentation(CHASER, intruder).any()


def test_frame_is_an_rgb_image_and_repeatable(renderer) -> None:
    intruder = POSES[1]
    a = renderer.render(CHASER, intruder, 1.0)
    b = renderer.render(CHASER, intruder, 1.0)
    assert a.rgb.shape == (120, 160, 3) and a.rgb.dtype == np.uint8
    assert np.array_equal(a.rgb, b.rgb)
    assert a.truth == renderer.truth(CHASER, intruder)
    # Sky at the top, darker ground at the bottom, the (dark) quad where the box says.
    assert a.rgb[:10].mean() > a.rgb[-10:].mean()
    x0, y0, x1, y1 = (int(round(v)) for v in a.truth.box_px)
    assert a.rgb[y0:y1, x0:x1].min() < 60


def test_rendered_depth_agrees_with_the_true_distance(renderer) -> None:
    intruder = Pose((6.0, 0.0, -10.0))
    _, depth = renderer.render_depth(CHASER, intruder)
    mask = renderer.segmentation(CHASER, intruder)
    assert np.median(depth[mask]) == pytest.approx(6.0 - CAM.mount_offset_m[0], abs=0.25)


def test_set_scene_changes_the_world_and_is_deterministic(renderer) -> None:
    view = Pose((0.0, 0.0, -20.0), (0.0, -0.2, 0.7))
    far = Pose((0.0, 0.0, 0.0))  # at home, behind/below: not in this view
    renderer.set_scene(8)
    a = renderer.render(view, far).rgb
    renderer.set_scene(9)
    b = renderer.render(view, far).rgb
    renderer.set_scene(8)
    c = renderer.render(view, far).rgb
    renderer.set_scene(7)
    assert np.array_equal(a, c) and not np.array_equal(a, b)


def test_numpy2_has_no_infty_and_rendering_does_not_need_it(renderer) -> None:
    # pyrender's bounds code uses np.infty; our render path must not touch it (no global shim).
    if np.lib.NumpyVersion(np.__version__) >= "2.0.0":
        assert not hasattr(np, "infty")
    renderer.render(CHASER, POSES[0])


@pytest.mark.parametrize("bad", [Pose((float("nan"), 0.0, -10.0)), Pose((0.0, 0.0, -10.0), (0.0, float("inf"), 0.0))])
def test_bad_poses_raise_before_drawing(renderer, bad: Pose) -> None:
    with pytest.raises(ValueError):
        renderer.render(bad, POSES[0])
    with pytest.raises(ValueError):
        renderer.render(CHASER, bad)
    with pytest.raises(ValueError):
        renderer.render(CHASER, POSES[0], float("nan"))


def test_snapshot_command_writes_the_view_with_its_box(tmp_path) -> None:
    import argparse

    import cv2

    from flightsim import snapshot

    parser = argparse.ArgumentParser()
    snapshot.add_arguments(parser)
    out = tmp_path / "view.png"
    assert snapshot.run(parser.parse_args(["--seed", "7", "--out", str(out), "--width", "160", "--height", "120"])) == 0
    image = cv2.imread(str(out))
    assert image.shape == (120, 160, 3)
    red = (image[..., 2] > 200) & (image[..., 1] < 90) & (image[..., 0] < 90)
    assert red.sum() > 20  # the drawn box


def test_occlusion_behind_a_tree_is_measured() -> None:
    # A narrow lens, so a quad 18 m away covers plenty of pixels.
    zoom = renderer_module.ChaseRenderer(SceneConfig(seed=7, n_trees=300), CameraConfig(width=160, height=120, hfov_deg=30.0))
    trees = zoom.scene.trees
    k = int(np.argmin(np.hypot(*trees.ne.T)))  # the nearest tree to home
    n, e = trees.ne[k]
    crown_down = float(trees.base_down[k] - 0.6 * trees.height[k])  # inside either kind of crown
    away = np.array([n, e]) / np.hypot(n, e)
    chaser_ne = np.array([n, e]) - 14.0 * away  # outside any crown (radius < 8 m)
    yaw = math.atan2(away[1], away[0])
    chaser = Pose((float(chaser_ne[0]), float(chaser_ne[1]), crown_down - 0.5), (0.0, 0.0, yaw))
    hidden = Pose((float(n + 4.0 * away[0]), float(e + 4.0 * away[1]), crown_down))
    assert zoom.truth(chaser, hidden).in_view and zoom.segmentation(chaser, hidden).sum() > 12
    assert zoom.occluded_fraction(chaser, hidden, 0.0) > 0.9
    in_front = Pose((float(n - 9.0 * away[0]), float(e - 9.0 * away[1]), crown_down))
    assert zoom.occluded_fraction(chaser, in_front, 0.0) == 0.0
