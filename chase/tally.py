"""``chase tally RUN [RUN ...] [--against RUN ...]``: one summary of evaluations flown in chunks, and a paired comparison.

A 500-episode vision evaluation is flown in chunks (``chase eval --only 151-250 --out RUN``) so that
a machine can be shared or a session can stop; this merges the chunks' ``eval.csv`` by episode
number and prints what ``chase eval`` would have printed for the whole: tracked (own box and by the
ground truth) with its 95 % Wilson interval, truly in view, distance, collisions, and the lost
episodes. ``--against`` merges a second set (another policy, detector or option on the same seed)
and compares the two on the episodes both flew: episodes tracked by only one side (exact two-sided
sign test on those), and the mean per-episode difference in truly-in-view with its standard error.

An episode in two chunks of one set is an error (which one counts?), unless ``--later-wins``: a
re-flight given after the first pass replaces it. Counts are by the ground truth when every row
has it (``tracked_truth``), else by the policy's own box, and the output says which. ``--json FILE``
writes the summary with the keys of ``chase eval --json`` that ``eval.csv`` holds.
"""

from __future__ import annotations

import argparse
import csv
import json
import logging
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from agent.logging_utils import EVAL_COLUMNS, EVAL_CSV

log = logging.getLogger(__name__)

Z95 = 1.959963984540054  # the two-sided 95 % normal quantile
TRUE_CELLS = ("1", "1.0", "true", "True")


class TallyError(ValueError):
    """A run that cannot be tallied: no eval.csv, missing columns, an episode twice."""


@dataclass(frozen=True)
class Episode:
    """One eval.csv row, typed; ``tracked_truth`` None where the run had no ground truth."""

    episode: int
    source: str  # the file it came from, for messages
    tracked: bool
    tracked_truth: bool | None
    true_in_view: float
    in_view: float
    distance_m: float
    collision_steps: int
    total_reward: float
    steps: int


