"""``chase replay MISSION --policy shipped|pid|CKPT``: fly a policy against a scripted intruder mission.

Starts ``chase sitl --mission FILE`` (lockstep; ``--realtime`` free-running at real time for
watching), connects the agent over UDP (``agent.config.open_env``), resets the world with the seed
(airborne, in GUIDED; the mission player draws the start poses) and flies
``agent.evaluate.run_episode`` for the mission's duration. Writes a run folder
(``chase.run_folder``): the SITL's tlog, steps.csv, metrics.json, trajectories.png /
timeseries.png and camera.mp4.

Choices:
- The replay flies the whole mission: losing sight for 50 steps does not end it (as it ends a
  training episode); ``tracked`` in the metrics says whether that happened. A flight failure
  (left GUIDED, disarmed) does end it.
- The seed defaults to the mission file's ``seed`` (else 0); in lockstep a seed gives the same
  replay every time.
- ``--camera tracker`` (default: cheap, no detector weights needed) observes through the camera's
  onboard tracker and the video shows a synthetic view with the tracker's box; ``--camera frames``
  renders, streams JPEG frames over MAVLink and runs the detector, and the video is those frames.
- ``--all`` validates every library mission first, then replays each (one SITL each, progress bar
  over missions), prints one table, and writes summary.json / summary.csv beside the run folders.

Bad input (unknown mission, invalid file, unknown policy) is reported before anything starts; exit 2.
A run that fails (SITL died, link timeout) exits 1.
"""

from __future__ import annotations

import argparse
import csv
import json
import logging
import math
import struct
import sys
import time
from dataclasses import dataclass, field, replace
from datetime import datetime
from pathlib import Path
from typing import Any

from agent.vision_args import VISION_CAMERA_SIZE, add_camera_size_argument
from chase.run_folder import (AGENT_TLOG, LOST_STEPS, METRICS_JSON, STEPS_CSV, TLOG, VIDEO, RunInfo, StepLog,
                              StepRecord, compute_metrics, default_run_dir, read_steps, slug, write_metrics)

log = logging.getLogger(__name__)

NAMED_VALUE_EVADING = "EVADING"  # NAMED_VALUE_INT from the intruder (sysid 2), if the SITL sends it


@dataclass
class ReplayConfig:
    mission: str = "straight_line"  # library name or file
    policy: str = "shipped"
    seed: int | None = None  # None: the mission's seed, else 0
    out: Path | None = None  # None: runs/replay-<mission>-<policy>-<seed>-<stamp>
    runs_root: Path = Path("runs")
    realtime: bool = False
    camera: str = "tracker"  # tracker | frames
    duration_s: float | None = None  # None: the mission's (plus its trigger delay)
    control_period_s: float = 0.1
    action_scale: str = "default"
    min_altitude_m: float = 0.0  # the chaser's altitude floor above home (0: off)
    detector: str | None = None
    camera_size: tuple[int, int] = VISION_CAMERA_SIZE  # frames, with the SITL started here: its resolution
    camera_pitch_deg: float = 0.0  # the camera's tilt up from the nose (the SITL's --camera-pitch)
    level_box: float | None = None  # --level-box [DOWN_DEG]: the box a held camera sees (agent.level_box; None: off)
    aim_offset: float = 0.0  # --aim-offset H (agent.aim_offset; 0: off)
    approach_brake: float = 0.0  # --approach-brake GAIN (agent.approach_brake; 0: off)
    search: str = "policy"  # --search policy|pid (agent.pid_search)
    pid_gains: tuple[tuple[str, Any], ...] = ()  # --pid-gain KEY=VALUE pairs (agent.pid.PidGains)
    instance: int = 0
    connect: str | None = None
    heartbeat_timeout_s: float = 20.0  # give up on a silent vehicle after this long
    sitl_args: list[str] = field(default_factory=list)
    video: bool = True
    plots: bool = True
    progress: bool = True


@dataclass
class PreparedReplay:
    """A replay whose inputs are all checked: nothing has started yet."""

    config: ReplayConfig
    mission_path: Path
    mission: Any  # missions.schema.Mission
    seed: int
    steps: int
    run_dir: Path


@dataclass
class ReplayResult:
    run_dir: Path
    metrics: dict[str, Any]
    wall_s: float
    error: str | None = None


