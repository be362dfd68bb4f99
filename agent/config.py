"""Command-line options shared by ``chase train`` and ``chase eval``, and opening the environment.

Either ``--connect URL`` to a simulator already running in lockstep, or (default) a ``chase sitl``
child process on instance ``-I N`` started and stopped around the run.
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import math
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING, Iterator

from agent.action import ActionScale, AltitudeFloor, min_altitude_arg
from agent.env import ChaseEnv, EnvConfig
from agent.reward import RewardConfig
from agent.sitl_process import PAPER_MISSION, SitlOptions, SitlProcess
from agent.settings_arg import apply_settings, bounded_float, setting_parser
from agent.vision_args import add_camera_size_argument, add_vision_arguments, weak_threshold_or_none

if TYPE_CHECKING:
    from agent.pid import PidGains

log = logging.getLogger(__name__)


heartbeat_timeout_arg = bounded_float("heartbeat timeout", 0.0, 3600.0, low_open=True, unit="seconds")


def add_heartbeat_timeout_argument(parser: argparse.ArgumentParser | argparse._ArgumentGroup) -> None:
    """``--heartbeat-timeout S`` (eval, train, replay): how long to wait for the autopilot at connect."""
    default = EnvConfig.connect_timeout_s
    parser.add_argument("--heartbeat-timeout", type=heartbeat_timeout_arg, default=default, metavar="S",
                        help=f"give up when no autopilot heartbeat arrives within S seconds (default {default:g})")


def add_env_arguments(parser: argparse.ArgumentParser) -> None:
    g = parser.add_argument_group("simulator and environment")
    g.add_argument("--connect", metavar="URL", default=None,
                   help="MAVLink URL of a SITL already running in lockstep (e.g. udpin:127.0.0.1:14550); "
                        "default: start `chase sitl --lockstep` for the run")
    add_heartbeat_timeout_argument(g)
    g.add_argument("-I", "--instance", type=int, default=0,
                   help="SITL instance N when it is started for you (ports 5760+10N, 14550+10N)")
    g.add_argument("--mission", default=str(PAPER_MISSION) if PAPER_MISSION.exists() else None,
                   help="intruder mission file for the SITL it starts (default: missions/paper.yaml)")
    g.add_argument("--tlog", action="store_true", help="let the SITL it starts write a .tlog (off: size)")
    g.add_argument("--sitl-arg", action="append", default=[], metavar="ARG",
                   help="extra argument for `chase sitl` (repeatable, e.g. --sitl-arg=--wind=3)")
    g.add_argument("--sysid", type=int, default=1, help="the chaser's MAVLink system id")
    g.add_argument("--source", choices=("tracker", "vision"), default="tracker",
                   help="observation source: the camera's onboard tracker, or frames + detector")
    g.add_argument("--detector", default=None, help="vision: detector weights, a detector.onnx or a folder holding one (default: the shipped one)")
    add_vision_arguments(g)
    add_camera_size_argument(g)
    g.add_argument("--roi-zoom", type=float, default=0.0, metavar="FACTOR",
                   help="vision: also run the detector on the region around a small tracked box, zoomed "
                        "FACTOR times, e.g. 2 (default 0: the full frame only; see agent/vision/roi_zoom.py)")
    g.add_argument("--no-ego-motion", action="store_true",
                   help="vision: do not turn the box filter's track by the camera's own rotation "
                        "(see agent/vision/ego_motion.py)")
    add_camera_pitch_argument(g)
    add_level_box_argument(g)
    g.add_argument("--control-period", type=float, default=0.1, help="seconds of simulated time per step")
    g.add_argument("--action-scale", choices=("default", "paper"), default="default",
                   help="action limits: default (8/3/3 m/s, 90 deg/s) or paper (1 m/s, 1 rad/s)")
    g.add_argument("--max-steps", type=int, default=750, help="steps per episode (time limit)")
    g.add_argument("--min-altitude", type=min_altitude_arg, default=0.0, metavar="M",
                   help="never command the chaser below M metres above home (default 0: off, as the paper)")
    add_pid_gain_argument(g)


def add_pid_gain_argument(group: argparse.ArgumentParser | argparse._ArgumentGroup) -> None:
    """``--pid-gain KEY=VALUE``: the PID's settings (``--policy pid``, and ``chase train``'s teacher)."""
    from agent.pid import PidGains

    group.add_argument("--pid-gain", type=setting_parser(PidGains, "PID gain"), action="append", default=[],
                       metavar="KEY=VALUE",
                       help="override a PID setting (agent.pid.PidGains) for --policy pid and for chase train's "
                            "demonstrations, e.g. --pid-gain search_edge=0.6 (repeatable)")


def add_camera_pitch_argument(parser: argparse.ArgumentParser | argparse._ArgumentGroup) -> None:
    """``--camera-pitch DEG``: the camera's tilt (chase eval/train/replay; fly has its own alias)."""
    parser.add_argument("--camera-pitch", type=camera_pitch_arg, default=0.0, metavar="DEG",
                        help="the camera's tilt up from the chaser's nose, deg (default 0: the paper's forward "
                             "camera). A SITL started for you mounts its camera so; with --connect give the "
                             "camera's own: the ground truth's field of view and the box filter's ego-motion use it")


