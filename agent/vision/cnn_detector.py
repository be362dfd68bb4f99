"""The shipped intruder detector: the tiny CenterNet, run through ONNX Runtime (measured fastest),
OpenCV DNN or torch."""

from __future__ import annotations

import dataclasses
import json
import logging
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from agent.vision import centernet_decode
from agent.vision.boxes import Letterbox, image_blob, iou_matrix, letterbox, nms
from agent.vision.onnx_runtime import ort_forward, resolve_backend
from agent.vision.refiner import BoxRefiner, combined_score
from agent.vision.types import Detection, validate_image

log = logging.getLogger(__name__)

WEIGHTS_DIR = Path(__file__).resolve().parents[1] / "weights"
DEFAULT_WEIGHTS = WEIGHTS_DIR / "detector.onnx"


@dataclass(frozen=True)
class ModelInfo:
    """The sidecar JSON written next to the ONNX file by ``chase detector train``."""

    width: int = 320
    height: int = 240
    stride: int = 4
    score_threshold: float = 0.3
    max_detections: int = 1  # one intruder: the best box only (fewer false alarms, measured)
    net: dict | None = None  # NetConfig fields, for the torch backend
    # The input for near intruders (``detector_pair``): weights trained on 640x480 frames miss a box
    # wider than their ~250 px receptive field and find it at 320x240. None: the model's own size.
    near_input: tuple[int, int] | None = None
    # A second stage for small candidates (``agent.vision.refiner``): its ONNX file, relative to
    # this JSON's folder; None: the first stage alone.
    refiner: str | None = None

    @classmethod
    def load(cls, onnx_path: Path) -> ModelInfo:
        side = onnx_path.with_suffix(".json")
        if not side.exists():
            log.warning("no %s next to the model; assuming 320x240 stride 4", side.name)
            return cls()
        data = json.loads(side.read_text())
        info = cls(**{k: data[k] for k in ("width", "height", "stride", "score_threshold", "max_detections", "net", "refiner")
                      if k in data})
        if data.get("near_input") is not None:
            near = data["near_input"]
            if not (isinstance(near, list) and len(near) == 2 and all(isinstance(v, int) for v in near)):
                raise ValueError(f"{side}: near_input must be [width, height], got {near!r}")
            check_input_size(*near)
            info = dataclasses.replace(info, near_input=(near[0], near[1]))
        return info


INPUT_MULTIPLE = 16  # the deepest stride: other sizes misalign the top-down path's feature maps


def check_input_size(width: int, height: int) -> None:
    if width < INPUT_MULTIPLE or height < INPUT_MULTIPLE or width % INPUT_MULTIPLE or height % INPUT_MULTIPLE:
        raise ValueError(f"{width}x{height}: a detector input (and a camera the detector runs at) must be at "
                         f"least {INPUT_MULTIPLE} px and a multiple of {INPUT_MULTIPLE} each way")


def parse_input_size(text: str | None) -> tuple[int, int] | None:
    """``--detector-input WxH`` (e.g. 640x480); None or "" for the model's own size."""
    if not text:
        return None
    parts = text.lower().split("x")
    try:
        width, height = (int(v) for v in parts)
    except ValueError:
        raise ValueError(f"detector input must be WxH, e.g. 640x480, got {text!r}") from None
    check_input_size(width, height)
    return width, height


