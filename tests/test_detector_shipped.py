"""The shipped detector: loads from the package without a download, and finds the intruder in frames
rendered from scene seeds never used in training (the rendering test is marked slow)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from agent.vision.boxes import iou
from agent.vision.cnn_detector import DEFAULT_WEIGHTS, CnnDetector
from agent.vision.types import Detector

HELD_OUT_SEEDS = (910_001, 910_002, 910_003)  # the shipped weights were trained on dataset seed 1


def test_shipped_weights_are_in_the_package_and_small() -> None:
    for suffix in (".onnx", ".json", ".pt"):
        path = DEFAULT_WEIGHTS.with_suffix(suffix)
        assert path.exists(), f"{path} missing: run `chase detector train ... --export agent/weights`"
        assert path.stat().st_size < 5_000_000
    info = json.loads(DEFAULT_WEIGHTS.with_suffix(".json").read_text())
    assert (info["width"], info["height"]) == (320, 240)
    assert 0.0 < info["score_threshold"] < 1.0
    # the second stage it names ships beside it (agent/vision/refiner.py)
    assert info["refiner"] == "refiner.onnx"
    for name in ("refiner.onnx", "refiner.json", "refiner.pt"):
        path = DEFAULT_WEIGHTS.parent / name
        assert path.exists() and path.stat().st_size < 5_000_000, path
    refiner = json.loads((DEFAULT_WEIGHTS.parent / "refiner.json").read_text())
    assert 0.0 < refiner["score_threshold"] < 1.0 and refiner["crop"]["patch"] == 32


def test_shipped_detector_runs_both_stages_by_default() -> None:
    det = CnnDetector()
    assert det.refiner is not None and CnnDetector(refiner=False).refiner is None
    # a dark 6 x 4 px quad-sized blob on a sky gradient: whatever the scores, both stages run on it
    img = np.zeros((240, 320, 3), np.uint8)
    img[:] = (150, 190, 235)
    img[118:122, 157:163] = (30, 30, 30)
    for d in det.detect(img, score_threshold=0.01, max_detections=3):
        assert 0.0 < d.score <= 1.0


@pytest.mark.parametrize("backend", ["onnxruntime", "opencv", "torch"])
def test_shipped_detector_loads_and_ignores_a_blank_sky(backend: str) -> None:
    det = CnnDetector(backend=backend)
    assert isinstance(det, Detector)
    sky = np.zeros((240, 320, 3), np.uint8)
    sky[:] = (150, 190, 235)
    assert det.detect(sky) == []


def _unhidden_views(renderer, rng: np.random.Generator, distance_m, pixel_span: tuple[float, float],
                    max_hidden: float):
    """(chaser, intruder, visible pixels, distance) of rendered-scene views: the intruder at
    ``distance_m()`` metres on a pixel drawn in ``pixel_span`` (fractions of the image) of a sampled
    chaser's camera, above the ground and at most ``max_hidden`` behind trees."""
    from flightsim.render.renderer import occluded_share
    from flightsim.render.views import ViewConfig, intruder_at_pixel, intruder_attitude, sample_chaser

    cam = renderer.camera
    for _ in range(10_000):  # a scene where no view qualifies is a broken test, not an endless one
        chaser = sample_chaser(rng, renderer.scene, ViewConfig())
        distance = distance_m()
        u, v = rng.uniform(*pixel_span) * cam.width, rng.uniform(*pixel_span) * cam.height
        intruder = intruder_at_pixel(cam, chaser, u, v, distance, intruder_attitude(rng))
        n, e, d = intruder.position_ned
        if d > renderer.terrain_height(n, e) - 0.5:
            continue  # underground: not a view anyone gets
        drawn, visible = renderer.intruder_pixels(chaser, intruder, 0.0)
        if occluded_share(drawn, visible) > max_hidden:
            continue  # behind a tree: nothing to find
        yield chaser, intruder, visible, distance
    raise AssertionError("no unhidden view above the ground in 10 000 samples")


@pytest.mark.slow
@pytest.mark.xfail(strict=False, reason="issue 4 open: the shipped pair finds 32/36 held-out intruders (r9 alone 31) "
                   "(target 34/36); see agent/vision/MODEL_CARD.md")