def wilson_interval(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """The Wilson score interval of a binomial proportion (sound near 0 and 1, unlike p +- z se)."""
    if n <= 0:
        raise ValueError("n must be > 0")
    if not 0 <= successes <= n:
        raise ValueError(f"successes must be in [0, {n}], got {successes}")
    p = successes / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


def sign_test_p(only_a: int, only_b: int) -> float:
    """Exact two-sided sign test: how likely a split at least this uneven is if both sides are alike."""
    n = only_a + only_b
    if n == 0:
        return 1.0
    k = min(only_a, only_b)
    tail = sum(math.comb(n, i) for i in range(k + 1)) / 2.0 ** n
    return min(1.0, 2.0 * tail)


def _float(cell: str | None) -> float:
    try:
        return float(cell) if cell not in (None, "") else math.nan
    except ValueError:
        return math.nan


def _csv_path(run: Path) -> Path:
    path = run / EVAL_CSV if run.is_dir() else run
    if not path.is_file():
        raise TallyError(f"{run}: no {EVAL_CSV} (give a `chase eval --out RUN` folder or the file itself)")
    return path


def read_run(run: Path) -> list[Episode]:
    """The episodes of one ``eval.csv`` (or the folder holding it)."""
    path = _csv_path(run)
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        needed = {"episode", "tracked", "tracked_truth", "true_in_view_fraction", "in_view_fraction",
                  "mean_distance_m", "collisions", "total_reward", "steps"}
        missing = needed - set(reader.fieldnames or ())
        if missing:
            raise TallyError(f"{path} lacks the columns {sorted(missing)} (expected those of {EVAL_CSV}: "
                             f"{', '.join(EVAL_COLUMNS)})")
        episodes = []
        for line, row in enumerate(reader, start=2):
            try:
                number = int(row["episode"])
            except (TypeError, ValueError):
                raise TallyError(f"{path}:{line}: episode {row['episode']!r} is not a number") from None
            truth = row["tracked_truth"]
            episodes.append(Episode(
                episode=number, source=str(path), tracked=row["tracked"] in TRUE_CELLS,
                tracked_truth=None if truth in (None, "") else truth in TRUE_CELLS,
                true_in_view=_float(row["true_in_view_fraction"]), in_view=_float(row["in_view_fraction"]),
                distance_m=_float(row["mean_distance_m"]), collision_steps=int(_float(row["collisions"]) or 0),
                total_reward=_float(row["total_reward"]), steps=int(_float(row["steps"]) or 0)))
    return episodes


def merge_runs(runs: list[Path], later_wins: bool = False) -> dict[int, Episode]:
    """Episodes by number over several runs of one set; an episode twice is an error unless ``later_wins``."""
    merged: dict[int, Episode] = {}
    for run in runs:
        for ep in read_run(run):
            if ep.episode in merged and not later_wins:
                raise TallyError(f"episode {ep.episode} is in both {merged[ep.episode].source} and {ep.source} "
                                 "(pass --later-wins to let the later run's re-flight count)")
            merged[ep.episode] = ep
    if not merged:
        raise TallyError(f"no episodes in {', '.join(map(str, runs))}")
    return dict(sorted(merged.items()))


def _mean(values: list[float]) -> float | None:
    finite = [v for v in values if math.isfinite(v)]
    return sum(finite) / len(finite) if finite else None


def _ranges(numbers: list[int]) -> str:
    """[1, 2, 3, 7] -> '1-3,7' (the form ``chase eval --only`` takes)."""
    runs: list[list[int]] = []
    for n in numbers:
        if runs and n == runs[-1][1] + 1:
            runs[-1][1] = n
        else:
            runs.append([n, n])
    return ",".join(str(lo) if lo == hi else f"{lo}-{hi}" for lo, hi in runs)


def _counted_tracked(ep: Episode, by_truth: bool) -> bool:
    """Tracked by the truth when the whole set has it, else by the policy's own box."""
    return bool(ep.tracked_truth) if by_truth else ep.tracked


def summarise(episodes: dict[int, Episode]) -> dict[str, Any]:
    eps = list(episodes.values())
    n = len(eps)
    by_truth = all(e.tracked_truth is not None for e in eps)
    counted = sum(_counted_tracked(e, by_truth) for e in eps)
    low, high = wilson_interval(counted, n)
    return {
        "episodes": n,
        "episode_list": _ranges(sorted(episodes)),
        "tracked": sum(e.tracked for e in eps),
        "tracked_truth": counted if by_truth else None,
        "counted_by": "ground truth" if by_truth else "own box",
        "tracked_fraction": counted / n,
        "tracked_wilson95": [low, high],
        "mean_true_in_view_fraction": _mean([e.true_in_view for e in eps]),
        "mean_in_view_fraction": _mean([e.in_view for e in eps]),
        "mean_distance_m": _mean([e.distance_m for e in eps]),
        "collisions": sum(e.collision_steps > 0 for e in eps),
        "collision_steps": sum(e.collision_steps for e in eps),
        "mean_total_reward": _mean([e.total_reward for e in eps]),
        "mean_steps": _mean([float(e.steps) for e in eps]),
        "lost_episodes": [e.episode for e in eps if not _counted_tracked(e, by_truth)],
    }


def compare(a: dict[int, Episode], b: dict[int, Episode]) -> dict[str, Any]:
    """Paired on the episodes both sets flew."""
    common = sorted(set(a) & set(b))
    if not common:
        raise TallyError("the two sets share no episode numbers: nothing to pair")
    by_truth = all(a[k].tracked_truth is not None and b[k].tracked_truth is not None for k in common)
    only_a = [k for k in common if _counted_tracked(a[k], by_truth) and not _counted_tracked(b[k], by_truth)]
    only_b = [k for k in common if _counted_tracked(b[k], by_truth) and not _counted_tracked(a[k], by_truth)]
    diffs = [a[k].true_in_view - b[k].true_in_view for k in common
             if math.isfinite(a[k].true_in_view) and math.isfinite(b[k].true_in_view)]
    mean_diff = se = None
    if diffs:
        mean_diff = sum(diffs) / len(diffs)
        if len(diffs) > 1:
            var = sum((d - mean_diff) ** 2 for d in diffs) / (len(diffs) - 1)
            se = math.sqrt(var / len(diffs))
    return {
        "paired_episodes": len(common),
        "counted_by": "ground truth" if by_truth else "own box",
        "tracked_a": sum(_counted_tracked(a[k], by_truth) for k in common),
        "tracked_b": sum(_counted_tracked(b[k], by_truth) for k in common),
        "only_a": only_a,
        "only_b": only_b,
        "sign_test_p": sign_test_p(len(only_a), len(only_b)),
        "true_in_view_diff": mean_diff,  # a minus b, per episode
        "true_in_view_diff_se": se,
    }


def _fmt(value: float | None, spec: str) -> str:
    return "n/a" if value is None else format(value, spec)


def describe(label: str, s: dict[str, Any]) -> str:
    low, high = s["tracked_wilson95"]
    count = s["tracked_truth"] if s["tracked_truth"] is not None else s["tracked"]
    lines = [
        f"{label}: {s['episodes']} episodes ({s['episode_list']})",
        f"  tracked by the {s['counted_by']}: {count}/{s['episodes']} = {s['tracked_fraction']:.1%} "
        f"(95 % Wilson {low:.1%}-{high:.1%}); own box {s['tracked']}",
        f"  truly in view {_fmt(s['mean_true_in_view_fraction'], '.1%')}, in view (own box) "
        f"{_fmt(s['mean_in_view_fraction'], '.1%')}, mean distance {_fmt(s['mean_distance_m'], '.2f')} m, "
        f"collisions in {s['collisions']} episodes ({s['collision_steps']} steps)",
        f"  lost: {_ranges(s['lost_episodes']) or 'none'}",
    ]
    return "\n".join(lines)


def describe_pair(c: dict[str, Any]) -> str:
    diff, se = c["true_in_view_diff"], c["true_in_view_diff_se"]
    in_view = "n/a" if diff is None else f"{100 * diff:+.1f} points" + ("" if se is None else f" (se {100 * se:.1f})")
    return "\n".join([
        f"paired on {c['paired_episodes']} episodes, by the {c['counted_by']}: "
        f"A {c['tracked_a']}, B {c['tracked_b']}; only A {len(c['only_a'])}, only B {len(c['only_b'])} "
        f"(sign test p = {c['sign_test_p']:.3g})",
        f"  only A: {_ranges(c['only_a']) or 'none'}; only B: {_ranges(c['only_b']) or 'none'}",
        f"  truly in view, A - B per episode: {in_view}",
    ])


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("runs", type=Path, nargs="+", metavar="RUN",
                        help=f"run folders (chase eval --out RUN) or their {EVAL_CSV} files, merged by episode")
    parser.add_argument("--against", type=Path, nargs="+", default=None, metavar="RUN",
                        help="a second set to compare with, paired by episode (e.g. the other policy)")
    parser.add_argument("--later-wins", action="store_true",
                        help="an episode in several runs of a set: the last run given counts (a re-flight)")
    parser.add_argument("--json", type=Path, default=None, metavar="FILE", help="write the summary as JSON")


def run(args: argparse.Namespace) -> int:
    try:
        a = merge_runs(list(args.runs), args.later_wins)
        b = merge_runs(list(args.against), args.later_wins) if args.against else None
        paired = compare(a, b) if b is not None else None
    except (TallyError, OSError) as exc:
        log.error("%s", exc)
        return 1
    out: dict[str, Any] = summarise(a)
    if b is None:
        print(describe("runs", out))
    else:
        out = {"a": out, "b": summarise(b), "paired": paired}
        print(describe("A", out["a"]))
        print(describe("B", out["b"]))
        print(describe_pair(paired))
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(out, indent=2) + "\n")
        log.info("wrote %s", args.json)
    return 0
