"""A second, zoomed detector pass where the box filter expects a small intruder.

A chase keeps the intruder 5-15 m away, where it is 5-15 px wide at 320x240 and seen against the
treeline: the full-frame detector's weakest case (shipped weights, level held-out set, seed 1002:
recall 0.70 at 5-10 m, 0.55 at 10-15 m). The same detector run on the image region around the
track's predicted box, cut to 1/factor of the frame and scaled back up to the detector's input,
sees the intruder factor times larger, where it does well (same set, region centred within ~8 px
of the intruder: 0.88 and 0.72; together with the full frame 0.90 and 0.76; 2-15 m 0.75 -> 0.89).
A zoomed pass on an empty region false-alarms no more often than a full frame (4.5 % vs 5.6 %).
Costs one more detector pass per frame while a small box is tracked.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from agent.vision.boxes import iou
from agent.vision.types import Box, Detection


@dataclass(frozen=True)
class ZoomConfig:
    factor: float = 2.0  # the region is 1/factor of the frame each way, scaled up by factor
    max_box_px: float = 24.0  # only for tracks narrower and lower than this: bigger ones are found anyway
    merge_iou: float = 0.3  # a zoomed box overlapping a full-frame one this much is the same intruder

    def __post_init__(self) -> None:
        if not self.factor > 1.0:
            raise ValueError(f"zoom factor must be > 1, got {self.factor}")


def zoom_from_factor(factor: float) -> ZoomConfig | None:
    """``--roi-zoom FACTOR``: the config, or None for 0 (the full-frame pass only)."""
    return None if factor == 0 else ZoomConfig(factor=float(factor))


def wants_zoom(predicted: Box | None, config: ZoomConfig) -> bool:
    if predicted is None:
        return False
    x0, y0, x1, y1 = predicted
    return max(x1 - x0, y1 - y0) < config.max_box_px


def region(centre: tuple[float, float], image_wh: tuple[int, int], factor: float) -> tuple[int, int, int, int]:
    """(x0, y0, w, h) of the 1/factor region around ``centre``, shifted to stay inside the image."""
    width, height = image_wh
    w, h = max(1, int(round(width / factor))), max(1, int(round(height / factor)))
    x0 = int(round(min(max(centre[0] - w / 2, 0), width - w)))
    y0 = int(round(min(max(centre[1] - h / 2, 0), height - h)))
    return x0, y0, w, h


def zoom_detect(detector, image: np.ndarray, centre: tuple[float, float],  # noqa: ANN001 - any Detector
                config: ZoomConfig) -> list[Detection]:
    """The detector on the zoomed region around ``centre``, boxes in full-image pixels."""
    height, width = image.shape[:2]
    x0, y0, w, h = region(centre, (width, height), config.factor)
    roi = cv2.resize(image[y0:y0 + h, x0:x0 + w], (width, height), interpolation=cv2.INTER_LINEAR)
    sx, sy = w / width, h / height
    out = []
    for d in detector.detect(roi):
        bx0, by0, bx1, by1 = d.box_px
        out.append(Detection((x0 + bx0 * sx, y0 + by0 * sy, x0 + bx1 * sx, y0 + by1 * sy), d.score))
    return out


def merge(full: list[Detection], zoomed: list[Detection], merge_iou: float) -> list[Detection]:
    """Both passes' boxes, one per intruder: where a zoomed box overlaps a full-frame one, the zoomed
    one (drawn from 4x the pixels) stands in for it at the better of the two scores."""
    kept = list(full)
    for z in zoomed:
        twins = [k for k, f in enumerate(kept) if iou(np.asarray(f.box_px), np.asarray(z.box_px)) >= merge_iou]
        if not twins:
            kept.append(z)
            continue
        best = max([kept[k].score for k in twins] + [z.score])
        kept = [f for k, f in enumerate(kept) if k not in twins] + [Detection(z.box_px, best)]
    return sorted(kept, key=lambda d: -d.score)
