"""How tight are the renderer's truth boxes? IoU between the projected-mesh box (what labels hold) and
the bounding box of the pixels the intruder actually covers (segmentation pass), by distance band.

    python bench/bench_label_tightness.py [--views 300 --seed 77]

Why it matters: a detector can only see drawn pixels. Where thin arms and rotor rims fall between
pixel centres they are not drawn (no MSAA), the label box is wider than anything visible, and
"IoU >= 0.5 with the label" caps recall even for a perfect pixel-tight detector.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from pathlib import Path

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from agent.vision.boxes import iou  # noqa: E402
from agent.vision.metrics import BANDS_M, band_name  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--views", type=int, default=300)
    ap.add_argument("--seed", type=int, default=77)
    args = ap.parse_args()
    from flightsim.render.renderer import ChaseRenderer
    from flightsim.render.scene import SceneConfig
    from flightsim.render.views import ViewConfig, intruder_at_pixel, intruder_attitude, sample_chaser

    r = ChaseRenderer(SceneConfig(seed=args.seed))
    cam = r.camera
    rng = np.random.default_rng(args.seed)
    rows = []
    while len(rows) < args.views:
        chaser = sample_chaser(rng, r.scene, ViewConfig())
        d = float(math.exp(rng.uniform(math.log(1.0), math.log(40.0))))
        intruder = intruder_at_pixel(cam, chaser, rng.uniform(30, 290), rng.uniform(30, 210), d, intruder_attitude(rng))
        truth = r.truth(chaser, intruder)
        if not truth.in_view or truth.visible_fraction < 1.0:
            continue
        ys, xs = np.nonzero(r.segmentation(chaser, intruder))
        seg = (xs.min(), ys.min(), xs.max() + 1, ys.max() + 1) if len(xs) else (0, 0, 0, 0)
        rows.append((truth.distance_m, iou(truth.box_px, seg), len(xs)))
    a = np.array(rows)
    print(f"{args.views} fully in-view intruders, IoU(label box, drawn-pixel box)")
    print(f"{'band m':>8} {'n':>5} {'median':>7} {'p5':>6} {'< 0.5':>7} {'< 0.7':>7} {'no pixel':>9}")
    for lo, hi in [(0.0, 2.0), (2.0, 15.0), *[b for b in BANDS_M if b[0] >= 15]]:
        m = (a[:, 0] >= lo) & (a[:, 0] < hi)
        if not m.any():
            continue
        v = a[m, 1]
        print(f"{band_name(lo, hi):>8} {m.sum():>5} {np.median(v):>7.3f} {np.percentile(v, 5):>6.3f} "
              f"{(v < 0.5).mean():>7.3f} {(v < 0.7).mean():>7.3f} {(a[m, 2] == 0).mean():>9.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
