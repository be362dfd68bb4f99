"""`chase plots RUN` on a small synthetic run folder (agent.plots, agent.logging_utils)."""

import argparse
import math

import numpy as np
import pytest

from agent import plots
from agent.logging_utils import (
    ENDURANCE_STEPS_CSV,
    EVAL_COLUMNS,
    EVAL_CSV,
    EVAL_STEPS_CSV,
    STEP_COLUMNS,
    TRAIN_COLUMNS,
    TRAIN_CSV,
    CsvLogger,
    read_csv,
)


def write_run(run):
    rng = np.random.default_rng(0)
    with CsvLogger(run / TRAIN_CSV, TRAIN_COLUMNS) as log:
        for ep in range(1, 31):
            log.write({"episode": ep, "steps": 750, "total_reward": ep * 10.0, "align": 1.0, "track": 2.0,
                       "penalty": 0.0, "abs_value_error": 100.0 / ep, "critic_loss": None if ep < 3 else 1.0,
                       "actor_loss": -1.0, "tracked": ep > 20, "wall_s": ep * 1.5})
    with CsvLogger(run / EVAL_CSV, EVAL_COLUMNS) as log:
        for ep in range(1, 6):
            log.write({"episode": ep, "steps": 750, "total_reward": 100.0, "abs_value_error": 5.0, "tracked": 1})
    for name, episodes, steps in ((EVAL_STEPS_CSV, 5, 40), (ENDURANCE_STEPS_CSV, 1, 300)):
        with CsvLogger(run / name, STEP_COLUMNS) as log:
            for ep in range(1, episodes + 1):
                for t in range(steps):
                    log.write({"episode": ep, "step": t + 1, "time_s": t * 0.1,
                               "chaser_n": t * 0.1, "chaser_e": math.sin(t / 5), "chaser_d": -10.0,
                               "intruder_n": t * 0.1 + 3, "intruder_e": 0.0, "intruder_d": -11.0,
                               "in_view": 1, "align": rng.uniform(-10, 5), "track": rng.uniform(-10, 5),
                               "penalty": 0.0, "reward": 0.0, "distance_m": 3.2})


def test_plots_write_the_papers_figures(tmp_path):
    write_run(tmp_path)
    args = argparse.Namespace(run=tmp_path, episodes=None, window=5, dpi=60)
    assert plots.run(args) == 0
    for name in ("training.png", "evaluation.png", "trajectories.png", "endurance.png"):
        path = tmp_path / name
        assert path.is_file() and path.stat().st_size > 5000
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_plots_cli_parses_and_fails_clearly_on_an_empty_folder(tmp_path):
    parser = argparse.ArgumentParser()
    plots.add_arguments(parser)
    args = parser.parse_args([str(tmp_path), "--episodes", "2", "3"])
    assert args.episodes == [2, 3] and args.window == 50
    assert plots.run(args) == 1


def test_csv_logger_appends_and_checks_columns(tmp_path):
    path = tmp_path / "t.csv"
    with CsvLogger(path, ("a", "b")) as log:
        log.write({"a": 1, "b": 0.5})
    with CsvLogger(path, ("a", "b")) as log:  # resume: appends, no second header
        log.write({"a": 2, "b": float("nan")})
        with pytest.raises(ValueError):
            log.write({"c": 1})
    cols = read_csv(path)
    assert cols["a"] == [1.0, 2.0] and cols["b"][0] == 0.5 and math.isnan(cols["b"][1])
    with pytest.raises(ValueError):
        CsvLogger(path, ("a", "x"))


def test_moving_average_ignores_nans():
    y = np.array([1.0, np.nan, 3.0, 5.0])
    np.testing.assert_allclose(plots.moving_average(y, 2), [1.0, 1.0, 3.0, 4.0])
    assert np.isnan(plots.moving_average(np.array([np.nan]), 3)[0])
