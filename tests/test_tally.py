"""`chase tally`: chunked evaluations merged by episode, the Wilson interval, the paired sign test."""

from __future__ import annotations

import json

import pytest

from agent.evaluate import EpisodeResult
from agent.logging_utils import EVAL_COLUMNS, EVAL_CSV, CsvLogger
from chase.cli import main
from chase.tally import TallyError, compare, merge_runs, sign_test_p, summarise, wilson_interval


def _result(tracked: bool, truly_lost: bool = False, out_every: int = 0, distance: float = 8.0,
            collision_steps: int = 0) -> EpisodeResult:
    """An episode as ``chase eval`` ends one: 750 steps, or lost at 300 (its own box lost); the
    intruder truly out of view for 60 steps in a row (``truly_lost``) or on every ``out_every``-th step."""
    r = EpisodeResult(seed=0, steps=750 if tracked else 300, truncated=tracked, lost=not tracked,
                      collision_steps=collision_steps, distances=[distance])
    for k in range(r.steps):
        r.count_truth(not (truly_lost and 100 <= k < 160) and not (out_every and k % out_every == 0))
    return r


def _write_run(folder, results: dict[int, EpisodeResult]):
    """An eval.csv written by the writer ``chase eval --out`` uses."""
    with CsvLogger(folder / EVAL_CSV, EVAL_COLUMNS) as out:
        for episode, res in results.items():
            out.write(res.row(episode, wall_s=1.0))
    return folder


def test_the_interval_and_the_sign_test_against_hand_computed_values() -> None:
    low, high = wilson_interval(462, 500)  # the README's 1-500 figure
    assert (round(low, 3), round(high, 3)) == (0.897, 0.944)
    assert wilson_interval(0, 10)[0] == 0.0 and wilson_interval(10, 10)[1] == pytest.approx(1.0)
    assert wilson_interval(0, 10)[1] == pytest.approx(0.2775, abs=1e-4)  # (z^2/n)/(1 + z^2/n), z = 1.96
    assert sign_test_p(2, 8) == pytest.approx(2 * (1 + 10 + 45) / 1024)  # 0.109
    assert sign_test_p(18, 2) == pytest.approx(2 * (1 + 20 + 190) / 2 ** 20)
    assert sign_test_p(0, 0) == 1.0 and sign_test_p(5, 5) == 1.0
    with pytest.raises(ValueError):
        wilson_interval(3, 2)


def test_chunks_merge_into_one_summary_counted_by_the_truth(tmp_path) -> None:
    first = _write_run(tmp_path / "a1", {1: _result(True), 2: _result(False), 3: _result(True, truly_lost=True)})
    second = _write_run(tmp_path / "a2", {4: _result(True, distance=10.0, collision_steps=3), 5: _result(True)})
    s = summarise(merge_runs([first, second]))
    assert s["episodes"] == 5 and s["episode_list"] == "1-5"
    # episode 3 kept its own box (tracked) but the intruder was truly out of view for 60 steps in a row
    assert (s["tracked"], s["tracked_truth"], s["counted_by"]) == (4, 3, "ground truth")
    assert s["lost_episodes"] == [2, 3]
    assert s["tracked_wilson95"] == list(wilson_interval(3, 5))
    assert s["mean_distance_m"] == pytest.approx((4 * 8.0 + 10.0) / 5)
    assert (s["collisions"], s["collision_steps"]) == (1, 3)


def test_an_episode_in_two_chunks_is_refused_unless_the_later_wins(tmp_path) -> None:
    first = _write_run(tmp_path / "pass1", {1: _result(True), 2: _result(False)})
    again = _write_run(tmp_path / "reflown", {2: _result(True)})
    with pytest.raises(TallyError, match="episode 2 is in both"):
        merge_runs([first, again])
    assert summarise(merge_runs([first, again], later_wins=True))["tracked_truth"] == 2


def test_two_sets_are_paired_by_episode(tmp_path) -> None:
    policy = _write_run(tmp_path / "policy", {k: _result(k != 3) for k in range(1, 11)})
    pid = _write_run(tmp_path / "pid", {k: _result(k in (1, 2, 3), out_every=5 if k <= 3 else 0) for k in range(1, 13)})
    c = compare(merge_runs([policy]), merge_runs([pid]))
    assert c["paired_episodes"] == 10  # the pid's 11 and 12 have no partner
    assert (c["tracked_a"], c["tracked_b"]) == (9, 3)
    assert c["only_a"] == [4, 5, 6, 7, 8, 9, 10] and c["only_b"] == [3]
    assert c["sign_test_p"] == pytest.approx(sign_test_p(7, 1))
    # truly in view: the pid's episodes 1-3 saw it on 4 steps of 5, all the others on every step
    assert c["true_in_view_diff"] == pytest.approx(3 * 0.2 / 10)
    assert c["true_in_view_diff_se"] == pytest.approx(0.2 * (3 * 7 / 10 / 9) ** 0.5 / 10 ** 0.5)

def test_the_command_prints_and_writes_json_and_says_what_is_wrong(tmp_path, capsys, caplog) -> None:
    a = _write_run(tmp_path / "a", {1: _result(True), 2: _result(False)})
    b = _write_run(tmp_path / "b", {1: _result(False), 2: _result(False)})
    assert main(["tally", str(a), "--against", str(b / EVAL_CSV), "--json", str(tmp_path / "t.json")]) == 0
    printed = capsys.readouterr().out
    assert "1/2 = 50.0%" in printed and "only A 1, only B 0" in printed
    written = json.loads((tmp_path / "t.json").read_text())
    assert written["paired"]["only_a"] == [1] and written["b"]["tracked_truth"] == 0

    assert main(["tally", str(tmp_path / "nowhere")]) == 1
    assert "no eval.csv" in caplog.text
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / EVAL_CSV).write_text("episode,steps\n1,750\n")
    assert main(["tally", str(tmp_path / "bad")]) == 1
    assert "lacks the columns" in caplog.text
    assert main(["tally", str(a), "--against", str(_write_run(tmp_path / "c", {7: _result(True)}))]) == 1
    assert "share no episode" in caplog.text
