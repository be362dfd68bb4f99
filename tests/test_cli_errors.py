"""A run that cannot go on says why in one line and exits non-zero, without a traceback: a vehicle
that never answers, a SITL that dies at boot, a missing dataset. (`-vv` keeps the traceback.)"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from agent.sitl_process import udp_port
from tests.sitl_helpers import free_instance


def _chase(*argv: str, timeout_s: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "chase", *argv], capture_output=True, text=True, timeout=timeout_s)


def test_eval_against_a_silent_url_gives_up_after_the_heartbeat_timeout() -> None:
    port = udp_port(free_instance())  # nothing sends there
    done = _chase("eval", "--connect", f"udpin:127.0.0.1:{port}", "--episodes", "1", "--heartbeat-timeout", "1",
                  "--no-progress")
    assert done.returncode == 1
    assert f"chase eval: no heartbeat from an ArduPilot copter autopilot on udpin:127.0.0.1:{port} within 1 s" \
        in done.stderr
    assert "Traceback" not in done.stderr


def test_a_heartbeat_timeout_that_is_not_a_positive_time_is_refused() -> None:
    done = _chase("eval", "--connect", "udpin:127.0.0.1:14550", "--heartbeat-timeout", "nan")
    assert done.returncode == 2
    assert "heartbeat timeout must be finite" in done.stderr


def test_a_sitl_that_exits_at_boot_is_reported_with_its_own_words(tmp_path: Path) -> None:
    done = _chase("eval", "--policy", "pid", "--episodes", "1", "-I", str(free_instance()), "--sitl-arg=--bogus",
                  "--heartbeat-timeout", "20", "--out", str(tmp_path / "run"), "--no-progress")
    assert done.returncode == 1
    assert "chase eval: SITL exited with code 2" in done.stderr
    assert "unrecognized arguments: --bogus" in done.stderr  # the SITL's own complaint, from its log
    assert "Traceback" not in done.stderr


def test_a_missing_dataset_is_named_and_verbose_mode_keeps_the_traceback(tmp_path: Path) -> None:
    missing = tmp_path / "no-such-set"
    done = _chase("detector", "eval", "--data", str(missing))
    assert done.returncode == 1
    assert f"no images/train, images/val or images/test in {missing}" in done.stderr
    assert "Traceback" not in done.stderr
    verbose = _chase("-vv", "detector", "eval", "--data", str(missing))
    assert verbose.returncode == 1 and "Traceback" in verbose.stderr


def test_replay_against_a_silent_url_gives_up_after_the_heartbeat_timeout(tmp_path: Path) -> None:
    port = udp_port(free_instance())
    done = _chase("replay", "zigzag", "--connect", f"udpin:127.0.0.1:{port}", "--heartbeat-timeout", "1",
                  "--no-progress", "--out", str(tmp_path / "run"))
    assert done.returncode == 1
    assert f"no heartbeat from an ArduPilot copter autopilot on udpin:127.0.0.1:{port} within 1 s" in done.stderr
    assert "Traceback" not in done.stderr
