"""BoxFilter: coasts through misses, tracks a moving box, gates out jumps, drops stale tracks."""

from __future__ import annotations

import numpy as np
import pytest

from agent.vision.box_filter import BoxFilter, BoxFilterConfig
from agent.vision.boxes import iou
from agent.vision.types import Detection


def _det(cx: float, cy: float, w: float = 10.0, h: float = 8.0, score: float = 0.9) -> Detection:
    return Detection((cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2), score)


def test_no_detection_no_track() -> None:
    f = BoxFilter()
    assert f.update([]) is None
    assert f.update(None) is None
    assert not f.active


def test_tracks_a_moving_box_and_coasts_through_misses() -> None:
    f = BoxFilter(BoxFilterConfig(max_coast=5, coast_velocity_decay=1.0))  # the plain constant-velocity model
    vx, vy = 3.0, -1.5  # px per frame
    for k in range(20):
        out = f.update([_det(50 + vx * k, 150 + vy * k)])
        assert out is not None and not out.coasted
    # velocity learned: predict three missed frames along the line
    for k in range(20, 23):
        out = f.update([])
        assert out is not None and out.coasted and out.misses == k - 19
        truth = _det(50 + vx * k, 150 + vy * k).box_px
        assert iou(out.box_px, truth) > 0.8, (k, out.box_px, truth)
    out = f.update([_det(50 + vx * 23, 150 + vy * 23)])
    assert not out.coasted and out.misses == 0


def test_track_dropped_after_max_coast() -> None:
    f = BoxFilter(BoxFilterConfig(max_coast=2))
    f.update([_det(100, 100)])
    assert f.update([]) is not None
    assert f.update([]) is not None
    assert f.update([]) is None
    assert not f.active


def test_a_long_tracked_box_coasts_longer_than_a_new_one() -> None:
    """An intruder followed for a while and then gone (behind a tree crown) is kept for ``long_coast``
    frames; a track of a few detections (a flicker, often clutter) only for ``max_coast``."""
    cfg = BoxFilterConfig(max_coast=3, long_coast=8, long_coast_hits=10)

    def coasted_frames(hits: int) -> int:
        f = BoxFilter(cfg)
        for _ in range(hits):
            f.update([_det(100, 100)])
        n = 0
        while f.update([]) is not None:
            n += 1
        return n

    assert coasted_frames(4) == 3
    assert coasted_frames(9) == 3
    assert coasted_frames(10) == 8


def test_coasting_holds_the_size_and_slows_the_centre() -> None:
    """A growing, moving box, then misses: the size stays at its last estimate (extrapolated growth or
    shrink would tell the policy the intruder came near or went away) and the centre's velocity decays."""
    f = BoxFilter(BoxFilterConfig(coast_velocity_decay=0.5))
    for k in range(20):
        f.update([_det(50 + 4.0 * k, 100, w=10 + 1.0 * k, h=8 + 0.8 * k)])
    last = f.update([_det(130, 100, w=30, h=24)])
    widths, centres = [], []
    for _ in range(4):
        out = f.update([])
        widths.append(out.box_px[2] - out.box_px[0])
        centres.append(0.5 * (out.box_px[0] + out.box_px[2]))
    assert widths[-1] == pytest.approx(widths[0])  # held after the first miss
    assert widths[0] == pytest.approx(last.box_px[2] - last.box_px[0], abs=1.5)
    steps = np.diff([0.5 * (last.box_px[0] + last.box_px[2])] + centres)
    assert steps[0] > 3.0  # the first prediction uses the full velocity (~4 px/frame)
    assert steps[1] == pytest.approx(0.5 * steps[0], rel=0.05) and steps[2] == pytest.approx(0.25 * steps[0], rel=0.05)


def test_gating_ignores_a_far_false_alarm_and_picks_the_consistent_detection() -> None:
    f = BoxFilter()
    for k in range(10):
        f.update([_det(100 + k, 100)])
    out = f.update([_det(300, 30, score=0.99)])  # a jump across the image: rejected, coasted instead
    assert out.coasted
    assert abs(0.5 * (out.box_px[0] + out.box_px[2]) - 110) < 3
    out = f.update([_det(300, 30, score=0.99), _det(111, 100, score=0.5)])
    assert not out.coasted
    assert abs(0.5 * (out.box_px[0] + out.box_px[2]) - 111) < 2


