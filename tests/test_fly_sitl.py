"""`chase fly` in real time against the free-running SITL: refuses when told not to change mode, else flies."""

from __future__ import annotations

import logging

import pytest

from sitl_helpers import sitl, sitl_available

from chase.cli import main

pytestmark = pytest.mark.slow


def test_fly_refuses_then_chases_in_the_running_sitl(tmp_path, caplog) -> None:
    sitl_available()
    proc = sitl(tmp_path, lockstep=False).start()
    try:
        url = proc.url
        # Boot state is STABILIZE: with --no-mode-change it must refuse, and say why.
        rc = main(["fly", "--connect", url, "--policy", "pid", "--no-mode-change", "--heartbeat-timeout", "20"])
        errors = " ".join(r.getMessage() for r in caplog.records if r.levelno >= logging.ERROR)
        assert rc == 2 and "STABILIZE, not GUIDED, and --no-mode-change" in errors
        caplog.clear()
        rc = main(["fly", "--connect", url, "--policy", "pid", "--duration", "4", "--takeoff-alt", "5",
                   "--arm-timeout", "90", "--intruder-sysid", "2", "--on-exit", "land"])
        assert rc == 0, " ".join(r.getMessage() for r in caplog.records)
    finally:
        proc.stop()
