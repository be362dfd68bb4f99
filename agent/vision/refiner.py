"""A second stage for small candidates: re-score and re-box each of the CenterNet's weak peaks.

Why: on held-out frames (seed 1001, 2-15 m) the shipped CenterNet's best peak lies on the intruder
in 96 % of the frames and one of its best three in 98 %, yet only 90 % score above the threshold
that keeps false alarms down: the intruders' heat peaks and the clutter's (tree tops, road edges)
overlap (agent/vision/MODEL_CARD.md, "The second stage"). A stride-4 heat map of a 5 px intruder
has one cell to say it; this net looks again at the candidate's own pixels, a square crop around
it scaled to ``PATCH`` x ``PATCH``, and answers "intruder or not" and "where exactly".

Output per crop: [logit, cx, cy, log w, log h] with the centre in crop units (0..1, 0.5 = the
crop's centre) and the size as a fraction of the crop's side, log.
"""

from __future__ import annotations

import json
import logging
import math
from dataclasses import asdict, dataclass
from pathlib import Path

import cv2
import numpy as np

log = logging.getLogger(__name__)

PATCH = 32  # the crop's side in the net's input, pixels (default of ``CropConfig.patch``)


@dataclass(frozen=True)
class CropConfig:
    """How a candidate box becomes a crop: a square ``context`` times the box's longer side, kept
    within [min_side, max_side] pixels of the detector's input. Candidates longer than
    ``max_box_px`` are left to the first stage (found 98 % of the time within 2 m)."""

    context: float = 4.0
    min_side: float = 24.0
    max_side: float = 128.0
    max_box_px: float = 32.0
    patch: int = PATCH  # the crop's side as the net sees it (a multiple of 8)

    def side(self, box: np.ndarray) -> float:
        longest = max(float(box[2] - box[0]), float(box[3] - box[1]), 1.0)
        return float(np.clip(self.context * longest, self.min_side, self.max_side))

    def to_dict(self) -> dict:
        return asdict(self)


