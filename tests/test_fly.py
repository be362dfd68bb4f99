"""`chase fly` refuses to start, and says why, when the vehicle is not in a flyable state; with
`--video` it takes its frames from a video file (agent.video) and refuses one that gives none."""

from __future__ import annotations

import logging
import socket

import cv2
import numpy as np
import pytest

from fake_copter import FakeCopter
from video_helpers import red_frames, write_video

from chase.cli import main


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _fly(port: int, *extra: str) -> int:
    return main(["fly", "--connect", f"udpin:127.0.0.1:{port}", "--policy", "pid", "--heartbeat-timeout", "2",
                 "--position-timeout", "1", "--camera-timeout", "1", "--arm-timeout", "1", "--duration", "0.5",
                 *extra])


def _refusal(caplog) -> str:
    return " ".join(r.getMessage() for r in caplog.records if r.levelno >= logging.ERROR)


def test_refuses_without_heartbeat(caplog) -> None:
    assert _fly(_free_port(), "--heartbeat-timeout", "0.5") == 2
    assert "no heartbeat from an ArduPilot copter" in _refusal(caplog)


@pytest.mark.parametrize(
    ("copter", "extra", "reason"),
    [
        ({"has_position": False}, (), "no position estimate"),
        ({"mode": 5}, ("--no-mode-change",), "LOITER, not GUIDED, and --no-mode-change"),
        ({}, ("--no-arm",), "disarmed and --no-arm"),
        ({"camera": False}, (), "no CAMERA_TRACKING_IMAGE_STATUS"),
        ({"prearm_failure": "GPS 1: Bad fix"}, (), "would not arm.*PreArm: GPS 1: Bad fix"),
    ],
)
def test_refuses_unflyable_vehicle_and_says_why(caplog, copter, extra, reason) -> None:
    port = _free_port()
    fake = FakeCopter(port, **copter).start()
    try:
        assert _fly(port, *extra) == 2
    finally:
        fake.close()
    import re

    text = _refusal(caplog)
    assert "refusing to fly" in text and re.search(reason, text), text
    assert 22 not in fake.commands  # never told to take off


def test_flyable_vehicle_takes_off_and_chases(caplog) -> None:
    port = _free_port()
    fake = FakeCopter(port).start()
    try:
        assert _fly(port) == 0
    finally:
        fake.close()
    assert fake.armed and 22 in fake.commands


def test_vision_source_refuses_without_frames_or_with_an_impossible_camera(caplog) -> None:
    port = _free_port()
    fake = FakeCopter(port).start()  # sends tracker reports, never an image
    try:
        assert _fly(port, "--source", "vision", "--camera-hfov", "70", "--camera-mount-pitch", "10") == 2
        assert "refusing to fly" in _refusal(caplog) and "frame" in _refusal(caplog)
        caplog.clear()
        assert _fly(port, "--source", "vision", "--camera-hfov", "0") == 2
        assert "camera hfov must be in 1..179 deg" in _refusal(caplog)
    finally:
        fake.close()
    assert 22 not in fake.commands


def test_a_negative_or_non_finite_altitude_floor_is_refused_before_connecting(capsys) -> None:
    for bad in ("-1", "nan"):
        with pytest.raises(SystemExit) as exc:
            _fly(_free_port(), "--min-altitude", bad)
        assert exc.value.code == 2
        assert "--min-altitude" in capsys.readouterr().err


def test_the_shipped_policy_flies_with_the_pid_searching(caplog) -> None:
    port = _free_port()
    fake = FakeCopter(port).start()
    try:
        with caplog.at_level(logging.INFO, logger="agent.fly"):
            assert main(["fly", "--connect", f"udpin:127.0.0.1:{port}", "--policy", "shipped", "--search", "pid",
                         "--heartbeat-timeout", "2", "--position-timeout", "1", "--arm-timeout", "1",
                         "--duration", "0.5"]) == 0
    finally:
        fake.close()
    text = caplog.text
    assert "the PID searching" in text and "the PID searched on" in text
    with pytest.raises(SystemExit):
        main(["fly", "--connect", f"udpin:127.0.0.1:{port}", "--search", "sweep"])


def test_the_camera_aspect_parses_and_a_bad_one_is_refused_before_connecting(capsys) -> None:
    from agent.config import aspect_arg

    assert aspect_arg("16:9") == pytest.approx(16 / 9) and aspect_arg("1.5") == 1.5
    for bad in ("16:0", "wide", "nan", "0.1"):
        with pytest.raises(SystemExit) as exc:
            _fly(_free_port(), "--level-box", "--camera-aspect", bad)
        assert exc.value.code == 2
        assert "camera aspect" in capsys.readouterr().err


def test_fly_flies_with_the_level_box_of_a_16_9_tracker_camera() -> None:
    port = _free_port()
    fake = FakeCopter(port).start()
    try:
        assert _fly(port, "--level-box", "--camera-aspect", "16:9", "--duration", "0.5") == 0
    finally:
        fake.close()


