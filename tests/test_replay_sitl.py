"""``chase replay`` end to end against the real ``chase sitl`` child (slow: JSBSim, two autopilots)."""

from __future__ import annotations

import json
import random
from pathlib import Path

import pytest

from test_replay import ARTEFACTS, assert_metrics_match_csv, count_frames, tlog_messages

from agent.sitl_process import ports_in_use
from chase.cli import main

pytestmark = pytest.mark.slow


@pytest.fixture(autouse=True)
def _needs_sitl() -> None:
    pytest.importorskip("autopilot_bridge.autopilot", reason="the SITL autopilot has not landed yet")


def _free_instance() -> int:
    """A random instance whose UDP 14550+10N and TCP 5760+10N are free (other engineers test beside us)."""
    for _ in range(50):
        n = random.randint(100, 200)
        if not ports_in_use(n):
            return n
    raise RuntimeError("no free SITL instance")


def _replay(out: Path, *extra: str) -> int:
    return main(["replay", "straight_line", "--policy", "pid", "--duration", "4", "-I", str(_free_instance()),
                 "--out", str(out), "--no-progress", *extra])


def test_sitl_replay_writes_every_artefact(tmp_path: Path) -> None:
    out = tmp_path / "run"
    assert _replay(out) == 0, (out / "sitl.log").read_text()[-2000:] if (out / "sitl.log").exists() else ""
    for name in ARTEFACTS + ("sitl.tlog",):
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["steps"] == 40 and metrics["failure"] is None and metrics["lockstep"]
    assert_metrics_match_csv(metrics, out / "steps.csv", 0.1)
    assert metrics["mean_distance_m"] is not None and metrics["mean_distance_m"] > 1.0
    assert count_frames(out / "camera.mp4")[0] == 40
    msgs = tlog_messages(out / "sitl.tlog")
    sources = {m.get_srcSystem() for m in msgs}
    types = {m.get_type() for m in msgs}
    assert {1, 2} <= sources and {"HEARTBEAT", "LOCAL_POSITION_NED", "COMMAND_ACK"} <= types


def test_sitl_replay_is_deterministic_for_a_seed(tmp_path: Path) -> None:
    assert _replay(tmp_path / "a", "--seed", "3", "--no-video") == 0
    assert _replay(tmp_path / "b", "--seed", "3", "--no-video") == 0
    a, b = ((tmp_path / x / "steps.csv").read_text() for x in "ab")
    assert a == b and len(a.splitlines()) == 41


def test_sitl_replay_in_real_time(tmp_path: Path) -> None:
    import time

    out = tmp_path / "run"
    started = time.monotonic()
    assert _replay(out, "--realtime", "--duration", "3", "--no-video") == 0
    assert time.monotonic() - started >= 3.0  # paced by the wall clock, not lockstep
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["lockstep"] is False and metrics["steps"] == 30 and metrics["failure"] is None
    assert_metrics_match_csv(metrics, out / "steps.csv", 0.1)
    times = [float(line.split(",")[1]) for line in (out / "steps.csv").read_text().splitlines()[1:]]
    assert times == sorted(times) and 2.0 < times[-1] < 4.5  # simulated seconds since the reset
    assert (out / "sitl.tlog").stat().st_size > 0


def test_sitl_replay_video_shows_rendered_camera_frames(tmp_path: Path) -> None:
    """The full vision path: rendered frames over MAVLink, the shipped detector, the PID on its boxes."""
    out = tmp_path / "run"
    assert _replay(out, "--camera", "frames", "--duration", "2") == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["video"] == "camera frames" and metrics["camera_frames"] >= 15
    n, (h, w) = count_frames(out / "camera.mp4")
    assert n == 20 and (w, h) == (640, 480)
    types = {m.get_type() for m in tlog_messages(out / "sitl.tlog")}
    assert {"ENCAPSULATED_DATA", "DATA_TRANSMISSION_HANDSHAKE", "CAMERA_IMAGE_CAPTURED"} <= types
    # the detector saw the intruder the mission starts in front of the chaser (held-out recall ~0.9 at 2-5 m)
    assert metrics["in_view_fraction"] > 0.5, metrics
