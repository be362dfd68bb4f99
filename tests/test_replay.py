"""``chase replay``: the run-folder pieces on synthetic steps, bad input, and whole replays against the
kinematic lockstep peer over real UDP (``--connect``). The real-SITL replay is in test_replay_sitl.py."""

from __future__ import annotations

import argparse
import csv
import json
import logging
import math
import socket
import threading
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
from pymavlink import mavutil

from fake_lockstep_sim import FakeLockstepSim

from chase.cli import main
from chase.replay import BadInput, ReplayConfig, format_table, prepare
from chase.replay_plots import draw_replay_plots
from chase.run_folder import (STEP_COLUMNS, StepLog, StepRecord, columns_of, compute_metrics, default_run_dir,
                              read_steps)
from chase.video import InsetMap, ReplayVideo

ARTEFACTS = ("steps.csv", "metrics.json", "trajectories.png", "timeseries.png", "camera.mp4")


# -- helpers --------------------------------------------------------------------------------------
def synthetic_records(n: int = 120, lost: tuple[int, int] = (40, 60), touch: tuple[int, int] = (80, 83),
                      period: float = 0.1) -> list[StepRecord]:
    """A chaser following an intruder on a circle; out of view over ``lost``, within 0.5 m over ``touch``."""
    out = []
    for k in range(n):
        t = (k + 1) * period
        intr = (10 * math.cos(t / 5), 10 * math.sin(t / 5), -10.0)
        gap = 0.3 if touch[0] <= k < touch[1] else 3.0 + math.sin(t)
        chas = (intr[0] - gap, intr[1], -10.0)
        seen = not (lost[0] <= k < lost[1])
        box = (0.45 + 0.01 * math.sin(t), 0.45, 0.55, 0.52) if seen else None
        cx, cy = (box[0] + box[2]) / 2 if box else 0, (box[1] + box[3]) / 2 if box else 0
        centring = math.hypot(cx - 0.5, cy - 0.5) / math.sqrt(0.5) if box else None
        out.append(StepRecord(k + 1, t, chas, 0.1 * k, intr, -0.2, gap, box, centring,
                              align=4.0 if seen else 0.0, track=3.0 if seen else 0.0,
                              penalty=-100.0 if gap < 0.5 else 0.0,
                              reward=(7.0 if seen else 0.0) + (-100.0 if gap < 0.5 else 0.0), evading=k > 100))
    return out


def _csv_rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def recompute_from_csv(path: Path, period: float) -> dict:
    """The metrics, independently of chase.run_folder, straight from the CSV text."""
    rows = _csv_rows(path)
    fl = lambda s: float(s) if s != "" else math.nan  # noqa: E731
    in_view = [r["in_view"] == "1" for r in rows]
    dist = [fl(r["distance_m"]) for r in rows if r["distance_m"] != ""]
    centring = [fl(r["centring_error"]) for r, v in zip(rows, in_view) if v]
    longest = run = 0
    for v in in_view:
        run = 0 if v else run + 1
        longest = max(longest, run)
    close = [r["distance_m"] != "" and float(r["distance_m"]) < 0.5 for r in rows]
    return {
        "steps": len(rows),
        "time_in_view_s": sum(in_view) * period,
        "mean_centring_error": sum(centring) / len(centring) if centring else None,
        "mean_distance_m": sum(dist) / len(dist),
        "min_distance_m": min(dist),
        "collision_steps": sum(close),
        "collisions": sum(1 for i, c in enumerate(close) if c and (i == 0 or not close[i - 1])),
        "longest_out_of_view_steps": longest,
        "total_reward": sum(fl(r["reward"]) for r in rows),
    }


def assert_metrics_match_csv(metrics: dict, csv_path: Path, period: float) -> None:
    expected = recompute_from_csv(csv_path, period)
    for key, value in expected.items():
        if value is None:
            assert metrics[key] is None, key
        else:
            assert metrics[key] == pytest.approx(value, rel=1e-9, abs=1e-9), key
    assert metrics["tracked"] == (expected["longest_out_of_view_steps"] < 50 and metrics["failure"] is None
                                  and metrics["steps"] >= metrics["planned_steps"] and expected["time_in_view_s"] > 0)


