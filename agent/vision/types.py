"""The detector interface shared by every detector: an RGB image in, pixel boxes with scores out."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

Box = tuple[float, float, float, float]  # (x0, y0, x1, y1) in pixels, x right, y down


@dataclass(frozen=True)
class Detection:
    """One detected intruder: its box in pixels of the input image and a confidence in 0..1."""

    box_px: Box
    score: float

    @property
    def center(self) -> tuple[float, float]:
        x0, y0, x1, y1 = self.box_px
        return (0.5 * (x0 + x1), 0.5 * (y0 + y1))

    @property
    def size(self) -> tuple[float, float]:
        x0, y0, x1, y1 = self.box_px
        return (x1 - x0, y1 - y0)


@runtime_checkable
class Detector(Protocol):
    """Anything that finds intruders in an HxWx3 uint8 RGB image."""

    def detect(self, image: np.ndarray) -> list[Detection]: ...


def validate_image(image: object) -> np.ndarray:
    """Return ``image`` if it is a non-empty HxWx3 uint8 array, else raise a ValueError saying why."""
    if not isinstance(image, np.ndarray):
        raise ValueError(f"image must be a numpy array (HxWx3 uint8 RGB), got {type(image).__name__}")
    if image.size == 0:
        raise ValueError(f"image is empty (shape {image.shape}); expected HxWx3 uint8 RGB")
    if image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(f"image must have shape HxWx3 (RGB), got shape {image.shape}")
    if image.dtype != np.uint8:
        raise ValueError(f"image must be uint8 (0..255 RGB), got dtype {image.dtype}")
    return image


def clip_box(box: Box, width: int, height: int) -> Box:
    x0, y0, x1, y1 = box
    return (
        float(min(max(x0, 0.0), width)),
        float(min(max(y0, 0.0), height)),
        float(min(max(x1, 0.0), width)),
        float(min(max(y1, 0.0), height)),
    )
