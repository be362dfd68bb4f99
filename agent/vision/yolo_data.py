"""Read a YOLO-layout dataset (Ultralytics / YOLOv5): images/{split}, labels/{split}, data.yaml.

Labels are `class cx cy w h` normalised to 0..1 per line; an empty or missing label file means no
intruder. The true distance of each labelled intruder comes from the dataset's per-image metadata
(see ``_metadata``), so evaluation can be split by distance band.
"""

from __future__ import annotations

import csv
import json
import logging
import math
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

log = logging.getLogger(__name__)

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp")


@dataclass
class Sample:
    image_path: Path
    boxes_px: np.ndarray  # (N, 4) xyxy pixels
    distances_m: np.ndarray  # (N,) true distance per box, NaN where unknown
    width: int
    height: int
    meta: dict = field(default_factory=dict)

    @property
    def ambiguous(self) -> bool:
        """No label, yet the intruder is (partly) in view: too small (< 2 px) or mostly hidden by
        trees/terrain. Neither a positive nor a clean negative, so training and scoring skip it."""
        if len(self.boxes_px):
            return False
        vis = self.meta.get("visible_fraction")
        return vis is not None and float(vis) > 0.0

    def load_rgb(self) -> np.ndarray:
        return read_rgb(self.image_path)


def read_rgb(path: Path) -> np.ndarray:
    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if bgr is None:
        raise OSError(f"cannot read image {path}")
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def parse_label_file(path: Path, width: int, height: int) -> np.ndarray:
    """YOLO txt -> (N, 4) xyxy pixel boxes (class 0 only; a single-class detector)."""
    if not path.exists():
        return np.zeros((0, 4))
    rows = []
    for n, line in enumerate(path.read_text().splitlines(), 1):
        parts = line.split()
        if not parts:
            continue
        if len(parts) != 5:
            raise ValueError(f"{path}:{n}: expected 'class cx cy w h', got {line!r}")
        cls, cx, cy, w, h = int(float(parts[0])), *map(float, parts[1:])
        if cls != 0:
            continue
        rows.append([(cx - w / 2) * width, (cy - h / 2) * height, (cx + w / 2) * width, (cy + h / 2) * height])
    return np.asarray(rows, dtype=np.float64).reshape(-1, 4)


def _metadata(root: Path, split: str) -> dict[str, dict]:
    """Per-image metadata keyed by image stem, from whichever form the dataset carries.

    Accepted: ``metadata.csv`` at the root (what ``chase dataset`` writes: ``file``, ``split``,
    ``labelled``, ``distance_m``, ``visible_fraction``, ...), a JSON-lines file (``meta/{split}.jsonl``, ``metadata/{split}.jsonl``, ``{split}.jsonl``,
    ``metadata.jsonl``) or per-image JSON files (``meta/{split}/{stem}.json``,
    ``metadata/{split}/{stem}.json``). A record names its image by ``image``/``file``/``stem`` (or the
    file name) and carries ``distance_m`` (or ``distance``) and optionally ``in_view``.
    """
    out: dict[str, dict] = {}
    csv_path = root / "metadata.csv"
    if csv_path.exists():
        with csv_path.open(newline="") as f:
            for rec in csv.DictReader(f):
                key = Path(rec.get("file") or rec.get("image") or "")
                if rec.get("split") not in (None, "", split) or not key.stem:
                    continue
                out[key.stem] = {k: _number(v) for k, v in rec.items()}
    for name in ("meta", "metadata"):
        d = root / name / split
        if d.is_dir():
            for p in sorted(d.glob("*.json")):
                out[p.stem] = json.loads(p.read_text())
    candidates = [root / n / f"{split}.jsonl" for n in ("meta", "metadata")] + [
        root / f"{split}.jsonl",
        root / "metadata.jsonl",
        root / "meta.jsonl",
    ]
    for p in candidates:
        if p.exists():
            for line in p.read_text().splitlines():
                if not line.strip():
                    continue
                rec = json.loads(line)
                key = rec.get("stem") or rec.get("image") or rec.get("file") or rec.get("name")
                if key is None:
                    continue
                key_path = Path(str(key))
                if rec.get("split") not in (None, split) and key_path.parent.name != split:
                    continue
                out.setdefault(key_path.stem, rec)
    return out


def _number(v: str | None):
    if v is None or v == "":
        return None
    try:
        f = float(v)
    except ValueError:
        return v
    return int(f) if f.is_integer() and "." not in v and "e" not in v.lower() else f


def _distance_of(rec: dict | None) -> float:
    if not rec:
        return math.nan
    for k in ("distance_m", "distance", "true_distance_m", "range_m"):
        v = rec.get(k)
        if v is not None:
            return float(v)
    truth = rec.get("truth")
    if isinstance(truth, dict):
        return _distance_of(truth)
    return math.nan


def load_split(root: str | Path, split: str) -> list[Sample]:
    """All samples of one split (``train``/``val``/``test``), sorted by file name."""
    root = Path(root)
    img_dir = root / "images" / split
    if not img_dir.is_dir():
        raise FileNotFoundError(f"no images/{split} folder in {root} (a YOLO-layout dataset expected)")
    meta = _metadata(root, split)
    samples = []
    paths = sorted(p for p in img_dir.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
    size_cache: tuple[int, int] | None = None
    for p in paths:
        rec = meta.get(p.stem, {})
        w, h = rec.get("width"), rec.get("height")
        if w is None or h is None:
            if size_cache is None:
                img = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
                size_cache = (img.shape[1], img.shape[0])
            w, h = size_cache  # one dataset, one camera: read the size once
        boxes = parse_label_file(root / "labels" / split / (p.stem + ".txt"), int(w), int(h))
        dist = np.full(len(boxes), _distance_of(rec))
        samples.append(Sample(p, boxes, dist, int(w), int(h), rec))
    if not samples:
        raise FileNotFoundError(f"no images in {img_dir}")
    n_dist = sum(int(np.isfinite(s.distances_m).any()) for s in samples)
    log.info("%s/%s: %d images, %d with a box, %d with a distance", root.name, split, len(samples),
             sum(len(s.boxes_px) > 0 for s in samples), n_dist)
    return samples
