"""What the BoxFilter buys: per-frame hit rate (IoU >= 0.5) and mean IoU, raw detector vs filtered.

    python bench/bench_box_filter.py [--sequences 4 --frames 150 --seed 2000] [--miss 0.05 --fa 0.02]
                                     [--motion pixel|turning]

Renders smooth chase sequences (flightsim.render; scenes from seeds not used in training), runs
the shipped detector on every frame, then optionally knocks out detections in bursts (a Markov
chain: start with probability --miss, go on with 0.5, ~2-frame bursts) and adds false alarms
(--fa per frame, a box of the same size elsewhere) to stand in for a worse detector or occlusion.
Raw = the detector's best box per frame; filtered = BoxFilter's output. The truth is the dataset's
label (the box of the intruder's visible pixels), so the detector is scored as it was trained.

--motion pixel (the default, the figures in docs/results-log.md since 2026-12-13): the intruder drifts
smoothly across the image while the camera barely turns. --motion turning: a chase's view, the
intruder wandering in bearing near the chaser's height (a smooth random bearing rate, ~0.5 rad/s)
and the chaser yawing after it as a 10 Hz controller would, with noise: what the ego-motion warp is for.
The "ego-motion" rows turn the track by the chaser's true change of attitude between frames.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from dataclasses import replace
from pathlib import Path

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from agent.vision.box_filter import BoxFilter, BoxFilterConfig  # noqa: E402
from agent.vision.boxes import iou  # noqa: E402
from agent.vision.cnn_detector import CnnDetector  # noqa: E402
from agent.vision.ego_motion import PixelWarp, matrix_from_euler  # noqa: E402
from agent.vision.types import Detection  # noqa: E402


def render_sequence(renderer, rng: np.random.Generator, frames: int, fps: float):  # noqa: ANN001
    from flightsim.render.views import ViewConfig, intruder_at_pixel, sample_chaser
    from flightsim.state import Pose

    cam = renderer.camera
    base = sample_chaser(rng, renderer.scene, ViewConfig())
    d0 = float(rng.uniform(4.0, 25.0))
    au, av = rng.uniform(40, 120), rng.uniform(20, 80)
    w1, w2, w3 = rng.uniform(0.5, 1.6, 3)
    p1, p2 = rng.uniform(0, 2 * math.pi, 2)
    out = []
    for k in range(frames):
        t = k / fps
        roll, pitch, yaw = base.euler
        # looking a little up, the intruder kept in the upper image: mostly against sky and far hills
        chaser = Pose(base.position_ned, (roll + 0.05 * math.sin(2.1 * t), 0.12 + 0.04 * math.sin(1.3 * t), yaw + 0.08 * math.sin(0.7 * t)))
        u = cam.cx + au * math.sin(w1 * t + p1)
        v = cam.cy - 20 + 0.8 * av * math.sin(w2 * t + p2)
        d = d0 * (1 + 0.35 * math.sin(w3 * t))
        intruder = intruder_at_pixel(cam, chaser, u, v, d, (0.1 * math.sin(t), 0.1 * math.cos(1.3 * t), 0.5 * t))
        # The truth is the dataset's label: the box of the intruder's pixels the frame shows (the
        # projected mesh is wider at range, where thin arms fall between pixel centres); under the
        # ground or behind trees it is scored as "not in view", as the dataset does.
        out.append(_frame(renderer, chaser, intruder, t) + (chaser.euler,))
    return out


def render_turning_sequence(renderer, rng: np.random.Generator, frames: int, fps: float):  # noqa: ANN001
    """A chase's view: the intruder wanders in bearing near the chaser's height (its bearing rate a
    smooth random process, ~0.5 rad/s), the hovering chaser yaws after it as a controller at 10 Hz
    would (proportional to the bearing error, with step noise, through a 0.15 s rate lag)."""
    from flightsim.render.views import ViewConfig, sample_chaser
    from flightsim.state import Pose

    base = sample_chaser(rng, renderer.scene, ViewConfig())
    d0 = float(rng.uniform(4.0, 15.0))
    elev0 = math.radians(rng.uniform(-4, 6))
    bearing = yaw = base.euler[2]
    bearing_rate = yaw_rate = 0.0
    command = 0.0
    dt = 1.0 / fps
    out = []
    for k in range(frames):
        t = k * dt
        # Ornstein-Uhlenbeck bearing rate: std 0.5 rad/s, 1.5 s correlation (a drone's smooth turns)
        bearing_rate += -bearing_rate * dt / 1.5 + 0.5 * math.sqrt(2 * dt / 1.5) * rng.normal()
        bearing += bearing_rate * dt
        if k % max(1, round(fps / 10)) == 0:  # a new yaw-rate setpoint at 10 Hz
            err = (bearing - yaw + math.pi) % (2 * math.pi) - math.pi
            command = float(np.clip(2.0 * err + rng.normal(0.0, 0.3), -1.57, 1.57))
        yaw_rate += (command - yaw_rate) * dt / 0.15
        yaw += yaw_rate * dt
        chaser = Pose(base.position_ned, (0.05 * math.sin(2.1 * t), 0.04 * math.sin(1.3 * t), yaw))
        d = d0 * (1 + 0.3 * math.sin(0.9 * t))
        el = elev0 + math.radians(3) * math.sin(0.6 * t)
        rel = d * np.array([math.cos(el) * math.cos(bearing), math.cos(el) * math.sin(bearing), -math.sin(el)])
        intruder = Pose(tuple(map(float, np.asarray(base.position_ned) + rel)),
                        (0.1 * math.sin(t), 0.1 * math.cos(1.3 * t), bearing + 0.5 * t))
        out.append(_frame(renderer, chaser, intruder, t) + (chaser.euler,))
    return out


def _frame(renderer, chaser, intruder, t: float):  # noqa: ANN001, ANN202
    """(rgb, the dataset's label box or None, true distance) of one rendered view."""
    from flightsim.dataset import label_box
    from flightsim.render.renderer import occluded_share

    f = renderer.render(chaser, intruder, t)
    drawn, visible = renderer.intruder_pixels(chaser, intruder, t)
    box = label_box(visible) if f.truth.in_view else None
    n, e, dn = intruder.position_ned
    if box is not None and (dn > renderer.terrain_height(n, e) - 0.5 or occluded_share(drawn, visible) > 0.5):
        box = None
    return f.rgb, box, f.truth.distance_m


def corrupt(dets: list[Detection], rng: np.random.Generator, state: dict, miss: float, fa: float,
            w: int, h: int) -> list[Detection]:
    in_burst = state.get("burst", False)
    in_burst = rng.random() < (0.5 if in_burst else miss)
    state["burst"] = in_burst
    out = [] if in_burst else list(dets)
    if rng.random() < fa:
        bw, bh = (dets[0].size if dets else (10.0, 8.0))
        x, y = rng.uniform(0, w - bw), rng.uniform(0, h - bh)
        out.append(Detection((x, y, x + bw, y + bh), 0.6))
    return out


def score(outputs: list, truths: list) -> dict:
    hits, ious, wrong, jitter, lab = 0, [], 0, [], 0
    for box, truth in zip(outputs, truths):
        if truth is None:
            continue
        lab += 1
        v = iou(box, truth) if box is not None else 0.0
        ious.append(v)
        if v >= 0.5:
            hits += 1
            jitter.append(math.hypot((box[0] + box[2] - truth[0] - truth[2]) / 2, (box[1] + box[3] - truth[1] - truth[3]) / 2))
        elif box is not None:
            wrong += 1
    return {"frames": lab, "hit_rate": hits / max(lab, 1), "mean_iou": float(np.mean(ious)) if ious else 0.0,
            "wrong_box_rate": wrong / max(lab, 1), "centre_err_px": float(np.mean(jitter)) if jitter else None}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--weights", type=Path, default=None)
    ap.add_argument("--sequences", type=int, default=4)
    ap.add_argument("--frames", type=int, default=150)
    ap.add_argument("--seed", type=int, default=2000)
    ap.add_argument("--miss", type=float, default=0.05, help="burst-start probability of dropped detections")
    ap.add_argument("--fa", type=float, default=0.02, help="false alarms per frame")
    ap.add_argument("--motion", choices=("pixel", "turning"), default="pixel",
                    help="pixel: the intruder drifts across a still camera; turning: a chase's view, the chaser yawing")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    from flightsim.render.renderer import ChaseRenderer
    from flightsim.render.scene import SceneConfig

    det = CnnDetector(args.weights)
    renderer = ChaseRenderer(SceneConfig(seed=args.seed))
    render = render_sequence if args.motion == "pixel" else render_turning_sequence
    base = BoxFilterConfig()
    # the filter before 2026-12-17 night: no long coast, size extrapolated, a fixed size-blind floor
    before = replace(base, long_coast=base.max_coast, coast_velocity_decay=1.0, hold_size_when_coasting=False,
                     floor_size_ratio=1e9, floor_growth_per_miss=0.0)
    # name: (filter config, ego-motion warp)
    variants = {"default, no ego-motion": (base, False), "coast 10": (replace(base, max_coast=10), False),
                "no gate": (replace(base, gate_chi2=1e9), False),
                "no gate floor": (replace(base, gate_floor_px=0.0), False),
                "ego-motion (vision default)": (base, True),
                "ego-motion, coast 10": (replace(base, max_coast=10), True),
                "ego-motion, no size gate/takeover": (replace(base, gate_size_ratio=0.0, takeover_hits=0), True),
                "ego-motion, the filter before 12-17 night": (replace(before, gate_size_ratio=0.0, takeover_hits=0), True)}
    results: dict[str, dict] = {}
    for condition, (miss, fa) in {"detector as is": (0.0, 0.0), f"+ misses {args.miss} / false alarms {args.fa}": (args.miss, args.fa)}.items():
        truths, raw, filt = [], [], {k: [] for k in variants}
        for s in range(args.sequences):
            renderer.set_scene(args.seed + s)
            seq = render(renderer, np.random.default_rng([args.seed, s]), args.frames, 15.0)
            crng, state = np.random.default_rng([args.seed, s, 1]), {}
            filters = {k: BoxFilter(c) for k, (c, _) in variants.items()}
            previous = None
            for rgb, truth, _dist, euler in seq:
                dets = corrupt(det.detect(rgb), crng, state, miss, fa, rgb.shape[1], rgb.shape[0])
                truths.append(truth)
                raw.append(max(dets, key=lambda d: d.score).box_px if dets else None)
                rotation = matrix_from_euler(*euler)
                for k, f in filters.items():
                    if variants[k][1] and previous is not None:
                        f.apply_warp(PixelWarp(previous, rotation, rgb.shape[1], rgb.shape[0]))
                    o = f.update(dets)
                    filt[k].append(o.box_px if o is not None else None)
                previous = rotation
        results[condition] = {"raw": score(raw, truths), **{f"filtered ({k})": score(v, truths) for k, v in filt.items()}}
    for condition, rows in results.items():
        print(f"\n{condition}: {rows['raw']['frames']} frames with the intruder in view (of {args.sequences * args.frames})")
        print(f"{'':<40} {'hit rate':>9} {'mean IoU':>9} {'wrong box':>10} {'centre err px':>14}")
        for name, r in rows.items():
            ce = "-" if r["centre_err_px"] is None else f"{r['centre_err_px']:.2f}"
            print(f"{name:<40} {r['hit_rate']:>9.4f} {r['mean_iou']:>9.3f} {r['wrong_box_rate']:>10.4f} {ce:>14}")
    if args.json:
        args.json.write_text(json.dumps(results, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
