"""Run a user's own YOLOv5 / YOLOv8 ONNX export (Ultralytics layouts) as a Detector.

Layouts (auto-detected from the output shape):
- v5: (1, N, 5 + nc) rows [cx, cy, w, h, objectness, class scores...], e.g. 1 x 25200 x 85 at 640;
  score = objectness * best class score.
- v8: (1, 4 + nc, N) columns [cx, cy, w, h, class scores...], e.g. 1 x 84 x 8400; no objectness.
Boxes are in letterboxed network-input pixels; they are mapped back to the image and NMS'd
(cv2.dnn.NMSBoxes). Runs through ONNX Runtime when it is installed (``backend="auto"``), else OpenCV DNN.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import cv2
import numpy as np

from agent.vision.boxes import image_blob, letterbox, nms
from agent.vision.onnx_runtime import ort_forward, resolve_backend
from agent.vision.types import Detection, validate_image

Layout = Literal["auto", "v5", "v8"]


def onnx_input_size(path: Path, default: tuple[int, int] = (640, 640)) -> tuple[int, int]:
    """(width, height) of the model's first input, ``default`` where the axes are dynamic."""
    import onnx

    model = onnx.load(str(path), load_external_data=False)
    dims = model.graph.input[0].type.tensor_type.shape.dim
    if len(dims) == 4 and dims[2].dim_value > 0 and dims[3].dim_value > 0:
        return int(dims[3].dim_value), int(dims[2].dim_value)
    return default


def detect_layout(shape: tuple[int, ...]) -> Literal["v5", "v8"]:
    """v5 keeps candidates along axis 1 (many rows, few columns); v8 along axis 2."""
    if len(shape) != 3:
        raise ValueError(f"YOLO output must be 3-D (1, N, 5+nc) or (1, 4+nc, N), got shape {shape}")
    return "v5" if shape[1] >= shape[2] else "v8"


def decode_yolo(
    output: np.ndarray,
    layout: Layout = "auto",
    score_threshold: float = 0.25,
    class_ids: tuple[int, ...] | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Raw output -> (xyxy boxes (N, 4), scores (N,), class ids (N,)) above threshold, before NMS."""
    out = np.asarray(output, dtype=np.float32)
    if out.ndim == 2:
        out = out[None]
    kind = detect_layout(out.shape) if layout == "auto" else layout
    rows = out[0] if kind == "v5" else out[0].T
    if kind == "v5":
        if rows.shape[1] < 6:
            raise ValueError(f"v5 rows need >= 6 values (box, objectness, classes), got {rows.shape[1]}")
        obj, cls = rows[:, 4], rows[:, 5:]
    else:
        if rows.shape[1] < 5:
            raise ValueError(f"v8 rows need >= 5 values (box, classes), got {rows.shape[1]}")
        obj, cls = None, rows[:, 4:]
    if class_ids is not None:
        keep_cls = np.asarray(class_ids, dtype=np.int64)
        cls_sub = cls[:, keep_cls]
        best = cls_sub.argmax(axis=1)
        cls_id = keep_cls[best]
        cls_score = cls_sub[np.arange(len(rows)), best]
    else:
        cls_id = cls.argmax(axis=1)
        cls_score = cls[np.arange(len(rows)), cls_id]
    scores = cls_score * obj if obj is not None else cls_score
    sel = scores > score_threshold
    r, scores, cls_id = rows[sel], scores[sel], cls_id[sel]
    boxes = np.stack([r[:, 0] - r[:, 2] / 2, r[:, 1] - r[:, 3] / 2, r[:, 0] + r[:, 2] / 2, r[:, 1] + r[:, 3] / 2], 1)
    return boxes.astype(np.float64), scores.astype(np.float64), cls_id


class YoloOnnxDetector:
    """A standard Ultralytics YOLOv5 / YOLOv8 ONNX export, through OpenCV DNN, as a Detector."""

    def __init__(
        self,
        path: str | Path,
        *,
        layout: Layout = "auto",
        input_size: tuple[int, int] | None = None,
        score_threshold: float = 0.25,
        nms_iou: float = 0.45,
        max_detections: int = 100,
        class_ids: tuple[int, ...] | None = None,
        agnostic_nms: bool = False,
        backend: str = "auto",
        threads: int = 1,
    ):
        self.agnostic_nms = agnostic_nms
        self.path = Path(path)
        if not self.path.exists():
            raise FileNotFoundError(f"YOLO ONNX model not found: {self.path}")
        if layout not in ("auto", "v5", "v8"):
            raise ValueError(f"layout must be 'auto', 'v5' or 'v8', got {layout!r}")
        self.layout: Layout = layout
        self.input_size = input_size or onnx_input_size(self.path)  # (width, height)
        self.score_threshold = score_threshold
        self.nms_iou = nms_iou
        self.max_detections = max_detections
        self.class_ids = class_ids
        backend = resolve_backend(backend)
        if backend == "onnxruntime":
            self._forward = ort_forward(self.path, threads, symbolic_hw=False)  # the export's own input
        elif backend == "opencv":
            self._net = cv2.dnn.readNetFromONNX(str(self.path))
            self._forward = self._forward_opencv
        else:
            raise ValueError(f"backend must be 'auto', 'onnxruntime' or 'opencv', got {backend!r}")
        self.backend = backend
        self.last_class_ids: np.ndarray = np.zeros(0, dtype=np.int64)

    def _forward_opencv(self, blob: np.ndarray) -> np.ndarray:
        self._net.setInput(blob)
        return self._net.forward()

    def detect(self, image: np.ndarray, *, score_threshold: float | None = None,
               max_detections: int | None = None) -> list[Detection]:
        """Boxes best first; the keywords override the detector's own threshold and count for this call."""
        image = validate_image(image)
        threshold = self.score_threshold if score_threshold is None else score_threshold
        count = self.max_detections if max_detections is None else max_detections
        fitted, lb = letterbox(image, *self.input_size)
        out = self._forward(image_blob(fitted))
        if self.layout == "auto":
            self.layout = detect_layout(out.shape)  # fixed by the first frame
        boxes, scores, cls = decode_yolo(out, self.layout, threshold, self.class_ids)
        # per-class NMS as Ultralytics does: shift each class's boxes apart so they never overlap
        shifted = boxes if self.agnostic_nms else boxes + (cls[:, None] * 8192.0)
        keep = nms(shifted, scores, self.nms_iou, count)
        boxes, scores, self.last_class_ids = lb.to_image(boxes[keep]), scores[keep], cls[keep]
        h, w = image.shape[:2]
        boxes[:, [0, 2]] = boxes[:, [0, 2]].clip(0, w)
        boxes[:, [1, 3]] = boxes[:, [1, 3]].clip(0, h)
        return [Detection(tuple(float(v) for v in b), float(s)) for b, s in zip(boxes, scores)]
