"""The vision source tracks the same way whatever the camera's resolution: the box filter works in
pixels of a 320 px wide frame (where its gate floor and noise were tuned), so a 640x480 camera seen
by a detector at 640x480 gives the normalised boxes a 320x240 one does."""

from __future__ import annotations

import numpy as np

from agent.boxsource import FILTER_WIDTH_PX, VisionSource, filter_scale, scaled_detection
from agent.frames import Frame
from agent.vision.types import Detection


class ScriptedIntruder:
    """Detections at a scripted normalised box, in the pixels of whatever image it is given."""

    def __init__(self, boxes: list[tuple[float, float, float, float] | None]) -> None:
        self.boxes = boxes
        self.calls = 0

    def detect(self, image: np.ndarray) -> list[Detection]:
        box = self.boxes[self.calls]
        self.calls += 1
        if box is None:
            return []
        h, w = image.shape[:2]
        return [Detection((box[0] * w, box[1] * h, box[2] * w, box[3] * h), 0.9)]


def _track(width: int, height: int, boxes) -> list:
    source = VisionSource(ScriptedIntruder(boxes), ego_motion=None)
    out = []
    for i in range(len(boxes)):
        source.receiver._queue.append(Frame(np.zeros((height, width, 3), np.uint8), index=i + 1))
        out.append(source.box())
    return out


def test_640_and_320_cameras_give_the_same_track() -> None:
    rng = np.random.default_rng(5)
    boxes, cx = [], 0.5
    for i in range(40):
        cx += rng.normal(0, 0.03)  # a small intruder wandering ~10 px a frame at 320 px
        boxes.append(None if i % 7 == 3 else (cx - 0.01, 0.49, cx + 0.01, 0.51))
    boxes[20] = (cx + 0.1, 0.49, cx + 0.12, 0.51)  # a jump of ~32 px at 320: inside the 40 px gate floor
    small, large = _track(320, 240, boxes), _track(640, 480, boxes)
    assert sum(b is not None for b in small) >= 35
    for a, b in zip(small, large):
        assert (a is None) == (b is None)
        if a is not None:
            np.testing.assert_allclose(a, b, atol=1e-9)


def test_scale_helpers() -> None:
    frame = Frame(np.zeros((480, 640, 3), np.uint8), index=1)
    assert filter_scale(frame) == FILTER_WIDTH_PX / 640
    d = Detection((10.0, 20.0, 30.0, 40.0), 0.7)
    assert scaled_detection(d, 1.0) is d
    assert scaled_detection(d, 0.5) == Detection((5.0, 10.0, 15.0, 20.0), 0.7)


def test_a_big_tracked_box_goes_through_the_near_detector() -> None:
    """A larger detector input misses near intruders: once the track expects a box wider than
    near_box_px (320-px-wide pixels), the frame goes through the near detector instead."""
    def box(width_px: float) -> tuple[float, float, float, float]:  # centred, width in 320-px-wide pixels
        half = width_px / 320 / 2
        return (0.5 - half, 0.5 - half, 0.5 + half, 0.5 + half)

    # an intruder coming near and going away again, 1.25x a frame (the filter's floor takes only
    # detections of about the track's size)
    widths = [12.8] * 4 + [16, 20, 25, 31, 39, 49, 61, 76, 76, 61, 49, 39, 31, 25, 20, 16] + [12.8] * 4
    script = [box(w) for w in widths]
    main_det, near_det = ScriptedIntruder(script), ScriptedIntruder(script)
    source = VisionSource(main_det, near_detector=near_det, ego_motion=None)
    used = []
    for i in range(len(script)):
        source.receiver._queue.append(Frame(np.zeros((480, 640, 3), np.uint8), index=i + 1))
        before = source.near_passes
        # both doubles answer from the same script position, whichever one is asked
        main_det.calls = near_det.calls = i
        source.box()
        used.append("near" if source.near_passes > before else "main")
    assert used[:8] == ["main"] * 8  # no track yet, then small boxes: the main (larger-input) detector
    assert used[9:16] == ["near"] * 7  # the track has grown past 32 px: the near detector
    assert used[-6:] == ["main"] * 6  # back to small: the main one again
    assert VisionSource(main_det, ego_motion=None).near_detector is None


def test_detector_pair_adds_a_near_detector_only_for_a_larger_input() -> None:
    from agent.vision.cnn_detector import detector_pair

    main, near = detector_pair(None, (640, 480))
    assert (main.info.width, main.info.height) == (640, 480)
    assert near is not None and (near.info.width, near.info.height) == (320, 240)
    assert detector_pair(None, None)[1] is None and detector_pair(None, (320, 240))[1] is None


def test_the_source_tells_the_filter_its_image_so_a_box_leaving_by_an_edge_ends_at_once() -> None:
    """The exit rule (BoxFilterConfig.exit_width) judges the box against the frame the source saw,
    in the filter's pixels, at either camera size; off, the same track coasts the long coast."""
    from agent.vision.box_filter import BoxFilter, BoxFilterConfig

    at_left_edge = [(0.0, 0.45, 0.03, 0.5)] * 20 + [None] * 20
    for width, height in ((320, 240), (640, 480)):
        for cfg, reported in ((BoxFilterConfig(exit_width=0.12, exit_coast=2), 22),
                              (BoxFilterConfig(), 20 + BoxFilterConfig().long_coast)):
            source = VisionSource(ScriptedIntruder(at_left_edge), ego_motion=None, box_filter=BoxFilter(cfg))
            boxes = []
            for i in range(len(at_left_edge)):
                source.receiver._queue.append(Frame(np.zeros((height, width, 3), np.uint8), index=i + 1))
                boxes.append(source.box())
            assert sum(b is not None for b in boxes) == reported, (width, cfg.exit_width)
