"""The box filter's second, low-score association through the vision source: one detector pass gives
the detections a plain pass gives plus the weak ones, and the weak ones steer a coasting track."""

from __future__ import annotations

import numpy as np
import pytest

from agent.boxsource import VisionSource
from agent.frames import Frame
from agent.vision.cnn_detector import CnnDetector
from agent.vision.types import Detection


def _textured(seed: int, width: int = 320, height: int = 240) -> np.ndarray:
    """Blobs and edges on a sky/grass split: enough structure for weak peaks of the heat map."""
    rng = np.random.default_rng(seed)
    image = np.zeros((height, width, 3), np.uint8)
    image[: height // 2] = (150, 180, 220)
    image[height // 2:] = (60, 110, 50)
    noise = rng.integers(0, 60, size=(height // 8, width // 8, 3), dtype=np.uint8)
    image = np.clip(image.astype(int) + np.kron(noise, np.ones((8, 8, 1), int)) - 30, 0, 255).astype(np.uint8)
    for _ in range(12):
        x, y = rng.integers(0, width - 12), rng.integers(0, height - 8)
        image[y:y + rng.integers(2, 8), x:x + rng.integers(3, 12)] = rng.integers(0, 80, 3)
    return image


@pytest.mark.parametrize("seed", range(4))
def test_one_pass_gives_the_plain_detections_and_the_weak_ones(seed: int) -> None:
    detector = CnnDetector(score_threshold=0.5)
    source = VisionSource(detector, weak_threshold=0.05, weak_candidates=4, ego_motion=None)
    image = _textured(seed)
    strong, weak = source._detect(detector, image)
    assert strong == detector.detect(image)  # the same boxes, to the bit, as without weak ones
    # the rest of the pass: below the threshold, or above it past the detector's count (one)
    assert len(weak) <= 4 and all(d.score > 0.05 and d not in strong for d in weak)
    assert any(d.score <= 0.5 for d in weak)
    assert [d.score for d in weak] == sorted((d.score for d in weak), reverse=True)
    off = VisionSource(detector, ego_motion=None)
    assert off._detect(detector, image) == (detector.detect(image), [])


class FadingIntruder:
    """A detector whose still intruder scores 0.9 for the first frames, then 0.3 (below its 0.5
    threshold) as it moves off."""

    score_threshold = 0.5
    max_detections = 1

    def __init__(self, strong_frames: int) -> None:
        self.strong_frames = strong_frames
        self.calls = 0

    def detect(self, image: np.ndarray, *, score_threshold: float | None = None,
               max_detections: int | None = None) -> list[Detection]:
        self.calls += 1
        score = 0.9 if self.calls <= self.strong_frames else 0.3
        threshold = self.score_threshold if score_threshold is None else score_threshold
        x = 150.0 + 3.0 * max(0, self.calls - self.strong_frames)  # still, then off at 3 px a frame
        return [Detection((x, 110.0, x + 10.0, 118.0), score)] if score > threshold else []


@pytest.mark.parametrize("weak_threshold", [None, 0.2])
def test_weak_detections_steer_the_coast_through_the_source(weak_threshold: float | None) -> None:
    source = VisionSource(FadingIntruder(strong_frames=6), weak_threshold=weak_threshold, ego_motion=None)
    boxes = []
    for i in range(30):
        source.receiver._queue.append(Frame(np.zeros((240, 320, 3), np.uint8), index=i + 1))
        boxes.append(source.box())
    coast = source.filter.config.max_coast
    assert sum(b is not None for b in boxes) == 6 + coast  # weak ones alone never keep it past the coast
    last = boxes[6 + coast - 1][0] * 320  # the last coasted box: steered by the weak ones, or predicted
    if weak_threshold is None:
        assert source.filter.weak_matches == 0 and last == pytest.approx(150.0, abs=0.5)
    else:
        assert last == pytest.approx(150.0 + 3.0 * coast, abs=1.5)