def test_new_track_starts_after_the_old_one_is_lost() -> None:
    f = BoxFilter(BoxFilterConfig(max_coast=1))
    for k in range(5):
        f.update([_det(100, 100)])
    f.update([_det(280, 40)])  # gated out, coasting (1 miss)
    out = f.update([_det(280, 40)])  # second miss > max_coast: restart on the new detection
    assert out is not None and not out.coasted
    assert iou(out.box_px, _det(280, 40).box_px) > 0.99


def test_smooths_jitter() -> None:
    rng = np.random.default_rng(0)
    f = BoxFilter()
    raw_err, filt_err = [], []
    for k in range(200):
        cx, cy = 100 + 0.5 * k, 120.0
        z = _det(cx + rng.normal(0, 1.0), cy + rng.normal(0, 1.0), 20 + rng.normal(0, 1.0), 16 + rng.normal(0, 1.0))
        out = f.update([z])
        if k > 20:
            truth = _det(cx, cy, 20, 16).box_px
            raw_err.append(1 - iou(z.box_px, truth))
            filt_err.append(1 - iou(out.box_px, truth))
    assert np.mean(filt_err) < 0.8 * np.mean(raw_err)


def test_accepts_a_single_detection() -> None:
    out = BoxFilter().update(_det(10, 10))
    assert out.box_px == pytest.approx(_det(10, 10).box_px)


def test_a_first_frame_false_alarm_does_not_hold_the_box_against_the_intruder() -> None:
    """The vision chase's start: one false alarm on the grass, then the intruder detected elsewhere."""
    f = BoxFilter()
    f.update([_det(20, 190, score=0.45)])  # unconfirmed track on a false alarm
    out = f.update([_det(160, 118)])  # far outside its gate: the unconfirmed track gives way at once
    assert out is not None and not out.coasted
    assert iou(out.box_px, _det(160, 118).box_px) > 0.99
    for k in range(1, 4):  # confirmed now: the same far jump is gated out again
        f.update([_det(160 + k, 118)])
    assert f.update([_det(20, 190, score=0.99)]).coasted


def test_gate_floor_keeps_a_small_box_the_camera_swung_away() -> None:
    # A 5 px intruder tracked still, then moved 25 px in one frame (the chaser yawed): the covariance
    # gate alone calls that a miss and coasts; the pixel floor (default 40 px) follows it, while a
    # detection 100 px away is still no match for a confirmed track.
    from dataclasses import replace

    def track(cfg: BoxFilterConfig) -> BoxFilter:
        f = BoxFilter(cfg)
        for _ in range(5):
            f.update([Detection((100.0, 100.0, 105.0, 104.0), 0.8)])
        return f

    jump = [Detection((125.0, 100.0, 130.0, 104.0), 0.8)]
    assert track(BoxFilterConfig()).update(jump).coasted is False
    assert track(replace(BoxFilterConfig(), gate_floor_px=0.0)).update(jump).coasted is True
    far = [Detection((200.0, 100.0, 205.0, 104.0), 0.8)]
    assert track(BoxFilterConfig()).update(far).coasted is True


def test_gate_floor_takes_only_a_detection_of_about_the_tracks_size() -> None:
    """The intruder (16 px) missed for a frame and a 3 px clutter speck 20 px away: not the intruder."""
    def track() -> BoxFilter:
        f = BoxFilter()
        for _ in range(10):
            f.update([_det(100, 100, w=16, h=12)])
        return f

    speck = _det(120, 100, w=3, h=2)
    assert track().update([speck]).coasted is True
    out = track().update([_det(120, 100, w=12, h=9)])  # a plausible size: the floor follows it
    assert out.coasted is False and 0.5 * (out.box_px[0] + out.box_px[2]) > 108  # pulled towards it


