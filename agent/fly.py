"""``chase fly``: fly a chaser policy in real time against any MAVLink vehicle (SITL or hardware).

No simulator commands are used: only what a companion computer sends to ArduCopter (streams,
GUIDED, arming, NAV_TAKEOFF, body-frame velocity + yaw-rate setpoints). Before anything moves the
vehicle is checked, and the command refuses to start (exit code 2, the reason logged) when:

- no ArduPilot copter heartbeat arrives (wrong URL, vehicle off);
- the vehicle reports a critical/failsafe state (HEARTBEAT system_status CRITICAL/EMERGENCY);
- no position estimate arrives (LOCAL_POSITION_NED + ATTITUDE), so GUIDED cannot fly;
- it is not in GUIDED and ``--no-mode-change`` forbids switching, or the mode change is refused;
- the camera sends nothing (no tracker reports / frames; with ``--video``, the local camera or file
  gives no frame);
- it is disarmed and ``--no-arm`` is given, or arming is refused (the PreArm reasons are quoted).

While flying, a mode change away from GUIDED (pilot takeover, failsafe) or a disarm stops the agent
at once (exit code 3) and nothing more is sent. At the end (``--duration`` or Ctrl-C) the vehicle
is left holding in GUIDED, or told to LAND/RTL/LOITER with ``--on-exit``.

Frames come over MAVLink (a camera component, as the SITL's) or, with ``--video SRC``, from a camera
the companion computer reads itself (``agent.video``): ArduPilot routes MAVLink images but has no
camera of its own to send. ``--leash`` / ``--max-altitude`` shape every setpoint so the chaser stays
within a range of where the chase began and under a ceiling (``agent.leash``), as
``--min-altitude`` keeps it above a floor. ``run(args, recorder)`` reports the flight, step by
step, to a ``FlightRecorder`` (``chase fly --out``: ``chase.fly_record``).
"""

from __future__ import annotations

import argparse
import logging
import time
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from agent import mavlink_numbers as wc
from agent.action import ActionScale, AltitudeFloor, min_altitude_arg, scale_action
from agent.boxsource import TrackerSource, VisionSource
from agent.level_box import level_box
from agent.observation import ObservationBuilder
from agent.vehicle import MavlinkVehicle, VehicleConfig, VehicleError, VehicleTimeout, mode_name
from agent.vision_args import add_vision_arguments, box_filter_config, weak_threshold_or_none

log = logging.getLogger(__name__)

EXIT_REFUSED = 2
EXIT_INTERRUPTED = 3
MAV_STATE_CRITICAL, MAV_STATE_EMERGENCY = 5, 6
ON_EXIT_MODES = {"land": wc.MODE_LAND, "rtl": wc.MODE_RTL, "loiter": wc.MODE_LOITER}


class Refused(Exception):
    """The vehicle is not in a state the agent may fly; the message says why."""


@dataclass(frozen=True)
class FlightStep:
    """One control step of a flight, for a recorder: the setpoint sent, then the box seen after it
    (the order of ``ChaseEnv.step``'s info)."""

    step: int  # 1-based
    wall_s: float  # since the chase began
    setpoint: tuple[float, float, float, float]  # forward, right, down m/s; yaw rate rad/s (+ = clockwise)
    box: tuple[float, float, float, float] | None  # the camera path's normalised box (None: not in view)
    frame: Any = None  # vision: the newest frame (agent.frames.Frame), else None


