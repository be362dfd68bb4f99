"""The simulated onboard tracker: normalised, NaN-free boxes near the truth, misses at the stated rate."""

import math

import numpy as np
import pytest

from autopilot_bridge.tracker_model import TrackerModel, track
from flightsim.render.truth import TruthBox

W, H = 320, 240
SEEN = TruthBox(True, (150.0, 110.0, 170.0, 122.0), 1.0, 8.0, (160.0, 116.0))
UNSEEN = TruthBox(False, None, 0.0, 50.0, None)


def test_reports_stay_normalised_and_near_truth() -> None:
    rng = np.random.default_rng(1)
    model = TrackerModel()
    boxes = [track(model, SEEN, W, H, rng).box for _ in range(2000)]
    hits = [b for b in boxes if b is not None]
    assert 0.95 < len(hits) / len(boxes) < 0.995  # ~2 % misses by default
    for x0, y0, x1, y1 in hits:
        assert all(math.isfinite(v) and 0.0 <= v <= 1.0 for v in (x0, y0, x1, y1))
        assert x1 > x0 and y1 > y0
        assert abs((x0 + x1) / 2 * W - 160.0) < 4.0 and abs((y0 + y1) / 2 * H - 116.0) < 4.0


def test_false_alarms_follow_their_probability_and_tiny_boxes_are_missed() -> None:
    rng = np.random.default_rng(2)
    model = TrackerModel(false_alarm_probability=0.1)
    reports = [track(model, UNSEEN, W, H, rng) for _ in range(3000)]
    rate = sum(r.false_alarm for r in reports) / len(reports)
    assert 0.07 < rate < 0.13
    tiny = TruthBox(True, (100.0, 100.0, 101.0, 101.0), 1.0, 60.0, (100.5, 100.5))
    assert all(track(TrackerModel(false_alarm_probability=0.0), tiny, W, H, rng).box is None for _ in range(200))


def test_same_seed_same_reports_and_bad_models_refused() -> None:
    a = [track(TrackerModel(), SEEN, W, H, np.random.default_rng(7)).box for _ in range(5)]
    b = [track(TrackerModel(), SEEN, W, H, np.random.default_rng(7)).box for _ in range(5)]
    assert a == b
    with pytest.raises(ValueError):
        TrackerModel(miss_probability=1.5)


def test_a_target_hidden_by_the_scene_is_missed_past_max_hidden_share() -> None:
    model = TrackerModel(miss_probability=0.0, false_alarm_probability=0.0)
    assert track(model, SEEN, W, H, np.random.default_rng(3), hidden_share=0.5).box is not None
    assert track(model, SEEN, W, H, np.random.default_rng(3), hidden_share=0.56).box is None
    # the draws per call stay fixed, so the occlusion does not shift the rest of the noise sequence
    a, b = np.random.default_rng(4), np.random.default_rng(4)
    track(model, SEEN, W, H, a, hidden_share=1.0)
    track(model, SEEN, W, H, b)
    assert a.random() == b.random()
    with pytest.raises(ValueError):
        TrackerModel(max_hidden_share=1.5)