def test_gate_floor_widens_while_coasting() -> None:
    """With ``floor_growth_per_miss`` (off by default), a track that coasted for a few frames takes back
    a detection farther from its prediction."""
    def coasted(misses: int) -> BoxFilter:
        f = BoxFilter(BoxFilterConfig(coast_velocity_decay=1.0, floor_growth_per_miss=0.5))
        for _ in range(20):
            f.update([_det(100, 100, w=16, h=12)])
        for _ in range(misses):
            f.update([])
        return f

    far = [_det(160, 100, w=16, h=12)]  # 60 px: beyond the 40 px floor of a fresh track
    assert coasted(0).update(far).coasted is True
    assert coasted(2).update(far).coasted is False  # 40 px x (1 + 0.5 x 2) = 80 px


def test_weak_detections_steer_a_coasting_track_but_do_not_renew_it() -> None:
    """After ByteTrack's second association: a detection below the detector's threshold inside the
    gate steers a confirmed track while it coasts; only a strong one renews it."""
    f = BoxFilter(BoxFilterConfig(max_coast=4, long_coast_hits=100, coast_velocity_decay=0.5))
    for _ in range(5):
        f.update([_det(100, 100)])  # a still intruder: no velocity to coast along
    for k in range(1, 5):  # it moves off, seen only weakly: the box follows it
        out = f.update([], weak=[_det(100 + 4 * k, 100, score=0.3)])
        assert out is not None and out.coasted and out.misses == k
        assert (out.box_px[0] + out.box_px[2]) / 2 > 100 + 4 * k - 3.0
    assert f.hits == 5 and f.weak_matches == 4 and f.score == pytest.approx(0.3)
    assert f.update([], weak=[_det(120, 100, score=0.3)]) is None  # coast limit: weak ones alone end it
    g = BoxFilter(BoxFilterConfig(max_coast=4, long_coast_hits=100))
    for _ in range(5):
        g.update([_det(100, 100)])
    for k in range(1, 4):
        g.update([], weak=[_det(100 + 4 * k, 100, score=0.3)])
    out = g.update([_det(116, 100)])  # a strong one renews it
    assert not out.coasted and out.misses == 0 and g.hits == 6


def test_weak_detections_never_start_or_steal_a_track() -> None:
    f = BoxFilter(BoxFilterConfig(max_coast=1))
    assert f.update([], weak=[_det(100, 100, score=0.3)]) is None and not f.active
    f.update([_det(100, 100)])  # one strong detection: not confirmed yet
    f.update([], weak=[_det(104, 100, score=0.3)])
    assert f.weak_matches == 0  # an unconfirmed track is as likely a false alarm: weak ones do not steer it
    g = BoxFilter(BoxFilterConfig(max_coast=2))
    for _ in range(5):
        g.update([_det(100, 100)])
    # a weak box far outside the gate, or of another size near it, is clutter
    assert g.update([], weak=[_det(250, 180, score=0.45)]).coasted
    g.update([], weak=[_det(104, 100, w=60, h=50, score=0.45)])
    assert g.weak_matches == 0
    # the pixel floor is for strong ones: a weak box of the track's size 20 px off does not pull it
    h = BoxFilter(BoxFilterConfig(max_coast=3))
    for _ in range(5):
        h.update([_det(100, 100)])
    h.update([], weak=[_det(120, 100, score=0.45)])
    assert h.weak_matches == 0
    assert not h.update([_det(120, 100)]).coasted  # where a strong one is taken


def test_a_strong_detection_goes_before_a_weak_one() -> None:
    f = BoxFilter()
    for _ in range(5):
        f.update([_det(100, 100)])
    out = f.update([_det(104, 100, score=0.8)], weak=[_det(100, 100, score=0.3)])
    assert f.weak_matches == 0 and out.score == pytest.approx(0.8)


