"""``chase losses RUN``: where a vision evaluation lost the intruder, per step and per lost episode.

Reads ``RUN/eval_steps.csv`` (``chase eval --source vision --out RUN``), or ``RUN/endurance_steps.csv``
(``chase eval --endurance N --out RUN``). The log's ``true_in_view``
is geometric (the intruder inside the camera's field of view); this adds what the camera could
actually see: for each in-view step where the policy's box was not on the intruder, the renderer's
depth test along the chaser's line of sight (trees, terrain, cars of the SITL's scene) says whether
the intruder was hidden. Steps are classed

- ``on``: the box within ``--on-radius`` (image fractions) of the intruder's true image position;
- ``occluded``: not on it, and more than half of the intruder's pixels hidden;
- ``miss``: no box, the intruder visible; ``clutter``: a box elsewhere, the intruder visible;
- ``out``: the intruder outside the field of view.

An episode is lost at the first step of a ``--lost-steps`` run out of view (``out of view``: not
tracked by the truth), or, when it ended early without one, where the policy's box went for good
(``box lost``: the environment ends an episode after that many steps without a box). Its cause is
read from the ``--window`` steps before (for ``box lost``, those steps too): ``occlusion`` (any occluded step), ``close pass``
(nearer than ``--close-m`` when it left), ``clutter`` or ``miss`` (most of the last five in-view
steps), else ``other``. Each loss also says where the intruder went (``exit``: the image edge it
crossed, from its true image position at the first step out of view: ``top``, ``bottom``, ``left``,
``right``; ``behind`` the camera; ``range`` beyond the ground truth's reach; ``in view`` for a box
lost) and ``above_m``, how far above the chaser it was at the last step before (negative: below):
a close pass with the chaser below leaves by the top. Writes ``RUN/losses.csv`` (one row per lost
episode) and prints a summary.
The scene must be the one the SITL flew (``--scene-seed``, the SITL's default 0).
"""

from __future__ import annotations

import argparse
import collections
import csv
import logging
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from agent.logging_utils import ENDURANCE_STEPS_CSV, EVAL_STEPS_CSV, CsvLogger

log = logging.getLogger(__name__)

LOSSES_CSV = "losses.csv"
LOSS_COLUMNS = ["episode", "lost_at_step", "kind", "cause", "distance_m", "exit", "above_m", "before"]
STEP_CLASSES = ("on", "occluded", "miss", "clutter", "out")
# one letter per class for the ``before`` column (the steps leading to a loss, oldest first)
LETTERS = {"on": "o", "occluded": "H", "miss": "n", "clutter": "c", "out": "_"}


@dataclass(frozen=True)
class LossSettings:
    on_radius: float = 0.08  # image fractions: the box's centre this near the truth is "on" it
    hidden_share: float = 0.5  # occluded when more than this share of its pixels are hidden
    lost_steps: int = 50
    window: int = 30
    close_m: float = 3.5


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("run", type=Path, help=f"run folder holding {EVAL_STEPS_CSV} or {ENDURANCE_STEPS_CSV} (chase eval --out RUN)")
    parser.add_argument("--scene-seed", type=int, default=0, help="the SITL's --scene-seed (default 0)")
    d = LossSettings()
    parser.add_argument("--on-radius", type=float, default=d.on_radius,
                        help=f"box centre within this of the truth counts as on the intruder (default {d.on_radius})")
    parser.add_argument("--lost-steps", type=int, default=d.lost_steps, help="steps out of view that lose it")
    parser.add_argument("--window", type=int, default=d.window, help="steps before a loss read for its cause")
    parser.add_argument("--close-m", type=float, default=d.close_m, help="a loss nearer than this is a close pass")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