class FlightRecorder(Protocol):
    """What ``run`` tells a recorder (``chase fly --out``: chase.fly_record), so the agent stays free of it."""

    def attach(self, vehicle: MavlinkVehicle) -> None:
        """The vehicle is connected (before the pre-flight checks)."""

    def step(self, vehicle: MavlinkVehicle, step: FlightStep) -> None:
        """One control step has been flown."""

    def close(self, code: int, problem: str | None) -> None:
        """The flight is over with exit ``code``; ``problem``: why it stopped early, if it did."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--connect", default="udpin:0.0.0.0:14550", metavar="URL",
                        help="MAVLink URL (udpin:0.0.0.0:14550, tcp:127.0.0.1:5760, /dev/ttyACM0, ...)")
    parser.add_argument("--baud", type=int, default=None,
                        help="a serial --connect's baud rate (default: the one in the URL, e.g. /dev/ttyUSB0,57600, "
                             "else 115200); a SiK radio and ArduPilot's SERIALn_BAUD default want 57600")
    parser.add_argument("--policy", default="shipped", help="shipped | pid | PATH to a DDPG checkpoint")
    parser.add_argument("--sysid", type=int, default=None, help="the chaser's system id (default: first copter)")
    parser.add_argument("--intruder-sysid", type=int, default=None,
                        help="a cooperative intruder's sysid, for logging the true distance only")
    parser.add_argument("--source", choices=("tracker", "vision"), default="tracker")
    parser.add_argument("--detector", default=None, help="vision: detector weights, a detector.onnx or a folder holding one (default: the shipped one)")
    parser.add_argument("--video", type=_video_arg, default=None, metavar="SRC",
                        help="vision: frames from the companion computer's own camera instead of MAVLink image "
                             "transmission (which ArduPilot does not implement): a device index (0 = /dev/video0), "
                             "a file (played at its frame rate), or a stream URL OpenCV's FFmpeg backend opens "
                             "(rtsp://...); the camera's attitude is the autopilot's ATTITUDE (agent.video)")
    parser.add_argument("--video-loop", action="store_true",
                        help="vision: a --video file starts again at its end (a recorded clip for a dry run)")
    add_vision_arguments(parser)
    parser.add_argument("--roi-zoom", type=float, default=0.0, metavar="FACTOR",
                        help="vision: zoom of a second detector pass around a small tracked box, e.g. 2 "
                             "(default 0: none)")
    parser.add_argument("--no-ego-motion", action="store_true",
                        help="vision: do not turn the box filter's track by the camera's own rotation")
    parser.add_argument("--camera-hfov", type=float, default=90.0,
                        help="the camera's horizontal field of view in degrees (the vision path's ego-motion warp, --level-box)")
    from agent.config import (add_aim_offset_argument, add_approach_brake_argument, add_level_box_argument,
                              add_pid_gain_argument, add_search_argument, aspect_arg, camera_pitch_arg)

    parser.add_argument("--camera-pitch", "--camera-mount-pitch", dest="camera_mount_pitch", type=camera_pitch_arg,
                        default=0.0, metavar="DEG",
                        help="vision: degrees the camera is tilted up from the body's x axis (ego-motion warp; "
                             "the same as chase eval's --camera-pitch)")
    add_level_box_argument(parser)
    parser.add_argument("--camera-aspect", type=aspect_arg, default=4.0 / 3.0, metavar="W:H",
                        help="--level-box with the tracker source: the camera's image width over height, "
                             "e.g. 16:9 (default 4:3, the simulated camera's); with frames their own size is used")
    parser.add_argument("--camera-sysid", type=int, default=None, help="camera's system id (default: the chaser's)")
    parser.add_argument("--camera-compid", type=int, default=wc.CAMERA_COMPID)
    parser.add_argument("--action-scale", choices=("default", "paper", "policy"), default="policy",
                        help="action limits; 'policy' = what the policy was trained with (default if unknown)")
    parser.add_argument("--control-period", type=float, default=0.1, help="seconds between setpoints")
    add_pid_gain_argument(parser)
    add_approach_brake_argument(parser)
    add_aim_offset_argument(parser)
    add_search_argument(parser)
    parser.add_argument("--duration", type=float, default=None, help="seconds to chase (default: until Ctrl-C)")
    parser.add_argument("--min-altitude", type=min_altitude_arg, default=3.0, metavar="M",
                        help="never command a descent below M metres above home; below it, climb (default 3; "
                             "0: off). An intruder that lands would otherwise be followed into the ground")
    from agent.leash import leash_range_arg, max_altitude_arg

    parser.add_argument("--leash", type=leash_range_arg, default=0.0, metavar="M",
                        help="never command the chaser farther than M metres horizontally from where the chase "
                             "began: the speed outwards is capped so it can stop in time, and past M it comes "
                             "back (agent.leash; default 0: off). Set the autopilot's fence too")
    parser.add_argument("--max-altitude", type=max_altitude_arg, default=0.0, metavar="M",
                        help="never command a climb above M metres above home, the same way (default 0: off)")
    parser.add_argument("--takeoff-alt", type=float, default=10.0, help="metres above home if it must take off")
    parser.add_argument("--no-mode-change", action="store_true", help="refuse unless already in GUIDED")
    parser.add_argument("--no-arm", action="store_true", help="refuse unless already armed and flying")
    parser.add_argument("--on-exit", choices=("hold", "land", "rtl", "loiter"), default="hold")
    parser.add_argument("--heartbeat-timeout", type=float, default=10.0)
    parser.add_argument("--position-timeout", type=float, default=10.0)
    parser.add_argument("--camera-timeout", type=float, default=5.0)
    parser.add_argument("--arm-timeout", type=float, default=60.0)


def _video_arg(text: str) -> str | int:
    from agent.video import video_source_arg

    try:
        return video_source_arg(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def preflight(vehicle: MavlinkVehicle, source: Any, args: argparse.Namespace) -> None:
    """Raise Refused with a reason unless the vehicle can be flown; arm and take off if allowed."""
    try:
        t = vehicle.wait_heartbeat(args.heartbeat_timeout)
    except VehicleTimeout as exc:
        raise Refused(str(exc)) from None
    if t.system_status in (MAV_STATE_CRITICAL, MAV_STATE_EMERGENCY):
        raise Refused(f"vehicle {vehicle.sysid} reports system_status {t.system_status} (failsafe or critical)")
    try:
        vehicle.request_streams(1.0 / args.control_period)
    except VehicleError as exc:
        raise Refused(f"vehicle does not accept stream requests: {exc}") from None
    deadline = time.monotonic() + args.position_timeout
    while not vehicle.has_position() and time.monotonic() < deadline:
        vehicle.pump(0.1)
    if not vehicle.has_position():
        raise Refused(f"no position estimate from vehicle {vehicle.sysid} within {args.position_timeout:.0f} s "
                      "(no LOCAL_POSITION_NED/ATTITUDE): GUIDED cannot fly without one")
    if vehicle.mode != wc.MODE_GUIDED and args.no_mode_change:
        raise Refused(f"vehicle is in {mode_name(vehicle.mode)}, not GUIDED, and --no-mode-change was given")
    if not vehicle.armed and args.no_arm:
        raise Refused("vehicle is disarmed and --no-arm was given")
    receiver = getattr(source, "receiver", None)
    if receiver is not None and getattr(receiver, "camera_sysid", 1) is None:
        receiver.camera_sysid = vehicle.sysid  # a camera of the companion computer's own rides on this vehicle
    source.attach(vehicle)
    deadline = time.monotonic() + args.camera_timeout
    while not source.seen_anything() and time.monotonic() < deadline:
        vehicle.pump(0.1)
    if not source.seen_anything():
        if getattr(args, "video", None) is not None:
            raise Refused(f"no frames from video source {args.video!r} within {args.camera_timeout:.0f} s")
        what = "CAMERA_TRACKING_IMAGE_STATUS" if args.source == "tracker" else "image frames"
        raise Refused(f"no {what} from camera {args.camera_sysid or vehicle.sysid}/{args.camera_compid} "
                      f"within {args.camera_timeout:.0f} s")
    try:
        if vehicle.mode != wc.MODE_GUIDED:
            vehicle.set_mode(wc.MODE_GUIDED)
        if not vehicle.armed:
            vehicle.arm(timeout_s=args.arm_timeout)
            vehicle.takeoff(args.takeoff_alt)
        elif (vehicle.telemetry.altitude_m or 0.0) < 0.5:
            vehicle.takeoff(args.takeoff_alt)
    except VehicleError as exc:
        raise Refused(str(exc)) from None


def _scale(args: argparse.Namespace, policy: Any) -> ActionScale:
    if args.action_scale != "policy":
        return ActionScale.preset(args.action_scale)
    meta = getattr(policy, "metadata", None) or {}
    return ActionScale(**meta["action_scale"]) if "action_scale" in meta else ActionScale()


def run(args: argparse.Namespace, recorder: FlightRecorder | None = None) -> int:
    from agent.config import (aim_offset_from_args, approach_brake_from_args, box_frame_from_args, level_hold_from_args,
                              pid_gains_from_args, search_gains_from_args, warn_on_box_frame, warn_on_camera_pitch)
    from agent.policy import PolicyNotFound, load_policy

    try:
        policy = load_policy(args.policy, pid_gains=pid_gains_from_args(args), torch_threads=1,
                             approach_brake=approach_brake_from_args(args), aim_offset=aim_offset_from_args(args),
                             search_gains=search_gains_from_args(args))
    except (PolicyNotFound, ValueError) as exc:
        log.error("refusing to fly: %s", exc)
        return EXIT_REFUSED
    if args.video is not None and args.source != "vision":
        log.error("refusing to fly: --video gives frames for the detector: it needs --source vision")
        return EXIT_REFUSED
    scale = _scale(args, policy)
    warn_on_camera_pitch(policy, args.camera_mount_pitch)
    warn_on_box_frame(policy, box_frame_from_args(args), level_hold_from_args(args))
    vcfg = VehicleConfig(url=args.connect, sysid=args.sysid, intruder_sysid=args.intruder_sysid, lockstep=False,
                         baud=args.baud,
                         heartbeat_timeout_s=args.heartbeat_timeout, arm_timeout_s=args.arm_timeout)
    try:
        vehicle = MavlinkVehicle(config=vcfg)
    except (OSError, ValueError) as exc:
        log.error("refusing to fly: %s", exc)
        return EXIT_REFUSED
    with vehicle:
        camera_sysid = args.camera_sysid
        if args.source == "tracker":
            source: Any = TrackerSource(camera_sysid or 1, args.camera_compid, 1.0 / args.control_period)
        else:
            from agent.vision.box_filter import BoxFilter
            from agent.vision.cnn_detector import detector_pair
            from agent.vision.ego_motion import EgoMotionConfig
            from agent.vision.roi_zoom import zoom_from_factor

            try:
                zoom = zoom_from_factor(args.roi_zoom)
                ego = None if args.no_ego_motion else EgoMotionConfig(args.camera_hfov, args.camera_mount_pitch)
                detector, near_detector = detector_pair(args.detector, args.detector_input, args.detector_threshold,
                                                        refiner=not args.no_refiner)
                feed = None
                if args.video is not None:
                    from agent.video import VideoFeed

                    # None until --sysid (_retarget_camera) or the heartbeat (preflight) names the
                    # vehicle: its ATTITUDE turns the track
                    feed = VideoFeed(args.video, camera_sysid=camera_sysid, loop=args.video_loop)
            except (OSError, ValueError) as exc:  # FileNotFoundError is an OSError
                log.error("refusing to fly with --source vision: %s", exc)
                return EXIT_REFUSED
            source = VisionSource(detector, camera_sysid=camera_sysid or 1, camera_compid=args.camera_compid,
                                  jpg_quality=args.jpeg_quality, zoom=zoom, ego_motion=ego,
                                  box_filter=BoxFilter(box_filter_config(args.box_filter)),
                                  near_detector=near_detector,
                                  weak_threshold=weak_threshold_or_none(args.weak_threshold), receiver=feed)
        code, problem = EXIT_REFUSED, None
        if recorder is not None:
            recorder.attach(vehicle)
        try:
            try:
                if camera_sysid is None and args.sysid is not None:
                    _retarget_camera(source, args.sysid)
                preflight(vehicle, source, args)
            except Refused as exc:
                log.error("refusing to fly: %s", exc)
                source.detach(vehicle)  # stop the stream asked for (or the video reader)
                problem = f"refused: {exc}"
                return EXIT_REFUSED
            code, problem = chase(vehicle, source, policy, scale, args, recorder)
            return code
        except BaseException as exc:  # a command refused mid-flight, a SIGTERM (SystemExit): recorded, then raised
            code = exc.code if isinstance(exc, SystemExit) and isinstance(exc.code, int) else 1
            problem = f"{type(exc).__name__}: {exc}"
            raise
        finally:
            if recorder is not None:
                recorder.close(code, problem)


def _retarget_camera(source: Any, sysid: int) -> None:
    reader = getattr(source, "reader", None) or getattr(source, "receiver", None)
    reader.camera_sysid = sysid


def chase(vehicle: MavlinkVehicle, source: Any, policy: Any, scale: ActionScale, args: argparse.Namespace,
          recorder: FlightRecorder | None = None) -> tuple[int, str | None]:
    """The real-time loop: one setpoint per control period until --duration, Ctrl-C or an interruption.
    Returns (exit code, why it stopped early or None)."""
    from agent.leash import Leash

    builder = ObservationBuilder(scale)
    floor = AltitudeFloor(min_m=args.min_altitude)
    leash = Leash(max_range_m=getattr(args, "leash", 0.0), max_altitude_m=getattr(args, "max_altitude", 0.0))
    t = vehicle.telemetry
    anchor = None if t.position_ned is None else np.array(t.position_ned[:2], float)  # where the chase began
    if leash.active:
        parts = [f"ceiling {leash.max_altitude_m:g} m above home"] if leash.max_altitude_m else []
        if leash.max_range_m:
            parts.insert(0, f"{leash.max_range_m:g} m from N {anchor[0]:.1f} E {anchor[1]:.1f}" if anchor is not None
                         else "no range: no position to anchor it")
        log.info("leash: %s", ", ".join(parts))
    policy.reset()
    source.reset()

    def observed(box: Any) -> Any:  # --level-box: the box a held camera would see (agent.level_box)
        if getattr(args, "level_box", None) is None:
            return box
        frame = getattr(source, "last_frame", None)  # a normalised box needs the image's aspect to turn
        aspect = frame.width / frame.height if frame is not None else getattr(args, "camera_aspect", 4.0 / 3.0)
        return level_box(box, t.attitude, hfov_deg=args.camera_hfov, aspect=aspect,
                         mount_pitch_deg=args.camera_mount_pitch, hold_down_deg=args.level_box)

    obs = builder.reset(observed(source.box()), t.velocity_ned, t.yaw)
    period = args.control_period
    start = next_tick = time.monotonic()
    steps = seen = leashed = 0
    code = 0
    problem: str | None = None
    log.info("chasing (policy %s, %s source, %.0f Hz%s)", args.policy, args.source, 1.0 / period,
             ", the PID searching" if getattr(args, "search", "policy") == "pid" else "")
    try:
        while args.duration is None or time.monotonic() - start < args.duration:
            problem = vehicle.flight_problem()
            if problem:
                log.error("stopping: %s", problem)
                code = EXIT_INTERRUPTED
                break
            cmd = floor.limit(scale_action(policy.act(obs), scale), t.altitude_m)
            if leash.active:
                offset = None if anchor is None or t.position_ned is None else t.position_ned[:2] - anchor
                held = leash.limit(cmd, t.yaw, offset, t.altitude_m)
                leashed += held is not cmd
                cmd = held
            setpoint = (cmd.forward_mps, cmd.right_mps, cmd.down_mps, cmd.yaw_rate_rads)
            vehicle.send_velocity_body(*setpoint)
            next_tick += period
            vehicle.pump(max(0.0, next_tick - time.monotonic()))
            vehicle.check_link()
            box = source.box()
            seen += box is not None
            steps += 1
            obs = builder.step(observed(box), t.velocity_ned, t.yaw)
            if recorder is not None:
                recorder.step(vehicle, FlightStep(steps, time.monotonic() - start, setpoint, box,
                                                  getattr(source, "last_frame", None)))
    except KeyboardInterrupt:
        log.info("interrupted")
    except VehicleTimeout as exc:
        log.error("stopping: %s", exc)
        source.detach(vehicle)
        return EXIT_INTERRUPTED, str(exc)
    finally:
        log.info("%d steps, intruder in view %.0f %% of them", steps, 100.0 * seen / max(steps, 1))
        if leash.active:
            log.info("the leash shaped %d setpoints", leashed)
        if getattr(policy, "search_steps", None) is not None:
            log.info("the PID searched on %d of them", policy.search_steps)
            if getattr(policy, "coast_steps", 0):
                log.info("and coasted on a box lost mid-image on %d", policy.coast_steps)
    if code == 0:
        _on_exit(vehicle, args.on_exit)
    source.detach(vehicle)
    return code, problem


def _on_exit(vehicle: MavlinkVehicle, what: str) -> None:
    try:
        vehicle.hold()
        if what in ON_EXIT_MODES:
            vehicle.set_mode(ON_EXIT_MODES[what])
    except VehicleError as exc:
        log.error("could not %s at exit: %s", what, exc)
