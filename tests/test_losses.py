"""`chase losses`: step classes, where and why an episode was lost, occlusion by a real tree of the scene."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from chase.losses import (LOSSES_CSV, LossSettings, OcclusionProbe, analyse, classify_step, exit_edge, loss_cause,
                          loss_start)


def _row(episode: int, step: int, *, in_view: bool = True, box: tuple[float, float] | None = (0.5, 0.5),
         truth: tuple[float, float] | None = (0.5, 0.5), chaser=(0.0, 0.0, -10.0), intruder=(8.0, 0.0, -10.0),
         distance: float = 8.0) -> dict:
    return {"episode": episode, "step": step, "time_s": 0.1 * step, "true_in_view": int(in_view),
            "box_cx": "" if box is None else box[0], "box_cy": "" if box is None else box[1],
            "true_cx": "" if truth is None else truth[0], "true_cy": "" if truth is None else truth[1],
            "chaser_n": chaser[0], "chaser_e": chaser[1], "chaser_d": chaser[2],
            "intruder_n": intruder[0], "intruder_e": intruder[1], "intruder_d": intruder[2], "distance_m": distance}


def test_step_classes_without_occlusion() -> None:
    assert classify_step(_row(1, 1), None) == "on"
    assert classify_step(_row(1, 1, box=(0.7, 0.5)), None) == "clutter"
    assert classify_step(_row(1, 1, box=None), None) == "miss"
    assert classify_step(_row(1, 1, in_view=False, truth=None), None) == "out"
    assert classify_step(_row(1, 1, box=(0.55, 0.55)), None, LossSettings(on_radius=0.05)) == "clutter"


def test_loss_start_and_cause() -> None:
    assert loss_start(["on"] * 10 + ["out"] * 49 + ["on"], 50) is None
    assert loss_start(["on"] * 10 + ["out"] * 50, 50) == 10
    assert loss_cause(["on", "occluded", "on"], 8.0) == "occlusion"
    assert loss_cause(["on"] * 5, 1.0) == "close pass"
    assert loss_cause(["on", "clutter", "clutter", "out", "clutter"], 8.0) == "clutter"
    assert loss_cause(["on", "miss", "miss", "miss", "on"], 8.0) == "miss"
    assert loss_cause(["on"] * 5, 8.0) == "other"


def _tree_between() -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """A chaser and an intruder 8 m either side of the tree nearest home, at its crown's height."""
    from flightsim.render.scene import SceneConfig, build_scene

    trees = build_scene(SceneConfig(seed=0)).trees
    k = int(np.argmin(np.hypot(trees.ne[:, 0], trees.ne[:, 1])))
    n, e = (float(v) for v in trees.ne[k])
    down = float(trees.base_down[k] - 0.4 * trees.height[k])
    u = np.array([n, e]) / np.hypot(n, e)
    return (n - 8 * u[0], e - 8 * u[1], down), (n + 8 * u[0], e + 8 * u[1], down)


def test_the_probe_sees_a_tree_of_the_scene_between_the_drones() -> None:
    probe = OcclusionProbe(scene_seed=0)
    chaser, intruder = _tree_between()
    assert probe.hidden_share(chaser, intruder, 0.0) > 0.9
    assert probe.hidden_share((chaser[0], chaser[1], -60.0), (intruder[0], intruder[1], -60.0), 0.0) == 0.0