class OcclusionProbe:
    """The share of the intruder hidden from a point, by the renderer's depth test.

    Occlusion is a property of the line of sight, so the probe camera looks straight at the
    intruder (not along the chaser's attitude, which the step log does not hold) with a narrow
    field of view: the intruder covers enough pixels to judge at 40 m."""

    def __init__(self, scene_seed: int = 0) -> None:
        from flightsim.render.camera import CameraConfig
        from flightsim.render.renderer import ChaseRenderer
        from flightsim.render.scene import SceneConfig

        self._renderer = ChaseRenderer(SceneConfig(seed=scene_seed), CameraConfig(width=160, height=120, hfov_deg=20.0))

    def hidden_share(self, chaser_ned: tuple[float, float, float], intruder_ned: tuple[float, float, float],
                     time_s: float) -> float:
        from flightsim.state import Pose

        dn, de, dd = (i - c for i, c in zip(intruder_ned, chaser_ned))
        yaw, pitch = math.atan2(de, dn), math.atan2(-dd, math.hypot(dn, de))
        return self._renderer.occluded_fraction(Pose(tuple(chaser_ned), (0.0, pitch, yaw)), Pose(tuple(intruder_ned)),
                                                time_s)


def _floats(row: dict[str, Any], *keys: str) -> tuple[float, ...] | None:
    try:
        values = tuple(float(row[k]) for k in keys)
    except (KeyError, TypeError, ValueError):
        return None
    return values if all(math.isfinite(v) for v in values) else None


def classify_step(row: dict[str, Any], probe: OcclusionProbe | None, s: LossSettings = LossSettings()) -> str:
    """One step's class (``STEP_CLASSES``); ``probe`` None: occlusion is not looked at."""
    if str(row.get("true_in_view")) not in ("1", "1.0", "True"):
        return "out"
    box, truth = _floats(row, "box_cx", "box_cy"), _floats(row, "true_cx", "true_cy")
    if box is not None and truth is not None and math.hypot(box[0] - truth[0], box[1] - truth[1]) < s.on_radius:
        return "on"
    chaser = _floats(row, "chaser_n", "chaser_e", "chaser_d")
    intruder = _floats(row, "intruder_n", "intruder_e", "intruder_d")
    if probe is not None and chaser is not None and intruder is not None:
        if probe.hidden_share(chaser, intruder, float(row.get("time_s") or 0.0)) > s.hidden_share:
            return "occluded"
    return "miss" if box is None else "clutter"


def loss_start(classes: list[str], lost_steps: int) -> int | None:
    """Index of the first step of the first ``lost_steps`` run out of view, or None."""
    run = 0
    for i, c in enumerate(classes):
        run = run + 1 if c == "out" else 0
        if run == lost_steps:
            return i - lost_steps + 1
    return None


def loss_cause(before: list[str], distance_m: float | None, s: LossSettings = LossSettings()) -> str:
    """Why the intruder was lost, from the classes of the steps before the loss (oldest first)."""
    if "occluded" in before:
        return "occlusion"
    if distance_m is not None and distance_m < s.close_m:
        return "close pass"
    last = [c for c in before if c != "out"][-5:]
    for cause in ("clutter", "miss"):
        if last and last.count(cause) * 2 > len(last):
            return cause
    return "other"


def exit_edge(row: dict[str, Any]) -> str:
    """Where the intruder was at a step out of view: the image edge beyond its true image position
    (the farther outside when past two), ``behind`` the camera, or ``range`` (inside the image's
    directions, beyond the ground truth's reach)."""
    truth = _floats(row, "true_cx", "true_cy")
    if truth is None:
        return "behind"
    u, v = truth
    beyond = {"left": -u, "right": u - 1.0, "top": -v, "bottom": v - 1.0}
    edge, by = max(beyond.items(), key=lambda kv: kv[1])
    return edge if by > 0 else "range"


