"""The vehicle client: an ArduCopter (real, SITL, or our emulator) seen only through MAVLink.

``MavlinkVehicle`` does what a companion computer does with ArduCopter (MAVLINK.md sections 1-6):
connect, wait for the autopilot's heartbeat, ask for telemetry, GUIDED, arm with retries while
pre-arm checks fail, NAV_TAKEOFF, body-frame velocity + yaw-rate setpoints, watch for the mode
leaving GUIDED or a disarm, land. Every wait has a deadline: a vehicle that stops answering raises
``VehicleTimeout``, never hangs.

Setpoint frame: MAV_FRAME_BODY_OFFSET_NED (9) with type_mask 0x5C7 (1479: ignore position,
acceleration and yaw; use velocity and yaw rate). ArduCopter rotates velocity by the current yaw
for both BODY_NED (8) and BODY_OFFSET_NED (9) (``Copter::rotate_body_frame_to_NE``; the two differ
only for positions), so for velocity they are the same; 9 is the frame the ArduPilot wiki documents
for body-relative velocity and the one older firmware (Copter 3.x) accepts, so it is the default
(``body_frame=8`` is available). The yaw *rate* is always sent, even 0: with yaw ignored as well,
ArduCopter turns the nose into the direction of travel (WP_YAW_BEHAVIOR), which would swing the
camera off the intruder.

Lockstep (our simulator only, agent/mavlink_numbers.py): ``advance(ms)`` sends CMD_ADVANCE to the
world-control component (sysid, 250) and reads every message up to its COMMAND_ACK; in lockstep the
vehicle's clock only moves on ``advance``, so the waits below (mode, arm, takeoff) advance time
themselves instead of sleeping.

Ground truth: the intruder's own telemetry (sysid 2 in our SITL) is cached in ``intruder`` for
rewards and metrics; it must never enter an observation.
"""

from __future__ import annotations

import contextlib
import logging
import math
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any, Callable, Iterable, Iterator

import numpy as np

from agent import mavlink_numbers as wc
from agent.mavconn import connect

log = logging.getLogger(__name__)

# MAVLink enums used here (common.xml), named locally so the reader sees the numbers.
MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_MODE_FLAG_SAFETY_ARMED = 128
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
COPTER_TYPES = {2, 3, 4, 13, 14, 15, 29, 35}  # quad, coaxial, heli, hexa, octo, tri, dodeca, deca
MAV_TYPE_ONBOARD_CONTROLLER = 18
MAV_AUTOPILOT_INVALID = 8
MAV_STATE_ACTIVE = 4
MAV_RESULT_ACCEPTED, MAV_RESULT_TEMPORARILY_REJECTED, MAV_RESULT_DENIED = 0, 1, 2
MAV_RESULT_UNSUPPORTED, MAV_RESULT_FAILED, MAV_RESULT_IN_PROGRESS = 3, 4, 5
RESULT_NAMES = {0: "ACCEPTED", 1: "TEMPORARILY_REJECTED", 2: "DENIED", 3: "UNSUPPORTED", 4: "FAILED",
                5: "IN_PROGRESS", 6: "CANCELLED"}
MAV_CMD_NAV_TAKEOFF = 22
MAV_CMD_DO_SET_MODE = 176
MAV_CMD_COMPONENT_ARM_DISARM = 400
MAV_CMD_SET_MESSAGE_INTERVAL = 511
MAV_CMD_REQUEST_MESSAGE = 512
MAV_DATA_STREAM_POSITION, MAV_DATA_STREAM_EXTRA1, MAV_DATA_STREAM_EXTENDED_STATUS = 6, 10, 2
MAV_FRAME_BODY_NED, MAV_FRAME_BODY_OFFSET_NED = 8, 9
# type_mask: ignore x,y,z (0x7), ax,ay,az (0x1C0) and yaw (0x400); keep vx,vy,vz and yaw_rate.
TYPE_MASK_VEL_YAWRATE = 0x0007 | 0x01C0 | 0x0400  # 1479
MODE_NAMES = {0: "STABILIZE", 1: "ACRO", 2: "ALT_HOLD", 3: "AUTO", 4: "GUIDED", 5: "LOITER", 6: "RTL",
              7: "CIRCLE", 9: "LAND", 11: "DRIFT", 13: "SPORT", 14: "FLIP", 15: "AUTOTUNE", 16: "POSHOLD",
              17: "BRAKE", 18: "THROW", 19: "AVOID_ADSB", 20: "GUIDED_NOGPS", 21: "SMART_RTL",
              22: "FLOWHOLD", 23: "FOLLOW", 24: "ZIGZAG", 25: "SYSTEMID", 26: "AUTOROTATE", 27: "AUTO_RTL",
              28: "TURTLE"}