class BadInput(ValueError):
    """The replay cannot start: the message says why (mission file, policy, option)."""


# -- preparation (no side effects) ----------------------------------------------------------------
def prepare(cfg: ReplayConfig) -> PreparedReplay:
    from missions.errors import MissionError
    from missions.library import resolve
    from missions.loader import load_mission

    if cfg.camera not in ("tracker", "frames"):
        raise BadInput(f"--camera must be tracker or frames, got {cfg.camera!r}")
    if not 0.001 <= cfg.control_period_s <= 10:
        raise BadInput(f"--control-period must be in 0.001..10 s, got {cfg.control_period_s}")
    if cfg.duration_s is not None and not (0 < cfg.duration_s <= 3600):
        raise BadInput(f"--duration must be in (0, 3600] s, got {cfg.duration_s}")
    if not (math.isfinite(cfg.min_altitude_m) and cfg.min_altitude_m >= 0):
        raise BadInput(f"--min-altitude must be >= 0 m, got {cfg.min_altitude_m}")
    try:
        path = resolve(cfg.mission)
        mission = load_mission(path)
    except MissionError as exc:
        raise BadInput(f"invalid mission:\n{exc}") from None
    if cfg.camera == "frames":
        from agent.vision.cnn_detector import DEFAULT_WEIGHTS

        weights = Path(cfg.detector) if cfg.detector else DEFAULT_WEIGHTS
        if not weights.with_suffix(".onnx").is_file():
            raise BadInput(f"--camera frames needs detector weights: no {weights.with_suffix('.onnx')} "
                           "(train one with `chase detector`, pass --detector PATH, or use --camera tracker)")
    seed = cfg.seed if cfg.seed is not None else (mission.seed if mission.seed is not None else 0)
    if not 0 <= seed <= 16_777_215:  # exact in a float32 command parameter (agent.mavlink_numbers.MAX_SEED)
        raise BadInput(f"--seed must be in 0..16777215, got {seed}")
    duration = cfg.duration_s if cfg.duration_s is not None else mission.duration_s + mission.trigger.delay_s
    steps = max(1, int(math.ceil(duration / cfg.control_period_s - 1e-9)))
    run_dir = cfg.out or default_run_dir(mission.name, cfg.policy, seed, cfg.runs_root)
    return PreparedReplay(cfg, path, mission, seed, steps, Path(run_dir))


def load_replay_policy(cfg: ReplayConfig) -> tuple[Any, Any]:
    """The policy and the action scale it was trained with (``agent.evaluate``'s loader); BadInput if unknown."""
    from agent.evaluate import load_policy_and_settings
    from agent.policy import PolicyNotFound

    # the options chase eval's loader reads (it also warns on a camera tilt the policy was not trained with)
    options = argparse.Namespace(camera_pitch=cfg.camera_pitch_deg, level_box=cfg.level_box, aim_offset=cfg.aim_offset,
                                 approach_brake=cfg.approach_brake, control_period=cfg.control_period_s,
                                 pid_gain=list(cfg.pid_gains), search=cfg.search)
    try:
        return load_policy_and_settings(cfg.policy, options)
    except (PolicyNotFound, ValueError) as exc:
        raise BadInput(str(exc)) from None


# -- one replay -----------------------------------------------------------------------------------
class EvadingFlag:
    """Listener: the intruder's evasion state, when the simulator publishes it (else stays None)."""

    def __init__(self, intruder_sysid: int) -> None:
        self.sysid = intruder_sysid
        self.value: bool | None = None

    def handle(self, msg: Any) -> None:
        if msg.get_type() == "NAMED_VALUE_INT" and msg.get_srcSystem() == self.sysid:
            name = msg.name if isinstance(msg.name, str) else bytes(msg.name).decode("ascii", "ignore")
            if name.rstrip("\x00") == NAMED_VALUE_EVADING:
                self.value = bool(msg.value)


class TlogRecorder:
    """Listener writing received messages as a .tlog (big-endian unix microseconds + the raw packet), as
    mavutil's logfile does (its UDP reader skips that logfile, hence this)."""

    def __init__(self, path: Path) -> None:
        self._file = open(path, "wb")

    def handle(self, msg: Any) -> None:
        self._file.write(struct.pack(">Q", int(time.time() * 1e6) & ~3) + bytes(msg.get_msgbuf()))

    def close(self) -> None:
        self._file.close()