def test_an_episode_lost_behind_a_tree_is_called_occlusion_and_written(tmp_path) -> None:
    chaser, intruder = _tree_between()
    rows = [_row(1, k) for k in range(1, 21)]  # on it in the open (the default poses: over home)
    rows += [_row(1, k, box=None, chaser=chaser, intruder=intruder) for k in range(21, 26)]  # hidden
    rows += [_row(1, k, in_view=False, box=None, truth=None) for k in range(26, 80)]  # then gone
    rows += [_row(2, k) for k in range(1, 80)]  # tracked throughout
    rows += [_row(3, k) for k in range(1, 10)] + [_row(3, k, box=None) for k in range(10, 60)]  # box lost, early end
    counts, losses = analyse(rows, OcclusionProbe(0))
    assert counts["occluded"] == 5 and counts["out"] == 54 and counts["miss"] == 50
    assert [(x["episode"], x["kind"], x["cause"]) for x in losses] == [(1, "out of view", "occlusion"),
                                                                     (3, "box lost", "miss")]
    assert losses[0]["lost_at_step"] == 26 and losses[0]["before"].endswith("oHHHHH")
    assert losses[1]["lost_at_step"] == 10
    assert [(x["exit"], x["above_m"]) for x in losses] == [("behind", 0.0), ("in view", 0.0)]

    # the command: a run folder with an eval_steps.csv in, losses.csv out
    with open(tmp_path / "eval_steps.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    from chase.cli import main

    assert main(["losses", str(tmp_path)]) == 0
    assert main(["losses", str(tmp_path)]) == 0  # a second run replaces the file, does not append
    written = list(csv.DictReader(open(tmp_path / LOSSES_CSV)))
    assert [(r["episode"], r["cause"]) for r in written] == [("1", "occlusion"), ("3", "miss")]


def test_the_exit_is_the_edge_the_intruder_crossed_and_the_height_is_kept() -> None:
    assert exit_edge(_row(1, 1, in_view=False, truth=(0.5, -0.2))) == "top"
    assert exit_edge(_row(1, 1, in_view=False, truth=(1.1, 1.4))) == "bottom"  # farther past the bottom
    assert exit_edge(_row(1, 1, in_view=False, truth=(-0.3, 0.5))) == "left"
    assert exit_edge(_row(1, 1, in_view=False, truth=(1.2, 0.5))) == "right"
    assert exit_edge(_row(1, 1, in_view=False, truth=None)) == "behind"
    assert exit_edge(_row(1, 1, in_view=False, truth=(0.5, 0.5))) == "range"  # in the image's directions, too far
    # a pass over a chaser flying 1.5 m below: out by the top, the intruder above
    rows = [_row(1, k, chaser=(0.0, 0.0, -8.5), intruder=(1.0, 0.0, -10.0), distance=1.8) for k in range(1, 11)]
    rows += [_row(1, k, in_view=False, box=None, truth=(0.5, -0.4)) for k in range(11, 61)]
    _, losses = analyse(rows, None)
    assert [(x["exit"], x["above_m"], x["cause"]) for x in losses] == [("top", 1.5, "close pass")]


def test_a_folder_without_the_step_log_is_a_clear_error(tmp_path, caplog) -> None:
    from chase.cli import main

    assert main(["losses", str(tmp_path)]) == 1
    assert "eval_steps.csv" in caplog.text
    with open(tmp_path / "eval_steps.csv", "w") as f:
        f.write("episode,step,in_view\n1,1,1\n")
    assert main(["losses", str(tmp_path)]) == 1
    assert "lacks the columns" in caplog.text
    assert main(["losses", str(tmp_path), "--lost-steps", "0"]) == 2


@pytest.mark.parametrize("value", ["", "nan", "x"])
def test_unreadable_cells_are_not_a_box(value) -> None:
    row = _row(1, 1)
    row["box_cx"] = value
    assert classify_step(row, None) == "miss"


def test_an_endurance_log_is_read_and_its_end_without_a_box_is_a_loss(tmp_path) -> None:
    tracked = [_row(1, k) for k in range(1, 200)]
    assert analyse(tracked, None)[1] == []  # one episode that kept its box to the end: nothing lost
    rows = [_row(1, k) for k in range(1, 150)] + [_row(1, k, box=None) for k in range(150, 200)]
    _, losses = analyse(rows, None)
    assert [(x["episode"], x["kind"], x["lost_at_step"], x["cause"]) for x in losses] == [(1, "box lost", 150, "miss")]

    with open(tmp_path / "endurance_steps.csv", "w", newline="") as f:  # what chase eval --endurance writes
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    from chase.cli import main

    assert main(["losses", str(tmp_path), "--no-progress"]) == 0
    assert [r["lost_at_step"] for r in csv.DictReader(open(tmp_path / LOSSES_CSV))] == ["150"]