# Message ids streamed from the autopilot (SET_MESSAGE_INTERVAL), and the REQUEST_DATA_STREAM
# groups holding them for a fallback.
MSG_HEARTBEAT, MSG_SYS_STATUS, MSG_ATTITUDE, MSG_LOCAL_POSITION_NED = 0, 1, 30, 32
MSG_GLOBAL_POSITION_INT, MSG_HOME_POSITION, MSG_EXTENDED_SYS_STATE = 33, 242, 245


def mode_name(mode: int | None) -> str:
    return "unknown" if mode is None else MODE_NAMES.get(mode, f"mode {mode}")


class _Cork:
    def __init__(self) -> None:
        self.buf = bytearray()

    def write(self, data: bytes) -> None:
        self.buf += data


class VehicleError(RuntimeError):
    """Anything that stops the vehicle from doing what was asked; the message says why."""


class VehicleTimeout(VehicleError):
    """The vehicle (or the simulator) did not answer within its deadline."""


class CommandRejected(VehicleError):
    """A COMMAND_ACK came back with a result other than ACCEPTED."""

    def __init__(self, command: int, result: int, detail: str = "") -> None:
        self.command, self.result = command, result
        super().__init__(f"command {command} answered {RESULT_NAMES.get(result, result)}{': ' + detail if detail else ''}")


class FlightInterrupted(VehicleError):
    """The vehicle left GUIDED or disarmed while the agent was flying it (pilot, failsafe, crash)."""


@dataclass
class Telemetry:
    """The latest state one vehicle reported. Positions and velocities local NED (m, m/s) from the
    EKF origin; angles in radians; ``*_wall`` are ``time.monotonic()`` receive times."""

    sysid: int
    compid: int = 1
    vehicle_type: int = 0
    mode: int | None = None
    armed: bool = False
    system_status: int = 0
    heartbeat_wall: float | None = None
    time_boot_ms: int | None = None
    attitude: np.ndarray | None = None  # roll, pitch, yaw
    rates: np.ndarray | None = None  # rollspeed, pitchspeed, yawspeed
    attitude_wall: float | None = None
    position_ned: np.ndarray | None = None
    velocity_ned: np.ndarray | None = None
    local_wall: float | None = None
    lat_deg: float | None = None
    lon_deg: float | None = None
    alt_amsl_m: float | None = None
    relative_alt_m: float | None = None
    global_wall: float | None = None
    landed_state: int | None = None
    home_set: bool = False
    statustexts: deque = field(default_factory=lambda: deque(maxlen=64))  # (wall, severity, text)
    last_message_wall: float | None = None

    @property
    def yaw(self) -> float | None:
        return None if self.attitude is None else float(self.attitude[2])

    @property
    def altitude_m(self) -> float | None:
        """Height above home: GLOBAL_POSITION_INT.relative_alt, else -down of LOCAL_POSITION_NED."""
        if self.relative_alt_m is not None:
            return self.relative_alt_m
        return None if self.position_ned is None else -float(self.position_ned[2])

    def update(self, msg: Any, now: float) -> None:
        mtype = msg.get_type()
        self.last_message_wall = now
        if mtype == "HEARTBEAT":
            self.vehicle_type = int(msg.type)
            self.mode = int(msg.custom_mode) if msg.base_mode & MAV_MODE_FLAG_CUSTOM_MODE_ENABLED else None
            self.armed = bool(msg.base_mode & MAV_MODE_FLAG_SAFETY_ARMED)
            self.system_status = int(msg.system_status)
            self.heartbeat_wall = now
        elif mtype == "ATTITUDE":
            self.time_boot_ms = int(msg.time_boot_ms)
            self.attitude = np.array([msg.roll, msg.pitch, msg.yaw], dtype=np.float64)
            self.rates = np.array([msg.rollspeed, msg.pitchspeed, msg.yawspeed], dtype=np.float64)
            self.attitude_wall = now
        elif mtype == "LOCAL_POSITION_NED":
            self.time_boot_ms = int(msg.time_boot_ms)
            self.position_ned = np.array([msg.x, msg.y, msg.z], dtype=np.float64)
            self.velocity_ned = np.array([msg.vx, msg.vy, msg.vz], dtype=np.float64)
            self.local_wall = now
        elif mtype == "GLOBAL_POSITION_INT":
            self.lat_deg, self.lon_deg = msg.lat * 1e-7, msg.lon * 1e-7
            self.alt_amsl_m, self.relative_alt_m = msg.alt * 1e-3, msg.relative_alt * 1e-3
            self.global_wall = now
        elif mtype == "EXTENDED_SYS_STATE":
            self.landed_state = int(msg.landed_state)
        elif mtype == "HOME_POSITION":
            self.home_set = True
        elif mtype == "STATUSTEXT":
            text = msg.text if isinstance(msg.text, str) else bytes(msg.text).decode("ascii", "replace")
            self.statustexts.append((now, int(msg.severity), text.rstrip("\0")))

    def clear_state(self) -> None:
        """Forget kinematic state (after a simulator reset the old values are wrong)."""
        self.attitude = self.rates = self.position_ned = self.velocity_ned = None
        self.attitude_wall = self.local_wall = self.global_wall = None
        self.relative_alt_m = None

    def texts_since(self, t: float) -> list[str]:
        return [text for (when, _sev, text) in self.statustexts if when >= t]