def crop_patch(image: np.ndarray, cx: float, cy: float, side: float, patch: int = PATCH) -> np.ndarray:
    """The ``side`` x ``side`` square centred on (cx, cy), edges replicated past the image border,
    resized to ``patch`` x ``patch`` (blurred to the output's sampling when shrinking, bilinear
    when enlarging). The one crop used in training and at inference."""
    scale = patch / side
    # pixel i covers [i, i + 1) (the labels' convention): the square [cx - side/2, cx + side/2) maps
    # onto [0, PATCH), i.e. pixel centres u = scale * x + (0.5 - x0) * scale - 0.5
    tx, ty = (0.5 - (cx - side / 2)) * scale - 0.5, (0.5 - (cy - side / 2)) * scale - 0.5
    m = np.array([[scale, 0.0, tx], [0.0, scale, ty]], np.float64)
    if scale < 1.0:
        # shrink: blur to the output's sampling first (warpAffine has no area filter)
        s = int(math.floor(cx - side / 2)), int(math.floor(cy - side / 2))
        e = int(math.ceil(cx + side / 2)) + 1, int(math.ceil(cy + side / 2)) + 1
        h, w = image.shape[:2]
        pad = (max(0, -s[1]), max(0, e[1] - h), max(0, -s[0]), max(0, e[0] - w))
        region = image[max(s[1], 0) : min(e[1], h), max(s[0], 0) : min(e[0], w)]
        if any(pad):
            region = cv2.copyMakeBorder(region, *pad, cv2.BORDER_REPLICATE)
        k = 1.0 / scale
        region = cv2.GaussianBlur(region, (0, 0), sigmaX=0.45 * k, sigmaY=0.45 * k)
        m[:, 2] += np.array([s[0], s[1]]) * scale
        return cv2.warpAffine(region, m, (patch, patch), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    return cv2.warpAffine(image, m, (patch, patch), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


def box_to_crop(box: np.ndarray, cx: float, cy: float, side: float) -> np.ndarray:
    """xyxy image box -> (cx, cy, log w, log h) in the crop's units (the regression target)."""
    bx, by = (box[0] + box[2]) / 2, (box[1] + box[3]) / 2
    bw, bh = max(box[2] - box[0], 0.25), max(box[3] - box[1], 0.25)
    return np.array([(bx - cx) / side + 0.5, (by - cy) / side + 0.5, math.log(bw / side), math.log(bh / side)],
                    np.float32)


def crop_to_box(reg: np.ndarray, cx: float, cy: float, side: float) -> np.ndarray:
    """(cx, cy, log w, log h) in crop units -> xyxy image box (the inverse of ``box_to_crop``)."""
    bx, by = cx + (float(reg[0]) - 0.5) * side, cy + (float(reg[1]) - 0.5) * side
    bw, bh = side * math.exp(float(np.clip(reg[2], -6, 1))), side * math.exp(float(np.clip(reg[3], -6, 1)))
    return np.array([bx - bw / 2, by - bh / 2, bx + bw / 2, by + bh / 2])


def patches_blob(patches: list[np.ndarray]) -> np.ndarray:
    """K HWC uint8 crops -> (K, 3, patch, patch) float32 in 0..1 (the net's input)."""
    return np.stack(patches).transpose(0, 3, 1, 2).astype(np.float32) * np.float32(1.0 / 255.0)


def combined_score(first: np.ndarray | float, second: np.ndarray | float) -> np.ndarray | float:
    """A refined candidate's score: the geometric mean of the two stages' probabilities (they err on
    different candidates; held out, the mean separates intruder from clutter best, MODEL_CARD)."""
    return np.sqrt(np.multiply(first, second))


def build_net(patch: int = PATCH, width: float = 1.0):  # noqa: ANN201 - torch imported lazily: inference needs only ONNX Runtime
    """Plain 3x3 convolutions (dense ones are fast at these sizes on a CPU), 32 -> 16 -> 8 -> 4,
    then a small MLP: ~3.5 M multiply-adds per crop at ``width`` 1 (measured: 2 000 crops/s training
    on one core); ``width`` scales every layer's channels (the compute by about its square)."""
    from torch import nn

    def ch(n: int) -> int:
        return max(8, int(round(n * width / 4.0)) * 4)

    def block(cin: int, cout: int, stride: int) -> list:
        return [nn.Conv2d(cin, cout, 3, stride, 1, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True)]

    c1, c2, c3, c4, hidden = ch(24), ch(32), ch(48), ch(64), ch(128)
    return nn.Sequential(
        *block(3, c1, 2), *block(c1, c2, 1), *block(c2, c3, 2), *block(c3, c3, 1), *block(c3, c4, 2),
        nn.Flatten(), nn.Linear(c4 * (patch // 8) ** 2, hidden), nn.ReLU(inplace=True), nn.Linear(hidden, 5),
    )


@dataclass(frozen=True)
class RefinerInfo:
    """``refiner.json``: how the crops are cut and the score a refined candidate needs."""

    crop: CropConfig = CropConfig()
    score_threshold: float = 0.5
    candidate_threshold: float = 0.1  # first-stage score a peak needs to be looked at again
    candidates: int = 3  # first-stage peaks looked at per frame
    # first-stage score a candidate too long to refine (> crop.max_box_px) needs; None: the first
    # stage's own threshold (the shipped pair). The first stage's was tuned against all its clutter,
    # mostly small and now vetted here; 0.3 found more near intruders held out but not in the chase
    large_box_threshold: float | None = None

    @classmethod
    def load(cls, path: Path) -> RefinerInfo:
        data = json.loads(path.read_text())
        crop = CropConfig(**data.get("crop", {}))
        keys = ("score_threshold", "candidate_threshold", "candidates", "large_box_threshold")
        return cls(crop=crop, **{k: data[k] for k in keys if k in data})

    def to_dict(self) -> dict:
        return {"crop": self.crop.to_dict(), "score_threshold": self.score_threshold,
                "candidate_threshold": self.candidate_threshold, "candidates": self.candidates,
                "large_box_threshold": self.large_box_threshold}


class BoxRefiner:
    """The second stage at inference, through ONNX Runtime (one thread): ``refine(image, boxes)``."""

    def __init__(self, onnx_path: str | Path, threads: int = 1):
        from agent.vision.onnx_runtime import ort_forward

        path = Path(onnx_path)
        if not path.exists():
            raise FileNotFoundError(f"refiner weights not found: {path}")
        side = path.with_suffix(".json")
        if not side.exists():
            raise FileNotFoundError(f"refiner sidecar not found: {side} (written by `chase detector refine`)")
        self.path = path
        self.info = RefinerInfo.load(side)
        self._forward = ort_forward(path, threads, symbolic_hw=False)

    def refine(self, image: np.ndarray, boxes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Candidate xyxy boxes (in ``image`` pixels) -> (refined boxes, probabilities), one per box."""
        boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
        if len(boxes) == 0:
            return boxes, np.zeros(0)
        crops, geo = [], []
        for b in boxes:
            cx, cy, side = (b[0] + b[2]) / 2, (b[1] + b[3]) / 2, self.info.crop.side(b)
            crops.append(crop_patch(image, cx, cy, side, self.info.crop.patch))
            geo.append((cx, cy, side))
        out = self._forward(patches_blob(crops))
        probs = 1.0 / (1.0 + np.exp(-out[:, 0].astype(np.float64)))
        refined = np.array([crop_to_box(o[1:], *g) for o, g in zip(out, geo)])
        return refined, probs
