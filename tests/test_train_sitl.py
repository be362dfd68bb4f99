"""`chase train` and `chase eval` starting and stopping a real SITL in lockstep, over real UDP."""

from __future__ import annotations

import json
import math

import pytest

from sitl_helpers import free_instance, sitl_available

from agent.ddpg import DDPG
from agent.logging_utils import TRAIN_COLUMNS, read_csv
from chase.cli import main

pytestmark = pytest.mark.slow


def test_two_episode_training_run_writes_logs_and_a_checkpoint_that_loads(tmp_path) -> None:
    sitl_available()
    out = tmp_path / "run"
    rc = main(["train", "-I", str(free_instance()), "--out", str(out), "--episodes", "2", "--max-steps", "60",
               "--learning-starts", "32", "--batch-size", "32", "--checkpoint-every", "1", "--no-progress"])
    assert rc == 0, (out / "sitl.log").read_text()[-2000:]
    cols = read_csv(out / "train.csv")
    assert tuple(cols) == TRAIN_COLUMNS and cols["episode"] == [1.0, 2.0]
    agent = DDPG.load(out / "checkpoint.pt", replay=True)
    assert agent.episodes == 2 and len(agent.replay) == sum(cols["steps"]) and agent.updates > 0
    assert list((out / "tb").glob("events.out.tfevents.*"))
    js = tmp_path / "eval.json"
    assert main(["eval", "-I", str(free_instance()), "--policy", str(out / "final.pt"), "--episodes", "2",
                 "--max-steps", "40", "--json", str(js), "--no-progress"]) == 0
    summary = json.loads(js.read_text())
    assert summary["episodes"] == 2 and summary["mean_distance_m"] is not None
    assert summary["search"] == "policy"  # the run's options are in its summary


def test_eval_on_two_workers_equals_the_serial_eval(tmp_path) -> None:
    """Each episode depends only on its seed in lockstep, so two SITLs give the one-SITL summary."""
    sitl_available()
    n = free_instance()
    common = ["--policy", "pid", "--episodes", "3", "--seed", "7", "--max-steps", "80", "--no-progress"]
    serial, parallel = tmp_path / "serial.json", tmp_path / "parallel.json"
    assert main(["eval", "-I", str(n), *common, "--json", str(serial)]) == 0
    assert main(["eval", "-I", str(n), *common, "--workers", "2", "--json", str(parallel),
                 "--out", str(tmp_path / "run")]) == 0
    a, b = json.loads(serial.read_text()), json.loads(parallel.read_text())
    assert b["workers"] == 2 and a["workers"] == 1
    timing = {"wall_s", "steps_per_s", "workers"}
    assert {k: v for k, v in a.items() if k not in timing} == {k: v for k, v in b.items() if k not in timing}
    steps = read_csv(tmp_path / "run" / "eval_steps.csv")
    assert sorted(set(steps["episode"])) == [1.0, 2.0, 3.0]
    assert len(steps["step"]) == sum(read_csv(tmp_path / "run" / "eval.csv")["steps"])
    # The step log places the policy's box and the truth in the same image: in tracker mode (the
    # camera's own tracker) the box is on the intruder, so the two centres agree.
    gaps = [math.hypot(bx - tx, by - ty) for bx, by, tx, ty, seen in
            zip(steps["box_cx"], steps["box_cy"], steps["true_cx"], steps["true_cy"], steps["in_view"])
            if seen == 1.0 and math.isfinite(tx)]
    assert len(gaps) > 100 and sorted(gaps)[len(gaps) // 2] < 0.03, sorted(gaps)[len(gaps) // 2]
    # ... and the action flown on each step: normalised, and the PID turns towards an off-centre box
    for name in ("act_forward", "act_lateral", "act_vertical", "act_yaw"):
        assert len(steps[name]) == len(steps["step"]) and all(-1.0 <= v <= 1.0 for v in steps[name]), name
    turns = [(yaw, bx) for yaw, bx, seen in zip(steps["act_yaw"], steps["box_cx"], steps["in_view"])
             if seen == 1.0 and abs(bx - 0.5) > 0.05]
    assert turns and all(yaw * (bx - 0.5) > 0 for yaw, bx in turns)
    # ... and the chaser's attitude: the heading moves the way the yaw command turns it
    moves = [(math.remainder(b - a, 360.0), cmd) for a, b, cmd, ea, eb in
             zip(steps["chaser_yaw_deg"], steps["chaser_yaw_deg"][1:], steps["act_yaw"], steps["episode"],
                 steps["episode"][1:]) if ea == eb and abs(cmd) > 0.3]
    assert moves and sum(turn * cmd > 0 for turn, cmd in moves) > 0.8 * len(moves)
    assert all(-45.0 < p < 45.0 for p in steps["chaser_pitch_deg"] if math.isfinite(p))
    assert main(["eval", "--connect", "udpin:127.0.0.1:1", *common, "--workers", "2"]) == 2
    # --only re-flies one episode of the seed, bit for bit as it flew among the others.
    only = tmp_path / "only.json"
    assert main(["eval", "-I", str(n), *common, "--only", "3", "--json", str(only),
                 "--out", str(tmp_path / "one")]) == 0
    assert json.loads(only.read_text())["only"] == [3] and json.loads(only.read_text())["episodes"] == 1
    every, one = read_csv(tmp_path / "run" / "eval.csv"), read_csv(tmp_path / "one" / "eval.csv")
    third = every["episode"].index(3.0)
    assert one["episode"] == [3.0]
    assert [one[k][0] for k in ("steps", "total_reward", "mean_distance_m")] == \
        [every[k][third] for k in ("steps", "total_reward", "mean_distance_m")]