@dataclass
class VehicleConfig:
    """How to reach and drive the vehicle. Times in seconds (wall clock unless said otherwise)."""

    url: str = "udpin:0.0.0.0:14550"
    sysid: int | None = None  # None: the first ArduPilot copter heartbeat (not intruder_sysid)
    intruder_sysid: int | None = wc.INTRUDER_SYSID  # ground truth source; None for a real flight
    source_system: int = 255
    source_component: int = 191  # MAV_COMP_ID_ONBOARD_COMPUTER
    baud: int | None = None  # a serial url's baud (None: the one in the url, else 115200)
    heartbeat_timeout_s: float = 15.0
    command_timeout_s: float = 1.5  # per try
    command_retries: int = 3
    link_timeout_s: float = 5.0  # nothing from the vehicle for this long -> VehicleTimeout
    telemetry_hz: float = 10.0
    body_frame: int = MAV_FRAME_BODY_OFFSET_NED
    arm_timeout_s: float = 90.0  # real SITL refuses arming for ~40 s after boot
    arm_retry_s: float = 2.0
    takeoff_timeout_s: float = 60.0
    mode_timeout_s: float = 5.0
    lockstep: bool = False  # the peer is our simulator in lockstep: waits advance sim time
    lockstep_step_ms: int = 100  # sim time advanced per wait iteration in lockstep
    advance_timeout_s: float = 10.0  # wall time allowed for one CMD_ADVANCE beyond the span itself
    agent_heartbeat_s: float = 1.0


