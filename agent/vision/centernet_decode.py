"""Turn the CenterNet output map into boxes: peaks of the heat map, then offset + size at each peak."""

from __future__ import annotations

import math

import numpy as np

from agent.vision.boxes import nms


def logit(p: float) -> float:
    p = min(max(p, 1e-6), 1 - 1e-6)
    return math.log(p / (1 - p))


def decode(
    out: np.ndarray,
    stride: int,
    score_threshold: float,
    nms_iou: float = 0.5,
    max_detections: int = 10,
) -> tuple[np.ndarray, np.ndarray]:
    """(5, H, W) raw map -> (xyxy boxes in network-input pixels (N, 4), scores (N,)), best first.

    Thresholds on the logit first (no sigmoid over the whole map), then keeps only cells that are the
    maximum of their 3x3 neighbourhood, as CenterNet's max-pool NMS does; a box NMS follows for the
    rare double peaks of one large target.
    """
    heat = out[0]
    h, w = heat.shape
    cand = np.flatnonzero(heat.ravel() > logit(score_threshold))
    if cand.size == 0:
        return np.zeros((0, 4)), np.zeros(0)
    ci, cj = np.divmod(cand, w)
    padded = np.pad(heat, 1, mode="constant", constant_values=-np.inf)
    v = heat[ci, cj]
    is_peak = np.ones(cand.size, dtype=bool)
    for di in (0, 1, 2):
        for dj in (0, 1, 2):
            if di == 1 and dj == 1:
                continue
            # ties resolved toward the first cell so a flat plateau still gives one peak
            nb = padded[ci + di, cj + dj]
            is_peak &= (v > nb) | ((v == nb) & ((di, dj) > (1, 1)))
    ci, cj, v = ci[is_peak], cj[is_peak], v[is_peak]
    if ci.size > 4 * max_detections:
        top = np.argsort(-v)[: 4 * max_detections]
        ci, cj, v = ci[top], cj[top], v[top]
    cx = (cj + out[1, ci, cj]) * stride
    cy = (ci + out[2, ci, cj]) * stride
    bw = stride * np.exp(np.clip(out[3, ci, cj], -10, 10))
    bh = stride * np.exp(np.clip(out[4, ci, cj], -10, 10))
    boxes = np.stack([cx - bw / 2, cy - bh / 2, cx + bw / 2, cy + bh / 2], axis=1).astype(np.float64)
    scores = 1.0 / (1.0 + np.exp(-v.astype(np.float64)))
    keep = nms(boxes, scores, nms_iou, max_detections)
    return boxes[keep], scores[keep]
