"""``chase plots RUN``: the paper's figures from a run folder's CSV logs (``agent.logging_utils``).

Writes PNGs into RUN, each only when its CSV is there:
- ``training.png``    (train.csv): (a) total reward per episode, (b) absolute value error per episode;
- ``evaluation.png``  (eval.csv): the same two panels for the test episodes;
- ``trajectories.png`` (eval_steps.csv): four test episodes in 3D, chaser green, intruder red;
- ``endurance.png``   (endurance_steps.csv): align and track reward per step of the endurance run.
Raw values are drawn thin, a trailing moving average (``--window``) bold.
"""

from __future__ import annotations

import argparse
import logging
import math
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from matplotlib.figure import Figure

from agent.logging_utils import ENDURANCE_STEPS_CSV, EVAL_CSV, EVAL_STEPS_CSV, TRAIN_CSV, read_csv

log = logging.getLogger(__name__)

CHASER_COLOUR = "green"
INTRUDER_COLOUR = "red"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("run", type=Path, help="run folder holding train.csv / eval.csv / *_steps.csv")
    parser.add_argument("--episodes", type=int, nargs="+", default=None,
                        help="evaluation episodes to draw in 3D (default: the first four logged)")
    parser.add_argument("--window", type=int, default=50, help="moving-average window (episodes or steps)")
    parser.add_argument("--dpi", type=int, default=110, help="resolution of the PNGs")


def run(args: argparse.Namespace) -> int:
    if not Path(args.run).is_dir():
        log.error("no run folder %s", args.run)
        return 1
    written = draw_all(args.run, episodes=args.episodes, window=args.window, dpi=getattr(args, "dpi", 110))
    if not written:
        log.error("no figures drawn: %s has none of %s", args.run, (TRAIN_CSV, EVAL_CSV, EVAL_STEPS_CSV, ENDURANCE_STEPS_CSV))
        return 1
    for path in written:
        log.info("wrote %s", path)
    return 0


def draw_all(run_dir: Path, episodes: list[int] | None = None, window: int = 50, dpi: int = 110) -> list[Path]:
    run_dir = Path(run_dir)
    written: list[Path] = []
    for csv_name, png_name, draw in (
        (TRAIN_CSV, "training.png", lambda c: plot_episode_metrics(c, "Training", window)),
        (EVAL_CSV, "evaluation.png", lambda c: plot_episode_metrics(c, "Evaluation", window)),
        (EVAL_STEPS_CSV, "trajectories.png", lambda c: plot_trajectories(c, episodes)),
        (ENDURANCE_STEPS_CSV, "endurance.png", lambda c: plot_endurance(c, window)),
    ):
        csv_path = run_dir / csv_name
        if not csv_path.is_file():
            log.debug("skip %s: no %s", png_name, csv_path)
            continue
        cols = read_csv(csv_path)
        if not cols or not next(iter(cols.values())):
            log.warning("skip %s: %s has no rows", png_name, csv_path)
            continue
        out = run_dir / png_name
        draw(cols).savefig(out, dpi=dpi)
        written.append(out)
    return written


def moving_average(y: np.ndarray, window: int) -> np.ndarray:
    """Trailing mean over up to ``window`` values, ignoring NaNs (NaN where the window has none)."""
    y = np.asarray(y, dtype=np.float64)
    ok = np.isfinite(y)
    csum = np.concatenate([[0.0], np.cumsum(np.where(ok, y, 0.0))])
    ccount = np.concatenate([[0], np.cumsum(ok)])
    idx = np.arange(1, len(y) + 1)
    lo = np.maximum(idx - max(window, 1), 0)
    count = ccount[idx] - ccount[lo]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(count > 0, (csum[idx] - csum[lo]) / np.maximum(count, 1), np.nan)


def _figure(**kwargs: object) -> "Figure":
    """A Figure built without pyplot: no global backend state, PNGs through Agg."""
    from matplotlib.figure import Figure

    return Figure(**kwargs)


def _series(ax, x: np.ndarray, y: np.ndarray, colour: str, label: str, window: int) -> None:  # noqa: ANN001
    ax.plot(x, y, color=colour, alpha=0.3, linewidth=0.7)
    ax.plot(x, moving_average(y, window), color=colour, linewidth=1.8, label=f"{label} (mean of {window})")


def plot_episode_metrics(cols: dict[str, list[float]], title: str, window: int) -> "Figure":
    episodes = np.asarray(cols["episode"])
    fig = _figure(figsize=(11, 4), layout="constrained")
    ax_r, ax_v = fig.subplots(1, 2)
    _series(ax_r, episodes, np.asarray(cols["total_reward"]), "tab:blue", "total reward", window)
    ax_r.set(title=f"(a) {title}: total reward per episode", xlabel="episode", ylabel="total reward")
    _series(ax_v, episodes, np.asarray(cols.get("abs_value_error", [math.nan] * len(episodes))), "tab:purple",
            "|return - Q|", window)
    ax_v.set(title=f"(b) {title}: absolute value error", xlabel="episode", ylabel="absolute value error")
    for ax in (ax_r, ax_v):
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    if "tracked" in cols:
        tracked = np.nansum(cols["tracked"])
        fig.suptitle(f"{title}: {int(tracked)} of {len(episodes)} episodes tracked")
    return fig


def plot_trajectories(cols: dict[str, list[float]], episodes: list[int] | None = None) -> "Figure":
    import mpl_toolkits.mplot3d  # noqa: F401 - registers the "3d" projection

    ep = np.asarray(cols["episode"])
    chosen = episodes or [int(e) for e in dict.fromkeys(ep[np.isfinite(ep)].astype(int))][:4]
    fig = _figure(figsize=(10, 9), layout="constrained")
    for k, episode in enumerate(chosen[:4]):
        ax = fig.add_subplot(2, 2, k + 1, projection="3d")
        rows = ep == episode
        for who, colour in (("chaser", CHASER_COLOUR), ("intruder", INTRUDER_COLOUR)):
            n = np.asarray(cols[f"{who}_n"])[rows]
            e = np.asarray(cols[f"{who}_e"])[rows]
            up = -np.asarray(cols[f"{who}_d"])[rows]
            ax.plot(e, n, up, color=colour, linewidth=1.2, label=who)
            if len(n):
                ax.scatter([e[0]], [n[0]], [up[0]], color=colour, marker="o", s=20)  # start
        ax.set(title=f"({'abcd'[k]}) episode {episode}", xlabel="east (m)", ylabel="north (m)", zlabel="altitude (m)")
        ax.legend(loc="upper left", fontsize=8)
    return fig


def plot_endurance(cols: dict[str, list[float]], window: int) -> "Figure":
    step = np.arange(1, len(cols["align"]) + 1) if "step" not in cols else np.asarray(cols["step"])
    fig = _figure(figsize=(11, 6), layout="constrained")
    ax_a, ax_t = fig.subplots(2, 1, sharex=True)
    _series(ax_a, step, np.asarray(cols["align"]), "tab:blue", "R_align", window)
    _series(ax_t, step, np.asarray(cols["track"]), "tab:orange", "R_track", window)
    ax_a.set(title="Endurance run: align and track reward per step", ylabel="R_align")
    ax_t.set(xlabel="step", ylabel="R_track")
    for ax in (ax_a, ax_t):
        ax.grid(alpha=0.3)
        ax.legend(loc="lower right", fontsize=8)
    return fig
