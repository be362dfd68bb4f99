"""Box geometry shared by the detectors, the metrics and the filter: IoU, NMS, letterboxing."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np


def iou(a: np.ndarray | tuple, b: np.ndarray | tuple) -> float:
    """IoU of two (x0, y0, x1, y1) boxes."""
    ax0, ay0, ax1, ay1 = (float(v) for v in a)
    bx0, by0, bx1, by1 = (float(v) for v in b)
    iw = max(0.0, min(ax1, bx1) - max(ax0, bx0))
    ih = max(0.0, min(ay1, by1) - max(ay0, by0))
    inter = iw * ih
    union = max(0.0, ax1 - ax0) * max(0.0, ay1 - ay0) + max(0.0, bx1 - bx0) * max(0.0, by1 - by0) - inter
    return inter / union if union > 0 else 0.0


def iou_matrix(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pairwise IoU of (N, 4) and (M, 4) xyxy boxes -> (N, M)."""
    a = np.asarray(a, dtype=np.float64).reshape(-1, 4)
    b = np.asarray(b, dtype=np.float64).reshape(-1, 4)
    iw = np.clip(np.minimum(a[:, None, 2], b[None, :, 2]) - np.maximum(a[:, None, 0], b[None, :, 0]), 0, None)
    ih = np.clip(np.minimum(a[:, None, 3], b[None, :, 3]) - np.maximum(a[:, None, 1], b[None, :, 1]), 0, None)
    inter = iw * ih
    area_a = np.clip(a[:, 2] - a[:, 0], 0, None) * np.clip(a[:, 3] - a[:, 1], 0, None)
    area_b = np.clip(b[:, 2] - b[:, 0], 0, None) * np.clip(b[:, 3] - b[:, 1], 0, None)
    union = area_a[:, None] + area_b[None, :] - inter
    return np.where(union > 0, inter / np.maximum(union, 1e-12), 0.0)


def nms(boxes: np.ndarray, scores: np.ndarray, iou_threshold: float, max_detections: int) -> np.ndarray:
    """Indices kept by greedy NMS (OpenCV's NMSBoxes), best score first, at most ``max_detections``."""
    if len(boxes) == 0:
        return np.zeros(0, dtype=np.int64)
    if len(boxes) == 1:
        return np.zeros(1, dtype=np.int64)
    xywh = np.stack([boxes[:, 0], boxes[:, 1], boxes[:, 2] - boxes[:, 0], boxes[:, 3] - boxes[:, 1]], axis=1)
    keep = cv2.dnn.NMSBoxes(xywh.astype(np.float32).tolist(), scores.astype(np.float32).tolist(), 0.0, iou_threshold)
    keep = np.asarray(keep, dtype=np.int64).reshape(-1)
    keep = keep[np.argsort(-scores[keep], kind="stable")]
    return keep[:max_detections]


@dataclass(frozen=True)
class Letterbox:
    """How an image was fitted into the network input: scale, then pad (left, top)."""

    scale: float
    pad_x: float
    pad_y: float

    def to_image(self, boxes: np.ndarray) -> np.ndarray:
        """Network-input xyxy boxes -> original-image pixels."""
        out = np.asarray(boxes, dtype=np.float64).copy()
        out[:, [0, 2]] = (out[:, [0, 2]] - self.pad_x) / self.scale
        out[:, [1, 3]] = (out[:, [1, 3]] - self.pad_y) / self.scale
        return out

    def to_input(self, boxes: np.ndarray) -> np.ndarray:
        """Original-image xyxy boxes -> network-input pixels (the inverse of ``to_image``)."""
        out = np.asarray(boxes, dtype=np.float64).reshape(-1, 4).copy()
        out[:, [0, 2]] = out[:, [0, 2]] * self.scale + self.pad_x
        out[:, [1, 3]] = out[:, [1, 3]] * self.scale + self.pad_y
        return out


def image_blob(rgb: np.ndarray) -> np.ndarray:
    """HWC uint8 -> a new NCHW float32 array in 0..1, channels kept (the networks' input).

    One numpy ufunc writing through the transposed view: 0.6 ms at 640x480 against 6.2 ms for
    ``cv2.dnn.blobFromImage(rgb, 1/255)``, the same values to the bit (a quarter of a 640x480
    ``CnnDetector.detect`` was this copy)."""
    blob = np.empty((1, rgb.shape[2], rgb.shape[0], rgb.shape[1]), np.float32)
    np.multiply(rgb.transpose(2, 0, 1), np.float32(1.0 / 255.0), out=blob[0], casting="unsafe")
    return blob


def letterbox(image: np.ndarray, width: int, height: int, pad_value: int = 114) -> tuple[np.ndarray, Letterbox]:
    """Resize keeping the aspect ratio and pad (centred) to width x height; identity when sizes match."""
    h, w = image.shape[:2]
    if (w, h) == (width, height):
        return image, Letterbox(1.0, 0.0, 0.0)
    scale = min(width / w, height / h)
    nw, nh = int(round(w * scale)), int(round(h * scale))
    interp = cv2.INTER_AREA if scale < 1 else cv2.INTER_LINEAR
    resized = cv2.resize(image, (nw, nh), interpolation=interp)
    px, py = (width - nw) // 2, (height - nh) // 2
    canvas = np.full((height, width, 3), pad_value, dtype=np.uint8)
    canvas[py : py + nh, px : px + nw] = resized
    return canvas, Letterbox(scale, float(px), float(py))
