"""Attitude controller (AC_AttitudeControl_Multi): shaped attitude target -> body-rate targets.

The *attitude target* (Euler roll/pitch/yaw with Euler-rate feed-forward) moves toward the demanded
angles with the input time constant ATC_INPUT_TC and the acceleration limits ATC_ACCEL_*_MAX; the yaw
rate of the target is capped by ATC_SLEW_YAW (or ATC_RATE_Y_MAX when set and smaller). The error
between that target and the measured attitude goes through a square-root controller (ATC_ANG_*_P)
and, with the target's own rate as feed-forward, becomes the body-rate target of the rate loop.

Runs at the outer-loop rate (100 Hz by default, see autopilot.py); the rate loop runs every step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from autopilot_bridge.control.shaping import sqrt_controller, wrap_pi

_RAD = math.pi / 180.0
# AC_AttitudeControl.h constants
ACCEL_RP_CONTROLLER_MIN = 40.0 * _RAD
ACCEL_RP_CONTROLLER_MAX = 720.0 * _RAD
ACCEL_Y_CONTROLLER_MIN = 10.0 * _RAD
ACCEL_Y_CONTROLLER_MAX = 120.0 * _RAD
YAW_MAX_ERROR_ANGLE = 45.0 * _RAD
THRUST_ERROR_ANGLE = 30.0 * _RAD


@dataclass(slots=True)
class AttitudeConfig:
    """Limits and gains in SI (rad, rad/s, rad/s^2), converted from the ATC_* parameters."""

    ang_p_roll: float = 4.5
    ang_p_pitch: float = 4.5
    ang_p_yaw: float = 4.5
    accel_roll_max: float = 1100.0 * _RAD
    accel_pitch_max: float = 1100.0 * _RAD
    accel_yaw_max: float = 270.0 * _RAD
    rate_roll_max: float = 0.0  # 0 = no limit
    rate_pitch_max: float = 0.0
    rate_yaw_max: float = 0.0
    slew_yaw: float = 60.0 * _RAD
    input_tc: float = 0.15
    angle_max: float = 30.0 * _RAD  # ANGLE_MAX, lean limit for every mode

    @property
    def slew_yaw_max(self) -> float:
        """ATC_SLEW_YAW, or ATC_RATE_Y_MAX when that is set and smaller (get_slew_yaw_max_rads)."""
        if self.rate_yaw_max > 0.0:
            return min(self.rate_yaw_max, self.slew_yaw)
        return self.slew_yaw


def _rp_accel(accel_max: float) -> float:
    """Deceleration the angle sqrt controller may plan with: half the limit, clamped."""
    return max(ACCEL_RP_CONTROLLER_MIN, min(ACCEL_RP_CONTROLLER_MAX, accel_max * 0.5))


def _input_shaping_angle(error: float, tc: float, accel_max: float, target_rate: float,
                         desired_rate: float, max_rate: float, dt: float) -> float:
    """AC_AttitudeControl::input_shaping_angle: rate that stops at the angle, accel-limited."""
    desired_rate += sqrt_controller(error, 1.0 / max(tc, 0.01), accel_max, dt)
    if max_rate > 0.0:
        desired_rate = max(-max_rate, min(max_rate, desired_rate))
    return _input_shaping_rate(target_rate, desired_rate, accel_max, dt)


def _input_shaping_rate(target_rate: float, desired_rate: float, accel_max: float, dt: float) -> float:
    if accel_max > 0.0:
        step = accel_max * dt
        return max(target_rate - step, min(target_rate + step, desired_rate))
    return desired_rate


def body_to_euler_rates(roll: float, pitch: float, p: float, q: float, r: float) -> tuple[float, float, float]:
    """Body rates (rad/s) -> Euler-angle rates at (roll, pitch); pitch kept off +-90 deg."""
    sr, cr = math.sin(roll), math.cos(roll)
    cp = math.cos(pitch)
    cp = math.copysign(max(abs(cp), 0.1), cp)
    tp = math.sin(pitch) / cp
    return p + (sr * q + cr * r) * tp, cr * q - sr * r, (sr * q + cr * r) / cp


class AttitudeControl:
    """Holds the attitude target; each ``update`` returns body-rate targets (p, q, r) in rad/s."""

    def __init__(self, config: AttitudeConfig) -> None:
        self.cfg = config  # property: also caches the derived limits
        self.roll_t = self.pitch_t = self.yaw_t = 0.0
        self.rate_r = self.rate_p = self.rate_y = 0.0  # Euler-rate targets (feed-forward)
        self.body_rate_target = (0.0, 0.0, 0.0)
        self.throttle_in = 0.0
        self.throttle_out = 0.0  # with angle boost
        self.angle_error = 0.0  # tilt error between target and measured attitude, rad

    @property
    def cfg(self) -> AttitudeConfig:
        return self._cfg

    @cfg.setter
    def cfg(self, config: AttitudeConfig) -> None:
        self._cfg = config
        self._acc_r = _rp_accel(config.accel_roll_max)
        self._acc_p = _rp_accel(config.accel_pitch_max)
        self._acc_y = max(ACCEL_Y_CONTROLLER_MIN, min(ACCEL_Y_CONTROLLER_MAX, config.accel_yaw_max * 0.5))

    def reset(self, roll: float, pitch: float, yaw: float) -> None:
        """Target := measured attitude, rates zero (reset_yaw_target_and_rate + relax)."""
        self.roll_t, self.pitch_t, self.yaw_t = roll, pitch, yaw
        self.rate_r = self.rate_p = self.rate_y = 0.0
        self.body_rate_target = (0.0, 0.0, 0.0)

    def reset_yaw(self, yaw: float) -> None:
        self.yaw_t = yaw
        self.rate_y = 0.0

    # --- inputs ---------------------------------------------------------------------------------
    def _shape_roll_pitch(self, roll: float, pitch: float, dt: float) -> None:
        c = self.cfg
        lim = c.angle_max
        roll = max(-lim, min(lim, roll))
        pitch = max(-lim, min(lim, pitch))
        self.rate_r = _input_shaping_angle(wrap_pi(roll - self.roll_t), c.input_tc, c.accel_roll_max,
                                           self.rate_r, 0.0, c.rate_roll_max, dt)
        self.rate_p = _input_shaping_angle(wrap_pi(pitch - self.pitch_t), c.input_tc,
                                           c.accel_pitch_max, self.rate_p, 0.0, c.rate_pitch_max, dt)

    def input_euler_roll_pitch_yaw_rate(self, roll: float, pitch: float, yaw_rate: float,
                                        dt: float) -> None:
        """Angles for roll/pitch, a rate for yaw (stabilize, and GUIDED yaw-rate)."""
        c = self.cfg
        self._shape_roll_pitch(roll, pitch, dt)
        m = c.slew_yaw_max
        yaw_rate = max(-m, min(m, yaw_rate))
        self.rate_y = _input_shaping_rate(self.rate_y, yaw_rate, c.accel_yaw_max, dt)

    def input_euler_roll_pitch_heading(self, roll: float, pitch: float, heading: float,
                                       heading_rate: float, dt: float) -> None:
        """Angles for roll/pitch; a heading with a rate feed-forward (input_thrust_vector_heading)."""
        c = self.cfg
        self._shape_roll_pitch(roll, pitch, dt)
        m = c.slew_yaw_max
        heading_rate = max(-m, min(m, heading_rate))
        self.rate_y = _input_shaping_angle(wrap_pi(heading - self.yaw_t), c.input_tc, c.accel_yaw_max,
                                           self.rate_y, heading_rate, m, dt)

    def input_rate_bf_roll_pitch_yaw(self, p: float, q: float, r: float, dt: float) -> None:
        """Body rates (GUIDED attitude targets that ignore the attitude): turned into Euler rates at
        the target attitude, acceleration-limited, and integrated by ``update``. Unlike ArduPilot's
        rate input the lean stops at ANGLE_MAX, so a stale rate cannot flip the emulated vehicle."""
        c = self.cfg
        er, ep, ey = body_to_euler_rates(self.roll_t, self.pitch_t, p, q, r)
        m = c.slew_yaw_max
        self.rate_r = self._rate_within_lean(self.roll_t, _input_shaping_rate(self.rate_r, er, c.accel_roll_max, dt), dt)
        self.rate_p = self._rate_within_lean(self.pitch_t, _input_shaping_rate(self.rate_p, ep, c.accel_pitch_max, dt), dt)
        self.rate_y = _input_shaping_rate(self.rate_y, max(-m, min(m, ey)), c.accel_yaw_max, dt)

    def _rate_within_lean(self, angle: float, rate: float, dt: float) -> float:
        """The rate cut so that one step of it ends at +-ANGLE_MAX at most."""
        lim = self.cfg.angle_max
        return max((-lim - angle) / dt, min((lim - angle) / dt, rate)) if dt > 0.0 else 0.0

    def set_throttle_out(self, throttle: float, cos_tilt: float, apply_boost: bool = True) -> None:
        """Collective thrust 0..1; angle boost divides by the tilt cosine (get_throttle_boosted)."""
        self.throttle_in = throttle
        if apply_boost:
            inverted = max(0.0, min(1.0, 10.0 * cos_tilt))
            boost = 1.0 / max(0.5, min(1.0, cos_tilt))
            throttle = throttle * inverted * boost
        self.throttle_out = throttle

    # --- controller -----------------------------------------------------------------------------
    def update(self, qw: float, qx: float, qy: float, qz: float, dt: float) -> tuple[float, float, float]:
        """Run the angle loop against the measured quaternion (body->NED); advance the target."""
        c = self._cfg
        r_t, p_t = self.roll_t, self.pitch_t
        # target quaternion (euler_to_quat inlined; the half-angle trig is reused below)
        cos, sin = math.cos, math.sin
        cr, sr = cos(r_t * 0.5), sin(r_t * 0.5)
        cp, sp = cos(p_t * 0.5), sin(p_t * 0.5)
        cy, sy = cos(self.yaw_t * 0.5), sin(self.yaw_t * 0.5)
        tw = cr * cp * cy + sr * sp * sy
        tx = sr * cp * cy - cr * sp * sy
        ty = cr * sp * cy + sr * cp * sy
        tz = cr * cp * sy - sr * sp * cy
        # error rotation in the body frame: q_err = conj(q_meas) * q_target
        ew = qw * tw + qx * tx + qy * ty + qz * tz
        ex = qw * tx - qx * tw - qy * tz + qz * ty
        ey = qw * ty + qx * tz - qy * tw - qz * tx
        ez = qw * tz - qx * ty + qy * tx - qz * tw
        if ew < 0.0:  # shortest way round
            ew, ex, ey, ez = -ew, -ex, -ey, -ez
        vn = math.sqrt(ex * ex + ey * ey + ez * ez)
        if vn > 1e-9:
            k = 2.0 * math.atan2(vn, ew) / vn
            ex, ey, ez = ex * k, ey * k, ez * k
        else:
            ex, ey, ez = 2.0 * ex, 2.0 * ey, 2.0 * ez
        tilt_err = math.sqrt(ex * ex + ey * ey)
        self.angle_error = tilt_err
        # limit the heading error (thrust_heading_rotation_angles), dragging the yaw target along
        if ez > YAW_MAX_ERROR_ANGLE or ez < -YAW_MAX_ERROR_ANGLE:
            lim = YAW_MAX_ERROR_ANGLE if ez > 0.0 else -YAW_MAX_ERROR_ANGLE
            self.yaw_t = wrap_pi(self.yaw_t - (ez - lim))
            ez = lim
        wx = sqrt_controller(ex, c.ang_p_roll, self._acc_r, dt)
        wy = sqrt_controller(ey, c.ang_p_pitch, self._acc_p, dt)
        wz = sqrt_controller(ez, c.ang_p_yaw, self._acc_y, dt)
        # feed-forward: the target's Euler rates as body rates (euler_rate_to_ang_vel)
        sr, cr = 2.0 * sr * cr, cr * cr - sr * sr  # full-angle from the half-angle terms
        sp, cp = 2.0 * sp * cp, cp * cp - sp * sp
        er, ep, ey_ = self.rate_r, self.rate_p, self.rate_y
        wx += er - sp * ey_
        wy += cr * ep + sr * cp * ey_
        wz += -sr * ep + cr * cp * ey_
        # a large tilt error gets priority over yaw (AC_ATTITUDE_THRUST_ERROR_ANGLE)
        if tilt_err > 2.0 * THRUST_ERROR_ANGLE:
            wz = 0.0
        elif tilt_err > THRUST_ERROR_ANGLE:
            wz *= 1.0 - (tilt_err - THRUST_ERROR_ANGLE) / THRUST_ERROR_ANGLE
        if c.rate_roll_max > 0.0:
            wx = max(-c.rate_roll_max, min(c.rate_roll_max, wx))
        if c.rate_pitch_max > 0.0:
            wy = max(-c.rate_pitch_max, min(c.rate_pitch_max, wy))
        if c.rate_yaw_max > 0.0:
            wz = max(-c.rate_yaw_max, min(c.rate_yaw_max, wz))
        # advance the target along its own rate
        self.roll_t = r_t + er * dt
        self.pitch_t = p_t + ep * dt
        self.yaw_t = wrap_pi(self.yaw_t + ey_ * dt)
        self.body_rate_target = (wx, wy, wz)
        return wx, wy, wz
