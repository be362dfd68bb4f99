"""The replay's figures from its step columns (``chase.run_folder``): matplotlib Figures without pyplot (Agg).

- ``trajectories.png``: both trajectories in 3D (east, north, altitude), chaser green, intruder red
  (``agent.plots`` colours), start dots, end crosses;
- ``timeseries.png``: true distance (with the 0.5 m collision line) and the box's centring error
  over time, out-of-view spans shaded.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from agent.plots import CHASER_COLOUR, INTRUDER_COLOUR
from chase.run_folder import COLLISION_DISTANCE_M, TIMESERIES_PNG, TRAJECTORIES_PNG

if TYPE_CHECKING:
    from matplotlib.figure import Figure


def _figure(**kwargs: object) -> "Figure":
    from matplotlib.figure import Figure

    return Figure(**kwargs)


def plot_trajectories_3d(cols: Mapping[str, np.ndarray], title: str = "") -> "Figure":
    import mpl_toolkits.mplot3d  # noqa: F401 - registers the "3d" projection

    fig = _figure(figsize=(7.5, 6.5), layout="constrained")
    ax = fig.add_subplot(1, 1, 1, projection="3d")
    for who, colour in (("chaser", CHASER_COLOUR), ("intruder", INTRUDER_COLOUR)):
        n, e, up = cols[f"{who}_n"], cols[f"{who}_e"], -cols[f"{who}_d"]
        ok = np.isfinite(n) & np.isfinite(e) & np.isfinite(up)
        n, e, up = n[ok], e[ok], up[ok]
        ax.plot(e, n, up, color=colour, linewidth=1.3, label=who)
        if len(n):
            ax.scatter([e[0]], [n[0]], [up[0]], color=colour, marker="o", s=25)
            ax.scatter([e[-1]], [n[-1]], [up[-1]], color=colour, marker="x", s=35)
    _equal_horizontal(ax, cols)
    ax.set(xlabel="east (m)", ylabel="north (m)", zlabel="altitude (m)", title=title or "trajectories")
    ax.legend(loc="upper left", fontsize=8)
    return fig


def _equal_horizontal(ax, cols: Mapping[str, np.ndarray]) -> None:  # noqa: ANN001 - a 3D Axes
    """Same metres per unit north and east (a straight chase must not look like a zigzag)."""
    n = np.concatenate([cols["chaser_n"], cols["intruder_n"]])
    e = np.concatenate([cols["chaser_e"], cols["intruder_e"]])
    n, e = n[np.isfinite(n)], e[np.isfinite(e)]
    if not len(n) or not len(e):
        return
    half = max(float(np.ptp(n)), float(np.ptp(e)), 2.0) / 2.0 * 1.05
    cn, ce = (n.max() + n.min()) / 2.0, (e.max() + e.min()) / 2.0
    ax.set_xlim(ce - half, ce + half)
    ax.set_ylim(cn - half, cn + half)


def plot_timeseries(cols: Mapping[str, np.ndarray], title: str = "") -> "Figure":
    t = cols["time_s"]
    if not np.isfinite(t).any():
        t = cols["step"]
    fig = _figure(figsize=(10, 6), layout="constrained")
    ax_d, ax_c = fig.subplots(2, 1, sharex=True)
    ax_d.plot(t, cols["distance_m"], color="tab:blue", linewidth=1.2, label="true distance")
    ax_d.axhline(COLLISION_DISTANCE_M, color="tab:red", linestyle="--", linewidth=0.8, label="collision (0.5 m)")
    ax_d.set(ylabel="distance (m)", title=title or "distance and centring error")
    ax_d.set_ylim(bottom=0)
    ax_c.plot(t, cols["centring_error"], color="tab:orange", linewidth=1.0, label="centring error (0 centre, 1 corner)")
    ax_c.set(xlabel="time (s)", ylabel="centring error", ylim=(0, 1.05))
    out = np.nan_to_num(cols["in_view"]) < 0.5
    if out.any() and len(t) > 1:
        dt = float(np.nanmedian(np.diff(t))) if len(t) > 1 else 0.1
        for ax in (ax_d, ax_c):
            for start, stop in _spans(out):
                ax.axvspan(t[start], t[stop - 1] + dt, color="grey", alpha=0.15, linewidth=0)
        ax_c.plot([], [], color="grey", alpha=0.3, linewidth=6, label="out of view")
    for ax in (ax_d, ax_c):
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    return fig


def _spans(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, stop) index spans where ``mask`` is true."""
    m = np.concatenate([[False], np.asarray(mask, bool), [False]])
    edges = np.flatnonzero(m[1:] != m[:-1])
    return list(zip(edges[::2].tolist(), edges[1::2].tolist()))


def draw_replay_plots(run_dir: Path, cols: Mapping[str, np.ndarray], title: str = "", dpi: int = 110) -> list[Path]:
    written = []
    for name, fig in ((TRAJECTORIES_PNG, plot_trajectories_3d(cols, title)),
                      (TIMESERIES_PNG, plot_timeseries(cols, title))):
        path = Path(run_dir) / name
        fig.savefig(path, dpi=dpi)
        written.append(path)
    return written