def test_report_hits_keeps_a_one_frame_false_alarm_from_the_policy() -> None:
    """With ``report_hits=2`` a track is reported from its second matched detection on: a flicker
    elsewhere in the image (then coasting for ``max_coast`` frames) never becomes the box."""
    f = BoxFilter(BoxFilterConfig(report_hits=2, max_coast=5))
    assert f.update([_det(280, 40)]) is None  # one false alarm: a tentative track, not reported
    assert f.active
    for _ in range(5):
        assert f.update([]) is None  # it coasts silently, then goes
    assert f.update([]) is None and not f.active
    # a real intruder: reported from the second detection, and through its coasts once confirmed
    assert f.update([_det(100, 100)]) is None
    out = f.update([_det(101, 100)])
    assert out is not None and not out.coasted and f.hits == 2
    out = f.update([])
    assert out is not None and out.coasted
    # the default reports at once, as before
    assert BoxFilter().update([_det(280, 40)]) is not None


def test_report_hits_confirms_across_a_missed_frame() -> None:
    """A tentative track coasts (silently) and is confirmed by the next detection in its gate."""
    f = BoxFilter(BoxFilterConfig(report_hits=2))
    assert f.update([_det(100, 100)]) is None
    assert f.update([]) is None
    out = f.update([_det(102, 101)])
    assert out is not None and iou(out.box_px, _det(102, 101).box_px) > 0.8


def _long_track(f: BoxFilter, cx: float = 160.0, cy: float = 120.0, w: float = 34.0, frames: int = 20) -> None:
    for _ in range(frames):
        f.update([_det(cx, cy, w, w * 0.55)])


def test_gate_size_ratio_keeps_a_long_coasted_track_off_a_speck() -> None:
    """Seed 2026 episode 18: after 15 coasted frames a 34 px track took an 11 px speck 150 px away."""
    cfg = BoxFilterConfig(gate_size_ratio=2.0, gate_floor_px=0.0, accel_abs=3.0)
    loose = BoxFilter(BoxFilterConfig(gate_floor_px=0.0, accel_abs=3.0, gate_size_ratio=0.0))
    strict = BoxFilter(cfg)
    for f in (loose, strict):
        _long_track(f)
        for _ in range(12):
            assert f.update([]).coasted
    speck = _det(160.0 + 60.0, 120.0 + 20.0, 11.0, 6.0)
    assert loose.mahalanobis2(speck) <= loose.config.gate_chi2  # the wide gate would take it...
    assert not loose.update([speck]).coasted
    out = strict.update([speck])  # ...the size check does not
    assert out.coasted and strict.misses == 13
    near_size = _det(160.0 + 30.0, 120.0, 30.0, 16.0)
    assert not strict.update([near_size]).coasted  # one of about its size still renews it


def test_takeover_a_detection_persisting_elsewhere_replaces_a_coasting_track() -> None:
    """The same episode: the intruder was detected frame after frame while the track coasted on a speck."""
    f = BoxFilter(BoxFilterConfig(takeover_hits=3))
    _long_track(f)
    elsewhere = [_det(280.0 + 2.0 * k, 60.0, 30.0, 16.0) for k in range(3)]
    assert f.update([elsewhere[0]]).coasted
    assert f.update([elsewhere[1]]).coasted
    out = f.update([elsewhere[2]])
    assert not out.coasted and f.misses == 0
    cx = (out.box_px[0] + out.box_px[2]) / 2
    assert cx == pytest.approx(284.0, abs=3.0)


def test_takeover_needs_a_challenger_matched_in_every_frame() -> None:
    f = BoxFilter(BoxFilterConfig(takeover_hits=3))
    _long_track(f)
    for k, dets in enumerate([[_det(280.0, 60.0, 30.0, 16.0)], [], [_det(282.0, 60.0, 30.0, 16.0)],
                              [_det(284.0, 60.0, 30.0, 16.0)], [_det(10.0, 200.0, 30.0, 16.0)]]):
        out = f.update(dets)
        assert out.coasted, k  # a gap, then a jump: never three in a row
        assert abs((out.box_px[0] + out.box_px[2]) / 2 - 160.0) < 5.0
    off = BoxFilter(BoxFilterConfig(takeover_hits=0))
    _long_track(off)
    for k in range(3):
        assert off.update([_det(280.0 + 2.0 * k, 60.0, 30.0, 16.0)]).coasted


