"""A replay's run folder: its file names, the per-step CSV, and the metrics computed from the steps.

Layout (``chase replay``)::

    runs/replay-<mission>-<policy>-<seed>-<YYYYmmdd-HHMMSS>/
        sitl.tlog         every MAVLink message the SITL sent and received (its ``--tlog``);
                          with ``--connect`` the agent's own received-message log ``agent.tlog`` instead
        sitl.log          the SITL child's output
        steps.csv         one row per control step, ``STEP_COLUMNS``
        metrics.json      ``compute_metrics`` of the steps, plus the settings of the run
        trajectories.png  both trajectories in 3D (chaser green, intruder red)
        timeseries.png    distance and centring error over time
        camera.mp4        the chaser's camera (or a synthetic view in tracker mode) with the box and an inset map

The metrics are a pure function of the CSV's columns, so ``compute_metrics(read_steps(csv))`` gives the
same numbers as the run (up to the CSV's 6 significant digits): tests check exactly that.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Iterable, Mapping
from dataclasses import asdict, dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Any

import numpy as np

from agent.logging_utils import CsvLogger, read_csv

TLOG = "sitl.tlog"
AGENT_TLOG = "agent.tlog"
SITL_LOG = "sitl.log"
STEPS_CSV = "steps.csv"
METRICS_JSON = "metrics.json"
TRAJECTORIES_PNG = "trajectories.png"
TIMESERIES_PNG = "timeseries.png"
VIDEO = "camera.mp4"

COLLISION_DISTANCE_M = 0.5  # a step closer than this counts as a collision (the paper's penalty radius)
LOST_STEPS = 50  # this many consecutive steps out of view = the intruder is lost (the paper's end condition)

# Positions are true NED metres about home (telemetry of sysid 1 and 2); yaw in degrees (file boundary);
# box_* the normalised box (0..1, y down) the policy saw; cmd_* the body-frame velocity + yaw-rate
# setpoint sent after it (yaw rate in deg/s, + = clockwise); empty cells = not available.
STEP_COLUMNS = (
    "step", "time_s",
    "chaser_n", "chaser_e", "chaser_d", "chaser_yaw_deg",
    "intruder_n", "intruder_e", "intruder_d", "intruder_yaw_deg",
    "distance_m", "box_x0", "box_y0", "box_x1", "box_y1", "in_view", "centring_error",
    "align", "track", "penalty", "reward", "evading",
    "cmd_forward_mps", "cmd_right_mps", "cmd_down_mps", "cmd_yaw_rate_degs",
)


@dataclass
class StepRecord:
    """One control step of a replay (what goes into a CSV row, and what the video and plots draw)."""

    step: int
    time_s: float | None
    chaser_ned: tuple[float, float, float] | None
    chaser_yaw_rad: float | None
    intruder_ned: tuple[float, float, float] | None
    intruder_yaw_rad: float | None
    distance_m: float | None
    box: tuple[float, float, float, float] | None
    centring_error: float | None
    align: float
    track: float
    penalty: float
    reward: float
    evading: bool | None = None
    setpoint: tuple[float, float, float, float] | None = None  # forward, right, down m/s; yaw rate rad/s

    @property
    def in_view(self) -> bool:
        return self.box is not None

    def row(self) -> dict[str, Any]:
        c = self.chaser_ned or (None, None, None)
        i = self.intruder_ned or (None, None, None)
        b = self.box or (None, None, None, None)
        sp = self.setpoint or (None, None, None, None)
        deg = lambda a: None if a is None else math.degrees(a)  # noqa: E731
        return {
            "step": self.step, "time_s": self.time_s,
            "chaser_n": c[0], "chaser_e": c[1], "chaser_d": c[2], "chaser_yaw_deg": deg(self.chaser_yaw_rad),
            "intruder_n": i[0], "intruder_e": i[1], "intruder_d": i[2],
            "intruder_yaw_deg": deg(self.intruder_yaw_rad),
            "distance_m": self.distance_m, "box_x0": b[0], "box_y0": b[1], "box_x1": b[2], "box_y1": b[3],
            "in_view": self.in_view, "centring_error": self.centring_error, "align": self.align,
            "track": self.track, "penalty": self.penalty, "reward": self.reward, "evading": self.evading,
            "cmd_forward_mps": sp[0], "cmd_right_mps": sp[1], "cmd_down_mps": sp[2],
            "cmd_yaw_rate_degs": deg(sp[3]),
        }


@dataclass
class RunInfo:
    """What identifies a replay; stored in metrics.json next to the numbers."""

    mission: str
    policy: str
    seed: int
    camera: str = "tracker"
    lockstep: bool = True
    control_period_s: float = 0.1
    planned_steps: int = 0
    mission_file: str = ""
    extra: dict[str, Any] = field(default_factory=dict)


def slug(text: str) -> str:
    """A file-name-safe short form (a checkpoint path becomes its stem)."""
    p = Path(text)
    base = p.stem if p.suffix else p.name
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", base).strip("_") or "x"


def default_run_dir(mission: str, policy: str, seed: int, root: Path = Path("runs"),
                    now: datetime | None = None) -> Path:
    stamp = (now or datetime.now()).strftime("%Y%m%d-%H%M%S")
    return Path(root) / f"replay-{slug(mission)}-{slug(policy)}-{seed}-{stamp}"


class StepLog:
    """Appends ``StepRecord`` rows to ``steps.csv`` (flushed per row: a killed replay keeps its log)."""

    def __init__(self, path: Path) -> None:
        if path.exists():
            path.unlink()  # a replay's log is never appended to: one run, one file
        self._logger = CsvLogger(path, STEP_COLUMNS)
        self.path = path

    def write(self, record: StepRecord) -> None:
        self._logger.write(record.row())

    def close(self) -> None:
        self._logger.close()

    def __enter__(self) -> "StepLog":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def read_steps(path: Path) -> dict[str, np.ndarray]:
    """steps.csv as float arrays (empty cells -> NaN)."""
    return {k: np.asarray(v, dtype=np.float64) for k, v in read_csv(path).items()}


def columns_of(records: Iterable[StepRecord]) -> dict[str, np.ndarray]:
    """The same column arrays ``read_steps`` gives, straight from records (no CSV rounding)."""
    rows = [r.row() for r in records]
    out: dict[str, np.ndarray] = {}
    for name in STEP_COLUMNS:
        vals = [row[name] for row in rows]
        out[name] = np.array([math.nan if v is None else float(v) for v in vals], dtype=np.float64)
    return out


def _longest_run(mask: np.ndarray) -> int:
    best = cur = 0
    for m in mask:
        cur = cur + 1 if m else 0
        best = max(best, cur)
    return best


def _count_entries(mask: np.ndarray) -> int:
    """Number of times ``mask`` turns true (separate collision events, not steps)."""
    m = np.asarray(mask, dtype=bool)
    return int(m[0]) + int(np.sum(m[1:] & ~m[:-1])) if len(m) else 0


def _finite_or_none(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def compute_metrics(cols: Mapping[str, np.ndarray], control_period_s: float, *, planned_steps: int | None = None,
                    failure: str | None = None, lost_steps: int = LOST_STEPS,
                    collision_distance_m: float = COLLISION_DISTANCE_M) -> dict[str, Any]:
    """The replay's numbers from its step columns.

    tracked: every planned step flown, no ``lost_steps`` consecutive steps out of view, no flight failure,
    and the intruder seen at least once (a replay shorter than ``lost_steps`` that never saw it is not tracked).
    time_in_view_s: in-view steps x control period. mean_centring_error: over in-view steps (0 centre,
    1 corner). collisions: separate approaches closer than ``collision_distance_m`` (collision_steps
    counts the steps). Distances are the true ones; NaN distances (no ground truth) are skipped.
    """
    n = len(cols["step"])
    in_view = np.nan_to_num(cols["in_view"]) > 0.5
    dist = cols["distance_m"]
    d_ok = dist[np.isfinite(dist)]
    centring = cols["centring_error"][in_view]
    centring = centring[np.isfinite(centring)]
    close = np.isfinite(dist) & (dist < collision_distance_m)
    longest_lost = _longest_run(~in_view)
    complete = planned_steps is None or n >= planned_steps
    evading = cols.get("evading")
    evading_known = evading is not None and bool(np.isfinite(evading).any())
    reward = cols["reward"]
    metrics: dict[str, Any] = {
        "tracked": bool(in_view.any() and complete and longest_lost < lost_steps and failure is None),
        "steps": n,
        "planned_steps": planned_steps,
        "duration_s": n * control_period_s,
        "time_in_view_s": float(in_view.sum()) * control_period_s,
        "in_view_fraction": float(in_view.mean()) if n else 0.0,
        "longest_out_of_view_steps": longest_lost,
        "mean_centring_error": _finite_or_none(float(centring.mean())) if len(centring) else None,
        "mean_distance_m": float(d_ok.mean()) if len(d_ok) else None,
        "min_distance_m": float(d_ok.min()) if len(d_ok) else None,
        "collisions": _count_entries(close),
        "collision_steps": int(close.sum()),
        "total_reward": float(np.nansum(reward)),
        "mean_reward": float(np.nanmean(reward)) if n else None,
        "evading_fraction": float(np.nanmean(evading)) if evading_known else None,
        "failure": failure,
    }
    return metrics


def write_metrics(path: Path, metrics: Mapping[str, Any], info: RunInfo) -> dict[str, Any]:
    doc = {**metrics, **{k: v for k, v in asdict(info).items() if k != "extra"}, **info.extra}
    path.write_text(json.dumps(doc, indent=2, default=_json_default) + "\n")
    return doc


def _json_default(obj: Any) -> Any:
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.floating,)):
        return float(obj)
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")
