"""Rotation and scaling augmentation (as the paper did), applied to a wider rendered canvas.

The image is rendered on a canvas wider than the output with the same focal length, then rotated
and scaled about its centre and cropped to the output size, so no border or mirrored copy of the
intruder ever enters the frame. The box is recomputed from the transformed silhouette points, not
from the rotated box corners, so it stays tight.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class AugmentConfig:
    probability: float = 0.5  # of an image being rotated/scaled
    max_angle_deg: float = 20.0
    min_scale: float = 0.85
    max_scale: float = 1.3

    def __post_init__(self) -> None:
        if not (0.0 <= self.probability <= 1.0 and 0.0 <= self.max_angle_deg < 90.0 and 0 < self.min_scale <= self.max_scale):
            raise ValueError(f"bad augmentation settings: {self}")


def canvas_size(width: int, height: int, aug: AugmentConfig) -> tuple[int, int]:
    """Smallest canvas (same parity as the output) that covers every rotated/scaled output window."""
    a = math.radians(aug.max_angle_deg)
    s = min(aug.min_scale, 1.0)
    half_w = (width / 2 * math.cos(a) + height / 2 * math.sin(a)) / s
    half_h = (width / 2 * math.sin(a) + height / 2 * math.cos(a)) / s
    cw = max(width, 2 * math.ceil(half_w + 1))
    ch = max(height, 2 * math.ceil(half_h + 1))
    # Keep (canvas - output) even so the un-augmented crop is an exact pixel window.
    return cw + (cw - width) % 2, ch + (ch - height) % 2


def affine(canvas: tuple[int, int], out: tuple[int, int], angle_deg: float, scale: float) -> np.ndarray:
    """2x3 map from canvas to output in continuous pixel coordinates (pixel i spans [i, i+1))."""
    cw, ch = canvas
    w, h = out
    a = math.radians(angle_deg)
    A = scale * np.array([[math.cos(a), math.sin(a)], [-math.sin(a), math.cos(a)]])
    centre_in = np.array([cw / 2.0, ch / 2.0])
    centre_out = np.array([w / 2.0, h / 2.0])
    return np.hstack([A, (centre_out - A @ centre_in)[:, None]])


def apply_points(M: np.ndarray, uv: np.ndarray) -> np.ndarray:
    return uv @ M[:, :2].T + M[:, 2]


def warp(image: np.ndarray, M: np.ndarray, out: tuple[int, int], *, identity_crop: bool) -> np.ndarray:
    """Warp ``image`` (canvas) to ``out`` = (w, h). OpenCV samples at pixel centres (integers), so the
    continuous-coordinate map is shifted by half a pixel on both sides."""
    w, h = out
    if identity_crop:
        ch, cw = image.shape[:2]
        x0, y0 = (cw - w) // 2, (ch - h) // 2
        return np.ascontiguousarray(image[y0:y0 + h, x0:x0 + w])
    A, t = M[:, :2], M[:, 2]
    M_cv = np.hstack([A, (A @ np.array([0.5, 0.5]) + t - 0.5)[:, None]])
    return cv2.warpAffine(image, M_cv, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