def _env_args(prep: PreparedReplay) -> argparse.Namespace:
    """What ``agent.config.open_env`` reads, for this replay."""
    cfg = prep.config
    extra = ["--seed", str(prep.seed), "--tlog", str((prep.run_dir / TLOG).resolve())]
    if cfg.realtime:
        extra += ["--speedup", "1"]
    return argparse.Namespace(connect=cfg.connect, instance=cfg.instance, mission=str(prep.mission_path),
                              sitl_arg=extra + list(cfg.sitl_args), tlog=True, lockstep=not cfg.realtime,
                              source="tracker" if cfg.camera == "tracker" else "vision", camera_size=cfg.camera_size,
                              camera_pitch=cfg.camera_pitch_deg)


def _env_config(prep: PreparedReplay, trained_scale: Any) -> Any:
    from agent.action import ActionScale, AltitudeFloor
    from agent.env import EnvConfig
    from agent.reward import RewardConfig

    cfg = prep.config
    scale = ActionScale.preset(cfg.action_scale)
    if trained_scale is not None and cfg.action_scale == "default" and trained_scale != scale:
        log.info("using the action scale the policy was trained with: %s", trained_scale)
        scale = trained_scale
    # lost_steps past the end: a replay flies the whole mission; the 50-step loss is judged in the metrics.
    reward = RewardConfig(max_steps=prep.steps, lost_steps=prep.steps + 1)
    return EnvConfig(url="", lockstep=not cfg.realtime, source="tracker" if cfg.camera == "tracker" else "vision",
                     detector_weights=cfg.detector, control_period_s=cfg.control_period_s, action_scale=scale,
                     detector_input=None if cfg.connect else cfg.camera_size,
                     camera_aspect=4.0 / 3.0 if cfg.connect or cfg.camera == "tracker"
                     else cfg.camera_size[0] / cfg.camera_size[1],
                     camera_mount_pitch_deg=cfg.camera_pitch_deg,
                     box_frame="camera" if cfg.level_box is None else "level",
                     level_hold_down_deg=cfg.level_box or 0.0,
                     altitude_floor=AltitudeFloor(min_m=cfg.min_altitude_m), reward=reward,
                     connect_timeout_s=cfg.heartbeat_timeout_s)


def _tuple(a: Any) -> tuple[float, ...] | None:
    return None if a is None else tuple(float(v) for v in a)