class CnnDetector:
    """Single-class detector; ``detect(rgb)`` returns at most ``max_detections`` boxes, best first
    (default from the sidecar JSON: 1, the single intruder the chase is about).

    backend "onnxruntime" runs the ONNX file through ONNX Runtime on ``threads`` CPU threads (its
    height and width made symbolic, so one session serves any input size); "opencv" through cv2.dnn;
    "torch" runs the .pt checkpoint beside it with BatchNorm folded; "auto" (default) is
    onnxruntime when it is installed, else opencv. Measured by bench/bench_detector.py on one core:
    ONNX Runtime ~2x faster than OpenCV DNN (2026-12-17: forward 2.4-3.2 vs 5.7-6.3 ms at 320x240,
    10.3 vs 18.3 ms at 640x480), OpenCV DNN ~2x faster than torch (torch's depthwise convolutions
    are slow at these sizes). The three agree to ~3e-6 on the raw map.
    """

    def __init__(
        self,
        weights: str | Path | None = None,
        *,
        backend: str = "auto",
        threads: int = 1,
        score_threshold: float | None = None,
        nms_iou: float = 0.5,
        max_detections: int | None = None,
        input_size: tuple[int, int] | None = None,
        refiner: str | Path | bool = True,
        large_box_threshold: float | None | str = "refiner",
    ):
        path = weights_path(weights)  # a file, or a run folder of `chase detector train`, or agent/weights
        if not path.exists():
            raise FileNotFoundError(f"detector weights not found: {path}")
        self.path = path
        self.info = ModelInfo.load(path)
        if input_size is not None:
            # The net is fully convolutional: a larger input sees a small intruder larger, where the
            # weights find it more often (MODEL_CARD: "input size"), at (w*h) / (320*240) times the cost.
            self.info = dataclasses.replace(self.info, width=int(input_size[0]), height=int(input_size[1]))
        check_input_size(self.info.width, self.info.height)
        self.score_threshold = self.info.score_threshold if score_threshold is None else float(score_threshold)
        self.nms_iou = nms_iou
        self.max_detections = self.info.max_detections if max_detections is None else int(max_detections)
        backend = resolve_backend(backend)
        self.backend = backend
        if backend == "onnxruntime":
            self._ort = ort_forward(path, threads)
            self._forward = self._forward_ort
        elif backend == "opencv":
            self._net = cv2.dnn.readNetFromONNX(str(path))
            self._forward = self._forward_opencv
        elif backend == "torch":
            self._torch_model = _load_torch(path.with_suffix(".pt"))
            self._forward = self._forward_torch
        else:
            raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
        # refiner True: the one detector.json names (if any); False: none; a path: that one
        self.refiner: BoxRefiner | None = None
        if refiner is True and self.info.refiner:
            refiner = path.parent / self.info.refiner
        if refiner not in (True, False, None):
            self.refiner = BoxRefiner(refiner, threads)
        self.refiner_threshold = None if self.refiner is None else (
            self.refiner.info.score_threshold if score_threshold is None else float(score_threshold))
        # a candidate too long to refine: ``large_box_threshold`` "refiner" takes the refiner's rule for
        # it (none when one threshold is asked for), None the first stage's threshold, a number that one
        if large_box_threshold == "refiner":
            self.large_box_threshold = None if self.refiner is None or score_threshold is not None else (
                self.refiner.info.large_box_threshold)
        elif large_box_threshold is None:
            self.large_box_threshold = None
        else:
            if self.refiner is None:
                raise ValueError("large_box_threshold needs a second stage (a candidate is long only for the "
                                 "refiner), and these weights run without one")
            self.large_box_threshold = float(large_box_threshold)

    def preprocess(self, image: np.ndarray) -> tuple[np.ndarray, Letterbox]:
        fitted, lb = letterbox(image, self.info.width, self.info.height)
        return image_blob(fitted), lb  # channels stay RGB as in training

    def _forward_ort(self, blob: np.ndarray) -> np.ndarray:
        return self._ort(blob)[0]

    def _forward_opencv(self, blob: np.ndarray) -> np.ndarray:
        self._net.setInput(blob)
        return self._net.forward()[0]

    def _forward_torch(self, blob: np.ndarray) -> np.ndarray:
        import torch

        with torch.inference_mode():
            return self._torch_model(torch.from_numpy(blob)).numpy()[0]

    def raw(self, image: np.ndarray) -> np.ndarray:
        """The (5, H/4, W/4) output map for an image (for tests and debugging)."""
        blob, _ = self.preprocess(validate_image(image))
        return self._forward(blob)

    def candidates(self, image: np.ndarray, score_threshold: float, max_detections: int
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, Letterbox]:
        """The first stage alone: (boxes in network-input pixels, scores, the network-input image,
        its letterbox), best first."""
        fitted, lb = letterbox(image, self.info.width, self.info.height)
        out = self._forward(image_blob(fitted))
        boxes, scores = centernet_decode.decode(out, self.info.stride, score_threshold, self.nms_iou, max_detections)
        return boxes, scores, fitted, lb

    def detect(self, image: np.ndarray, *, score_threshold: float | None = None,
               max_detections: int | None = None) -> list[Detection]:
        """Boxes best first; ``score_threshold`` / ``max_detections`` override the detector's own for
        this call."""
        image = validate_image(image)
        keep = self.max_detections if max_detections is None else max_detections
        if score_threshold is None:
            boxes, scores, _, lb = self._passes(image, keep, None)
        else:  # one threshold for every candidate, refined or not
            boxes, scores, _, lb = self._passes(image, keep, float(score_threshold), own=False)
        return self._detections(image, boxes, scores, lb)

    def detect_split(self, image: np.ndarray, weak_threshold: float, weak_count: int
                     ) -> tuple[list[Detection], list[Detection]]:
        """(what ``detect`` returns, up to ``weak_count`` more boxes down to ``weak_threshold``):
        one pass, for the box filter's second, low-score association."""
        image = validate_image(image)
        boxes, scores, strong, lb = self._passes(image, self.max_detections + weak_count, weak_threshold,
                                                 strong_keep=self.max_detections)
        first = np.flatnonzero(strong)[: self.max_detections]
        rest = np.setdiff1d(np.arange(len(boxes)), first)[:weak_count]  # in order: best first
        order = np.concatenate([first, rest])
        dets = self._detections(image, boxes[order], scores[order], lb)
        return dets[: len(first)], dets[len(first) :]

    def _detections(self, image: np.ndarray, boxes: np.ndarray, scores: np.ndarray, lb: Letterbox) -> list[Detection]:
        if len(boxes) == 0:
            return []
        boxes = lb.to_image(boxes)
        h, w = image.shape[:2]
        boxes[:, [0, 2]] = boxes[:, [0, 2]].clip(0, w)
        boxes[:, [1, 3]] = boxes[:, [1, 3]].clip(0, h)
        return [Detection(tuple(float(v) for v in b), float(s)) for b, s in zip(boxes, scores)]

    def refinable(self, boxes: np.ndarray) -> np.ndarray:
        """Which candidates (xyxy, network-input pixels) the second stage looks at again: those at
        most ``crop.max_box_px`` long; none without a refiner."""
        if self.refiner is None or len(boxes) == 0:
            return np.zeros(len(boxes), bool)
        longest = np.maximum(boxes[:, 2] - boxes[:, 0], boxes[:, 3] - boxes[:, 1])
        return longest <= self.refiner.info.crop.max_box_px

    def own_thresholds(self, refined: np.ndarray) -> np.ndarray:
        """The score each candidate needs by its own rule: the refiner's threshold where it was
        refined, else ``large_box_threshold`` (None: the first stage's threshold)."""
        out = np.full(len(refined), self.score_threshold if self.large_box_threshold is None
                      else self.large_box_threshold)
        if refined.any():  # only a detector with a refiner refines
            out[refined] = self.refiner_threshold
        return out

    def _passes(self, image: np.ndarray, keep: int, extra_threshold: float | None, own: bool = True,
                strong_keep: int | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray, Letterbox]:
        """(boxes in network-input pixels, scores, strong mask, letterbox), strong first, then best
        first, at most ``keep``. Strong: above the candidate's own threshold (``own``; else
        ``extra_threshold``). Kept: strong, or above ``extra_threshold``. ``strong_keep``: the
        ``keep`` of the plain pass whose strong boxes these must equal (``detect_split``).

        With a refiner the first stage's best peaks are taken down to its candidate threshold; each
        small one is re-boxed by the refiner and scored by the geometric mean of the two stages'
        probabilities (they err on different candidates: held out, the mean tells intruder from
        clutter with AUC 0.998 against 0.987 and 0.997 for either alone) and needs the refiner's
        threshold; a large one keeps the first stage's box and score, and needs the refiner's
        ``large_box_threshold`` (None: the first stage's threshold)."""
        if not own:
            low = float(extra_threshold)
        else:
            low = self.score_threshold if extra_threshold is None else min(extra_threshold, self.score_threshold)
        if self.refiner is None:
            boxes, scores, _, lb = self.candidates(image, low, keep)
            strong = scores >= (self.score_threshold if own else low)
            return boxes, scores, strong, lb
        info = self.refiner.info
        # the candidates a plain pass refines, whatever this call asks for besides: so the strong
        # boxes of a split pass are the plain pass's to the bit
        pool = max(keep if strong_keep is None else strong_keep, info.candidates)
        eligible_from = min(self.score_threshold if own else low, info.candidate_threshold)
        budget = max(keep, pool)
        boxes, scores, fitted, lb = self.candidates(image, min(low, info.candidate_threshold),
                                                    max(budget, DECODE_BUDGET))
        boxes, scores = boxes[:budget], scores[:budget]
        eligible = (np.arange(len(boxes)) < pool) & (scores >= eligible_from)
        small = self.refinable(boxes)
        if small.any():
            refined, probs = self.refiner.refine(fitted, boxes[small])
            boxes[small], scores[small] = refined, combined_score(scores[small], probs)
        own_threshold = self.own_thresholds(small) if own else np.full(len(boxes), low)
        strong = eligible & (scores >= own_threshold)
        weak = ~strong & (scores >= low) if extra_threshold is not None else np.zeros(len(boxes), bool)
        # NMS among the strong, then among the weak with those over a kept strong box dropped: a
        # weak box never suppresses a strong one
        s_idx = np.flatnonzero(strong)[nms(boxes[strong], scores[strong], self.nms_iou, int(strong.sum()))]
        w_idx = np.flatnonzero(weak)[nms(boxes[weak], scores[weak], self.nms_iou, int(weak.sum()))]
        if len(s_idx) and len(w_idx):
            w_idx = w_idx[iou_matrix(boxes[w_idx], boxes[s_idx]).max(axis=1) <= self.nms_iou]
        order = np.concatenate([s_idx, w_idx]).astype(np.int64)[:keep]
        return boxes[order], scores[order], strong[order], lb