level_hold_arg = bounded_float("level box hold pitch", -45.0, 45.0, unit="degrees")


def add_level_box_argument(parser: argparse.ArgumentParser | argparse._ArgumentGroup) -> None:
    """``--level-box [DOWN_DEG]``: the observation's box as a held camera would see it (``agent.level_box``)."""
    parser.add_argument("--level-box", type=level_hold_arg, nargs="?", const=0.0, default=None, metavar="DOWN_DEG",
                        help="give the policy the box a camera held level (or DOWN_DEG nose down, e.g. 6: the "
                             "body's cruise attitude) would see: the chaser's roll and pitch taken out "
                             "(agent.level_box); the reward and the logs keep the camera's own. A policy trained "
                             "with it records it (default: off, the paper's body-fixed camera)")


def box_frame_from_args(args: argparse.Namespace) -> str:
    return "camera" if getattr(args, "level_box", None) is None else "level"


def level_hold_from_args(args: argparse.Namespace) -> float:
    hold = getattr(args, "level_box", None)
    return 0.0 if hold is None else float(hold)


def trained_metadata(policy: object) -> dict | None:
    """A trained checkpoint's metadata (what ``chase train`` recorded), or None for a policy that
    was never trained (the PID)."""
    meta = getattr(policy, "metadata", None)
    return meta if isinstance(meta, dict) and "action_scale" in meta else None


def warn_on_box_frame(policy: object, box_frame: str, hold_down_deg: float = 0.0) -> None:
    """Log a warning when a trained policy's box frame (checkpoint ``box_frame``; "camera" when
    absent), or its level box's hold pitch (``level_hold_down_deg``), is not what it is about to fly with."""
    meta = trained_metadata(policy)
    if meta is None:
        return
    trained = str(meta.get("box_frame", "camera"))
    if trained != box_frame:
        log.warning("the policy was trained on boxes in the %s frame and flies with the %s frame (--level-box)",
                    trained, box_frame)
    elif box_frame == "level":
        trained_hold = float(meta.get("level_hold_down_deg", 0.0) or 0.0)
        if abs(trained_hold - hold_down_deg) > 1e-6:
            log.warning("the policy was trained on level boxes held %g deg nose down and flies with %g "
                        "(--level-box %g)", trained_hold, hold_down_deg, trained_hold)


def add_approach_brake_argument(parser: argparse.ArgumentParser | argparse._ArgumentGroup) -> None:
    """``--approach-brake GAIN``: back off when the box grows fast (``agent.approach_brake``)."""
    parser.add_argument("--approach-brake", type=approach_brake_gain_arg, default=0.0, metavar="GAIN",
                        help="cap the policy's forward command at -GAIN x (box growth rate - 0.3/s) while the "
                             "intruder closes in (agent.approach_brake; default 0: off)")


def add_aim_offset_argument(parser: argparse.ArgumentParser | argparse._ArgumentGroup) -> None:
    """``--aim-offset H``: hold a far box above the centre (``agent.aim_offset``)."""
    parser.add_argument("--aim-offset", type=aim_offset_arg, default=0.0, metavar="H",
                        help="hold a far intruder's box H image heights above the centre, back to the centre as it "
                             "nears, so the chaser flies below it and sees it against the sky (agent.aim_offset; "
                             "e.g. 0.15; default 0: off)")


