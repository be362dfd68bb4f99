"""MAVProxy (a real ground station) flies ``chase sitl``: mode guided, arm throttle, takeoff 10,
velocity 2 0 0, setyaw; and a mission: wp load, mode auto. Observed through its console output, as
ArduPilot's autotest drives it through a pty (pexpect), waiting for text before each command.

MAVProxy's ``--daemon`` reads no console input at all, so the console runs interactively here.
"""

from __future__ import annotations

import contextlib
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from conftest import free_sitl_instance

pexpect = pytest.importorskip("pexpect")
ROOT = Path(__file__).resolve().parents[1]
MAVPROXY = shutil.which("mavproxy.py")


def _status(mp, msg: str, field: str, timeout: float = 5.0) -> float | None:
    mp.sendline(f"status {msg}")
    i = mp.expect([rf"{msg} {{[^}}]*\b{field} : (-?[0-9.e+-]+)", pexpect.TIMEOUT], timeout=timeout)
    return float(mp.match.group(1)) if i == 0 else None


@contextlib.contextmanager
def _sitl_and_mavproxy(tmp_path: Path, *sitl_args: str):
    """A free-running ``chase sitl`` and an interactive MAVProxy on it; both ended on exit, and the
    SITL must have exited cleanly (code 0). Yields the pexpect child."""
    inst = free_sitl_instance()
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    sitl_log = open(tmp_path / "sitl.log", "wb")
    sitl = subprocess.Popen([sys.executable, "-m", "chase", "sitl", "-I", str(inst), *sitl_args,
                             "--state-dir", str(tmp_path / "state")],
                            env=env, stdout=sitl_log, stderr=subprocess.STDOUT, cwd=str(tmp_path))
    mp_log = open(tmp_path / "mavproxy.log", "w")
    mp = pexpect.spawn(MAVPROXY, [f"--master=udpin:127.0.0.1:{14550 + 10 * inst}", "--no-state"],
                       env=dict(os.environ, HOME=str(tmp_path)), encoding="utf-8", timeout=60,
                       logfile=mp_log, cwd=str(tmp_path))
    try:
        yield mp
        assert sitl.poll() is None
    finally:
        mp.terminate(force=True)
        mp_log.close()
        sitl.terminate()
        try:
            sitl.wait(15)
        except subprocess.TimeoutExpired:
            sitl.kill()
        sitl_log.close()
    assert sitl.returncode == 0, (tmp_path / "sitl.log").read_text()[-2000:]


def _arm(mp) -> None:
    """Arming is refused while the estimator settles ("PreArm:"/"Arm:" texts), then accepted."""
    deadline = time.monotonic() + 60
    while True:
        mp.sendline("arm throttle")
        i = mp.expect(["ARMED", "COMPONENT_ARM_DISARM: FAILED", pexpect.TIMEOUT], timeout=5)
        if i == 0:
            return
        assert time.monotonic() < deadline, "never armed"
        time.sleep(1.0)


@pytest.mark.slow
@pytest.mark.timeout(300)
@pytest.mark.skipif(MAVPROXY is None, reason="mavproxy.py not installed")
def test_mavproxy_guided_flight(tmp_path) -> None:
    with _sitl_and_mavproxy(tmp_path, "--speedup", "2", "--tlog", str(tmp_path / "sitl.tlog")) as mp:
        mp.expect("Detected vehicle 1:1")
        mp.expect("online system 1")
        # MAVProxy first asks MAVFTP for @PARAM/param.pck; the NAK makes it fall back to the list.
        mp.expect(r"Received (\d+) parameters", timeout=60)
        assert int(mp.match.group(1)) > 100
        mp.sendline("mode guided")
        mp.expect("Got COMMAND_ACK: DO_SET_MODE: ACCEPTED")
        mp.expect("GUIDED>")
        _arm(mp)
        mp.sendline("takeoff 10")
        mp.expect("Got COMMAND_ACK: NAV_TAKEOFF: ACCEPTED")
        deadline = time.monotonic() + 40
        alt = 0.0
        while time.monotonic() < deadline:
            alt = (_status(mp, "GLOBAL_POSITION_INT", "relative_alt") or 0.0) / 1000.0
            if alt > 9.5:
                break
            time.sleep(1.0)
        assert alt > 9.5, f"took off to only {alt:.1f} m"
        # velocity 2 0 0: BODY_NED forward 2 m/s (re-sent inside GUID_TIMEOUT).
        end = time.monotonic() + 6
        while time.monotonic() < end:
            mp.sendline("velocity 2 0 0")
            mp.expect(r"x:2\.0+, y:0\.0+, z:0\.0+")
            time.sleep(0.5)
        gs = _status(mp, "VFR_HUD", "groundspeed")
        assert gs is not None and gs == pytest.approx(2.0, abs=0.3)
        mp.sendline("setyaw 90 30 0")
        mp.expect("Got COMMAND_ACK: CONDITION_YAW: ACCEPTED")
        mp.sendline("mode land")
        mp.expect("Got COMMAND_ACK: DO_SET_MODE: ACCEPTED")
        mp.expect("LAND>")
    log_text = (tmp_path / "mavproxy.log").read_text()
    assert "fence breach" not in log_text
    assert re.search(r"AP: Arming motors", log_text)


@pytest.mark.slow
@pytest.mark.timeout(300)
@pytest.mark.skipif(MAVPROXY is None, reason="mavproxy.py not installed")
def test_mavproxy_wp_load_and_auto(tmp_path) -> None:
    from flightsim.geodesy import CMAC, ned_to_geodetic

    lat, lon, _ = ned_to_geodetic(CMAC, 15.0, 0.0, 0.0)
    (tmp_path / "mission.txt").write_text(
        "QGC WPL 110\n"
        f"0\t1\t0\t16\t0\t0\t0\t0\t{CMAC.lat_deg:.7f}\t{CMAC.lon_deg:.7f}\t{CMAC.alt_m:.2f}\t1\n"
        "1\t0\t3\t22\t0\t0\t0\t0\t0\t0\t8\t1\n"
        f"2\t0\t3\t16\t0\t0\t0\t0\t{lat:.7f}\t{lon:.7f}\t8\t1\n"
        "3\t0\t3\t20\t0\t0\t0\t0\t0\t0\t0\t1\n")
    with _sitl_and_mavproxy(tmp_path, "--speedup", "3", "--no-tlog") as mp:
        mp.expect("online system 1")
        mp.expect(r"Received (\d+) parameters", timeout=60)
        mp.sendline("wp load mission.txt")
        mp.expect(r"Sent all 4 waypoints|Sent all 3 waypoints|Loaded 4 waypoints", timeout=30)
        mp.sendline("mode guided")
        mp.expect("GUIDED>")
        _arm(mp)
        mp.sendline("mode auto")
        mp.expect("Mission: 1 Takeoff")
        mp.expect(r"Reached command #1", timeout=60)
        mp.expect(r"Reached command #2", timeout=60)
        mp.expect("Mission: 3 RTL")
        mp.expect("Reached command #3", timeout=90)  # RTL: home, land, disarm
    log_text = (tmp_path / "mavproxy.log").read_text()
    assert "AUTO>" in log_text and "AP: Disarming motors" in log_text