# Peaks decoded before the refiner's pool is cut from them (4x as many raw peaks go into NMS): one
# budget for every call, so that a call asking for more boxes sees the same best ones.
DECODE_BUDGET = 16


BACKENDS = ("auto", "onnxruntime", "opencv", "torch")


def weights_path(weights: str | Path | None) -> Path:
    """The ONNX file ``CnnDetector(weights)`` loads (None: the shipped one; a folder: its detector.onnx)."""
    path = Path(weights) if weights is not None else DEFAULT_WEIGHTS
    if path.is_dir():
        path = path / "detector.onnx"
    return path.with_suffix(".onnx") if path.suffix == ".pt" else path


def describe(weights: str | Path | None) -> dict:
    """What a run records about its detector: the ONNX file and the second stage it names (or None)."""
    path = weights_path(weights)
    info = ModelInfo.load(path) if path.exists() else ModelInfo()
    return {"detector": str(path), "refiner": str(path.parent / info.refiner) if info.refiner else None}


def _load_torch(pt_path: Path):
    import torch

    from agent.vision.model import NetConfig, TinyCenterNet, fuse_for_inference

    if not pt_path.exists():
        raise FileNotFoundError(f"torch checkpoint not found: {pt_path}")
    ckpt = torch.load(pt_path, map_location="cpu", weights_only=True)
    model = TinyCenterNet(NetConfig(**ckpt["net"]))
    model.load_state_dict(ckpt["state_dict"])
    return fuse_for_inference(model)


