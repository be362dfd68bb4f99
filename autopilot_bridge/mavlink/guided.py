"""SET_POSITION_TARGET_LOCAL_NED / _GLOBAL_INT -> the autopilot's GUIDED API (MAVLINK.md §5).

ArduCopter's handlers (``GCS_Mavlink.cpp``), item by item:
- outside a guided mode the message is silently ignored;
- LOCAL_NED accepts frames LOCAL_NED(1), LOCAL_OFFSET_NED(7), BODY_NED(8), BODY_OFFSET_NED(9); any
  other frame stops and holds (``mode_guided.init(true)``);
- BODY frames rotate position xy, velocity and acceleration by the current *yaw only*; BODY_NED
  and both offset frames add the position to the current position; yaw in BODY frames is relative;
- FORCE_SET together with an acceleration is silently ignored (4.5/4.6);
- a NaN or |component| > 1000 in velocity (LOCAL: and acceleration) stops;
- type_mask: a set bit of a triple ignores the whole triple; dispatch pos+vel(+acc) ->
  posvelaccel, vel(+acc) -> velaccel, acc only -> accel, pos only -> destination, else stop;
- GLOBAL_INT frames 0/5 AMSL, 3/6 above home, 10/11 above terrain (flat world: the origin's
  ground); a bad lat/lon or unknown frame stops; pos+vel does not take terrain altitude.
SET_ATTITUDE_TARGET (``handle_message_set_attitude_target``), also GUIDED only:
- the thrust ignored, a quaternion off unit length by 1e-3 or more, or only some body rates given
  -> stop and hold; the attitude ignored -> the body rates alone;
- thrust 0..1 is a climb rate (0.5 hold, above it up to WPNAV_SPEED_UP, below down to WPNAV_SPEED_DN),
  or with GUID_OPTIONS bit 3 a collective thrust; a NaN thrust reads as the middle of its range
  (ArduPilot's constrain_float of NaN).
Beyond ArduPilot, for safety: a non-finite position, yaw or body rate also stops (ArduPilot would fly NaN).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from autopilot_bridge.mavlink.dialect import MAVLinkMessage, mavlink
from autopilot_bridge.modes.guided_angle import AngleTarget, quaternion_to_euler
from flightsim.geodesy import GeoPoint, geodetic_to_ned

M = mavlink
POS_IGNORE = 0x7
VEL_IGNORE = 0x38
ACC_IGNORE = 0x1C0
FORCE_SET = 0x200
YAW_IGNORE = 0x400
YAW_RATE_IGNORE = 0x800
ATT_RATES_IGNORE = 0x7  # ATTITUDE_TARGET_TYPEMASK_BODY_{ROLL,PITCH,YAW}_RATE_IGNORE
ATT_THROTTLE_IGNORE = 0x40
ATT_ATTITUDE_IGNORE = 0x80
GUID_OPTION_THRUST_AS_THRUST = 0x8
MAX_ABS_BODY_RATE = 50.0  # rad/s: beyond any airframe, a bad message

LOCAL_FRAMES = (M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_LOCAL_OFFSET_NED, M.MAV_FRAME_BODY_NED, M.MAV_FRAME_BODY_OFFSET_NED)
BODY_FRAMES = (M.MAV_FRAME_BODY_NED, M.MAV_FRAME_BODY_OFFSET_NED)
OFFSET_FRAMES = (M.MAV_FRAME_LOCAL_OFFSET_NED, M.MAV_FRAME_BODY_NED, M.MAV_FRAME_BODY_OFFSET_NED)
GLOBAL_AMSL = (M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT)
GLOBAL_REL = (M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
GLOBAL_TERRAIN = (M.MAV_FRAME_GLOBAL_TERRAIN_ALT, M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT)


def yaw_request_type() -> type:
    from autopilot_bridge.modes import YawRequest  # the core's type

    return YawRequest


def make_yaw(type_mask: int, yaw: float, yaw_rate: float, relative: bool) -> Any:
    YawRequest = yaw_request_type()
    use_yaw = not type_mask & YAW_IGNORE
    use_rate = not type_mask & YAW_RATE_IGNORE
    if use_yaw and use_rate:
        kind = "angle_rate"
    elif use_yaw:
        kind = "angle"
    elif use_rate:
        kind = "rate"
    else:
        kind = "none"
    return YawRequest(kind, float(yaw) if use_yaw else 0.0, float(yaw_rate) if use_rate else 0.0,
                      bool(relative and use_yaw))


def _sane(vec: np.ndarray) -> bool:
    """ArduCopter's sane_vel_or_acc_vector: no NaN and every component within +-1000."""
    return bool(np.all(np.isfinite(vec)) and np.all(np.abs(vec) <= 1000.0))