def count_frames(path: Path) -> tuple[int, tuple[int, int]]:
    cap = cv2.VideoCapture(str(path))
    n, shape = 0, (0, 0)
    while True:
        ok, frame = cap.read()
        if not ok:
            break
        n, shape = n + 1, frame.shape[:2]
    cap.release()
    return n, shape


def tlog_messages(path: Path) -> list:
    m = mavutil.mavlink_connection(str(path))
    msgs = []
    while (msg := m.recv_match()) is not None:
        msgs.append(msg)
    return msgs


# -- run folder, metrics, video, plots on synthetic data ------------------------------------------
def test_metrics_from_synthetic_steps() -> None:
    cols = columns_of(synthetic_records())
    m = compute_metrics(cols, 0.1, planned_steps=120)
    assert m["steps"] == 120 and m["longest_out_of_view_steps"] == 20 and m["tracked"]
    assert m["time_in_view_s"] == pytest.approx(10.0) and m["in_view_fraction"] == pytest.approx(100 / 120)
    assert m["collisions"] == 1 and m["collision_steps"] == 3 and m["min_distance_m"] == pytest.approx(0.3)
    assert m["evading_fraction"] == pytest.approx(19 / 120)
    # 50 steps out of view in a row = lost; fewer steps than planned or a failure = not tracked
    assert not compute_metrics(columns_of(synthetic_records(lost=(10, 60))), 0.1, planned_steps=120)["tracked"]
    assert compute_metrics(columns_of(synthetic_records(lost=(10, 59))), 0.1, planned_steps=120)["tracked"]
    assert not compute_metrics(cols, 0.1, planned_steps=121)["tracked"]
    assert not compute_metrics(cols, 0.1, planned_steps=120, failure="vehicle disarmed")["tracked"]
    assert not compute_metrics(columns_of(synthetic_records(30, lost=(0, 30))), 0.1, planned_steps=30)["tracked"]


def test_step_log_round_trip_and_metrics_match_csv(tmp_path: Path) -> None:
    records = synthetic_records()
    with StepLog(tmp_path / "steps.csv") as log_:
        for r in records:
            log_.write(r)
    header = next(csv.reader(open(tmp_path / "steps.csv")))
    assert tuple(header) == STEP_COLUMNS
    cols = read_steps(tmp_path / "steps.csv")
    metrics = compute_metrics(cols, 0.1, planned_steps=120)
    assert_metrics_match_csv(metrics, tmp_path / "steps.csv", 0.1)
    assert cols["chaser_yaw_deg"][10] == pytest.approx(math.degrees(1.0), rel=1e-5)
    assert math.isnan(cols["box_x0"][45]) and cols["in_view"][45] == 0


def test_video_synthetic_and_camera_frames(tmp_path: Path) -> None:
    records = synthetic_records(30)
    with ReplayVideo(tmp_path / "synthetic.mp4") as v:
        for r in records:
            v.add(r, None, synthetic=True)
    assert v.synthetic_frames == 30
    n, (h, w) = count_frames(tmp_path / "synthetic.mp4")
    assert n == 30 and (w, h) == (640, 480)

    rgb = np.zeros((120, 160, 3), np.uint8)
    rgb[..., 2] = 200  # blue sky in RGB
    with ReplayVideo(tmp_path / "camera.mp4") as v:
        for k, r in enumerate(records):
            v.add(r, rgb if k % 3 == 0 else None)  # frames slower than steps: the last one repeats
    assert v.synthetic_frames == 0
    n, (h, w) = count_frames(tmp_path / "camera.mp4")
    assert n == 30 and (w, h) == (640, 480)
    cap = cv2.VideoCapture(str(tmp_path / "camera.mp4"))
    ok, frame = cap.read()
    assert ok and frame[300, 100, 0] > 150  # blue survived RGB -> BGR (lower left: no HUD, no inset)


def test_inset_map_draws_both_tracks() -> None:
    m = InsetMap(100)
    for k in range(20):
        m.add((k * 1.0, 0.0), (k * 1.0 + 5, 2.0))
    img = m.draw()
    green = (img[..., 1] > 150) & (img[..., 2] < 100)
    red = (img[..., 2] > 150) & (img[..., 1] < 100)
    assert green.sum() > 10 and red.sum() > 10