def test_fly_takes_its_frames_from_a_video_file_and_refuses_a_bad_one(tmp_path, caplog) -> None:
    path = write_video(tmp_path / "red.avi", red_frames(30), fps=30.0)
    port = _free_port()
    fake = FakeCopter(port).start()  # a copter with no camera frames of its own
    try:
        with caplog.at_level(logging.INFO):
            assert _fly(port, "--source", "vision", "--video", str(path)) == 0, _refusal(caplog)
        assert fake.armed and 22 in fake.commands
        caplog.clear()
        assert _fly(port, "--video", str(path)) == 2  # frames are for the detector
        assert "needs --source vision" in _refusal(caplog)
        caplog.clear()
        assert _fly(port, "--source", "vision", "--video", str(tmp_path / "none.avi")) == 2
        assert "cannot open video source" in _refusal(caplog)
    finally:
        fake.close()


def test_fly_refuses_a_video_that_gives_no_frame_and_one_that_is_not_a_video(tmp_path, caplog) -> None:
    empty = tmp_path / "empty.avi"  # a container with no frame in it: it opens, and delivers nothing
    writer = cv2.VideoWriter(str(empty), cv2.VideoWriter_fourcc(*"MJPG"), 30.0, (160, 120))
    writer.release()
    not_video = tmp_path / "broken.avi"
    not_video.write_bytes(b"RIFF" + bytes(200))
    port = _free_port()
    fake = FakeCopter(port).start()
    try:
        assert _fly(port, "--source", "vision", "--video", str(empty), "--camera-timeout", "0.5") == 2
        assert "no frames from video source" in _refusal(caplog)
        caplog.clear()
        assert _fly(port, "--source", "vision", "--video", str(not_video)) == 2
        assert "cannot open video source" in _refusal(caplog)
    finally:
        fake.close()
    assert 22 not in fake.commands  # never told to take off


def test_fly_out_writes_the_flights_run_folder(tmp_path) -> None:
    import json

    from pymavlink import mavutil

    from chase.run_folder import STEP_COLUMNS, read_steps

    out = tmp_path / "flight"
    port = _free_port()
    fake = FakeCopter(port).start()
    try:
        assert _fly(port, "--out", str(out), "--duration", "1.0") == 0
    finally:
        fake.close()
    steps = read_steps(out / "steps.csv")
    n = len(steps["step"])
    assert 5 <= n <= 12 and list(steps["step"]) == list(range(1, n + 1))  # 10 Hz for 1 s
    assert tuple(steps) == STEP_COLUMNS
    assert np.isfinite(steps["cmd_forward_mps"]).all() and np.isfinite(steps["cmd_yaw_rate_degs"]).all()
    assert np.isfinite(steps["chaser_n"]).all() and np.all(np.diff(steps["time_s"]) > 0)
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["steps"] == n and metrics["exit_code"] == 0 and metrics["failure"] is None
    assert metrics["mission"] == "flight" and metrics["camera"] == "tracker" and metrics["lockstep"] is False
    for name in ("trajectories.png", "timeseries.png"):
        assert (out / name).stat().st_size > 1000
    video = cv2.VideoCapture(str(out / "camera.mp4"))
    assert int(video.get(cv2.CAP_PROP_FRAME_COUNT)) == n  # one frame per control step
    tlog = mavutil.mavlink_connection(str(out / "agent.tlog"))
    types = set()
    while (msg := tlog.recv_match(blocking=False)) is not None:
        types.add(msg.get_type())
    assert {"HEARTBEAT", "COMMAND_ACK", "CAMERA_TRACKING_IMAGE_STATUS"} <= types, types


def test_fly_out_records_a_refusal_and_a_video_flight(tmp_path) -> None:
    import json

    port = _free_port()
    fake = FakeCopter(port).start()
    path = write_video(tmp_path / "red.avi", red_frames(30), fps=30.0)
    try:
        assert _fly(port, "--out", str(tmp_path / "refused"), "--no-arm") == 2
        assert _fly(port, "--out", str(tmp_path / "video"), "--source", "vision", "--video", str(path)) == 0
        assert _fly(port, "--out", str(tmp_path / "never"), "--video", str(path)) == 2  # refused before connecting
    finally:
        fake.close()
    refused = json.loads((tmp_path / "refused" / "metrics.json").read_text())
    assert refused["exit_code"] == 2 and "disarmed and --no-arm" in refused["failure"] and refused["steps"] == 0
    flown = json.loads((tmp_path / "video" / "metrics.json").read_text())
    assert flown["exit_code"] == 0 and flown["camera_frames"] > 0 and flown["camera"] == "vision"
    assert flown["video_source"] == str(path)
    assert not (tmp_path / "never").exists()  # nothing was flown or connected to: no folder
