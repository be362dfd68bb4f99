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
from agent.vision.boxes import Letterbox, image_blob, letterbox
from agent.vision.onnx_runtime import ort_forward, resolve_backend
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

    @classmethod
    def load(cls, onnx_path: Path) -> ModelInfo:
        side = onnx_path.with_suffix(".json")
        if not side.exists():
            log.warning("no %s next to the model; assuming 320x240 stride 4", side.name)
            return cls()
        data = json.loads(side.read_text())
        info = cls(**{k: data[k] for k in ("width", "height", "stride", "score_threshold", "max_detections", "net")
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
    ):
        path = Path(weights) if weights is not None else DEFAULT_WEIGHTS
        if path.is_dir():  # a run folder of `chase detector train`, or agent/weights
            path = path / "detector.onnx"
        if path.suffix == ".pt":
            path = path.with_suffix(".onnx")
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

    def detect(self, image: np.ndarray, *, score_threshold: float | None = None,
               max_detections: int | None = None) -> list[Detection]:
        """Boxes best first; ``score_threshold`` / ``max_detections`` override the detector's own for
        this call (the box filter's second, low-score association asks for weaker candidates)."""
        image = validate_image(image)
        blob, lb = self.preprocess(image)
        out = self._forward(blob)
        boxes, scores = centernet_decode.decode(
            out, self.info.stride, self.score_threshold if score_threshold is None else score_threshold,
            self.nms_iou, self.max_detections if max_detections is None else max_detections,
        )
        if len(boxes) == 0:
            return []
        boxes = lb.to_image(boxes)
        h, w = image.shape[:2]
        boxes[:, [0, 2]] = boxes[:, [0, 2]].clip(0, w)
        boxes[:, [1, 3]] = boxes[:, [1, 3]].clip(0, h)
        return [Detection(tuple(float(v) for v in b), float(s)) for b, s in zip(boxes, scores)]


BACKENDS = ("auto", "onnxruntime", "opencv", "torch")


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
# chase 0.50 tracked 16 of 30 episodes by the truth against 12 at 0.40 (README).
LARGE_INPUT_SCORE_THRESHOLD = 0.5


def detector_pair(weights: str | Path | None = None, input_size: tuple[int, int] | None = None,
                  score_threshold: float | None = None) -> tuple[CnnDetector, CnnDetector | None]:
    """The detector at ``input_size`` (None: the model's own) and, when that is larger than the
    model's near input (``ModelInfo.near_input``, else the size it was trained at), the same weights
    at the near input for near intruders (``VisionSource.near_detector``), else None.
    ``score_threshold`` None: the model's own, or ``LARGE_INPUT_SCORE_THRESHOLD`` when run above the
    size it was trained at; both detectors use the same one."""
    main = CnnDetector(weights, input_size=input_size, score_threshold=score_threshold)
    own = ModelInfo.load(main.path)
    near_size = own.near_input or (own.width, own.height)
    if main.info.width * main.info.height > own.width * own.height and score_threshold is None:
        main.score_threshold = LARGE_INPUT_SCORE_THRESHOLD
    if main.info.width * main.info.height <= near_size[0] * near_size[1]:
        return main, None
    return main, CnnDetector(main.path, input_size=near_size, score_threshold=main.score_threshold)
