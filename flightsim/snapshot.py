"""``chase snapshot``: the chaser's view of a typical chase moment, with the true box drawn."""

from __future__ import annotations

import argparse
import logging
import os
from pathlib import Path

import numpy as np

log = logging.getLogger(__name__)


def draw_truth(rgb: np.ndarray, truth, *, label: bool = True) -> np.ndarray:  # noqa: ANN001 - TruthBox
    """A copy of ``rgb`` with the true box (and its distance) drawn in red."""
    import cv2

    out = np.ascontiguousarray(rgb.copy())
    if truth.box_px is None:
        return out
    x0, y0, x1, y1 = truth.box_px
    # Continuous box -> the pixels it covers (OpenCV draws on pixel centres).
    p0 = (int(np.floor(x0)), int(np.floor(y0)))
    p1 = (max(p0[0], int(np.ceil(x1)) - 1), max(p0[1], int(np.ceil(y1)) - 1))
    cv2.rectangle(out, p0, p1, (255, 40, 40), 1)
    if label:
        text = f"intruder {truth.distance_m:.1f} m"
        y = p0[1] - 4 if p0[1] > 14 else p1[1] + 12
        cv2.putText(out, text, (p0[0], y), cv2.FONT_HERSHEY_SIMPLEX, 0.35, (255, 40, 40), 1, cv2.LINE_AA)
    return out


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--seed", type=int, default=0, help="scene seed")
    parser.add_argument("--out", default="view.png", help="output image (PNG or JPEG by extension)")
    parser.add_argument("--width", type=int, default=320)
    parser.add_argument("--height", type=int, default=240)
    parser.add_argument("--hfov", type=float, default=90.0, help="horizontal field of view, degrees")
    parser.add_argument("--no-box", action="store_true", help="the plain camera image")


def run(args: argparse.Namespace) -> int:
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    import cv2

    from flightsim.render.camera import CameraConfig
    from flightsim.render.renderer import ChaseRenderer
    from flightsim.render.scene import SceneConfig
    from flightsim.render.views import typical_chase

    camera = CameraConfig(width=args.width, height=args.height, hfov_deg=args.hfov)
    renderer = ChaseRenderer(SceneConfig(seed=args.seed), camera)
    chaser, intruder, time_s = typical_chase(renderer.scene)
    frame = renderer.render(chaser, intruder, time_s)
    image = frame.rgb if args.no_box else draw_truth(frame.rgb, frame.truth)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(out), cv2.cvtColor(image, cv2.COLOR_RGB2BGR)):
        log.error("could not write %s", out)
        return 1
    t = frame.truth
    log.info("wrote %s (%dx%d, seed %d): intruder %s at %.1f m, box %s", out, args.width, args.height, args.seed,
             "in view" if t.in_view else "out of view", t.distance_m,
             None if t.box_px is None else tuple(round(v, 1) for v in t.box_px))
    return 0