def _rot_yaw(vec: np.ndarray, yaw: float) -> np.ndarray:
    """Copter::rotate_body_frame_to_NE: rotate x/y by the vehicle's yaw; z unchanged."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([vec[0] * c - vec[1] * s, vec[0] * s + vec[1] * c, vec[2]])


class GuidedInput:
    """Converts the two setpoint messages into calls on ``autopilot.guided``."""

    def __init__(self, autopilot: Any, origin: GeoPoint) -> None:
        self.ap = autopilot
        self.origin = origin
        self.stops = 0  # how many setpoints ended in stop-and-hold (invalid input)
        self.ignored = 0  # dropped outside GUIDED or for FORCE_SET

    def _stop(self) -> None:
        self.stops += 1
        self.ap.guided.stop_and_hold()

    def _dispatch(self, mask: int, pos: np.ndarray | None, vel: np.ndarray | None, acc: np.ndarray | None,
                  yaw: Any) -> None:
        g = self.ap.guided
        if pos is not None and vel is not None:
            g.set_destination_posvelaccel(pos, vel, acc if acc is not None else np.zeros(3), yaw)
        elif pos is None and vel is not None:
            g.set_velaccel(vel, acc if acc is not None else np.zeros(3), yaw)
        elif pos is None and vel is None and acc is not None:
            g.set_accel(acc, yaw)
        elif pos is not None and vel is None and acc is None:
            g.set_destination(pos, yaw)
        else:
            self._stop()

    def _force_ignored(self, mask: int) -> bool:
        """FORCE_SET with an acceleration: force inputs are unsupported, the message is dropped."""
        if mask & FORCE_SET and not mask & ACC_IGNORE:
            self.ignored += 1
            return True
        return False

    def _yaw_ok(self, msg: MAVLinkMessage, mask: int) -> bool:
        return ((mask & YAW_IGNORE or math.isfinite(msg.yaw))
                and (mask & YAW_RATE_IGNORE or math.isfinite(msg.yaw_rate)))

    # --- SET_POSITION_TARGET_LOCAL_NED (84) ---------------------------------------------------
    def handle_local(self, msg: MAVLinkMessage) -> None:
        if not self.ap.in_guided_mode():
            self.ignored += 1
            return
        frame = int(msg.coordinate_frame)
        if frame not in LOCAL_FRAMES:
            self._stop()
            return
        mask = int(msg.type_mask)
        if self._force_ignored(mask):
            return
        state = self.ap.state
        yaw_now = float(state.yaw)
        body = frame in BODY_FRAMES
        pos = vel = acc = None
        if not mask & POS_IGNORE:
            pos = np.array([msg.x, msg.y, msg.z], dtype=float)
            if not np.all(np.isfinite(pos)):
                self._stop()
                return
            if body:
                pos = _rot_yaw(pos, yaw_now)
            if frame in OFFSET_FRAMES:
                pos = pos + np.asarray(state.position_ned, dtype=float)
        if not mask & VEL_IGNORE:
            vel = np.array([msg.vx, msg.vy, msg.vz], dtype=float)
            if not _sane(vel):
                self._stop()
                return
            if body:
                vel = _rot_yaw(vel, yaw_now)
        if not mask & ACC_IGNORE:
            acc = np.array([msg.afx, msg.afy, msg.afz], dtype=float)
            if not _sane(acc):
                self._stop()
                return
            if body:
                acc = _rot_yaw(acc, yaw_now)
        if not self._yaw_ok(msg, mask):
            self._stop()
            return
        self._dispatch(mask, pos, vel, acc, make_yaw(mask, msg.yaw, msg.yaw_rate, relative=body))

    # --- SET_POSITION_TARGET_GLOBAL_INT (86) --------------------------------------------------
    def handle_global(self, msg: MAVLinkMessage) -> None:
        if not self.ap.in_guided_mode():
            self.ignored += 1
            return
        mask = int(msg.type_mask)
        if self._force_ignored(mask):
            return
        frame = int(msg.coordinate_frame)
        pos = vel = acc = None
        if not mask & POS_IGNORE:
            lat, lon, alt = int(msg.lat_int), int(msg.lon_int), float(msg.alt)
            if abs(lat) > 900000000 or abs(lon) > 1800000000 or not math.isfinite(alt):
                self._stop()
                return
            if frame in GLOBAL_AMSL:
                amsl = alt
            elif frame in GLOBAL_REL:
                home = self.ap.home if getattr(self.ap, "home_set", False) else self.origin
                amsl = home.alt_m + alt
            elif frame in GLOBAL_TERRAIN and mask & VEL_IGNORE:
                amsl = self.origin.alt_m + alt  # flat terrain at the origin's ground
            else:
                self._stop()  # unknown frame, or pos+vel with terrain altitude
                return
            pos = np.array(geodetic_to_ned(self.origin, lat * 1e-7, lon * 1e-7, amsl), dtype=float)
        if not mask & VEL_IGNORE:
            vel = np.array([msg.vx, msg.vy, msg.vz], dtype=float)
            if not _sane(vel):
                self._stop()
                return
        if not mask & ACC_IGNORE:
            acc = np.array([msg.afx, msg.afy, msg.afz], dtype=float)
            if not np.all(np.isfinite(acc)):
                self._stop()
                return
        if not self._yaw_ok(msg, mask):
            self._stop()
            return
        self._dispatch(mask, pos, vel, acc, make_yaw(mask, msg.yaw, msg.yaw_rate, relative=False))

    # --- SET_ATTITUDE_TARGET (82) ---------------------------------------------------------------
    def handle_attitude(self, msg: MAVLinkMessage) -> None:
        nogps = bool(getattr(self.ap, "in_guided_nogps", lambda: False)())
        if not nogps and not self.ap.in_guided_mode():
            self.ignored += 1
            return
        target = self._attitude_target(msg)
        if target is None:
            if nogps:  # ArduPilot re-inits GUIDED, not the running GUIDED_NOGPS: no effect
                self.ignored += 1
            else:
                self._stop()
            return
        (self.ap.flightmode if nogps else self.ap.guided).set_angle(target)

    def _attitude_target(self, msg: MAVLinkMessage) -> AngleTarget | None:
        """The message as an AngleTarget, or None where ArduCopter would stop (see the module doc)."""
        mask = int(msg.type_mask)
        if mask & ATT_THROTTLE_IGNORE:
            return None
        attitude = None
        if not mask & ATT_ATTITUDE_IGNORE:
            q = tuple(float(v) for v in msg.q)
            if not all(math.isfinite(v) for v in q) or abs(sum(v * v for v in q) - 1.0) >= 1e-3:
                return None
            attitude = quaternion_to_euler(q)
        rate_bits = mask & ATT_RATES_IGNORE
        if rate_bits == 0:
            rates = (float(msg.body_roll_rate), float(msg.body_pitch_rate), float(msg.body_yaw_rate))
            if not all(math.isfinite(v) and abs(v) <= MAX_ABS_BODY_RATE for v in rates):
                return None
        elif rate_bits == ATT_RATES_IGNORE:
            rates = (0.0, 0.0, 0.0)
        else:
            return None  # some rates but not all: ill-defined
        thrust = float(msg.thrust)
        if int(self.ap.params["GUID_OPTIONS"]) & GUID_OPTION_THRUST_AS_THRUST:
            thrust = 0.0 if math.isnan(thrust) else max(-1.0, min(1.0, thrust))
            return AngleTarget(attitude, rates, thrust=thrust, use_thrust=True)
        return AngleTarget(attitude, rates, climb=self.thrust_to_climb(thrust))

    def thrust_to_climb(self, thrust: float) -> float:
        """The message's thrust 0..1 as a climb rate (m/s up): 0.5 holds the altitude."""
        thrust = 0.5 if math.isnan(thrust) else max(0.0, min(1.0, thrust))
        p = self.ap.params
        if thrust > 0.5:
            return (thrust - 0.5) * 2.0 * float(p["WPNAV_SPEED_UP"]) * 0.01
        if thrust < 0.5:
            return -(0.5 - thrust) * 2.0 * abs(float(p["WPNAV_SPEED_DN"])) * 0.01
        return 0.0
