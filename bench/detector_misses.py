"""Why does the two-stage detector miss? Each labelled 2-15 m frame of a dataset it misses, classified.

    python bench/detector_misses.py --data /tmp/chase-data/heldout-s1001 [--weights RUN] [--input 640x480] [--csv F]

For every frame whose best detection is not the intruder at IoU 0.5, the first stage's 16 best peaks
above 0.05 are looked at (a peak is "on" the intruder when its centre lies within half the true box
of the truth's) and the frame gets one cause:

- ``no peak``: no first-stage peak on the intruder;
- ``ranked out``: a peak on it, but not among the ones the second stage looks at (refiner.json
  ``candidates``, 3);
- ``scored under``: refined, and the combined score under the threshold (the second stage's own
  probability is printed: a low one on a plainly visible intruder is the second stage's miss);
- ``boxed loosely``: scored high enough, but the box's IoU with the tight label is under 0.5;
- ``large, first stage under``: a candidate too long to be refined whose first-stage score is under
  its threshold (refiner.json ``large_box_threshold``, else the first stage's own).

What it prints is what MODEL_CARD.md ("What limits it", item 8) reports. Figures, not assertions.
"""

from __future__ import annotations

import argparse
import csv
import logging
import math
import sys
from collections import Counter
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from agent.vision.boxes import iou_matrix  # noqa: E402
from agent.vision.cnn_detector import CnnDetector, parse_input_size, use_large_input_threshold  # noqa: E402
from agent.vision.evaluate import load_samples  # noqa: E402
from agent.vision.metrics import CORE_RANGE_M, frame_distance  # noqa: E402
from agent.vision.refiner import combined_score  # noqa: E402

PEAKS = 16
PEAK_FLOOR = 0.05


def on_target(box: np.ndarray, truth: np.ndarray) -> bool:
    """The candidate's centre within half the true box (at least a pixel) of the truth's centre."""
    w, h = max(truth[2] - truth[0], 2.0), max(truth[3] - truth[1], 2.0)
    return (abs((box[0] + box[2] - truth[0] - truth[2]) / 2) <= w / 2 + 1
            and abs((box[1] + box[3] - truth[1] - truth[3]) / 2) <= h / 2 + 1)


def classify(det: CnnDetector, image: np.ndarray, truth: np.ndarray) -> dict:
    """The cause of a miss, with the first and second stage's scores on the intruder's peak."""
    ref = det.refiner
    boxes, scores, fitted, lb = det.candidates(image, PEAK_FLOOR, PEAKS)
    in_image = lb.to_image(boxes.copy()) if len(boxes) else boxes
    rank = next((k for k, b in enumerate(in_image) if on_target(b, truth)), -1)
    row = {"rank": rank, "first": math.nan, "second": math.nan, "combined": math.nan, "iou": math.nan}
    if rank < 0:
        return {**row, "cause": "no peak"}
    row["first"] = s1 = float(scores[rank])
    pool = ref.info.candidates if ref is not None else 1
    if rank >= pool:
        return {**row, "cause": "ranked out"}
    refinable = det.refinable(boxes[rank : rank + 1])
    needed = float(det.own_thresholds(refinable)[0])  # the detector's own rule for this candidate
    if not refinable[0]:
        row["iou"] = float(iou_matrix(in_image[rank : rank + 1], truth[None])[0, 0])
        cause = "large, first stage under" if s1 < needed else "boxed loosely" if row["iou"] < 0.5 \
            else "beaten by another box"
        return {**row, "cause": cause}
    refined, prob = ref.refine(fitted, boxes[rank : rank + 1])
    row["second"] = float(prob[0])
    row["combined"] = float(combined_score(s1, row["second"]))
    row["iou"] = float(iou_matrix(lb.to_image(refined.copy()), truth[None])[0, 0])
    if row["combined"] < needed:
        return {**row, "cause": "scored under"}
    return {**row, "cause": "boxed loosely" if row["iou"] < 0.5 else "beaten by another box"}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, required=True)
    ap.add_argument("--weights", type=Path, default=None, help="a run folder or detector.onnx (default: shipped)")
    ap.add_argument("--input", default=None, metavar="WxH", help="run the detector at this input (e.g. 640x480)")
    ap.add_argument("--csv", type=Path, default=None, help="write one row per missed frame here")
    args = ap.parse_args()
    logging.basicConfig(level=logging.WARNING)
    det = CnnDetector(args.weights, input_size=parse_input_size(args.input))
    use_large_input_threshold(det)
    lo, hi = CORE_RANGE_M
    rows, frames = [], 0
    for s in load_samples(args.data, "all"):
        if s.ambiguous or len(s.boxes_px) == 0:
            continue
        d = float(frame_distance(s.distances_m, len(s.boxes_px)))
        if not lo <= d < hi:
            continue
        frames += 1
        image, truth = s.load_rgb(), s.boxes_px[0]
        dets = det.detect(image)
        if dets and iou_matrix(np.array([dets[0].box_px]), truth[None])[0, 0] >= 0.5:
            continue
        w, h = truth[2] - truth[0], truth[3] - truth[1]
        rows.append({"file": str(s.image_path), "distance_m": round(d, 2), "width_px": round(float(w), 1),
                     "height_px": round(float(h), 1), **classify(det, image, truth)})
    counts = Counter(r["cause"] for r in rows)
    print(f"{args.data}: {frames} frames at {lo:g}-{hi:g} m, {frames - len(rows)} found "
          f"(recall {(frames - len(rows)) / max(frames, 1):.3f}), {len(rows)} missed")
    for cause, n in counts.most_common():
        mine = [r for r in rows if r["cause"] == cause]
        print(f"  {cause:26s} {n:4d}  {n / max(frames, 1):6.1%}  median {np.median([r['distance_m'] for r in mine]):5.1f} m, "
              f"{np.median([r['width_px'] for r in mine]):5.1f} px wide")
    if args.csv and rows:
        with open(args.csv, "w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=list(rows[0]))
            writer.writeheader()
            writer.writerows(rows)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
