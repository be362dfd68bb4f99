"""Training-time augmentation: scale jitter + shift, horizontal flip, brightness/contrast, JPEG.

JPEG round trips matter: the agent sees frames that crossed MAVLink as JPEG (quality ~80).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class AugmentConfig:
    flip_p: float = 0.5
    scale_range: tuple[float, float] = (0.7, 1.4)  # zoom factor (< 1 shrinks: the target looks farther)
    scale_p: float = 0.6
    shift_frac: float = 0.15
    brightness: float = 30.0  # +- added, 0..255 scale
    contrast: tuple[float, float] = (0.7, 1.3)
    color_gain: float = 0.08  # per-channel gain jitter
    noise_std: float = 4.0
    jpeg_p: float = 0.5
    jpeg_quality: tuple[int, int] = (55, 95)
    blur_p: float = 0.1
    # A box cut by the frame edge keeps its in-frame part, as the dataset labels an intruder partly out
    # of frame (the box of its drawn pixels); dropping it instead taught "partial = background" and
    # cost recall at the image edges. Slivers under this many pixels across go, as in the dataset.
    min_box_px: float = 2.0


_BANK: np.ndarray | None = None


def _noise_bank() -> np.ndarray:
    """Unit Gaussian noise drawn once (fixed seed) and cropped at random offsets: 20x cheaper per image."""
    global _BANK
    if _BANK is None:
        _BANK = np.random.default_rng(12345).standard_normal((720, 960, 3), dtype=np.float32)
    return _BANK


def clip_boxes(boxes: np.ndarray, w: int, h: int, min_px: float) -> np.ndarray:
    """Boxes cut to the [0, w] x [0, h] frame; those left narrower or lower than ``min_px`` are dropped."""
    bx = np.asarray(boxes, dtype=np.float64).reshape(-1, 4).copy()
    bx[:, [0, 2]] = bx[:, [0, 2]].clip(0, w)
    bx[:, [1, 3]] = bx[:, [1, 3]].clip(0, h)
    return bx[(bx[:, 2] - bx[:, 0] >= min_px) & (bx[:, 3] - bx[:, 1] >= min_px)]


def augment(image: np.ndarray, boxes: np.ndarray, rng: np.random.Generator, cfg: AugmentConfig) -> tuple[np.ndarray, np.ndarray]:
    h, w = image.shape[:2]
    img, bx = image, np.asarray(boxes, dtype=np.float64).reshape(-1, 4).copy()
    if rng.random() < cfg.scale_p:
        s = float(np.exp(rng.uniform(np.log(cfg.scale_range[0]), np.log(cfg.scale_range[1]))))
        tx = rng.uniform(-cfg.shift_frac, cfg.shift_frac) * w
        ty = rng.uniform(-cfg.shift_frac, cfg.shift_frac) * h
        # scale about the image centre, then shift
        M = np.array([[s, 0, (1 - s) * w / 2 + tx], [0, s, (1 - s) * h / 2 + ty]], dtype=np.float64)
        interp = cv2.INTER_AREA if s < 1 else cv2.INTER_LINEAR
        img = cv2.warpAffine(img, M, (w, h), flags=interp, borderMode=cv2.BORDER_REPLICATE)
        if len(bx):
            bx[:, [0, 2]] = bx[:, [0, 2]] * s + M[0, 2]
            bx[:, [1, 3]] = bx[:, [1, 3]] * s + M[1, 2]
            bx = clip_boxes(bx, w, h, cfg.min_box_px)
    if rng.random() < cfg.flip_p:
        img = img[:, ::-1]
        if len(bx):
            bx[:, [0, 2]] = w - bx[:, [2, 0]]
    # photometric jitter as one per-channel lookup table (cheap), about the image's mean level
    mean = np.asarray(cv2.mean(img)[:3], dtype=np.float32)
    gain = rng.uniform(*cfg.contrast) * (1 + rng.uniform(-cfg.color_gain, cfg.color_gain, 3)).astype(np.float32)
    levels = np.arange(256, dtype=np.float32)[:, None]
    lut = np.clip((levels - mean) * gain + mean + rng.uniform(-cfg.brightness, cfg.brightness), 0, 255)
    img = cv2.LUT(np.ascontiguousarray(img), lut.astype(np.uint8).reshape(256, 1, 3))
    bank = _noise_bank()
    if cfg.noise_std > 0 and rng.random() < 0.5 and bank.shape[0] >= h and bank.shape[1] >= w:
        oy, ox = int(rng.integers(0, bank.shape[0] - h + 1)), int(rng.integers(0, bank.shape[1] - w + 1))
        k = rng.uniform(0, cfg.noise_std)
        img = np.clip(img.astype(np.float32) + k * bank[oy : oy + h, ox : ox + w], 0, 255).astype(np.uint8)
    if rng.random() < cfg.blur_p:
        img = cv2.GaussianBlur(img, (3, 3), rng.uniform(0.3, 0.8))
    if rng.random() < cfg.jpeg_p:
        q = int(rng.integers(cfg.jpeg_quality[0], cfg.jpeg_quality[1] + 1))
        ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, q])
        if ok:
            img = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED)
    return np.ascontiguousarray(img), bx
