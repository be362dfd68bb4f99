"""User takeoff shared by GUIDED and LOITER (AC/takeoff.cpp ``Mode::auto_takeoff_run``).

Phases, as ArduCopter: motors spool up to THROTTLE_UNLIMITED (MOT_SPOOL_TIME); while still
``land_complete`` the throttle ramps by 1/TKOFF_SLEW_TIME per second until the vehicle moves (climb
target above 10 % of the climb speed, accel above half the vertical accel limit) or the throttle
reaches TKOFF_THR_MAX; then the vertical position controller shapes a climb to the target altitude
(climb speed limit, ACCEL_Z, PSC_JERK_Z) with the horizontal position held and yaw held.
Complete when the target is within 10 % of the climb and the climb target has slowed below 10 % of
the climb speed; afterwards the same call keeps holding that altitude.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from autopilot_bridge.control.motors import DesiredSpool, SpoolState

if TYPE_CHECKING:
    from autopilot_bridge.modes.base import Mode


class AutoTakeoff:
    def __init__(self, mode: "Mode") -> None:
        self._mode = mode
        self.running = False
        self.complete = False
        self.start_alt = 0.0
        self.complete_alt = 0.0

    def start(self, complete_alt_up: float) -> None:
        ap = self._mode.ap
        self.start_alt = ap.nav.alt
        self.complete_alt = complete_alt_up
        self.complete = False
        self.running = True

    def stop(self) -> None:
        self.running = False

    def run(self, dt: float, heading: tuple[bool, float, float]) -> None:
        mode = self._mode
        ap = mode.ap
        s = ap.nav
        if not ap.armed:
            mode.make_safe_ground_handling(dt)
            return
        ap.motors.desired = DesiredSpool.THROTTLE_UNLIMITED
        pos, att = ap.pos, ap.att
        if ap.motors.state != SpoolState.THROTTLE_UNLIMITED:
            # spooling up: relax everything, throttle decays to zero
            pos.relax_velocity_xy(s.pn, s.pe, s.vn, s.ve, s.roll, s.pitch, s.yaw)
            pos.init_z(s.alt, 0.0, 0.0, 0.0)
            att.reset_yaw(s.yaw)
            ap.rate.reset()
            att.input_euler_roll_pitch_yaw_rate(0.0, 0.0, 0.0, dt)
            att.set_throttle_out(0.0, s.cos_tilt)
            return
        if ap.land_complete:
            # on the ground: ramp the throttle until the vehicle starts to move
            p = ap.params
            slew = max(p["TKOFF_SLEW_TIME"], 0.01)
            throttle = min(max(att.throttle_in + dt / slew, 0.0), 1.0)
            att.set_throttle_out(throttle, s.cos_tilt)
            pos.init_z(s.alt, s.climb, s.acc_up, throttle)
            pos.relax_velocity_xy(s.pn, s.pe, s.vn, s.ve, s.roll, s.pitch, s.yaw)
            ap.rate.reset()
            att.input_euler_roll_pitch_yaw_rate(0.0, 0.0, 0.0, dt)
            if (throttle >= p["TKOFF_THR_MAX"] or pos.acc_des_z >= 0.5 * pos.cfg.accel_z
                    or pos.vel_des_z >= 0.1 * pos.cfg.speed_up):
                ap.set_land_complete(False)
            return
        pos.input_vel_accel_xy(0.0, 0.0, 0.0, 0.0, dt)
        pos.input_pos_vel_accel_z(self.complete_alt, 0.0, 0.0, dt)
        mode.update_pos_controllers(dt)
        mode.attitude_from_pos(dt, *heading)
        reached_alt = (pos.pos_z - self.start_alt) >= (self.complete_alt - self.start_alt) * 0.9
        reached_rate = pos.vel_des_z < pos.cfg.speed_up * 0.1
        if reached_alt and reached_rate:
            self.complete = True