class MavlinkVehicle:
    """A MAVLink vehicle (ArduCopter semantics). Use as a context manager or call ``close()``."""

    def __init__(self, url: str | None = None, config: VehicleConfig | None = None, **overrides: Any) -> None:
        cfg = config or VehicleConfig()
        if url is not None:
            overrides["url"] = url
        for key, value in overrides.items():
            if not hasattr(cfg, key):
                raise TypeError(f"unknown vehicle option {key!r}")
            setattr(cfg, key, value)
        if cfg.body_frame not in (MAV_FRAME_BODY_NED, MAV_FRAME_BODY_OFFSET_NED):
            raise ValueError(f"body_frame must be 8 (BODY_NED) or 9 (BODY_OFFSET_NED), got {cfg.body_frame}")
        self.config = cfg
        self.conn = connect(cfg.url, source_system=cfg.source_system, source_component=cfg.source_component,
                            baud=cfg.baud)
        self.sysid: int | None = cfg.sysid
        self.compid: int = 1
        self.telemetry: Telemetry | None = None
        self.intruder: Telemetry | None = None
        self.sim_time_ms: int | None = None  # from CMD_ADVANCE acks
        self._listeners: list[Callable[[Any], None]] = []
        self._acks: deque = deque(maxlen=64)
        self._last_agent_heartbeat = -math.inf
        self._collect: list[Any] | None = None
        self._advancing: tuple[int, int] | None = None  # (sysid, ms) of a span begun, not finished
        self.messages_received = 0

    # -- plumbing ---------------------------------------------------------------------------------
    def add_listener(self, fn: Callable[[Any], None]) -> None:
        """Call ``fn(msg)`` for every message received (frames, tracker)."""
        self._listeners.append(fn)

    def close(self) -> None:
        try:
            self.conn.close()
        except OSError:
            pass

    def __enter__(self) -> "MavlinkVehicle":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def mav(self) -> Any:
        return self.conn.mav

    def _dispatch(self, msg: Any) -> None:
        mtype = msg.get_type()
        if mtype == "BAD_DATA":
            return
        self.messages_received += 1
        now = time.monotonic()
        src, comp = msg.get_srcSystem(), msg.get_srcComponent()
        if self.sysid is not None and src == self.sysid:
            if comp == self.compid and self.telemetry is not None:
                self.telemetry.update(msg, now)
            elif mtype == "STATUSTEXT" and self.telemetry is not None:
                self.telemetry.update(msg, now)  # texts from any component of the vehicle
        elif src == self.config.intruder_sysid and src != self.sysid:
            if self.intruder is None and mtype == "HEARTBEAT" and msg.autopilot == MAV_AUTOPILOT_ARDUPILOTMEGA:
                self.intruder = Telemetry(src, comp)
                log.info("intruder (ground truth) sysid %d compid %d", src, comp)
            if self.intruder is not None and comp == self.intruder.compid:
                self.intruder.update(msg, now)
        if mtype == "COMMAND_ACK":
            self._acks.append(msg)
        elif mtype == "STATUSTEXT" and src == self.sysid:
            text = msg.text if isinstance(msg.text, str) else bytes(msg.text).decode("ascii", "replace")
            log.log(logging.WARNING if msg.severity <= 4 else logging.INFO, "vehicle %d: %s", src, text)
        if self._collect is not None:
            self._collect.append(msg)
        for fn in self._listeners:
            fn(msg)

    def _recv(self, deadline: float) -> Any | None:
        """One message (dispatched), or None once ``deadline`` (monotonic) has passed."""
        while True:
            msg = self.conn.recv_msg()
            if msg is not None:
                if msg.get_type() != "BAD_DATA":
                    self._dispatch(msg)
                    return msg
                continue
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return None
            self.conn.select(min(remaining, 0.05))

    def pump(self, duration_s: float = 0.0) -> int:
        """Read and dispatch everything that arrives within ``duration_s`` (0: what is queued now)."""
        deadline = time.monotonic() + duration_s
        n = 0
        while self._recv(deadline) is not None:
            n += 1
        self._maybe_send_heartbeat()
        return n

    def _maybe_send_heartbeat(self) -> None:
        # Companion computers announce themselves at 1 Hz (wall clock outside lockstep; per sim
        # second in lockstep, so the vehicle's sim-time GCS-failsafe timer sees a steady rate).
        now = (self.sim_time_ms or 0) / 1000.0 if self.config.lockstep else time.monotonic()
        if now - self._last_agent_heartbeat >= self.config.agent_heartbeat_s or now < self._last_agent_heartbeat:
            self._last_agent_heartbeat = now
            self.mav.heartbeat_send(MAV_TYPE_ONBOARD_CONTROLLER, MAV_AUTOPILOT_INVALID, 0, 0, MAV_STATE_ACTIVE)

    def check_link(self) -> None:
        """Raise VehicleTimeout if the vehicle has been silent for longer than ``link_timeout_s``."""
        t = self.telemetry
        last = t.last_message_wall if t else None
        if last is None or time.monotonic() - last > self.config.link_timeout_s:
            silent = "never answered" if last is None else f"silent for {time.monotonic() - last:.1f} s"
            raise VehicleTimeout(f"vehicle {self.sysid} on {self.config.url} {silent}")

    # -- connection -------------------------------------------------------------------------------
    def wait_heartbeat(self, timeout_s: float | None = None) -> Telemetry:
        """Wait for an ArduPilot copter autopilot's HEARTBEAT and lock onto its sysid/compid.

        Camera (type 30), GCS (6) and other non-autopilot heartbeats are ignored; with ``sysid`` None
        the first copter that is not the intruder (``intruder_sysid``) is taken.
        """
        cfg = self.config
        timeout_s = cfg.heartbeat_timeout_s if timeout_s is None else timeout_s
        deadline = time.monotonic() + timeout_s
        seen: set[str] = set()
        next_nudge = time.monotonic() + 0.5
        while True:
            msg = self._recv(min(deadline, next_nudge))
            if msg is None:
                if time.monotonic() >= deadline:
                    extra = f" (heard only: {', '.join(sorted(seen))})" if seen else ""
                    raise VehicleTimeout(
                        f"no heartbeat from an ArduPilot copter autopilot on {cfg.url} within {timeout_s:.0f} s{extra}"
                    )
                if cfg.lockstep:  # a lockstep simulator sends heartbeats only as its clock moves
                    self._nudge_lockstep()
                next_nudge = time.monotonic() + 0.5
                continue
            if msg.get_type() != "HEARTBEAT":
                continue
            src, comp = msg.get_srcSystem(), msg.get_srcComponent()
            if msg.autopilot != MAV_AUTOPILOT_ARDUPILOTMEGA or msg.type not in COPTER_TYPES:
                seen.add(f"sysid {src} compid {comp} type {msg.type} autopilot {msg.autopilot}")
                continue
            if (cfg.sysid is not None and src != cfg.sysid) or (cfg.sysid is None and src == cfg.intruder_sysid):
                continue
            self.sysid, self.compid = src, comp
            self.telemetry = Telemetry(src, comp)
            self.telemetry.update(msg, time.monotonic())
            log.info("vehicle sysid %d compid %d: %s, %s", src, comp, mode_name(self.telemetry.mode),
                     "armed" if self.telemetry.armed else "disarmed")
            if self.intruder is not None and self.intruder.sysid == src:
                self.intruder = None  # an explicit --sysid equal to intruder_sysid: no ground truth
            return self.telemetry

    def wait_intruder(self, timeout_s: float = 5.0) -> Telemetry:
        """Wait for the intruder's heartbeat (ground truth; simulator or a cooperative target)."""
        if self.config.intruder_sysid is None:
            raise VehicleError("no intruder sysid configured")
        self.wait_until(lambda: self.intruder is not None, timeout_s,
                        f"heartbeat of the intruder (sysid {self.config.intruder_sysid})")
        return self.intruder

    def _nudge_lockstep(self) -> None:
        sysid = self.sysid or self.config.sysid or wc.CHASER_SYSID
        self.mav.command_long_send(sysid, wc.WORLD_CONTROL_COMPID, wc.CMD_ADVANCE, 0,
                                   self.config.lockstep_step_ms, 0, 0, 0, 0, 0, 0)

    def request_streams(self, hz: float | None = None, *, sysids: Iterable[int] | None = None) -> None:
        """Ask for ATTITUDE, LOCAL_POSITION_NED, GLOBAL_POSITION_INT, HEARTBEAT at ``hz`` and
        SYS_STATUS/EXTENDED_SYS_STATE at 1 Hz, from the vehicle and (for ground truth) the intruder.

        SET_MESSAGE_INTERVAL first; where the autopilot denies it or does not answer,
        REQUEST_DATA_STREAM (POSITION, EXTRA1, EXTENDED_STATUS) as MAVProxy does.
        """
        hz = self.config.telemetry_hz if hz is None else hz
        targets = list(sysids) if sysids is not None else [self._need_sysid()] + (
            [self.intruder.sysid] if self.intruder is not None else [])
        fast = (MSG_ATTITUDE, MSG_LOCAL_POSITION_NED, MSG_GLOBAL_POSITION_INT, MSG_HEARTBEAT)
        slow = (MSG_SYS_STATUS, MSG_EXTENDED_SYS_STATE)
        done: set[int] = set()
        while True:
            if sysids is None and self.intruder is not None and self.intruder.sysid not in targets:
                targets.append(self.intruder.sysid)  # its heartbeat arrived while we were asking
            todo = [t for t in targets if t not in done]
            if not todo:
                break
            sysid = todo[0]
            done.add(sysid)
            fallback = False
            for msg_id, rate in [(m, hz) for m in fast] + [(m, 1.0) for m in slow]:
                try:
                    result = self.set_message_interval(msg_id, rate, sysid=sysid)
                except VehicleTimeout:
                    log.warning("sysid %d does not answer SET_MESSAGE_INTERVAL", sysid)
                    fallback = True
                    break
                if result != MAV_RESULT_ACCEPTED and msg_id in fast and msg_id != MSG_HEARTBEAT:
                    fallback = True
            if fallback:
                log.info("sysid %d: SET_MESSAGE_INTERVAL not honoured, falling back to REQUEST_DATA_STREAM", sysid)
                for stream in (MAV_DATA_STREAM_POSITION, MAV_DATA_STREAM_EXTRA1, MAV_DATA_STREAM_EXTENDED_STATUS):
                    self.mav.request_data_stream_send(sysid, 1, stream, max(1, int(round(hz))), 1)

    def set_message_interval(self, msg_id: int, hz: float, *, sysid: int | None = None,
                             compid: int | None = None, timeout_s: float | None = None,
                             retries: int | None = None) -> int:
        """MAV_CMD_SET_MESSAGE_INTERVAL; returns the MAV_RESULT (0 = accepted). hz <= 0 stops it."""
        interval_us = -1 if hz <= 0 else int(round(1e6 / hz))
        return self.command(MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, interval_us, sysid=sysid, compid=compid,
                            timeout_s=timeout_s, retries=retries, check=False)

    def _need_sysid(self) -> int:
        if self.sysid is None:
            raise VehicleError("no vehicle yet: call wait_heartbeat() first")
        return self.sysid

    # -- commands ---------------------------------------------------------------------------------
    def command(self, command: int, *params: float, sysid: int | None = None, compid: int | None = None,
                timeout_s: float | None = None, retries: int | None = None, check: bool = True) -> int:
        """COMMAND_LONG with retries (confirmation counts up); wait for its COMMAND_ACK.

        Returns the MAV_RESULT; with ``check`` a result other than ACCEPTED raises CommandRejected.
        No ack after every try raises VehicleTimeout.
        """
        sysid = self._need_sysid() if sysid is None else sysid
        compid = self.compid if compid is None else compid
        p = [float(v) for v in params] + [0.0] * (7 - len(params))
        timeout_s = self.config.command_timeout_s if timeout_s is None else timeout_s
        tries = 1 + (self.config.command_retries if retries is None else retries)
        for attempt in range(tries):
            self._acks.clear()
            self.mav.command_long_send(sysid, compid, command, min(attempt, 255), *p)
            ack = self._wait_ack(command, sysid, compid, time.monotonic() + timeout_s)
            if ack is not None:
                if ack.result == MAV_RESULT_IN_PROGRESS:
                    ack = self._wait_ack(command, sysid, compid, time.monotonic() + 10 * timeout_s, final=True)
                    if ack is None:
                        break
                if check and ack.result != MAV_RESULT_ACCEPTED:
                    raise CommandRejected(command, int(ack.result), self._recent_texts())
                return int(ack.result)
        raise VehicleTimeout(f"no COMMAND_ACK for command {command} from {sysid}/{compid} on {self.config.url} "
                             f"after {tries} tries of {timeout_s:.1f} s")

    def _wait_ack(self, command: int, sysid: int, compid: int, deadline: float, final: bool = False) -> Any | None:
        while True:
            for ack in list(self._acks):
                if (ack.command == command and ack.get_srcSystem() == sysid
                        and (ack.get_srcComponent() == compid or compid == 0)
                        and not (final and ack.result == MAV_RESULT_IN_PROGRESS)):
                    self._acks.remove(ack)
                    return ack
            if self._recv(deadline) is None:
                return None

    def _recent_texts(self, seconds: float = 3.0) -> str:
        if self.telemetry is None:
            return ""
        return "; ".join(self.telemetry.texts_since(time.monotonic() - seconds))

    # -- waiting in vehicle time ------------------------------------------------------------------
    def wait_until(self, predicate: Callable[[], bool], timeout_s: float, what: str) -> None:
        """Wait until ``predicate()``: ``timeout_s`` of vehicle time (sim time in lockstep, where time is
        advanced here; wall time otherwise). Raises VehicleTimeout naming ``what``."""
        wall_deadline = time.monotonic() + (timeout_s if not self.config.lockstep else
                                            timeout_s + self.config.advance_timeout_s * 3)
        sim_left_ms = timeout_s * 1000.0
        while not predicate():
            if self.config.lockstep:
                if sim_left_ms <= 0:
                    raise VehicleTimeout(f"{what}: not within {timeout_s:.0f} s of simulated time")
                self.advance(self.config.lockstep_step_ms)
                sim_left_ms -= self.config.lockstep_step_ms
            else:
                if self._recv(min(wall_deadline, time.monotonic() + 0.1)) is None and time.monotonic() >= wall_deadline:
                    raise VehicleTimeout(f"{what}: not within {timeout_s:.0f} s")
                self.check_link()
            if time.monotonic() > wall_deadline:
                raise VehicleTimeout(f"{what}: not within {timeout_s:.0f} s")

    def sleep(self, seconds: float) -> None:
        """Let ``seconds`` of vehicle time pass while reading messages."""
        if self.config.lockstep:
            self.advance(int(round(seconds * 1000)))
        else:
            self.pump(seconds)

    # -- flight -----------------------------------------------------------------------------------
    @property
    def mode(self) -> int | None:
        return None if self.telemetry is None else self.telemetry.mode

    @property
    def armed(self) -> bool:
        return bool(self.telemetry and self.telemetry.armed)

    def has_position(self, max_age_s: float = 3.0) -> bool:
        t = self.telemetry
        return bool(t and t.local_wall is not None and time.monotonic() - t.local_wall <= max_age_s
                    and t.attitude is not None)

    def set_mode(self, mode: int, timeout_s: float | None = None) -> None:
        """DO_SET_MODE(CUSTOM_MODE_ENABLED, mode); check the ack, then the heartbeat's custom_mode."""
        timeout_s = self.config.mode_timeout_s if timeout_s is None else timeout_s
        if self.mode == mode:
            return
        self.command(MAV_CMD_DO_SET_MODE, MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode)
        self.wait_until(lambda: self.mode == mode, timeout_s, f"heartbeat to show {mode_name(mode)}")
        log.info("mode %s", mode_name(mode))

    def arm(self, timeout_s: float | None = None, force: bool = False) -> None:
        """Arm, retrying while pre-arm checks fail; give up after ``timeout_s`` with their reasons."""
        cfg = self.config
        timeout_s = cfg.arm_timeout_s if timeout_s is None else timeout_s
        start_wall, start_sim = time.monotonic(), self.sim_time_ms
        reasons: list[str] = []
        while not self.armed:
            t0 = time.monotonic()
            result = self.command(MAV_CMD_COMPONENT_ARM_DISARM, 1, 2989 if force else 0, check=False)
            if result == MAV_RESULT_ACCEPTED:
                self.wait_until(lambda: self.armed, cfg.mode_timeout_s, "heartbeat to show armed")
                break
            texts = [t for t in self.telemetry.texts_since(t0 - 1.0) if t.startswith(("PreArm", "Arm"))]
            for text in texts:
                if text not in reasons:
                    reasons.append(text)
                    log.warning("arming refused: %s", text)
            elapsed = self._elapsed_s(start_wall, start_sim)
            if elapsed >= timeout_s:
                why = "; ".join(reasons[-5:]) or f"result {RESULT_NAMES.get(result, result)}, no reason given"
                raise VehicleError(f"vehicle {self.sysid} would not arm within {timeout_s:.0f} s: {why}")
            self.sleep(cfg.arm_retry_s)
        log.info("armed")

    def _elapsed_s(self, start_wall: float, start_sim: int | None) -> float:
        if self.config.lockstep and start_sim is not None and self.sim_time_ms is not None:
            return (self.sim_time_ms - start_sim) / 1000.0
        return time.monotonic() - start_wall

    def takeoff(self, altitude_m: float, timeout_s: float | None = None, fraction: float = 0.95) -> None:
        """NAV_TAKEOFF to ``altitude_m`` above home (GUIDED, armed, landed); wait until near it."""
        if not (math.isfinite(altitude_m) and altitude_m > 0):
            raise ValueError(f"takeoff altitude must be > 0 m, got {altitude_m}")
        self.command(MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, altitude_m)
        timeout_s = self.config.takeoff_timeout_s if timeout_s is None else timeout_s

        def high_enough() -> bool:
            self.check_flying()
            alt = self.telemetry.altitude_m
            return alt is not None and alt >= fraction * altitude_m

        self.wait_until(high_enough, timeout_s, f"climb to {altitude_m:.1f} m")
        log.info("took off to %.1f m", self.telemetry.altitude_m)

    def prepare_guided_flight(self, altitude_m: float = 10.0, *, change_mode: bool = True) -> None:
        """GUIDED, armed and airborne: whatever of that is missing, done in order."""
        if self.mode != wc.MODE_GUIDED:
            if not change_mode:
                raise VehicleError(f"vehicle is in {mode_name(self.mode)}, not GUIDED, and mode changes are off")
            self.set_mode(wc.MODE_GUIDED)
        if not self.armed:
            self.arm()
            self.takeoff(altitude_m)
        elif (self.telemetry.altitude_m or 0.0) < 0.5:
            self.takeoff(altitude_m)

    def send_velocity_body(self, forward: float, right: float, down: float, yaw_rate: float) -> None:
        """Body-frame velocity (m/s, x forward, y right, z down) and yaw rate (rad/s, + clockwise)."""
        vals = (forward, right, down, yaw_rate)
        if not all(math.isfinite(v) for v in vals):
            raise ValueError(f"setpoint must be finite, got {vals}")
        t = self.telemetry
        boot_ms = (t.time_boot_ms or 0) if t else 0
        self.mav.set_position_target_local_ned_send(
            boot_ms & 0xFFFFFFFF, self._need_sysid(), self.compid, self.config.body_frame,
            TYPE_MASK_VEL_YAWRATE, 0, 0, 0, forward, right, down, 0, 0, 0, 0, yaw_rate)

    def hold(self) -> None:
        """Zero velocity and yaw rate (GUIDED keeps position)."""
        self.send_velocity_body(0.0, 0.0, 0.0, 0.0)

    def flight_problem(self) -> str | None:
        """Why the agent must stop flying (mode not GUIDED, disarmed), or None."""
        if self.telemetry is None:
            return "no vehicle"
        if not self.armed:
            return "vehicle disarmed"
        if self.mode != wc.MODE_GUIDED:
            texts = self._recent_texts(5.0)
            return f"mode changed to {mode_name(self.mode)}" + (f" ({texts})" if texts else "")
        return None

    def check_flying(self) -> None:
        problem = self.flight_problem()
        if problem:
            raise FlightInterrupted(problem)

    def land(self, wait: bool = False, timeout_s: float = 120.0) -> None:
        self.set_mode(wc.MODE_LAND)
        if wait:
            self.wait_until(lambda: not self.armed, timeout_s, "landing and disarm")

    # -- simulator only ---------------------------------------------------------------------------
    @contextlib.contextmanager
    def corked(self) -> Iterator[None]:
        """Messages sent inside the block leave in one datagram at its end (one syscall, one wake-up
        of the peer: on a loaded machine a UDP send costs a context switch)."""
        real, cork = self.mav.file, _Cork()
        self.mav.file = cork
        try:
            yield
        finally:
            self.mav.file = real
            if cork.buf:
                real.write(bytes(cork.buf))

    def advance(self, ms: int, setpoint: tuple[float, float, float, float] | None = None) -> list[Any]:
        """Lockstep: simulate ``ms`` milliseconds; return every message that arrived before the ack.

        ``setpoint`` (forward, right, down, yaw rate), if given, goes out in the same datagram just
        before the command, so it applies to the whole span.
        """
        self.begin_advance(ms, setpoint)
        return self.finish_advance()

    def begin_advance(self, ms: int, setpoint: tuple[float, float, float, float] | None = None) -> None:
        """The sending half of ``advance``: the simulator works while the caller does something else
        (a learning update), then ``finish_advance`` collects the span's messages and its ack."""
        ms = int(ms)
        if not 1 <= ms <= wc.MAX_ADVANCE_MS:
            raise ValueError(f"advance span must be 1..{wc.MAX_ADVANCE_MS} ms, got {ms}")
        if self._advancing is not None:
            raise VehicleError("a lockstep span is already in flight: finish_advance() first")
        sysid = self.sysid or self.config.sysid or wc.CHASER_SYSID
        self._acks.clear()
        with self.corked():
            if setpoint is not None:
                self.send_velocity_body(*setpoint)
            self.mav.command_long_send(sysid, wc.WORLD_CONTROL_COMPID, wc.CMD_ADVANCE, 0, ms, 0, 0, 0, 0, 0, 0)
        self._advancing = (sysid, ms)

    def finish_advance(self) -> list[Any]:
        if self._advancing is None:
            raise VehicleError("no lockstep span in flight: begin_advance() first")
        sysid, ms = self._advancing
        self._advancing = None
        self._collect = collected = []
        try:
            deadline = time.monotonic() + self.config.advance_timeout_s
            ack = self._wait_ack(wc.CMD_ADVANCE, sysid, wc.WORLD_CONTROL_COMPID, deadline)
        finally:
            self._collect = None
        if ack is None:
            raise VehicleTimeout(f"simulator on {self.config.url} did not finish a {ms} ms lockstep span within "
                                 f"{self.config.advance_timeout_s:.0f} s (is it running with --lockstep?)")
        if ack.result != MAV_RESULT_ACCEPTED:
            raise CommandRejected(wc.CMD_ADVANCE, int(ack.result), "the simulator is not in lockstep")
        self.sim_time_ms = int(getattr(ack, "result_param2", 0) or 0)
        self._maybe_send_heartbeat()
        return collected

    def probe_lockstep(self, timeout_s: float = 1.0) -> bool:
        """True if the peer is our simulator in lockstep (a 1 ms CMD_ADVANCE is accepted)."""
        try:
            result = self.command(wc.CMD_ADVANCE, 1, compid=wc.WORLD_CONTROL_COMPID, timeout_s=timeout_s,
                                  retries=0, check=False)
        except VehicleTimeout:
            return False
        return result == MAV_RESULT_ACCEPTED

    def reset(self, seed: int, airborne: bool = True) -> None:
        """Simulator episode reset: new start poses and intruder mission drawn from ``seed``."""
        if not 0 <= int(seed) <= wc.MAX_SEED:
            raise ValueError(f"seed must be in 0..{wc.MAX_SEED} (exact as a float32 command param), got {seed}")
        # a reset simulates the take-off to the start poses and may build a scene or the renderer (seconds
        # on a loaded machine): a patient wait, since a resent reset is run again after the first
        self.command(wc.CMD_RESET, int(seed), 1 if airborne else 0, compid=wc.WORLD_CONTROL_COMPID,
                     timeout_s=max(self.config.command_timeout_s, 15.0), retries=1)
        for t in (self.telemetry, self.intruder):
            if t is not None:
                t.clear_state()

    def set_pose(self, sysid: int, north: float, east: float, down: float, yaw_deg: float) -> None:
        """Simulator only: place vehicle ``sysid`` hovering at rest at NED metres from home."""
        self.command(wc.CMD_SET_POSE, sysid, north, east, down, yaw_deg, compid=wc.WORLD_CONTROL_COMPID)
        for t in (self.telemetry, self.intruder):
            if t is not None and t.sysid == sysid:
                t.clear_state()
