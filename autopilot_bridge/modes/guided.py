"""GUIDED (AC/mode_guided.cpp, 4.5/4.6 defaults: GUID_OPTIONS = 0).

Sub-modes and what they do each tick:
- TAKEOFF: NAV_TAKEOFF climb (modes/takeoff.py), then holds the target altitude.
- POS: ``set_destination``; the position controller shapes a straight line to it at <= WPNAV_SPEED
  (WPNAV_SPEED_UP/DN vertically). Never times out; only a yaw rate stops after GUID_TIMEOUT.
- VELACCEL: ``set_velaccel``; velocity (not clipped to WPNAV_SPEED) with acceleration feed-forward,
  position-stabilised (the shaped trajectory integrates position, so drift is corrected).
- POSVELACCEL: ``set_destination_posvelaccel``; the position target moves with the velocity.
- ACCEL: ``set_accel``; jerk-limited acceleration, integrated into the velocity/position trajectory.
- ANGLE: ``set_angle`` (SET_ATTITUDE_TARGET); attitude or body rates with a climb rate or thrust,
  no horizontal control (modes/guided_angle.py); levels and holds altitude after GUID_TIMEOUT.
After GUID_TIMEOUT without a new velocity/acceleration target the targets are zeroed: the vehicle
decelerates (accel/jerk limited) and holds, still in GUIDED. Landed or disarmed, targets are stored but
the motors stay at ground idle: only NAV_TAKEOFF leaves the ground.

All public setters take NED numpy arrays (m, m/s, m/s^2) in the EKF-origin frame and a YawRequest;
they return False (and stop and hold) for non-finite or absurd values.
"""

from __future__ import annotations

import math
from enum import Enum
from typing import Sequence

from autopilot_bridge.control.motors import DesiredSpool
from autopilot_bridge.modes import ModeNumber
from autopilot_bridge.modes.base import Mode, SpeedOverrides
from autopilot_bridge.modes.guided_angle import AngleTarget, GuidedAngle
from autopilot_bridge.modes.takeoff import AutoTakeoff
from autopilot_bridge.modes.yaw import NO_YAW, YawRequest

MAX_ABS_POS = 1.0e6  # m: anything beyond is a bad message, not a destination
MAX_ABS_VEL_ACC = 1000.0  # MAVLINK.md section 5: |component| > 1000 -> stop


class SubMode(Enum):
    TAKEOFF = "takeoff"
    POS = "pos"
    VELACCEL = "velaccel"
    POSVELACCEL = "posvelaccel"
    ACCEL = "accel"
    ANGLE = "angle"


def _vec3(v: Sequence[float] | None, limit: float) -> tuple[float, float, float] | None:
    """Three finite floats within +-limit, else None."""
    if v is None:
        return None
    try:
        a, b, c = (float(x) for x in v)
    except (TypeError, ValueError):
        return None
    if not (-limit <= a <= limit and -limit <= b <= limit and -limit <= c <= limit):
        return None  # also catches NaN
    return a, b, c