# At a larger input than the model's own, the tuned threshold lets more clutter through (held-out
# chase views at 640x480: 10 false alarms in 61 empty frames at 0.40, 3 at 0.50), and in the vision
# chase 0.50 tracked 16 of 30 episodes by the truth against 12 at 0.40 (docs/results-log.md).
LARGE_INPUT_SCORE_THRESHOLD = 0.5


def use_large_input_threshold(detector: CnnDetector) -> None:
    """Run above the size its weights were trained at, the first stage needs
    ``LARGE_INPUT_SCORE_THRESHOLD`` (the second stage keeps its own: its crops are cut to the
    candidate's size): what the vision chase and ``chase detector eval --input`` set unless told."""
    own = ModelInfo.load(detector.path)
    if detector.info.width * detector.info.height > own.width * own.height:
        detector.score_threshold = LARGE_INPUT_SCORE_THRESHOLD


def detector_pair(weights: str | Path | None = None, input_size: tuple[int, int] | None = None,
                  score_threshold: float | None = None, refiner: bool = True) -> tuple[CnnDetector, CnnDetector | None]:
    """The detector at ``input_size`` (None: the model's own) and, when that is larger than the
    model's near input (``ModelInfo.near_input``, else the size it was trained at), the same weights
    at the near input for near intruders (``VisionSource.near_detector``), else None.
    ``score_threshold`` None: the model's own, or ``LARGE_INPUT_SCORE_THRESHOLD`` when run above the
    size it was trained at; both detectors use the same one, and the same threshold for candidates
    too long to refine (the refiner's ``large_box_threshold``). ``refiner``: the second stage the
    weights' detector.json names (if any) in both."""
    main = CnnDetector(weights, input_size=input_size, score_threshold=score_threshold, refiner=refiner)
    own = ModelInfo.load(main.path)
    near_size = own.near_input or (own.width, own.height)
    if score_threshold is None:
        use_large_input_threshold(main)
    if main.info.width * main.info.height <= near_size[0] * near_size[1]:
        return main, None
    # the near detector sees the intruder large: its candidates are mostly too long to refine
    near = CnnDetector(main.path, input_size=near_size, score_threshold=main.score_threshold,
                       refiner=refiner and main.refiner is not None, large_box_threshold=main.large_box_threshold)
    return main, near
