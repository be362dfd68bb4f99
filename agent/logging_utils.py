"""The run folder's CSV logs: their names, their columns, and an append-only writer.

A run folder (``chase train --out RUN`` / ``chase eval --out RUN``) holds:

- ``train.csv``: one row per training episode, ``TRAIN_COLUMNS``:
  episode (1-based), steps, total_reward, align, track, penalty (sums over the episode),
  abs_value_error (``agent.ddpg.absolute_value_error``), critic_loss, actor_loss (means over the
  episode's updates; empty before learning starts), tracked (1 when the episode ran all its steps
  without the 50-step loss of sight, else 0), wall_s (seconds since the run started).
- ``eval.csv``: one row per evaluation episode, ``EVAL_COLUMNS`` (no losses; adds
  mean_distance_m, in_view_fraction, collisions, and the ground-truth true_in_view_fraction and
  tracked_truth, ``agent.evaluate``).
- ``eval_steps.csv`` / ``endurance_steps.csv``: one row per step, ``STEP_COLUMNS``: episode, step,
  time_s, the chaser's and the intruder's true NED positions (m), in_view (0/1), the reward terms
  align, track, penalty, reward, the true distance_m, true_in_view (ground truth, 0/1), the
  policy's box (centre box_cx, box_cy and width box_w, normalised to the image) and where the
  intruder truly is in the image (true_cx, true_cy, same units; empty when behind the camera), so a
  box on clutter shows as a box far from the truth; then the normalised action flown on that step
  (act_forward, act_lateral, act_vertical: + forward / right / down, act_yaw: + clockwise; each in
  [-1, 1], scaled by the run's action limits); then the chaser's pitch (+ nose up) and heading
  (0 north, + clockwise) in degrees, from its ATTITUDE, so a search after a loss can be read off.

Empty cells mean "not available". Rows are flushed as written, so a killed run keeps its log, and a
resumed run appends to it.
"""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

TRAIN_CSV = "train.csv"
EVAL_CSV = "eval.csv"
EVAL_STEPS_CSV = "eval_steps.csv"
ENDURANCE_STEPS_CSV = "endurance_steps.csv"

TRAIN_COLUMNS = (
    "episode", "steps", "total_reward", "align", "track", "penalty",
    "abs_value_error", "critic_loss", "actor_loss", "tracked", "wall_s",
)
EVAL_COLUMNS = (
    "episode", "steps", "total_reward", "align", "track", "penalty",
    "abs_value_error", "tracked", "mean_distance_m", "in_view_fraction", "collisions", "wall_s",
    "true_in_view_fraction", "tracked_truth",
)
ACTION_COLUMNS = ("act_forward", "act_lateral", "act_vertical", "act_yaw")  # the step log's action flown
STEP_COLUMNS = (
    "episode", "step", "time_s",
    "chaser_n", "chaser_e", "chaser_d", "intruder_n", "intruder_e", "intruder_d",
    "in_view", "align", "track", "penalty", "reward", "distance_m", "true_in_view",
    "box_cx", "box_cy", "box_w", "true_cx", "true_cy",
    *ACTION_COLUMNS,
    "chaser_pitch_deg", "chaser_yaw_deg",
)


def _cell(value: Any) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return ""
    if isinstance(value, bool):
        return str(int(value))
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)


class CsvLogger:
    """Appends dict rows to a CSV with fixed columns; writes the header only to a new file."""

    def __init__(self, path: str | os.PathLike, columns: Sequence[str]) -> None:
        self.path = Path(path)
        self.columns = tuple(columns)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        new = not self.path.exists() or self.path.stat().st_size == 0
        if not new:
            with open(self.path, newline="") as f:
                header = tuple(next(csv.reader(f), ()))
            if header != self.columns:
                raise ValueError(f"{self.path} has columns {header}, expected {self.columns}")
        self._file = open(self.path, "a", newline="")
        self._writer = csv.writer(self._file)
        if new:
            self._writer.writerow(self.columns)
            self._file.flush()

    def write(self, row: Mapping[str, Any]) -> None:
        unknown = set(row) - set(self.columns)
        if unknown:
            raise ValueError(f"unknown columns for {self.path.name}: {sorted(unknown)}")
        self._writer.writerow([_cell(row.get(c)) for c in self.columns])
        self._file.flush()

    def close(self) -> None:
        self._file.close()

    def __enter__(self) -> "CsvLogger":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def read_csv(path: str | os.PathLike) -> dict[str, list[float]]:
    """Columns of a numeric CSV as float lists (empty cells -> nan)."""
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        cols: dict[str, list[float]] = {name: [] for name in reader.fieldnames or []}
        for row in reader:
            for name in cols:
                cell = row.get(name) or ""
                try:
                    cols[name].append(float(cell) if cell != "" else math.nan)
                except ValueError:
                    cols[name].append(math.nan)
    return cols