def add_search_argument(parser: argparse.ArgumentParser | argparse._ArgumentGroup) -> None:
    """``--search policy|pid``: who flies once the intruder has left the view (``agent.pid_search``)."""
    parser.add_argument("--search", choices=("policy", "pid"), default="policy",
                        help="who flies once the intruder has left the view: the policy itself (default), or the "
                             "PID's search (hold the heading and climb / descend after a far box that left by the "
                             "top / bottom, else turn towards the side it left by, and keep turning that way; a "
                             "steady box lost mid-image stays with the policy for 2 s first; --pid-gain tunes it; "
                             "agent.pid_search)")


aim_offset_arg = bounded_float("aim offset", 0.0, 0.5, high_open=True, unit="image heights")


def aim_offset_from_args(args: argparse.Namespace) -> "AimOffsetConfig | None":
    """The aim offset, or None when ``--aim-offset`` is 0 (or absent)."""
    from agent.aim_offset import AimOffsetConfig

    offset = float(getattr(args, "aim_offset", 0.0) or 0.0)
    return AimOffsetConfig(far_offset=offset) if offset > 0 else None


camera_pitch_arg = bounded_float("camera pitch", -90.0, 90.0, unit="degrees")


def aspect_arg(text: str) -> float:
    """An image's width over its height: ``W:H`` (``16:9``) or one number (``1.777``), within 0.2..5."""
    parts = text.split(":")
    try:
        value = float(parts[0]) / float(parts[1]) if len(parts) == 2 else float(text)
    except (ValueError, ZeroDivisionError):
        raise argparse.ArgumentTypeError(f"camera aspect: expected W:H (e.g. 16:9) or a number, got {text!r}") from None
    if not (math.isfinite(value) and 0.2 <= value <= 5.0):
        raise argparse.ArgumentTypeError(f"camera aspect must be within 0.2..5 (width over height), got {text}")
    return value


approach_brake_gain_arg = bounded_float("approach brake gain", 0.0)


def warn_on_camera_pitch(policy: object, camera_pitch_deg: float) -> None:
    """Log a warning when a trained policy's camera tilt (its checkpoint's ``camera_pitch_deg``;
    checkpoints without it were trained level) is not the one it is about to fly with."""
    meta = trained_metadata(policy)
    if meta is None:
        return
    trained = float(meta.get("camera_pitch_deg", 0.0))
    if abs(trained - camera_pitch_deg) > 0.5:
        log.warning("the policy was trained with the camera tilted %g deg and flies with %g deg (--camera-pitch)",
                    trained, camera_pitch_deg)


def approach_brake_from_args(args: argparse.Namespace) -> "ApproachBrakeConfig | None":
    """The brake at the control period, or None when ``--approach-brake`` is 0 (or absent)."""
    from agent.approach_brake import ApproachBrakeConfig

    gain = float(getattr(args, "approach_brake", 0.0) or 0.0)
    return ApproachBrakeConfig(gain=gain, dt=getattr(args, "control_period", 0.1)) if gain > 0 else None


def search_gains_from_args(args: argparse.Namespace) -> "PidGains | None":
    """``--search pid``: the searching PID's gains (``agent.pid_search.SEARCH_MEMORY`` over the PID's
    defaults, then ``--pid-gain``); None for ``--search policy`` (or absent)."""
    from agent.pid import PidGains
    from agent.pid_search import SEARCH_MEMORY

    if getattr(args, "search", "policy") != "pid":
        return None
    return apply_settings(PidGains, getattr(args, "pid_gain", ()), dt=getattr(args, "control_period", 0.1),
                          **SEARCH_MEMORY)


def pid_gains_from_args(args: argparse.Namespace) -> "PidGains":
    """``PidGains`` at the control period with ``--pid-gain`` applied."""
    from agent.pid import PidGains

    return apply_settings(PidGains, getattr(args, "pid_gain", ()), dt=getattr(args, "control_period", 0.1))


