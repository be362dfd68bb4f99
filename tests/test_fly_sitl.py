"""`chase fly` in real time against the free-running SITL: refuses when told not to change mode, else
flies, with the camera's tracker or with frames from a video file (`--video`, a companion camera)."""

from __future__ import annotations

import json
import logging

import numpy as np
import pytest

from sitl_helpers import sitl, sitl_available
from video_helpers import rendered_chase_video

from chase.cli import main
from chase.run_folder import read_steps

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
        # A companion camera's recording instead of the SITL's frames: arms, takes off, flies, holds.
        video, _ = rendered_chase_video(tmp_path / "chase.avi", frames=48)
        with caplog.at_level(logging.INFO, logger="agent.fly"):
            rc = main(["fly", "--connect", url, "--policy", "shipped", "--source", "vision", "--video", str(video),
                       "--video-loop", "--duration", "3", "--takeoff-alt", "5", "--arm-timeout", "90", "--on-exit", "hold",
                       "--intruder-sysid", "2", "--out", str(tmp_path / "flight"), "--leash", "0.7"])
        assert rc == 0, " ".join(r.getMessage() for r in caplog.records)
        metrics = json.loads((tmp_path / "flight" / "metrics.json").read_text())  # the flight's run folder
        assert metrics["exit_code"] == 0 and metrics["camera_frames"] > 0 and metrics["steps"] >= 20
        assert metrics["mean_distance_m"] is not None and 0 < metrics["mean_distance_m"] < 100  # the SITL's intruder
        steps = read_steps(tmp_path / "flight" / "steps.csv")
        ne = np.column_stack([steps["chaser_n"], steps["chaser_e"]])
        reach = float(np.max(np.linalg.norm(ne - ne[0], axis=1)))
        assert reach < 1.4, reach  # unleashed it flies 2.5 m after the clip's intruder in these 3 s
        seen = [r.getMessage() for r in caplog.records if "intruder in view" in r.getMessage()]
        assert seen and not seen[-1].endswith("in view 0 % of them"), seen
        caplog.clear()
        rc = main(["fly", "--connect", url, "--policy", "pid", "--duration", "4", "--no-arm",
                   "--intruder-sysid", "2", "--on-exit", "land"])  # already flying: no arming, no takeoff
        assert rc == 0, " ".join(r.getMessage() for r in caplog.records)
    finally:
        proc.stop()
