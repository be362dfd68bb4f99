"""The plain-pymavlink examples fly a free-running ``chase sitl`` (sped up 4x) to their end, as a user
would run them against a SITL: each a subprocess over real UDP, checked by its exit code and output."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from sitl_helpers import sitl

ROOT = Path(__file__).resolve().parents[1]


def _fly(example: str, tmp_path: Path) -> str:
    with sitl(tmp_path, lockstep=False, extra=["--speedup", "4"]) as proc:
        out = subprocess.run([sys.executable, str(ROOT / "examples" / example), "--connect", proc.url],
                             capture_output=True, text=True, timeout=240)
        proc.check_alive()
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    return out.stdout


@pytest.mark.slow
@pytest.mark.timeout(300)
def test_guided_example_flies_and_lands(tmp_path) -> None:
    out = _fly("guided_pymavlink.py", tmp_path)
    assert "at 9." in out or "at 10." in out
    assert out.rstrip().endswith("landed and disarmed")


@pytest.mark.slow
@pytest.mark.timeout(300)
def test_auto_mission_example_flies_the_mission_and_lands(tmp_path) -> None:
    out = _fly("auto_mission_pymavlink.py", tmp_path)
    assert "mission uploaded" in out and "mission start: 0" in out
    reached = [line for line in out.splitlines() if line.startswith("reached item")]
    assert reached == ["reached item 1", "reached item 2", "reached item 3", "reached item 4"]
    assert "AP: Mission: 4 RTL" in out and out.rstrip().endswith("landed and disarmed")
