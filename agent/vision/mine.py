"""``chase detector mine``: the frames a detector gets wrong, as a dataset of their own.

Hard-example mining: run a detector over a YOLO-layout dataset (``chase dataset`` output) and copy
the images where it misses the intruder (no box at IoU >= 0.5; up to 15 m away by default) or
fires where there is none into ``out`` with their labels and metadata, ``repeat`` times each (hard
links when the file system allows). Passed as one more ``--data`` to ``chase detector train``, the
copies weigh those frames ``repeat`` times as much as the rest. Mine training sets only: frames mined from a held-out set
are not held out any more.
"""

from __future__ import annotations

import json
import logging
import os
import shutil
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from agent.vision.evaluate import frame_counts
from agent.vision.types import Detector
from agent.vision.yolo_data import Sample

log = logging.getLogger(__name__)

KINDS = ("miss", "false", "both")


@dataclass(frozen=True)
class MineConfig:
    kind: str = "both"  # "miss": missed intruders; "false": false alarms; "both"
    repeat: int = 3  # copies of each mined image
    iou: float = 0.5
    # misses farther than this are not mined (a 2 px intruder at 35 m is not a lesson); false alarms always
    max_miss_distance_m: float = 15.0

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"kind must be one of {KINDS}, got {self.kind!r}")
        if not 1 <= self.repeat <= 100:
            raise ValueError(f"repeat must be in 1..100, got {self.repeat}")
        if not 0.0 < self.iou <= 1.0:
            raise ValueError(f"iou must be in (0, 1], got {self.iou}")
        if not self.max_miss_distance_m > 0:
            raise ValueError(f"max_miss_distance_m must be positive, got {self.max_miss_distance_m}")


def wrong_on(detector: Detector, sample: Sample, iou: float) -> tuple[bool, bool]:
    """(missed the intruder, raised a false alarm) for one labelled frame, as ``chase detector eval`` scores it."""
    counts = frame_counts(detector, sample, iou)
    return counts.fn > 0, counts.fp > 0


def mine(detector: Detector, samples: list[Sample], out: Path, split: str = "train",
         config: MineConfig | None = None) -> dict:
    """Copy the frames ``detector`` gets wrong into ``out`` (YOLO layout, ``split``); returns counts."""
    config = config or MineConfig()
    out = Path(out)
    images, labels = out / "images" / split, out / "labels" / split
    images.mkdir(parents=True, exist_ok=True)
    labels.mkdir(parents=True, exist_ok=True)
    counts = {"frames": 0, "misses": 0, "false_alarms": 0, "mined": 0}
    meta_lines = []
    for s in tqdm(samples, desc="mine", mininterval=5):
        if s.ambiguous:
            continue
        counts["frames"] += 1
        missed, false = wrong_on(detector, s, config.iou)
        distances = s.distances_m[np.isfinite(s.distances_m)]
        if missed and distances.size and distances.min() > config.max_miss_distance_m:
            missed = False  # too far to learn from
        counts["misses"] += missed
        counts["false_alarms"] += false
        if not ((missed and config.kind != "false") or (false and config.kind != "miss")):
            continue
        counts["mined"] += 1
        root = s.image_path.parent.parent.parent  # <root>/images/<split>/<stem>.<ext>
        # the root's name and a short hash of its path: two datasets both called "data" stay apart
        stem = f"{root.name}-{zlib.crc32(str(root.resolve()).encode()):08x}_{s.image_path.stem}"
        label = root / "labels" / s.image_path.parent.name / (s.image_path.stem + ".txt")
        label_text = label.read_text() if label.exists() else ""
        rec = {k: v for k, v in s.meta.items() if isinstance(v, (int, float, str)) or v is None}
        rec.update(width=s.width, height=s.height, split=split, mined_as="miss" if missed else "false",
                   source=str(s.image_path))
        for k in range(config.repeat):
            name = f"{stem}_r{k}"
            _link_or_copy(s.image_path, images / (name + s.image_path.suffix))
            (labels / (name + ".txt")).write_text(label_text)
            meta_lines.append(json.dumps({**rec, "stem": name}))
    with (out / f"{split}.jsonl").open("a") as f:
        f.writelines(line + "\n" for line in meta_lines)
    # no val split of its own (chase detector train validates on the other roots); YOLO tools need
    # a val key, so it names the training images rather than a folder that does not exist
    (out / "data.yaml").write_text(f"path: {out.resolve()}\ntrain: images/train\nval: images/train\nnc: 1\n"
                                   "names: [intruder]\n")
    log.info("mined %d of %d frames (%d misses, %d with a false alarm) x%d -> %s", counts["mined"],
             counts["frames"], counts["misses"], counts["false_alarms"], config.repeat, out)
    return counts


def _link_or_copy(src: Path, dst: Path) -> None:
    if dst.exists():
        dst.unlink()
    try:
        os.link(src, dst)
    except OSError:
        shutil.copyfile(src, dst)
