"""STABILIZE (AC/mode_stabilize.cpp): the boot mode, pilot angles and manual throttle.

The pilot is the simulated RC input (``Autopilot.rc``, SITL defaults: sticks centred, RC3 = 1000).
With the throttle stick low the motors stay at ground idle, armed or not, so a vehicle sitting in
STABILIZE never takes off. In flight the same holds: switching to STABILIZE with the stick low levels
the vehicle and idles the motors, so it falls (what a real ArduCopter does with the stick down); an
RC override of channel 3 gives it throttle through ArduPilot's throttle curve around MOT_THST_HOVER.
"""

from __future__ import annotations

import math

from autopilot_bridge.control.motors import DesiredSpool, SpoolState
from autopilot_bridge.modes import ModeNumber
from autopilot_bridge.modes.base import Mode

RC_DEADZONE_US = 20
PILOT_YAW_RATE = math.radians(202.5)  # ACRO_Y_RATE default


def rc_norm(pwm: float, trim: float = 1500.0, span: float = 400.0) -> float:
    """A centred stick channel as -1..1 with ArduPilot's default 20 us dead zone."""
    d = pwm - trim
    if abs(d) <= RC_DEADZONE_US:
        return 0.0
    d -= math.copysign(RC_DEADZONE_US, d)
    return max(-1.0, min(1.0, d / (span - RC_DEADZONE_US)))


def throttle_control_in(pwm: float, low: float = 1100.0, high: float = 1900.0) -> float:
    """RC3 as 0..1000 (RC3_MIN/RC3_MAX defaults)."""
    return max(0.0, min(1000.0, (pwm - low) / (high - low) * 1000.0))


def pilot_desired_throttle(control_in: float, throttle_hover: float) -> float:
    """Mode::get_pilot_desired_throttle: stick mid maps to the hover throttle."""
    mid = 500.0
    t = control_in * 0.5 / mid if control_in < mid else 0.5 + (control_in - mid) * 0.5 / (1000.0 - mid)
    expo = max(-0.5, min(1.0, -(throttle_hover - 0.5) / 0.375))
    return t * (1.0 - expo) + expo * t * t * t


class ModeStabilize(Mode):
    number = ModeNumber.STABILIZE
    has_manual_throttle = True
    is_autopilot = False

    def run(self, dt: float) -> None:
        ap = self.ap
        rc = ap.rc
        angle_max = ap.att.cfg.angle_max
        roll = rc_norm(rc[0]) * angle_max
        pitch = rc_norm(rc[1]) * angle_max
        yaw_rate = rc_norm(rc[3]) * PILOT_YAW_RATE
        thr_in = throttle_control_in(rc[2])
        if not ap.armed:
            ap.motors.desired = DesiredSpool.SHUT_DOWN
        elif thr_in <= 0.0:
            ap.motors.desired = DesiredSpool.GROUND_IDLE
        else:
            ap.motors.desired = DesiredSpool.THROTTLE_UNLIMITED
        state = ap.motors.state
        s = ap.nav
        if state == SpoolState.SHUT_DOWN:
            ap.att.reset_yaw(s.yaw)
            ap.rate.reset()
        elif state == SpoolState.GROUND_IDLE:
            ap.att.reset_yaw(s.yaw)
            ap.rate.reset_i_smoothly(0.5 ** (dt / 0.1))
        elif state == SpoolState.THROTTLE_UNLIMITED and not ap.motors.limit.throttle_lower:
            ap.set_land_complete(False)
        ap.att.input_euler_roll_pitch_yaw_rate(roll, pitch, yaw_rate, dt)
        ap.att.set_throttle_out(pilot_desired_throttle(thr_in, ap.pos.throttle_hover), s.cos_tilt)
        # keep the position controller on the vehicle so a switch to an auto mode starts cleanly
        ap.pos.relax_velocity_xy(s.pn, s.pe, s.vn, s.ve, s.roll, s.pitch, s.yaw)