def run_replay(prep: PreparedReplay, policy: Any, trained_scale: Any = None) -> ReplayResult:
    """Fly one prepared replay and write its run folder."""
    from tqdm import tqdm

    from agent.config import open_env
    from agent.evaluate import run_episode
    from chase.video import ReplayVideo, VideoConfig
    from flightsim.render.camera import CameraConfig

    cfg = prep.config
    run_dir = prep.run_dir
    run_dir.mkdir(parents=True, exist_ok=True)
    env_cfg = _env_config(prep, trained_scale)
    records: list[StepRecord] = []
    started = time.monotonic()
    failure: str | None = None
    cam = CameraConfig()
    video = ReplayVideo(run_dir / VIDEO, VideoConfig(fps=1.0 / cfg.control_period_s),
                        synthetic_size=(cam.width, cam.height)) if cfg.video else None
    frames_seen = 0
    agent_tlog = None
    bar = tqdm(total=prep.steps, unit="step", desc=prep.mission.name, disable=not cfg.progress,
               dynamic_ncols=True)
    steplog = StepLog(run_dir / STEPS_CSV)
    try:
        with open_env(_env_args(prep), run_dir, env_cfg) as env:
            v = env.vehicle
            if cfg.connect:  # not our SITL, so no SITL tlog: keep the agent's received messages
                agent_tlog = TlogRecorder(run_dir / AGENT_TLOG)
                v.add_listener(agent_tlog.handle)
            evading = EvadingFlag(env_cfg.intruder_sysid)
            v.add_listener(evading.handle)
            if cfg.realtime:
                # env.reset resets the world only in lockstep; free-running, reset it here so the start
                # poses (airborne, GUIDED) come from the mission and the seed all the same.
                v.reset(prep.seed, airborne=True)
            last_index: int | None = None
            boot0_s: float | None = None

            def on_step(info: dict[str, Any], reward: float) -> None:
                nonlocal last_index, frames_seen, boot0_s
                t, it = v.telemetry, v.intruder
                sim_t = info.get("sim_time_s")  # lockstep: from the CMD_ADVANCE ack
                if sim_t is None and t is not None and t.time_boot_ms is not None:
                    # free-running: the chaser's boot clock, from one period before the first step
                    if boot0_s is None:
                        boot0_s = t.time_boot_ms / 1000.0 - cfg.control_period_s
                    sim_t = round(t.time_boot_ms / 1000.0 - boot0_s, 3)
                rec = StepRecord(
                    step=int(info["step"]),
                    time_s=sim_t if sim_t is not None else info["step"] * cfg.control_period_s,
                    chaser_ned=_tuple(info["chaser_position_ned"]), chaser_yaw_rad=None if t is None else t.yaw,
                    intruder_ned=_tuple(info["intruder_position_ned"]),
                    intruder_yaw_rad=None if it is None else it.yaw,
                    distance_m=info["distance_m"], box=_tuple(info["box"]), centring_error=info["centring_error"],
                    align=float(info["align"]), track=float(info["track"]), penalty=float(info["penalty"]),
                    reward=float(reward), evading=evading.value, setpoint=_tuple(info.get("setpoint")))
                records.append(rec)
                steplog.write(rec)
                if video is not None:
                    frame = getattr(env.source, "last_frame", None)  # vision: the newest decoded frame
                    image = None
                    if frame is not None and frame.index != last_index:
                        last_index, image = frame.index, frame.image
                        frames_seen += 1
                    video.add(rec, image, synthetic=True if cfg.camera == "tracker" else None)
                bar.update(1)

            res = run_episode(env, policy, prep.seed, episode=1, on_step=on_step)
            failure = res.failure
    except Exception as exc:
        failure = f"{type(exc).__name__}: {exc}"
        log.error("replay of %s failed: %s", prep.mission.name, failure)
        raise
    finally:
        bar.close()
        steplog.close()
        if agent_tlog is not None:
            agent_tlog.close()
        if video is not None:
            video.close()
        wall = time.monotonic() - started
        if records:
            _finish_folder(prep, failure, wall, frames_seen)
    metrics = json.loads((run_dir / METRICS_JSON).read_text())
    return ReplayResult(run_dir, metrics, wall)


def _finish_folder(prep: PreparedReplay, failure: str | None, wall_s: float, frames_seen: int) -> dict[str, Any]:
    """metrics.json (from steps.csv, the single source of truth) and the plots."""
    cfg = prep.config
    cols = read_steps(prep.run_dir / STEPS_CSV)
    metrics = compute_metrics(cols, cfg.control_period_s, planned_steps=prep.steps, failure=failure,
                              lost_steps=LOST_STEPS)
    info = RunInfo(mission=prep.mission.name, policy=cfg.policy, seed=prep.seed, camera=cfg.camera,
                   lockstep=not cfg.realtime, control_period_s=cfg.control_period_s, planned_steps=prep.steps,
                   mission_file=str(prep.mission_path),
                   extra={"wall_s": round(wall_s, 3),
                          "sim_to_wall": round(metrics["duration_s"] / wall_s, 3) if wall_s > 0 else None,
                          "camera_frames": frames_seen,
                          "camera_pitch_deg": cfg.camera_pitch_deg, "level_box": cfg.level_box,
                          "aim_offset": cfg.aim_offset, "approach_brake": cfg.approach_brake, "search": cfg.search,
                          "video": "camera frames" if frames_seen else "synthetic view (no camera frames)",
                          "tlog": AGENT_TLOG if cfg.connect else TLOG})
    doc = write_metrics(prep.run_dir / METRICS_JSON, metrics, info)
    if cfg.plots:
        from chase.replay_plots import draw_replay_plots

        draw_replay_plots(prep.run_dir, cols, f"{prep.mission.name} - {cfg.policy} - seed {prep.seed}")
    return doc