def env_config_from_args(args: argparse.Namespace, url: str) -> EnvConfig:
    size = started_camera_size(args)
    return EnvConfig(
        camera_aspect=4.0 / 3.0 if size is None else size[0] / size[1],  # the ground truth's frustum
        url=url,
        sysid=args.sysid,
        source=args.source,
        detector_weights=args.detector,
        detector_input=vision_detector_input(args),
        detector_threshold=args.detector_threshold,
        detector_refiner=not getattr(args, "no_refiner", False),
        weak_threshold=weak_threshold_or_none(args.weak_threshold),
        box_filter=tuple(args.box_filter),
        jpg_quality=args.jpeg_quality,
        roi_zoom=args.roi_zoom,
        ego_motion=not args.no_ego_motion,
        camera_mount_pitch_deg=getattr(args, "camera_pitch", 0.0),
        box_frame=box_frame_from_args(args),
        level_hold_down_deg=level_hold_from_args(args),
        control_period_s=args.control_period,
        connect_timeout_s=args.heartbeat_timeout,
        action_scale=ActionScale.preset(args.action_scale),
        altitude_floor=AltitudeFloor(min_m=args.min_altitude),
        reward=RewardConfig(max_steps=args.max_steps),
    )


def started_camera_size(args: argparse.Namespace) -> tuple[int, int] | None:
    """The camera of the SITL a vision run starts for itself (--camera-size); None with --connect
    or in tracker mode."""
    if args.connect or args.source != "vision":
        return None
    return getattr(args, "camera_size", None)


def vision_detector_input(args: argparse.Namespace) -> tuple[int, int] | None:
    """--detector-input, else the camera a SITL started for the run has (--camera-size), else None
    (with --connect the camera is whatever it is: the model's own input size)."""
    if args.detector_input is not None:
        return args.detector_input
    return None if args.connect else getattr(args, "camera_size", None)


def detector_problem(args: argparse.Namespace) -> str | None:
    """Why ``--source vision`` cannot run (no detector weights), before any simulator starts."""
    if args.source != "vision":
        return None
    from agent.vision.cnn_detector import DEFAULT_WEIGHTS

    path = Path(args.detector) if args.detector else DEFAULT_WEIGHTS
    if path.suffix == ".pt":
        path = path.with_suffix(".onnx")
    if not path.exists():
        return f"--source vision needs detector weights: {path} not found (train one with `chase detector`)"
    return None


@contextlib.contextmanager
def open_env(args: argparse.Namespace, run_dir: Path | None = None, config: EnvConfig | None = None) -> Iterator[ChaseEnv]:
    """The environment for a run: connected to ``--connect`` or to a SITL started for it."""
    sitl: SitlProcess | None = None
    stack = contextlib.ExitStack()
    if args.connect:
        url = args.connect
    else:
        camera = "tracker" if args.source == "tracker" else "frames"
        if run_dir is None:  # keep the SITL's saved parameters out of the working directory
            tmp = tempfile.TemporaryDirectory(prefix="chase-sitl-")
            stack.callback(tmp.cleanup)
            run_dir = Path(tmp.name)
        state_dir, log_path = run_dir / "sitl-state", run_dir / "sitl.log"
        if not args.mission:
            log.warning("no --mission, and %s is not there: the SITL's intruder will hover where it starts "
                        "(pass --mission FILE for the paper's episodes)", PAPER_MISSION)
        sitl = SitlProcess(SitlOptions(instance=args.instance, camera=camera, camera_size=started_camera_size(args),
                                       camera_pitch_deg=getattr(args, "camera_pitch", 0.0), mission=args.mission,
                                       extra=list(args.sitl_arg), log_path=log_path, state_dir=state_dir,
                                       tlog=args.tlog, lockstep=getattr(args, "lockstep", True)))  # replay --realtime: free
        url = sitl.url
    cfg = config or env_config_from_args(args, url)
    cfg.url = url
    env = None
    try:
        if sitl is not None:
            sitl.check_ports()  # another run on this instance: say so before binding its UDP port
        env = ChaseEnv(cfg)  # binds the UDP port before the SITL starts sending to it
        if sitl is not None:
            sitl.start()
        try:
            env.connect()
        except Exception:
            if sitl is not None:
                sitl.check_alive()  # a SITL that died says why
            raise
        env.sitl = sitl
        yield env
    finally:
        if env is not None:
            env.close()
        if sitl is not None:
            sitl.stop()
        stack.close()