def test_plots_written(tmp_path: Path) -> None:
    written = draw_replay_plots(tmp_path, columns_of(synthetic_records()), "synthetic")
    assert [p.name for p in written] == ["trajectories.png", "timeseries.png"]
    assert all(p.stat().st_size > 10_000 for p in written)


def test_table_is_aligned() -> None:
    rows = [{"mission": "zigzag", "seed": 2, "tracked": True, "time_in_view_s": 80.0, "in_view_fraction": 0.9,
             "mean_centring_error": 0.1, "mean_distance_m": 3.2, "min_distance_m": 1.0, "collisions": 0,
             "steps": 900, "total_reward": 1234.5, "wall_s": 60.0},
            {"mission": "paper", "seed": 0, "error": "RuntimeError: SITL exited"}]
    lines = format_table(rows).splitlines()
    assert len(lines) == 4 and len({len(x) for x in lines}) == 1
    assert "ERROR" in lines[3] and lines[3].split()[0] == "paper"


def test_default_run_dir_names_policy_checkpoints_by_stem() -> None:
    d = default_run_dir("zigzag", "runs/x/ckpt_100.pt", 3)
    assert d.name.startswith("replay-zigzag-ckpt_100-3-") and d.parent == Path("runs")


# -- bad input: before anything starts --------------------------------------------------------------
def test_unknown_mission_is_a_clear_error(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    with pytest.raises(BadInput, match="no such mission file or library mission"):
        prepare(ReplayConfig(mission="no_such_mission"))
    with caplog.at_level(logging.ERROR):
        rc = main(["replay", "no_such_mission", "--policy", "pid", "--out", str(tmp_path / "run")])
    assert rc == 2 and "no_such_mission" in caplog.text and "library: " in caplog.text
    assert not (tmp_path / "run").exists()


def test_invalid_mission_file_names_file_line_and_field(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: bad\nduration_s: 30\nlegs:\n  - {type: hover, duration_s: 5, sped: 3}\n")
    with caplog.at_level(logging.ERROR):
        rc = main(["replay", str(bad), "--policy", "pid", "--out", str(tmp_path / "run")])
    assert rc == 2 and f"{bad}:4" in caplog.text and "sped" in caplog.text
    assert not (tmp_path / "run").exists()


def test_bad_policy_and_arguments(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    with caplog.at_level(logging.ERROR):
        assert main(["replay", "zigzag", "--policy", str(tmp_path / "missing.pt")]) == 2
        assert main(["replay", "--policy", "pid"]) == 2
        assert main(["replay", "zigzag", "--all", "--policy", "pid"]) == 2
        assert main(["replay", "zigzag", "--policy", "pid", "--duration", "-1"]) == 2
    assert "missing.pt" in caplog.text and "--all" in caplog.text


def test_prepare_defaults_to_the_mission_seed_and_duration() -> None:
    prep = prepare(ReplayConfig(mission="zigzag", policy="pid"))
    assert prep.seed == prep.mission.seed == 2 and prep.steps == 900
    assert prep.run_dir.name.startswith("replay-zigzag-pid-2-")
    assert prepare(ReplayConfig(mission="missions/zigzag.yaml", seed=7, duration_s=2.05)).steps == 21


# -- whole replays against the kinematic lockstep peer ----------------------------------------------
def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _replay_against_fake(out: Path, *extra: str) -> int:
    port = _free_port()
    sims: list[FakeLockstepSim] = []

    def start() -> None:  # the agent binds the port first, as it does before starting a SITL
        time.sleep(0.3)
        sims.append(FakeLockstepSim(port).start())

    threading.Thread(target=start, daemon=True).start()
    try:
        return main(["replay", "straight_line", "--policy", "pid", "--connect", f"udpin:127.0.0.1:{port}",
                     "--duration", "4", "--out", str(out), "--no-progress", *extra])
    finally:
        for sim in sims:
            sim.close()


def test_replay_writes_every_artefact(tmp_path: Path) -> None:
    out = tmp_path / "run"
    assert _replay_against_fake(out) == 0
    for name in ARTEFACTS + ("agent.tlog",):
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["steps"] == metrics["planned_steps"] == 40 and metrics["mission"] == "straight_line"
    assert metrics["policy"] == "pid" and metrics["seed"] == 1 and metrics["video"].startswith("synthetic")
    assert_metrics_match_csv(metrics, out / "steps.csv", 0.1)
    assert count_frames(out / "camera.mp4")[0] == 40
    types = {m.get_type() for m in tlog_messages(out / "agent.tlog")}
    assert {"HEARTBEAT", "LOCAL_POSITION_NED", "CAMERA_TRACKING_IMAGE_STATUS", "COMMAND_ACK"} <= types


def test_replay_is_deterministic_for_a_seed(tmp_path: Path) -> None:
    assert _replay_against_fake(tmp_path / "a", "--seed", "5", "--no-video") == 0
    assert _replay_against_fake(tmp_path / "b", "--seed", "5", "--no-video") == 0
    assert _replay_against_fake(tmp_path / "c", "--seed", "6", "--no-video") == 0
    a, b, c = ((tmp_path / x / "steps.csv").read_text() for x in "abc")
    assert a == b and a != c


class DarkBlobDetector:
    """The test peer draws the intruder as a dark rectangle on a blue sky: threshold it."""

    def __init__(self, *args: object, **kwargs: object) -> None:
        pass

    def detect(self, image: np.ndarray) -> list:
        from agent.vision.types import Detection

        mask = (image.max(axis=2) < 80).astype(np.uint8)
        x, y, w, h = cv2.boundingRect(mask)
        return [Detection((float(x), float(y), float(x + w), float(y + h)), 0.9)] if w and h else []


def test_replay_with_camera_frames_records_them(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import agent.vision.cnn_detector as cnn

    weights = tmp_path / "stub.onnx"
    weights.write_bytes(b"stub")  # replay checks the weights exist; the stub detector never reads them
    monkeypatch.setattr(cnn, "detector_pair", lambda *a, **k: (DarkBlobDetector(), None))
    out = tmp_path / "run"
    assert _replay_against_fake(out, "--camera", "frames", "--detector", str(weights)) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["camera"] == "frames" and metrics["camera_frames"] > 20 and metrics["video"] == "camera frames"
    assert metrics["time_in_view_s"] > 2.0
    assert_metrics_match_csv(metrics, out / "steps.csv", 0.1)
    cap = cv2.VideoCapture(str(out / "camera.mp4"))
    frames = []
    while (got := cap.read())[0]:
        frames.append(got[1])
    assert len(frames) == 40
    # the fake's sky is BGR (200, 160, 90): the video shows the camera, not the synthetic background
    assert frames[-1][400, 100, 0] > 150


def test_replay_all_prints_one_table_and_writes_a_summary(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    from chase.replay import run_all

    port = _free_port()
    sim = FakeLockstepSim(port)
    cfg = ReplayConfig(policy="pid", connect=f"udpin:127.0.0.1:{port}", duration_s=1.0, out=tmp_path / "all",
                       video=False, progress=False)
    threading.Timer(0.3, sim.start).start()
    try:
        code, rows, out_dir = run_all(cfg, names=["straight_line", "zigzag"])
    finally:
        sim.close()
    assert code == 0 and out_dir == tmp_path / "all"
    assert [r["mission"] for r in rows] == ["straight_line", "zigzag"] and [r["seed"] for r in rows] == [1, 2]
    summary = json.loads((out_dir / "summary.json").read_text())
    assert [r["steps"] for r in summary] == [10, 10]
    assert len(_csv_rows(out_dir / "summary.csv")) == 2
    for r in rows:
        assert (Path(r["run_dir"]) / "metrics.json").is_file()
    table = format_table(rows).splitlines()
    assert table[2].startswith("straight_line") and table[3].startswith("zigzag")


def test_replay_all_checks_every_mission_first(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from chase import replay

    def boom(*a: object, **k: object) -> None:
        raise AssertionError("nothing may start before every mission is validated")

    monkeypatch.setattr(replay, "run_replay", boom)
    with pytest.raises(BadInput, match="no such mission"):
        replay.run_all(ReplayConfig(policy="pid", out=tmp_path / "all"), names=["zigzag", "nope"])
    assert not (tmp_path / "all").exists()


def test_command_line_exit_status_and_message(tmp_path: Path) -> None:
    import subprocess
    import sys

    proc = subprocess.run([sys.executable, "-m", "chase", "replay", "no_such_mission", "--policy", "pid"],
                          capture_output=True, text=True, timeout=120, cwd=tmp_path,
                          env={**__import__("os").environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])})
    assert proc.returncode == 2 and "no such mission file or library mission" in proc.stderr
    assert not (tmp_path / "runs").exists()


def test_the_camera_pitch_reaches_the_sitl_the_ground_truth_and_the_run_folder(tmp_path: Path) -> None:
    from agent.sitl_process import SitlOptions, SitlProcess
    from chase.replay import _env_args, _env_config

    prep = prepare(ReplayConfig(mission="zigzag", policy="pid", camera_pitch_deg=15.0, out=tmp_path / "p"))
    args = _env_args(prep)
    assert args.camera_pitch == 15.0 and _env_config(prep, None).camera_mount_pitch_deg == 15.0
    cmd = SitlProcess(SitlOptions(camera_pitch_deg=args.camera_pitch)).command()
    assert cmd[cmd.index("--camera-pitch") + 1] == "15"
    assert _env_config(prepare(ReplayConfig(mission="zigzag", policy="pid")), None).camera_mount_pitch_deg == 0.0

    out = tmp_path / "run"
    assert _replay_against_fake(out, "--camera-pitch", "15", "--no-video", "--aim-offset", "0.1",
                                "--pid-gain", "yaw_kp=0.7") == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert (metrics["camera_pitch_deg"], metrics["aim_offset"], metrics["approach_brake"]) == (15.0, 0.1, 0.0)
    assert metrics["search"] == "policy"
    for bad in ("91", "nan", "up"):
        with pytest.raises(SystemExit):
            main(["replay", "zigzag", "--policy", "pid", "--camera-pitch", bad])
    with pytest.raises(SystemExit):
        main(["replay", "zigzag", "--policy", "pid", "--min-altitude", "-1"])


def test_the_policy_options_reach_the_policy_and_a_tilt_it_was_trained_with_is_not_warned_of(
        tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    import torch

    from agent.aim_offset import AimOffset
    from agent.approach_brake import ApproachBrake
    from agent.policy import SHIPPED_WEIGHTS
    from chase.replay import load_replay_policy

    ckpt = torch.load(SHIPPED_WEIGHTS, map_location="cpu", weights_only=False)
    ckpt["metadata"]["camera_pitch_deg"] = 15.0  # as chase train --camera-pitch 15 writes it
    tilted = tmp_path / "tilted.pt"
    torch.save(ckpt, tilted)
    with caplog.at_level(logging.WARNING, logger="agent.config"):
        load_replay_policy(ReplayConfig(policy=str(tilted), camera_pitch_deg=15.0))
        assert not caplog.records  # flown with the tilt it was trained with
        load_replay_policy(ReplayConfig(policy=str(tilted)))
        assert len(caplog.records) == 1 and "trained with the camera tilted 15 deg and flies with 0 deg" in caplog.text

    plain, _ = load_replay_policy(ReplayConfig(policy="shipped"))
    assert not isinstance(plain, (AimOffset, ApproachBrake))
    wrapped, _ = load_replay_policy(ReplayConfig(policy="shipped", aim_offset=0.15, approach_brake=3.0))
    assert isinstance(wrapped, (AimOffset, ApproachBrake)) and type(wrapped) is not type(plain)
    pid, _ = load_replay_policy(ReplayConfig(policy="pid", control_period_s=0.05, pid_gains=(("yaw_kp", 1.5),)))
    assert pid.gains.yaw_kp == 1.5 and pid.gains.dt == 0.05
    from agent.pid_search import PidSearch

    searching, _ = load_replay_policy(ReplayConfig(policy="shipped", search="pid", control_period_s=0.05,
                                                   pid_gains=(("search_yaw", 0.8),)))
    assert isinstance(searching, PidSearch) and searching.pid.gains.search_yaw == 0.8
    assert searching.pid.gains.dt == 0.05 and searching.pid.gains.search_keep_direction  # SEARCH_MEMORY
    from chase.replay import add_arguments, config_from_args

    parser = argparse.ArgumentParser()
    add_arguments(parser)
    assert config_from_args(parser.parse_args(["zigzag", "--search", "pid"])).search == "pid"
    assert config_from_args(parser.parse_args(["zigzag"])).search == "policy"
    with pytest.raises(SystemExit):
        main(["replay", "zigzag", "--policy", "pid", "--aim-offset", "0.9"])