# -- the library ----------------------------------------------------------------------------------
TABLE_COLUMNS = (  # (header, metrics key, format)
    ("mission", "mission", "{}"), ("seed", "seed", "{}"), ("tracked", "tracked", "{}"),
    ("in view s", "time_in_view_s", "{:.1f}"), ("in view %", "in_view_fraction", "{:.0%}"),
    ("centring", "mean_centring_error", "{:.3f}"), ("mean d m", "mean_distance_m", "{:.2f}"),
    ("min d m", "min_distance_m", "{:.2f}"), ("collisions", "collisions", "{}"), ("steps", "steps", "{}"),
    ("reward", "total_reward", "{:.0f}"), ("wall s", "wall_s", "{:.1f}"),
)


def _fmt(value: Any, fmt: str) -> str:
    if value is None:
        return "-"
    try:
        return fmt.format(value)
    except (ValueError, TypeError):
        return str(value)


def format_table(rows: list[dict[str, Any]]) -> str:
    """Plain aligned text (numbers right-aligned), one line per mission."""
    header = [h for h, _, _ in TABLE_COLUMNS]
    body = [[_fmt(r.get(k), f) if not (k == "tracked" and r.get("error")) else "ERROR"
             for _, k, f in TABLE_COLUMNS] for r in rows]
    widths = [max(len(x) for x in col) for col in zip(header, *body)]
    lines = ["  ".join(h.ljust(w) if i == 0 else h.rjust(w) for i, (h, w) in enumerate(zip(header, widths)))]
    lines.append("  ".join("-" * w for w in widths))
    for row in body:
        lines.append("  ".join(c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(zip(row, widths))))
    return "\n".join(lines)


def write_summary(out_dir: Path, rows: list[dict[str, Any]]) -> None:
    (out_dir / "summary.json").write_text(json.dumps(rows, indent=2) + "\n")
    keys = [k for _, k, _ in TABLE_COLUMNS] + ["run_dir", "error"]
    with open(out_dir / "summary.csv", "w", newline="") as f:
        w = csv.DictWriter(f, keys, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in keys})


def run_all(cfg: ReplayConfig, names: list[str] | None = None) -> tuple[int, list[dict[str, Any]], Path]:
    from tqdm import tqdm

    from missions.library import list_missions

    names = names or list_missions()
    stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
    seed_part = "missionseed" if cfg.seed is None else str(cfg.seed)
    out_dir = cfg.out or cfg.runs_root / f"replay-all-{slug(cfg.policy)}-{seed_part}-{stamp}"
    preps = [prepare(replace(cfg, mission=n, out=out_dir / n, progress=False)) for n in names]  # all checked first
    policy, scale = load_replay_policy(cfg)
    out_dir.mkdir(parents=True, exist_ok=True)
    rows: list[dict[str, Any]] = []
    failed = 0
    bar = tqdm(preps, unit="mission", disable=not cfg.progress, dynamic_ncols=True)
    for prep in bar:
        bar.set_description(prep.mission.name)
        try:
            res = run_replay(prep, policy, scale)
            row = dict(res.metrics)
        except Exception as exc:  # one mission failing must not lose the others
            failed += 1
            row = {"mission": prep.mission.name, "seed": prep.seed, "error": f"{type(exc).__name__}: {exc}"}
            metrics_path = prep.run_dir / METRICS_JSON
            if metrics_path.exists():
                row = {**json.loads(metrics_path.read_text()), **row}
        row["run_dir"] = str(prep.run_dir)
        rows.append(row)
        write_summary(out_dir, rows)  # after each mission, so an interrupted --all keeps its table
    return (1 if failed else 0), rows, out_dir


