"""``chase fly --out DIR``: a real-time flight's run folder, in the replay's layout (``chase.run_folder``).

    DIR/
        agent.tlog        every MAVLink message the agent received, from connecting on (MAVExplorer,
                          MAVProxy ``--master agent.tlog``)
        steps.csv         one row per control step (``STEP_COLUMNS``): time since the chase began,
                          the chaser's LOCAL_POSITION_NED, the box, the setpoint sent, and the paper's
                          align / track terms of the box; the intruder and the distance only when a
                          cooperative one reports (``--intruder-sysid``)
        metrics.json      ``compute_metrics`` of the steps, the exit code, and the settings flown
        trajectories.png  timeseries.png
        camera.mp4        the frames the detector saw with the box (vision), or the synthetic view
                          with the tracker's box, at one frame per control step

The folder is written as the flight goes (the CSV flushed per row, the video frame by frame), so a
flight cut short by a crash or a kill keeps what it flew; metrics and plots are drawn at the end.
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path
from typing import Any

import numpy as np

from agent.env import relative_ned
from agent.fly import FlightStep
from agent.reward import EpisodeRewards, RewardConfig, align_error
from agent.vehicle import MavlinkVehicle
from chase.replay import TlogRecorder
from chase.run_folder import (AGENT_TLOG, LOST_STEPS, METRICS_JSON, STEPS_CSV, VIDEO, RunInfo, StepLog, StepRecord,
                              compute_metrics, read_steps, write_metrics)
from chase.video import ReplayVideo, VideoConfig

log = logging.getLogger(__name__)

NEVER = 1 << 62  # a flight has no step limit and does not end on a loss of sight


class FlightRecord:
    """A ``agent.fly.FlightRecorder`` writing ``out_dir``."""

    def __init__(self, out_dir: Path, args: argparse.Namespace, *, video: bool = True, plots: bool = True) -> None:
        self.out_dir = Path(out_dir)
        self.args = args
        self.want_video = video
        self.plots = plots
        self.rewards = EpisodeRewards(RewardConfig(max_steps=NEVER, lost_steps=NEVER))
        self.frames_seen = 0
        self._last_frame_index: int | None = None
        self.steps: StepLog | None = None
        self.video: ReplayVideo | None = None
        self._tlog: TlogRecorder | None = None

    def attach(self, vehicle: MavlinkVehicle) -> None:
        """Open the folder's files (only now: a command refused before connecting leaves no folder)."""
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.steps = StepLog(self.out_dir / STEPS_CSV)
        if self.want_video:
            self.video = ReplayVideo(self.out_dir / VIDEO, VideoConfig(fps=1.0 / self.args.control_period))
        self._tlog = TlogRecorder(self.out_dir / AGENT_TLOG)
        vehicle.add_listener(self._log_message)

    def _log_message(self, msg: Any) -> None:
        if self._tlog is not None:  # None once closed: the vehicle may still read a message after
            self._tlog.handle(msg)

    def step(self, vehicle: MavlinkVehicle, step: FlightStep) -> None:
        t, it = vehicle.telemetry, vehicle.intruder
        chaser = None if t is None or t.position_ned is None else np.asarray(t.position_ned, float)
        rel = relative_ned(t, it) if t is not None and it is not None else None
        distance = None if rel is None else float(np.linalg.norm(rel))
        intruder = None if rel is None or chaser is None else chaser + rel  # in the chaser's frame
        outcome = self.rewards.step(step.box, distance)
        terms = outcome.terms
        record = StepRecord(
            step=step.step, time_s=round(step.wall_s, 3),
            chaser_ned=None if chaser is None else tuple(float(v) for v in chaser),
            chaser_yaw_rad=None if t is None else t.yaw,
            intruder_ned=None if intruder is None else tuple(float(v) for v in intruder),
            intruder_yaw_rad=None if it is None else it.yaw,
            distance_m=distance, box=step.box, centring_error=None if step.box is None else align_error(step.box),
            align=terms.align, track=terms.track, penalty=terms.penalty, reward=terms.total,
            setpoint=tuple(float(v) for v in step.setpoint))
        if self.steps is None:
            raise RuntimeError("FlightRecord.step before attach")
        self.steps.write(record)
        image = None
        frame = step.frame
        if frame is not None and frame.index != self._last_frame_index:  # a new camera frame this step
            self._last_frame_index, image = frame.index, frame.image
            self.frames_seen += 1
        if self.video is not None:
            self.video.add(record, image, synthetic=True if self.args.source == "tracker" else None)

    def close(self, code: int, problem: str | None) -> None:
        if self.steps is None:
            return
        self.steps.close()
        if self._tlog is not None:
            self._tlog.close()
            self._tlog = None
        if self.video is not None:
            self.video.close()
        cols = read_steps(self.out_dir / STEPS_CSV)
        period = self.args.control_period
        metrics = compute_metrics(cols, period, failure=problem, lost_steps=LOST_STEPS)
        a = self.args
        info = RunInfo(mission="flight", policy=str(a.policy), seed=0, camera=a.source, lockstep=False,
                       control_period_s=period,
                       extra={"exit_code": code, "connect": a.connect, "video_source": _plain(getattr(a, "video", None)),
                              "camera_frames": self.frames_seen, "search": getattr(a, "search", "policy"),
                              "level_box": getattr(a, "level_box", None), "min_altitude_m": a.min_altitude,
                              "leash_m": getattr(a, "leash", 0.0), "max_altitude_m": getattr(a, "max_altitude", 0.0),
                              "intruder_sysid": a.intruder_sysid, "tlog": AGENT_TLOG})
        write_metrics(self.out_dir / METRICS_JSON, metrics, info)
        if self.plots and len(cols.get("step", ())):
            from chase.replay_plots import draw_replay_plots

            draw_replay_plots(self.out_dir, cols, f"flight - {a.policy} - {a.source}")
        log.info("flight record in %s (%d steps)", self.out_dir, len(cols.get("step", ())))


def _plain(value: Any) -> Any:
    return value if value is None or isinstance(value, (int, str)) else str(value)