def analyse(rows: list[dict[str, Any]], probe: OcclusionProbe | None, s: LossSettings = LossSettings(),
            progress: bool = False) -> tuple[collections.Counter, list[dict[str, Any]]]:
    """(step class counts, one dict per lost episode) for the rows of an eval_steps.csv."""
    from tqdm import tqdm

    episodes: dict[int, list[dict[str, Any]]] = collections.defaultdict(list)
    for row in rows:
        episodes[int(float(row["episode"]))].append(row)
    full_length = max((len(v) for v in episodes.values()), default=0)
    counts: collections.Counter = collections.Counter()
    losses = []
    for episode, steps in tqdm(sorted(episodes.items()), desc="episodes", unit="ep", disable=not progress):
        steps.sort(key=lambda r: int(float(r["step"])))
        classes = [classify_step(r, probe, s) for r in steps]
        counts.update(classes)
        start = loss_start(classes, s.lost_steps)
        if start is not None:
            kind, before = "out of view", classes[max(0, start - s.window):start]
            exit_to = exit_edge(steps[start])
        elif len(steps) >= s.lost_steps and (len(steps) < full_length or not any(
                _floats(r, "box_cx", "box_cy") for r in steps[-s.lost_steps:])):
            # ended early (or, alone in an endurance log, with no box at the end) with the intruder
            # still in the field of view: the policy's box was gone for the last lost_steps steps
            # (the environment's own end); read those steps too
            start = len(steps) - s.lost_steps
            kind, before = "box lost", classes[max(0, start - s.window):]
            exit_to = "in view"
        else:
            continue
        last = steps[start - 1] if start > 0 else steps[0]
        distance = _floats(last, "distance_m")
        heights = _floats(last, "chaser_d", "intruder_d")
        losses.append({"episode": episode, "lost_at_step": int(float(steps[start]["step"])), "kind": kind,
                       "cause": loss_cause(before, distance[0] if distance else None, s),
                       "distance_m": None if distance is None else round(distance[0], 2), "exit": exit_to,
                       "above_m": None if heights is None else round(heights[0] - heights[1], 2),
                       "before": "".join(LETTERS[c] for c in before)})
    return counts, losses


def run(args: argparse.Namespace) -> int:
    if args.lost_steps < 1 or args.window < 1 or not args.on_radius > 0 or not args.close_m >= 0:
        log.error("--lost-steps and --window must be >= 1, --on-radius > 0 and --close-m >= 0")
        return 2
    run_dir = Path(args.run)
    path = next((p for p in (run_dir / EVAL_STEPS_CSV, run_dir / ENDURANCE_STEPS_CSV) if p.is_file()), None)
    if path is None:
        log.error("no %s or %s in %s: run `chase eval --source vision --out %s` first",
                  EVAL_STEPS_CSV, ENDURANCE_STEPS_CSV, args.run, args.run)
        return 1
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    missing = {"box_cx", "true_cx", "chaser_n", "intruder_n", "true_in_view"} - set(rows[0] if rows else ())
    if missing:
        log.error("%s lacks the columns %s (written by chase eval since 2026-12-17)", path, sorted(missing))
        return 1
    s = LossSettings(on_radius=args.on_radius, lost_steps=args.lost_steps, window=args.window, close_m=args.close_m)
    counts, losses = analyse(rows, OcclusionProbe(args.scene_seed), s, progress=not args.no_progress)
    out = Path(args.run) / LOSSES_CSV
    out.unlink(missing_ok=True)  # CsvLogger appends: a second analysis replaces the first
    with CsvLogger(out, LOSS_COLUMNS) as writer:
        for loss in losses:
            writer.write(loss)
    total = sum(counts.values())
    print(f"{total} steps: " + ", ".join(f"{c} {counts[c] / total:.1%}" for c in STEP_CLASSES))
    causes = collections.Counter(loss["cause"] for loss in losses)
    print(f"{len(losses)} episodes lost: " + (", ".join(f"{k} {v}" for k, v in causes.most_common()) or "none"))
    exits = collections.Counter(loss["exit"] for loss in losses)
    if losses:
        print("  left the view by: " + ", ".join(f"{k} {v}" for k, v in exits.most_common()))
    for loss in losses:
        above = "" if loss["above_m"] is None else f", intruder {loss['above_m']:+.1f} m above"
        print(f"  episode {loss['episode']:>4} at step {loss['lost_at_step']:>4} ({loss['kind']}, {loss['exit']}, "
              f"{loss['distance_m']} m{above}): {loss['cause']:<10} {loss['before']}")
    log.info("wrote %s", out)
    return 0