# -- CLI ------------------------------------------------------------------------------------------
def add_arguments(parser: argparse.ArgumentParser) -> None:
    from agent.action import min_altitude_arg
    from agent.config import (add_aim_offset_argument, add_approach_brake_argument, add_camera_pitch_argument,
                              add_heartbeat_timeout_argument, add_level_box_argument, add_pid_gain_argument,
                              add_search_argument)

    parser.add_argument("mission", nargs="?", default=None,
                        help="library mission name (see missions/) or a mission YAML file; omit with --all")
    parser.add_argument("--all", action="store_true", help="replay every library mission and print one table")
    parser.add_argument("--policy", default="shipped", help="shipped | pid | PATH to a DDPG checkpoint")
    parser.add_argument("--seed", type=int, default=None, help="episode seed (default: the mission file's seed)")
    parser.add_argument("--out", type=Path, default=None,
                        help="run folder (default runs/replay-<mission>-<policy>-<seed>-<time>; with --all the "
                             "folder holding one run folder per mission and summary.json/csv)")
    parser.add_argument("--realtime", action="store_true",
                        help="free-running SITL at real time, for watching (default: lockstep, deterministic)")
    parser.add_argument("--camera", choices=("tracker", "frames"), default="tracker",
                        help="tracker: the camera's onboard tracker (video = synthetic view); frames: rendered "
                             "JPEG frames over MAVLink + the detector (video = the camera)")
    parser.add_argument("--duration", type=float, default=None, metavar="S",
                        help="simulated seconds to fly (default: the mission's duration)")
    parser.add_argument("--control-period", type=float, default=0.1, help="seconds of simulated time per step")
    parser.add_argument("--action-scale", choices=("default", "paper"), default="default")
    parser.add_argument("--min-altitude", type=min_altitude_arg, default=0.0, metavar="M",
                        help="never command the chaser below M metres above home (default 0: off)")
    add_camera_pitch_argument(parser)
    add_level_box_argument(parser)
    add_aim_offset_argument(parser)
    add_approach_brake_argument(parser)
    add_search_argument(parser)
    add_pid_gain_argument(parser)
    parser.add_argument("--detector", default=None, help="--camera frames: detector weights, a detector.onnx or a folder holding one (default: shipped)")
    add_camera_size_argument(parser)
    parser.add_argument("-I", "--instance", type=int, default=0, help="SITL instance N (ports 5760+10N, 14550+10N)")
    parser.add_argument("--connect", metavar="URL", default=None,
                        help="use a simulator already running with the mission (lockstep unless --realtime) "
                             "instead of starting one; the tlog is then the agent's received messages")
    add_heartbeat_timeout_argument(parser)
    parser.add_argument("--sitl-arg", action="append", default=[], metavar="ARG",
                        help="extra argument for `chase sitl` (repeatable, e.g. --sitl-arg=--wind=3)")
    parser.add_argument("--no-video", action="store_true", help="skip camera.mp4")
    parser.add_argument("--no-progress", action="store_true")


def config_from_args(args: argparse.Namespace) -> ReplayConfig:
    return ReplayConfig(mission=args.mission or "", policy=args.policy, seed=args.seed, out=args.out,
                        realtime=args.realtime, camera=args.camera, duration_s=args.duration,
                        control_period_s=args.control_period, action_scale=args.action_scale,
                        min_altitude_m=args.min_altitude, detector=args.detector, camera_size=args.camera_size,
                        camera_pitch_deg=args.camera_pitch, level_box=args.level_box, aim_offset=args.aim_offset,
                        approach_brake=args.approach_brake, search=args.search, pid_gains=tuple(args.pid_gain),
                        instance=args.instance, connect=args.connect, heartbeat_timeout_s=args.heartbeat_timeout,
                        sitl_args=list(args.sitl_arg),
                        video=not args.no_video, progress=not args.no_progress)


def run(args: argparse.Namespace) -> int:
    cfg = config_from_args(args)
    try:
        if args.all:
            if args.mission:
                raise BadInput("give either a MISSION or --all, not both")
            code, rows, out_dir = run_all(cfg)
            sys.stdout.write(format_table(rows) + "\n")  # the command's result
            log.info("summary: %s, %s", out_dir / "summary.json", out_dir / "summary.csv")
            return code
        if not args.mission:
            raise BadInput("name a MISSION (library name or file), or pass --all")
        prep = prepare(cfg)
        policy, scale = load_replay_policy(cfg)
    except BadInput as exc:
        log.error("%s", exc)
        return 2
    try:
        res = run_replay(prep, policy, scale)
    except Exception as exc:
        log.error("replay failed (%s); partial results in %s", exc, prep.run_dir)
        return 1
    sys.stdout.write(format_table([res.metrics]) + "\n")
    log.info("run folder: %s (%.1f s wall)", res.run_dir, res.wall_s)
    return 0 if res.metrics.get("failure") is None else 1

