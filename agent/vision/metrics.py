"""Detection metrics at IoU 0.5: precision, recall, mean IoU, split by the intruder's true distance."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from agent.vision.boxes import iou_matrix

BANDS_M: tuple[tuple[float, float], ...] = ((0, 2), (2, 5), (5, 10), (10, 15), (15, 20), (20, 30), (30, 40), (40, math.inf))
CORE_RANGE_M = (2.0, 15.0)  # the headline set


@dataclass
class Counts:
    tp: int = 0
    fp: int = 0
    fn: int = 0
    iou_sum: float = 0.0
    frames: int = 0
    smallest_found_px: float = math.inf  # the narrowest true box (min of w, h) that was found
    smallest_found_distance_m: float = math.nan

    @property
    def precision(self) -> float:
        return self.tp / (self.tp + self.fp) if self.tp + self.fp else (1.0 if self.fn == 0 else 0.0)

    @property
    def recall(self) -> float:
        return self.tp / (self.tp + self.fn) if self.tp + self.fn else 1.0

    @property
    def mean_iou(self) -> float:
        """Mean IoU of the true positives (how tight the boxes that count as found are)."""
        return self.iou_sum / self.tp if self.tp else 0.0

    def add(self, other: "Counts") -> None:
        self.tp += other.tp
        self.fp += other.fp
        self.fn += other.fn
        self.iou_sum += other.iou_sum
        self.frames += other.frames
        if other.smallest_found_px < self.smallest_found_px:
            self.smallest_found_px = other.smallest_found_px
            self.smallest_found_distance_m = other.smallest_found_distance_m

    def to_dict(self) -> dict:
        return {
            "precision": self.precision,
            "recall": self.recall,
            "mean_iou": self.mean_iou,
            "tp": self.tp,
            "fp": self.fp,
            "fn": self.fn,
            "frames": self.frames,
            "smallest_found_px": None if math.isinf(self.smallest_found_px) else self.smallest_found_px,
        }


def match(det_boxes: np.ndarray, det_scores: np.ndarray, gt_boxes: np.ndarray, iou_threshold: float = 0.5,
          gt_distances: np.ndarray | None = None) -> Counts:
    """Greedy matching, best score first: each truth box takes at most one detection at IoU >= threshold."""
    det_boxes = np.asarray(det_boxes, dtype=np.float64).reshape(-1, 4)
    gt_boxes = np.asarray(gt_boxes, dtype=np.float64).reshape(-1, 4)
    c = Counts(frames=1)
    order = np.argsort(-np.asarray(det_scores, dtype=np.float64).reshape(-1), kind="stable")
    ious = iou_matrix(det_boxes, gt_boxes)
    taken = np.zeros(len(gt_boxes), dtype=bool)
    for d in order:
        if len(gt_boxes) == 0:
            c.fp += 1
            continue
        cand = np.where(taken, -1.0, ious[d])
        g = int(np.argmax(cand))
        if cand[g] >= iou_threshold:
            taken[g] = True
            c.tp += 1
            c.iou_sum += float(cand[g])
            size = float(min(gt_boxes[g, 2] - gt_boxes[g, 0], gt_boxes[g, 3] - gt_boxes[g, 1]))
            if size < c.smallest_found_px:
                c.smallest_found_px = size
                c.smallest_found_distance_m = float(gt_distances[g]) if gt_distances is not None else math.nan
        else:
            c.fp += 1
    c.fn = int((~taken).sum())
    return c


def band_name(lo: float, hi: float) -> str:
    return f"{lo:g}-{hi:g}" if math.isfinite(hi) else f"{lo:g}+"


@dataclass
class Report:
    """Per-frame counts binned by the frame's intruder distance (frames without one: ``negatives``)."""

    bands: tuple[tuple[float, float], ...] = BANDS_M
    core: Counts = field(default_factory=Counts)
    by_band: dict[str, Counts] = field(default_factory=dict)
    negatives: Counts = field(default_factory=Counts)  # frames with no intruder labelled
    unknown_distance: Counts = field(default_factory=Counts)
    overall: Counts = field(default_factory=Counts)
    ambiguous_frames: int = 0  # skipped: intruder in view but unlabelled (too small or hidden)

    def add_frame(self, counts: Counts, distance_m: float | None) -> None:
        self.overall.add(counts)
        if distance_m is None:
            self.negatives.add(counts)
            return
        if not math.isfinite(distance_m):
            self.unknown_distance.add(counts)
            return
        if CORE_RANGE_M[0] <= distance_m < CORE_RANGE_M[1]:
            self.core.add(counts)
        for lo, hi in self.bands:
            if lo <= distance_m < hi:
                self.by_band.setdefault(band_name(lo, hi), Counts()).add(counts)
                break

    def to_dict(self) -> dict:
        d = self.core.to_dict()
        d["range_m"] = list(CORE_RANGE_M)
        d["by_distance"] = {
            band_name(lo, hi): self.by_band[band_name(lo, hi)].to_dict()
            for lo, hi in self.bands
            if band_name(lo, hi) in self.by_band
        }
        d["negatives"] = {"frames": self.negatives.frames, "false_alarms": self.negatives.fp}
        d["overall"] = self.overall.to_dict()
        d["ambiguous_frames"] = self.ambiguous_frames
        if self.unknown_distance.frames:
            d["unknown_distance"] = self.unknown_distance.to_dict()
        sm = self.overall
        d["smallest_found_px"] = None if math.isinf(sm.smallest_found_px) else sm.smallest_found_px
        d["smallest_found_distance_m"] = None if math.isnan(sm.smallest_found_distance_m) else sm.smallest_found_distance_m
        return d


def frame_distance(gt_distances: np.ndarray, n_boxes: int) -> float | None:
    """The distance a frame is binned by: its (nearest) intruder's; None for a frame with no intruder."""
    if n_boxes == 0:
        return None
    d = np.asarray(gt_distances, dtype=np.float64)
    d = d[np.isfinite(d)]
    return float(d.min()) if len(d) else math.nan