def test_a_matched_track_drops_its_challenger() -> None:
    f = BoxFilter(BoxFilterConfig(takeover_hits=3))
    _long_track(f)
    f.update([_det(280.0, 60.0, 30.0, 16.0)])
    f.update([_det(282.0, 60.0, 30.0, 16.0)])
    assert not f.update([_det(160.0, 120.0, 34.0, 18.7)]).coasted  # the track itself again
    out = f.update([_det(284.0, 60.0, 30.0, 16.0)])  # the challenger starts over: no takeover
    assert out.coasted and abs((out.box_px[0] + out.box_px[2]) / 2 - 160.0) < 5.0


def test_a_tentative_track_coasts_only_tentative_coast_frames() -> None:
    """A one-detection track is as likely a false alarm: with tentative_coast=0 it is gone at its
    first miss, while a confirmed track still coasts max_coast frames."""
    f = BoxFilter(BoxFilterConfig(tentative_coast=0))
    assert f.update([_det(100, 100)]) is not None
    assert f.update([]) is None and not f.active
    f.update([_det(100, 100)])
    f.update([_det(101, 100)])  # confirmed (confirm_hits=2)
    assert all(f.update([]) is not None for _ in range(5))
    assert f.update([]) is None
    # the default keeps the old behaviour: a tentative track coasts like any other
    d = BoxFilter()
    d.update([_det(100, 100)])
    assert all(d.update([]) is not None for _ in range(d.config.max_coast))
    assert d.update([]) is None
    with pytest.raises(ValueError):
        BoxFilterConfig(tentative_coast=-1)


def _frames_coasted(f: BoxFilter, image_size: tuple[float, float] | None) -> int:
    """Frames the filter's track is still reported once the detections stop."""
    n = 0
    while f.update([], image_size=image_size) is not None:
        n += 1
    return n


def _coasted_after(cfg: BoxFilterConfig, det: Detection, image_size: tuple[float, float] | None,
                   hits: int = 20) -> int:
    """Frames a track of ``hits`` matches of ``det`` is still reported once the detections stop."""
    f = BoxFilter(cfg)
    for _ in range(hits):
        assert f.update([det], image_size=image_size) is not None
    return _frames_coasted(f, image_size)


@pytest.mark.parametrize("where, det, exits", [
    ("near, mid-image", _det(320, 240, w=140, h=90), True),       # 0.22 of a 640 px image: passing the chaser
    ("small, at the left edge", _det(8, 240, w=14, h=10), True),  # leaving the view
    ("small, at the bottom edge", _det(320, 475, w=14, h=10), True),
    ("small, mid-image", _det(320, 240, w=14, h=10), False),      # a miss or a tree crown: the long coast
])
def test_a_track_vanishing_near_or_at_an_edge_coasts_only_exit_coast_frames(where, det, exits) -> None:
    size = (640.0, 480.0)
    cfg = BoxFilterConfig(exit_width=0.12, exit_margin=0.02, exit_coast=2)
    assert _coasted_after(cfg, det, size) == (2 if exits else cfg.long_coast), where
    # the rule off (the default), or no image size to judge by: the long coast everywhere
    assert _coasted_after(BoxFilterConfig(), det, size) == cfg.long_coast
    assert _coasted_after(cfg, det, None) == cfg.long_coast


def test_the_exit_rule_judges_the_last_matched_box_not_an_older_one() -> None:
    """A track that came in from the edge and is now mid-image coasts the long coast when missed."""
    size = (640.0, 480.0)
    cfg = BoxFilterConfig(exit_width=0.12)
    f = BoxFilter(cfg)
    for k in range(20):  # from the left edge to x = 160, 8 px a frame
        f.update([_det(8 + 8 * k, 240, w=14, h=10)], image_size=size)
    assert _frames_coasted(f, size) == cfg.long_coast


@pytest.mark.parametrize("bad", [{"exit_width": 1.5}, {"exit_margin": 0.5}, {"exit_coast": -1}])
def test_exit_rule_settings_out_of_range_are_refused(bad) -> None:
    with pytest.raises(ValueError, match="exit_"):
        BoxFilterConfig(**bad)
