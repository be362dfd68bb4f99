"""COMMAND_LONG / COMMAND_INT / SET_MODE for one vehicle, answered as ArduCopter does (MAVLINK.md §4).

COMMAND_LONG is converted to the COMMAND_INT form first (``GCS_Common.cpp::handle_command_long``:
frame GLOBAL_RELATIVE_ALT, x/y = param5/6 * 1e7) and every command is acked with COMMAND_ACK
(result, progress 0, result_param2 0, target = the sender) on the link it came from; unknown
commands are UNSUPPORTED. Acks are sent *before* any message a command queues (REQUEST_MESSAGE,
GET_HOME_POSITION), as ArduPilot defers those to its next send slot; MESSAGE_INTERVAL precedes its
ack, as in ``handle_command_get_message_interval``.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable

from autopilot_bridge.mavlink.dialect import MAVLinkMessage, mavlink
from autopilot_bridge.mavlink.streams import KNOWN_IDS

if TYPE_CHECKING:
    from autopilot_bridge.mavlink.links import Link
    from autopilot_bridge.mavlink.vehicle import VehicleComponent

log = logging.getLogger(__name__)
M = mavlink
R_ACCEPTED, R_TEMP_REJECTED, R_DENIED, R_UNSUPPORTED, R_FAILED = (
    M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_TEMPORARILY_REJECTED, M.MAV_RESULT_DENIED, M.MAV_RESULT_UNSUPPORTED,
    M.MAV_RESULT_FAILED)
ARM_MAGIC_FORCE = (2989.0, 21196.0)  # GCS.h: skip checks
DISARM_MAGIC_FORCE = 21196.0
MODE_GUIDED, MODE_LOITER, MODE_RTL, MODE_LAND = 4, 5, 6, 9
SCHED_LOOP_PERIOD_US = 2500  # ArduCopter's 400 Hz main loop


@dataclass(slots=True)
class Cmd:
    """A command in COMMAND_INT form (x, y in degE7 for positions)."""

    command: int
    p1: float
    p2: float
    p3: float
    p4: float
    x: int
    y: int
    z: float
    frame: int
    x_float: float  # COMMAND_LONG param5 as sent (for commands that use it as a plain number)
    y_float: float
    from_long: bool

    @classmethod
    def from_msg(cls, msg: MAVLinkMessage) -> "Cmd":
        if msg.get_type() == "COMMAND_LONG":
            p5, p6 = float(msg.param5), float(msg.param6)
            return cls(int(msg.command), float(msg.param1), float(msg.param2), float(msg.param3),
                       float(msg.param4), _degE7(p5), _degE7(p6), float(msg.param7),
                       M.MAV_FRAME_GLOBAL_RELATIVE_ALT, p5, p6, True)
        return cls(int(msg.command), float(msg.param1), float(msg.param2), float(msg.param3), float(msg.param4),
                   int(msg.x), int(msg.y), float(msg.z), int(msg.frame), float(msg.x), float(msg.y), False)


def _degE7(v: float) -> int:
    if not math.isfinite(v) or abs(v) > 214.0:
        return 2**31 - 1  # out of range: fails check_latlng
    return int(round(v * 1e7))


def _int(v: float, default: int = -1) -> int:
    return int(v) if math.isfinite(v) and abs(v) < 2**31 else default


def handle_command(vc: "VehicleComponent", msg: MAVLinkMessage, link: "Link", now: float) -> None:
    cmd = Cmd.from_msg(msg)
    handler = HANDLERS.get(cmd.command)
    after: list[Callable[[], None]] = []
    vc.defer_texts()
    try:
        result = R_UNSUPPORTED if handler is None else handler(vc, cmd, link, now, after)
    except Exception:  # noqa: BLE001 - a bad command must still be acked, never crash the loop
        log.exception("command %d failed", cmd.command)
        result = R_FAILED
    vc.ack(link, msg, cmd.command, result)
    vc.release_texts()
    for fn in after:
        fn()


def _outcome(vc: "VehicleComponent", outcome: object) -> int:
    """A core CommandOutcome -> MAV_RESULT. Its text is informational: the core queues its own
    STATUSTEXTs (pop_statustexts), which go out after the ack."""
    return int(getattr(outcome, "result", outcome))


# --- modes ------------------------------------------------------------------------------------
def set_mode_common(vc: "VehicleComponent", base_mode: float, custom_mode: float) -> int:
    """``_set_mode_common``: needs CUSTOM_MODE_ENABLED in base_mode; the mode number in custom_mode."""
    b = _int(base_mode, 0)
    if not b & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
        return R_DENIED
    mode = _int(custom_mode, -1)
    if mode < 0:
        return R_FAILED
    return _outcome(vc, vc.ap.request_mode(mode))


def do_set_mode(vc, c: Cmd, link, now, after) -> int:
    return set_mode_common(vc, c.p1, c.p2)


def _mode_cmd(mode: int):
    def handler(vc, c: Cmd, link, now, after) -> int:
        return _outcome(vc, vc.ap.request_mode(mode))
    return handler


# --- arming, takeoff ----------------------------------------------------------------------------
def arm_disarm(vc, c: Cmd, link, now, after) -> int:
    if c.p1 == 1.0:
        if vc.ap.armed:
            return R_ACCEPTED
        return _outcome(vc, vc.ap.arm(force=c.p2 in ARM_MAGIC_FORCE))
    if c.p1 == 0.0:
        if not vc.ap.armed:
            return R_ACCEPTED
        return _outcome(vc, vc.ap.disarm(force=c.p2 == DISARM_MAGIC_FORCE))
    return R_UNSUPPORTED


def nav_takeoff(vc, c: Cmd, link, now, after) -> int:
    if c.frame != M.MAV_FRAME_GLOBAL_RELATIVE_ALT:
        return R_DENIED  # metres above home only
    if not math.isfinite(c.z):
        return R_FAILED
    return _outcome(vc, vc.ap.user_takeoff(c.z))


def condition_yaw(vc, c: Cmd, link, now, after) -> int:
    if not all(math.isfinite(v) for v in (c.p1, c.p2, c.p3, c.p4)):
        return R_FAILED
    return _outcome(vc, vc.ap.condition_yaw(c.p1, c.p2, c.p3, c.p4))


def change_speed(vc, c: Cmd, link, now, after) -> int:
    if not (math.isfinite(c.p1) and math.isfinite(c.p2)):
        return R_FAILED
    return _outcome(vc, vc.ap.change_speed(int(c.p1), c.p2))


def do_reposition(vc, c: Cmd, link, now, after) -> int:
    """``handle_command_int_do_reposition``: DENIED outside guided unless the CHANGE_MODE flag is set."""
    change_mode = bool(_int(c.p2, 0) & M.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE)
    if not vc.ap.in_guided_mode() and not change_mode:
        return R_DENIED
    if abs(c.x) > 900000000 or abs(c.y) > 1800000000 or (c.x == 0 and c.y == 0) or not math.isfinite(c.z):
        return R_DENIED  # Location::sanitize would substitute the current position
    pos = vc.global_to_ned(c.x, c.y, c.z, c.frame)
    if pos is None:
        return R_DENIED
    if not vc.ap.in_guided_mode():
        r = _outcome(vc, vc.ap.request_mode(MODE_GUIDED))
        if r != R_ACCEPTED:
            return R_FAILED
    from autopilot_bridge.mavlink.guided import make_yaw
    vc.ap.guided.set_destination(pos, make_yaw(0xC00, 0.0, 0.0, False))
    return R_ACCEPTED


# --- messages and streams -----------------------------------------------------------------------
def set_message_interval(vc, c: Cmd, link, now, after) -> int:
    """``handle_command_set_message_interval``: p1 id, p2 us (0 default, -1 stop), p3 must be 0."""
    if c.p3 != 0.0:
        return R_DENIED
    msgid = _int(c.p1, -1)
    if msgid not in KNOWN_IDS:
        vc.send_text(M.MAV_SEVERITY_INFO, f"No ap_message for mavlink id ({max(msgid, 0)})")
        return R_DENIED
    if not math.isfinite(c.p2):
        return R_DENIED
    us = c.p2
    if us == -1.0:
        interval = None
    elif us == 0.0:
        interval = 1.0 if msgid == M.MAVLINK_MSG_ID_HEARTBEAT else vc.streams_of(link).default_interval(msgid)
    elif us < 0:
        return R_DENIED
    else:
        ms = max(1, min(60000, int(us // 1000)))
        if ms * 800 < SCHED_LOOP_PERIOD_US:  # faster than 80% of the main loop
            return R_DENIED
        interval = ms / 1000.0
    vc.set_interval(link, msgid, interval, now)
    return R_ACCEPTED


def get_message_interval(vc, c: Cmd, link, now, after) -> int:
    msgid = _int(c.p1, -1)
    if not 0 <= msgid < 2 << 15:
        return R_FAILED
    if msgid not in KNOWN_IDS:
        us = 0
    else:
        interval = vc.get_interval(link, msgid)
        us = -1 if interval is None else int(round(interval * 1e6))
    vc.send(M.MAVLink_message_interval_message(msgid, us), link)
    return R_ACCEPTED


def request_message(vc, c: Cmd, link, now, after) -> int:
    msgid = _int(c.p1, -1)
    if msgid not in KNOWN_IDS or not vc.can_build(msgid, now):
        return R_FAILED
    after.append(lambda: vc.send_now(msgid, link, now))
    return R_ACCEPTED


def request_autopilot_capabilities(vc, c: Cmd, link, now, after) -> int:
    if c.p1 != 1.0:
        return R_FAILED
    after.append(lambda: vc.send_now(M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, link, now))
    return R_ACCEPTED


def mission_start(vc, c: Cmd, link, now, after) -> int:
    """MAV_CMD_MISSION_START (Copter: params ignored): AUTO, and a finished mission starts over."""
    fn = getattr(vc.ap, "start_mission", None)
    if not callable(fn):
        return R_UNSUPPORTED
    return R_ACCEPTED if _outcome(vc, fn()) == R_ACCEPTED else R_FAILED


def set_mission_current(vc, c: Cmd, link, now, after) -> int:
    """MAV_CMD_DO_SET_MISSION_CURRENT: the next command AUTO flies (param1 = seq)."""
    fn = getattr(vc.ap, "set_mission_current", None)
    if not callable(fn):
        return R_UNSUPPORTED
    if not math.isfinite(c.p1) or not fn(int(c.p1)):
        return R_DENIED
    after.append(lambda: vc.send_now(M.MAVLINK_MSG_ID_MISSION_CURRENT, None, now))
    return R_ACCEPTED


def get_home_position(vc, c: Cmd, link, now, after) -> int:
    if vc.view.home() is None:
        return R_FAILED
    after.append(lambda: vc.send_home(link, now))
    return R_ACCEPTED


def run_prearm_checks(vc, c: Cmd, link, now, after) -> int:
    if vc.ap.armed:
        return R_TEMP_REJECTED
    fn = getattr(vc.ap, "run_prearm_checks", None)
    if callable(fn):
        fn(now)
    return R_ACCEPTED


HANDLERS: dict[int, Callable[..., int]] = {
    M.MAV_CMD_DO_SET_MODE: do_set_mode,
    M.MAV_CMD_COMPONENT_ARM_DISARM: arm_disarm,
    M.MAV_CMD_NAV_TAKEOFF: nav_takeoff,
    M.MAV_CMD_CONDITION_YAW: condition_yaw,
    M.MAV_CMD_DO_CHANGE_SPEED: change_speed,
    M.MAV_CMD_NAV_LAND: _mode_cmd(MODE_LAND),
    M.MAV_CMD_NAV_RETURN_TO_LAUNCH: _mode_cmd(MODE_RTL),
    M.MAV_CMD_NAV_LOITER_UNLIM: _mode_cmd(MODE_LOITER),
    M.MAV_CMD_DO_REPOSITION: do_reposition,
    M.MAV_CMD_MISSION_START: mission_start,
    M.MAV_CMD_DO_SET_MISSION_CURRENT: set_mission_current,
    M.MAV_CMD_SET_MESSAGE_INTERVAL: set_message_interval,
    M.MAV_CMD_GET_MESSAGE_INTERVAL: get_message_interval,
    M.MAV_CMD_REQUEST_MESSAGE: request_message,
    M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: request_autopilot_capabilities,
    M.MAV_CMD_GET_HOME_POSITION: get_home_position,
    M.MAV_CMD_RUN_PREARM_CHECKS: run_prearm_checks,
}
