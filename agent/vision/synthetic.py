"""A GL-free stand-in for ``chase dataset``: tiny quad silhouettes on textured sky/ground backgrounds.

Only for tests and for exercising the training pipeline quickly; the shipped weights are trained on
the rendered dataset. Writes the same YOLO layout (images/, labels/, meta/{split}.jsonl, data.yaml).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
import numpy as np

FX_320 = 160.0  # focal length in px at 320 wide, 90 deg HFOV
QUAD_SPAN_M = 0.5


def background(rng: np.random.Generator, width: int, height: int) -> np.ndarray:
    horizon = int(rng.uniform(0.2, 0.8) * height)
    img = np.empty((height, width, 3), np.float32)
    sky_top, sky_bot = rng.uniform(120, 255, 3), rng.uniform(150, 255, 3)
    t = np.linspace(0, 1, max(horizon, 1))[:, None, None]
    img[:horizon] = sky_top * (1 - t) + sky_bot * t
    ground = rng.uniform(40, 140, 3)
    img[horizon:] = ground
    noise = cv2.resize(rng.normal(0, 25, (height // 8 + 1, width // 8 + 1, 3)).astype(np.float32), (width, height))
    img[horizon:] += noise[horizon:] + rng.normal(0, 6, (height - horizon, width, 3))
    for _ in range(int(rng.integers(0, 25))):  # "trees": dark blobs near and below the horizon
        cx, cy = int(rng.uniform(0, width)), int(horizon + rng.uniform(-5, 0.5 * (height - horizon)))
        r = int(rng.uniform(2, 10))
        cv2.circle(img, (cx, cy), r, tuple(float(v) for v in rng.uniform(10, 70, 3)), -1)
    return np.clip(img, 0, 255).astype(np.uint8)


def draw_quad(img: np.ndarray, rng: np.random.Generator, cx: float, cy: float, span_px: float) -> np.ndarray:
    """Draw an X-frame quad (4x supersampled, so sub-pixel sizes are anti-aliased); return its box."""
    ss = 4
    h, w = img.shape[:2]
    half = span_px / 2
    x0, y0 = int(max(0, math.floor(cx - half - 2))), int(max(0, math.floor(cy - half - 2)))
    x1, y1 = int(min(w, math.ceil(cx + half + 2))), int(min(h, math.ceil(cy + half + 2)))
    if x1 <= x0 or y1 <= y0:
        return np.zeros((0, 4))
    mask = np.zeros(((y1 - y0) * ss, (x1 - x0) * ss), np.uint8)
    ang = rng.uniform(0, math.pi / 2)
    squash = rng.uniform(0.35, 1.0)  # seen from the side the quad is flatter than wide
    pts = []
    for k in range(4):
        a = ang + k * math.pi / 2
        px = (cx - x0 + 0.45 * span_px * math.cos(a)) * ss
        py = (cy - y0 + 0.45 * span_px * math.sin(a) * squash) * ss
        pts.append((px, py))
    c = ((cx - x0) * ss, (cy - y0) * ss)
    th = max(1, int(span_px * ss * 0.06))
    for px, py in pts:
        cv2.line(mask, (int(c[0]), int(c[1])), (int(px), int(py)), 255, th)
        cv2.ellipse(mask, (int(px), int(py)), (max(1, int(0.12 * span_px * ss)), max(1, int(0.12 * span_px * ss * squash))), 0, 0, 360, 255, -1)
    cv2.ellipse(mask, (int(c[0]), int(c[1])), (max(1, int(0.12 * span_px * ss)), max(1, int(0.1 * span_px * ss))), 0, 0, 360, 255, -1)
    ys, xs = np.nonzero(mask)
    if len(xs) == 0:
        return np.zeros((0, 4))
    alpha = cv2.resize(mask, (x1 - x0, y1 - y0), interpolation=cv2.INTER_AREA).astype(np.float32)[..., None] / 255
    color = rng.uniform(10, 60, 3).astype(np.float32)
    roi = img[y0:y1, x0:x1].astype(np.float32)
    img[y0:y1, x0:x1] = (roi * (1 - alpha) + color * alpha).astype(np.uint8)
    box = np.array([[x0 + xs.min() / ss, y0 + ys.min() / ss, x0 + (xs.max() + 1) / ss, y0 + (ys.max() + 1) / ss]])
    box[:, [0, 2]] = box[:, [0, 2]].clip(0, w)
    box[:, [1, 3]] = box[:, [1, 3]].clip(0, h)
    return box


def make_sample(rng: np.random.Generator, width: int = 320, height: int = 240, p_empty: float = 0.1,
                distance_range: tuple[float, float] = (1.5, 40.0)) -> tuple[np.ndarray, np.ndarray, float]:
    img = background(rng, width, height)
    if rng.random() < p_empty:
        return img, np.zeros((0, 4)), math.nan
    d = float(math.exp(rng.uniform(math.log(distance_range[0]), math.log(distance_range[1]))))
    span = QUAD_SPAN_M * FX_320 * (width / 320) / d
    cx, cy = rng.uniform(0.05, 0.95) * width, rng.uniform(0.05, 0.95) * height
    box = draw_quad(img, rng, cx, cy, span)
    return img, box, d


def write_dataset(out: str | Path, images: int, seed: int, val_fraction: float = 0.2, width: int = 320, height: int = 240) -> Path:
    out = Path(out)
    rng = np.random.default_rng(seed)
    n_val = int(round(images * val_fraction))
    for split in ("train", "val"):
        (out / "images" / split).mkdir(parents=True, exist_ok=True)
        (out / "labels" / split).mkdir(parents=True, exist_ok=True)
        (out / "meta").mkdir(exist_ok=True)
    metas: dict[str, list[str]] = {"train": [], "val": []}
    for i in range(images):
        split = "val" if i < n_val else "train"
        img, boxes, dist = make_sample(rng, width, height)
        stem = f"{seed:04d}_{i:06d}"
        cv2.imwrite(str(out / "images" / split / f"{stem}.png"), cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
        lines = [
            f"0 {(b[0] + b[2]) / 2 / width:.6f} {(b[1] + b[3]) / 2 / height:.6f} {(b[2] - b[0]) / width:.6f} {(b[3] - b[1]) / height:.6f}"
            for b in boxes
        ]
        (out / "labels" / split / f"{stem}.txt").write_text("".join(line + "\n" for line in lines))
        rec = {"image": f"images/{split}/{stem}.png", "distance_m": None if math.isnan(dist) else dist,
               "in_view": bool(len(boxes)), "width": width, "height": height}
        metas[split].append(json.dumps(rec))
    for split, lines in metas.items():
        (out / "meta" / f"{split}.jsonl").write_text("".join(line + "\n" for line in lines))
    (out / "data.yaml").write_text(f"path: {out.resolve()}\ntrain: images/train\nval: images/val\nnc: 1\nnames: ['intruder']\n")
    return out