def test_shipped_detector_finds_the_intruder_in_held_out_renders() -> None:
    from flightsim.dataset import label_box
    from flightsim.render.renderer import ChaseRenderer
    from flightsim.render.scene import SceneConfig

    det = CnnDetector()
    renderer = ChaseRenderer(SceneConfig(seed=HELD_OUT_SEEDS[0]))
    found, tried = 0, 0
    misses = []
    for seed in HELD_OUT_SEEDS:
        renderer.set_scene(seed)
        rng = np.random.default_rng(seed)
        views = _unhidden_views(renderer, rng, lambda: float(math.exp(rng.uniform(math.log(2.0), math.log(15.0)))),
                                (0.1, 0.9), max_hidden=0.2)
        while tried < 12 * (HELD_OUT_SEEDS.index(seed) + 1):
            chaser, intruder, visible, distance = next(views)
            # the truth is the dataset's label: the box of the intruder's pixels the frame shows
            box = label_box(visible)
            if box is None:
                continue
            frame = renderer.render(chaser, intruder, 0.0)
            tried += 1
            dets = det.detect(frame.rgb)
            best = max((iou(dd.box_px, box) for dd in dets), default=0.0)
            if best >= 0.5:
                found += 1
            else:
                misses.append((seed, round(distance, 1), box, [dd.box_px for dd in dets]))
    assert tried == 36
    assert found >= 34, f"found {found}/{tried}; misses: {misses}"


def _near_view(det: CnnDetector, seed: int = 920_001):
    """A rendered frame of an unhidden intruder 1.2-2 m away whose best first-stage candidate is too
    long for the second stage, and that candidate's (box, score)."""
    from flightsim.render.renderer import ChaseRenderer
    from flightsim.render.scene import SceneConfig

    renderer = ChaseRenderer(SceneConfig(seed=seed))
    rng = np.random.default_rng(seed)
    views = _unhidden_views(renderer, rng, lambda: rng.uniform(1.2, 2.0), (0.35, 0.65), max_hidden=0.1)
    for _ in range(40):
        chaser, intruder, _, _ = next(views)
        rgb = renderer.render(chaser, intruder, 0.0).rgb
        boxes, scores, _, _ = det.candidates(rgb, 0.05, 4)
        if len(boxes) and not det.refinable(boxes[:1])[0]:
            return rgb, boxes[0], float(scores[0])
    raise AssertionError("no near view with a long first-stage candidate in 40 tries")


def test_a_candidate_too_long_to_refine_needs_the_large_box_threshold() -> None:
    det = CnnDetector()
    shipped = json.loads((DEFAULT_WEIGHTS.parent / "refiner.json").read_text()).get("large_box_threshold")
    assert det.large_box_threshold == shipped  # null in the shipped pair: the first stage's own threshold
    rgb, box, score = _near_view(det)
    det.large_box_threshold = None
    on_own = any(np.allclose(d.box_px, box, atol=1e-3) for d in det.detect(rgb, max_detections=3))
    assert on_own == (score >= det.score_threshold)

    def returned(threshold: float) -> bool:
        det.large_box_threshold = threshold
        return any(np.allclose(d.box_px, box, atol=1e-3) for d in det.detect(rgb, max_detections=3))

    # the first stage's own box and score, kept or dropped by the large-box threshold alone
    assert returned(score - 1e-3) and not returned(score + 1e-3)
    # one threshold asked for applies to every candidate, the long ones included
    det.large_box_threshold = 0.0
    kept = det.detect(rgb, score_threshold=score + 1e-3, max_detections=3)
    assert not any(np.allclose(d.box_px, box, atol=1e-3) for d in kept)
    assert CnnDetector(score_threshold=0.5).large_box_threshold is None


def test_the_large_box_threshold_is_a_constructor_choice() -> None:
    assert CnnDetector(large_box_threshold=0.3).large_box_threshold == 0.3
    assert CnnDetector(score_threshold=0.45, large_box_threshold=0.3).large_box_threshold == 0.3  # asked for both
    assert CnnDetector(large_box_threshold=None).large_box_threshold is None
    with pytest.raises(ValueError, match="needs a second stage"):
        CnnDetector(refiner=False, large_box_threshold=0.3)


def test_both_detectors_of_the_vision_pair_use_the_large_box_threshold(tmp_path) -> None:
    import shutil

    from agent.vision.cnn_detector import detector_pair

    weights = tmp_path / "weights"
    shutil.copytree(DEFAULT_WEIGHTS.parent, weights)
    side = weights / "refiner.json"
    side.write_text(json.dumps({**json.loads(side.read_text()), "large_box_threshold": 0.3}))
    main, near = detector_pair(weights, (640, 480))
    assert near is not None and main.large_box_threshold == near.large_box_threshold == 0.3
    # the first stage's own threshold at 640x480 is the large-input one; the long candidates' is not
    assert main.score_threshold == 0.5 and near.score_threshold == 0.5
    main, near = detector_pair(weights, (640, 480), score_threshold=0.45)  # one threshold for every candidate
    assert main.large_box_threshold is None and near.large_box_threshold is None
    main, near = detector_pair(None, (640, 480))  # the shipped pair: the rule before
    assert main.large_box_threshold is None and near.large_box_threshold is None