class ModeGuided(SpeedOverrides, Mode):
    number = ModeNumber.GUIDED
    requires_position = True
    has_user_takeoff = True

    def __init__(self, ap) -> None:
        super().__init__(ap)
        self.submode = SubMode.VELACCEL
        self.takeoff = AutoTakeoff(self)
        self.angle = GuidedAngle(self)
        self.pos_target = (0.0, 0.0, 0.0)  # n, e, up (EKF origin)
        self.vel_target = (0.0, 0.0, 0.0)  # n, e, up
        self.acc_target = (0.0, 0.0, 0.0)
        self.update_time = -math.inf

    # --- life cycle -----------------------------------------------------------------------------
    def init(self, ignore_checks: bool) -> str | None:
        self._velaccel_start()
        self.vel_target = self.acc_target = (0.0, 0.0, 0.0)
        self.update_time = -math.inf
        return None

    def _pva_start(self) -> None:
        ap = self.ap
        self.clear_speed_overrides()  # DO_CHANGE_SPEED lasts until the next re-init
        ap.apply_pos_config()
        s = ap.nav
        ap.pos.init_xy(s.pn, s.pe, s.vn, s.ve, s.acc_n, s.acc_e, s.roll, s.pitch, s.yaw)
        ap.pos.init_z(s.alt, s.climb, s.acc_up, ap.att.throttle_in)
        ap.auto_yaw.set_mode_to_default(int(ap.params["WP_YAW_BEHAVIOR"]))

    def _velaccel_start(self) -> None:
        self.submode = SubMode.VELACCEL
        self.takeoff.stop()
        self._pva_start()

    # --- queries --------------------------------------------------------------------------------
    def is_taking_off(self) -> bool:
        return self.submode is SubMode.TAKEOFF and not self.takeoff.complete

    @property
    def timeout_s(self) -> float:
        return self.ap.guid_timeout  # max(GUID_TIMEOUT, 0.1), cached by the autopilot

    def timed_out(self) -> bool:
        return self.ap.now - self.update_time > self.ap.guid_timeout

    # --- targets (the public API, reached as autopilot.guided) ----------------------------------
    def _accept_yaw(self, yaw: YawRequest | None) -> YawRequest | None:
        yaw = NO_YAW if yaw is None else yaw
        return yaw if isinstance(yaw, YawRequest) and yaw.is_valid() else None

    def set_destination(self, pos_ned: Sequence[float], yaw: YawRequest | None = None) -> bool:
        p = _vec3(pos_ned, MAX_ABS_POS)
        y = self._accept_yaw(yaw)
        if p is None or y is None:
            self.stop_and_hold()
            return False
        if self.submode is not SubMode.POS:
            self.submode = SubMode.POS
            self.takeoff.stop()
            self._pva_start()
        self.ap.auto_yaw.apply_request(y, int(self.ap.params["WP_YAW_BEHAVIOR"]))
        self.pos_target = (p[0], p[1], -p[2])
        self.vel_target = self.acc_target = (0.0, 0.0, 0.0)
        self.update_time = self.ap.now
        return True

    def set_velaccel(self, vel_ned: Sequence[float], acc_ned: Sequence[float] | None = None,
                     yaw: YawRequest | None = None) -> bool:
        v = _vec3(vel_ned, MAX_ABS_VEL_ACC)
        a = _vec3(acc_ned if acc_ned is not None else (0.0, 0.0, 0.0), MAX_ABS_VEL_ACC)
        y = self._accept_yaw(yaw)
        if v is None or a is None or y is None:
            self.stop_and_hold()
            return False
        if self.submode is not SubMode.VELACCEL:
            self._velaccel_start()
        self.ap.auto_yaw.apply_request(y, int(self.ap.params["WP_YAW_BEHAVIOR"]))
        self.vel_target = (v[0], v[1], -v[2])
        self.acc_target = (a[0], a[1], -a[2])
        self.update_time = self.ap.now
        return True

    def set_destination_posvelaccel(self, pos_ned: Sequence[float], vel_ned: Sequence[float],
                                    acc_ned: Sequence[float] | None = None,
                                    yaw: YawRequest | None = None) -> bool:
        p = _vec3(pos_ned, MAX_ABS_POS)
        v = _vec3(vel_ned, MAX_ABS_VEL_ACC)
        a = _vec3(acc_ned if acc_ned is not None else (0.0, 0.0, 0.0), MAX_ABS_VEL_ACC)
        y = self._accept_yaw(yaw)
        if p is None or v is None or a is None or y is None:
            self.stop_and_hold()
            return False
        if self.submode is not SubMode.POSVELACCEL:
            self.submode = SubMode.POSVELACCEL
            self.takeoff.stop()
            self._pva_start()
        self.ap.auto_yaw.apply_request(y, int(self.ap.params["WP_YAW_BEHAVIOR"]))
        self.pos_target = (p[0], p[1], -p[2])
        self.vel_target = (v[0], v[1], -v[2])
        self.acc_target = (a[0], a[1], -a[2])
        self.update_time = self.ap.now
        return True

    def set_accel(self, acc_ned: Sequence[float], yaw: YawRequest | None = None) -> bool:
        a = _vec3(acc_ned, MAX_ABS_VEL_ACC)
        y = self._accept_yaw(yaw)
        if a is None or y is None:
            self.stop_and_hold()
            return False
        if self.submode is not SubMode.ACCEL:
            self.submode = SubMode.ACCEL
            self.takeoff.stop()
            self._pva_start()
        self.ap.auto_yaw.apply_request(y, int(self.ap.params["WP_YAW_BEHAVIOR"]))
        self.vel_target = (0.0, 0.0, 0.0)
        self.acc_target = (a[0], a[1], -a[2])
        self.update_time = self.ap.now
        return True

    def set_angle(self, target: AngleTarget) -> bool:
        """An attitude target (already validated by the MAVLink side): starts ANGLE if needed."""
        if self.submode is not SubMode.ANGLE:
            self.submode = SubMode.ANGLE
            self.takeoff.stop()
            self.angle.start()
        self.angle.set(target)
        return True

    def stop_and_hold(self) -> None:
        """ModeGuided::init(true): zero velocity target, decelerate and hold where it stops."""
        if self.submode is SubMode.TAKEOFF and self.ap.land_complete:
            self.takeoff.stop()
        self.init(True)

    def do_user_takeoff_start(self, alt_target_up: float) -> bool:
        self.submode = SubMode.TAKEOFF
        self.ap.auto_yaw.set_mode_to_default(0)  # yaw held during the climb
        s = self.ap.nav
        self.ap.pos.init_z(s.alt, s.climb, s.acc_up, self.ap.att.throttle_in)
        self.takeoff.start(alt_target_up)
        return True

    # --- run ------------------------------------------------------------------------------------
    def run(self, dt: float) -> None:
        sub = self.submode
        if sub is SubMode.TAKEOFF:
            self.takeoff.run(dt, self.ap.auto_yaw.heading(dt))
            return
        if sub is SubMode.ANGLE:  # handles the ground itself: it may take off
            self.angle.run(dt)
            return
        if self.is_disarmed_or_landed():
            self.make_safe_ground_handling(dt)
            return
        ap = self.ap
        ap.motors.desired = DesiredSpool.THROTTLE_UNLIMITED
        pos = ap.pos
        if sub is SubMode.POS:
            if self.timed_out():
                ap.auto_yaw.timeout()
            n, e, u = self.pos_target
            pos.input_pos_xyz(n, e, u, dt)
        else:
            if self.timed_out():
                self.vel_target = self.acc_target = (0.0, 0.0, 0.0)
                ap.auto_yaw.timeout()
            vn, ve, vu = self.vel_target
            an, ae, au = self.acc_target
            if sub is SubMode.VELACCEL:
                vn, ve, vu = ap.fence.adjust_velocity(vn, ve, vu, dt)  # AC_Avoid: stop short of the fence
                vn, ve = pos.input_vel_accel_xy(vn, ve, an, ae, dt, False)
                vu = pos.input_vel_accel_z(vu, au, dt, False)
                self.vel_target = (vn, ve, vu)
            elif sub is SubMode.POSVELACCEL:
                pn, pe, pu = self.pos_target
                pn, pe, vn, ve = pos.input_pos_vel_accel_xy(pn, pe, vn, ve, an, ae, dt, False)
                pu, vu = pos.input_pos_vel_accel_z(pu, vu, au, dt, False)
                self.pos_target = (pn, pe, pu)
                self.vel_target = (vn, ve, vu)
            else:  # ACCEL
                if self.timed_out():
                    pos.input_vel_accel_xy(0.0, 0.0, 0.0, 0.0, dt, False)
                    pos.input_vel_accel_z(0.0, 0.0, dt, False)
                else:
                    pos.input_accel_xy(an, ae, dt)
                    pos.input_accel_z(au, dt)
        self.update_pos_controllers(dt)
        self.attitude_from_pos(dt, *ap.auto_yaw.heading(dt))
