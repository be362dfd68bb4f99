"""The zoomed detector pass around the tracked box: region geometry, merging, box mapping on real
renders with the shipped detector, and the box filter's prediction it is centred on."""

from __future__ import annotations

import math
import os

import numpy as np
import pytest

from agent.vision.box_filter import BoxFilter
from agent.vision.boxes import iou
from agent.vision.roi_zoom import ZoomConfig, merge, region, wants_zoom, zoom_detect
from agent.vision.types import Detection


def test_region_is_centred_and_stays_inside_the_image() -> None:
    assert region((160, 120), (320, 240), 2.0) == (80, 60, 160, 120)
    assert region((5, 5), (320, 240), 2.0) == (0, 0, 160, 120)
    assert region((319, 239), (320, 240), 2.0) == (160, 120, 160, 120)
    assert region((-50, 400), (320, 240), 4.0) == (0, 180, 80, 60)
    with pytest.raises(ValueError):
        ZoomConfig(factor=1.0)


def test_merge_keeps_one_box_per_intruder() -> None:
    full = [Detection((10, 10, 20, 20), 0.5), Detection((200, 100, 210, 108), 0.9)]
    zoomed = [Detection((11, 10, 20, 19), 0.45), Detection((50, 50, 56, 55), 0.42)]
    out = merge(full, zoomed, 0.3)
    assert [d.box_px for d in out] == [(200, 100, 210, 108), (11, 10, 20, 19), (50, 50, 56, 55)]
    assert [d.score for d in out] == [0.9, 0.5, 0.42]  # the twin keeps the better score
    assert merge([], [], 0.3) == [] and merge(full, [], 0.3) == sorted(full, key=lambda d: -d.score)


def test_zoom_only_for_small_tracked_boxes() -> None:
    cfg = ZoomConfig(max_box_px=24.0)
    assert wants_zoom((0, 0, 10, 8), cfg) and not wants_zoom((0, 0, 30, 8), cfg) and not wants_zoom(None, cfg)


def test_predicted_box_extrapolates_without_moving_the_track() -> None:
    f = BoxFilter()
    assert f.predicted_box() is None
    for k in range(6):
        f.update([Detection((100 + 3 * k, 50, 110 + 3 * k, 58), 0.9)])
    before = f.x.copy()
    x0, y0, x1, y1 = f.predicted_box(2.0)
    assert (x0 + x1) / 2 == pytest.approx(105 + 3 * 7, abs=1.0)  # two frames on at ~3 px/frame
    assert (y0 + y1) / 2 == pytest.approx(54, abs=0.5)
    assert np.array_equal(f.x, before)


@pytest.mark.slow
def test_zoomed_pass_finds_small_level_intruders_in_full_image_pixels() -> None:
    # Real renders of held-out scenes, intruder 6-13 m away near the chaser's height (the chase's
    # own view), the zoomed region centred a few pixels off (as a track's prediction would be).
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    pytest.importorskip("flightsim.render.renderer")
    from agent.vision.cnn_detector import CnnDetector
    from flightsim.dataset import label_box
    from flightsim.render.renderer import ChaseRenderer, occluded_share
    from flightsim.render.scene import SceneConfig
    from flightsim.render.views import ViewConfig, intruder_at_pixel, intruder_attitude, ray_elevation, sample_chaser

    det = CnnDetector()
    renderer = ChaseRenderer(SceneConfig(seed=920_001))
    cam = renderer.camera
    rng = np.random.default_rng(920_001)
    cfg = ZoomConfig()
    tried = found_full = found_zoom = 0
    while tried < 16:
        chaser = sample_chaser(rng, renderer.scene, ViewConfig())
        u, v = rng.uniform(0.15, 0.85) * cam.width, rng.uniform(0.15, 0.85) * cam.height
        if abs(math.degrees(ray_elevation(cam, chaser, u, v))) > 10:
            continue
        intruder = intruder_at_pixel(cam, chaser, u, v, float(rng.uniform(6.0, 13.0)), intruder_attitude(rng))
        n, e, d = intruder.position_ned
        if d > renderer.terrain_height(n, e) - 0.5:
            continue
        drawn, visible = renderer.intruder_pixels(chaser, intruder, 0.0)
        box = label_box(visible)
        if box is None or occluded_share(drawn, visible) > 0.2:
            continue
        rgb = renderer.render(chaser, intruder, 0.0).rgb
        tried += 1
        centre = ((box[0] + box[2]) / 2 + rng.normal(0, 6), (box[1] + box[3]) / 2 + rng.normal(0, 6))
        zoomed = zoom_detect(det, rgb, centre, cfg)
        found_full += max((iou(dd.box_px, box) for dd in det.detect(rgb)), default=0.0) >= 0.5
        found_zoom += max((iou(dd.box_px, box) for dd in zoomed), default=0.0) >= 0.5
    # the boxes come back in full-image pixels (IoU >= 0.5 with the label), at least as often as the
    # full frame finds them (on the 823 level views of held-out seed 1002: 0.89 vs 0.79 at 2-15 m)
    assert found_zoom >= 10 and found_zoom >= found_full, (found_zoom, found_full)
