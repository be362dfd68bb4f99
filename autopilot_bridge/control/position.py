"""Position controller (AC_PosControl, ArduCopter 4.5/4.6) in SI units.

Two layers, as ArduPilot:
1. *Input shaping* (``input_*``) moves a desired trajectory (``pos_target``, ``vel_desired``,
   ``accel_desired``) toward the commanded position/velocity with acceleration limits (WPNAV_ACCEL,
   WPNAV_ACCEL_Z) and jerk limits (PSC_JERK_XY/Z). Velocity inputs are not clipped to WPNAV_SPEED;
   position inputs travel at <= WPNAV_SPEED (and WPNAV_SPEED_UP/DN vertically).
2. *Tracking* (``update_xy`` / ``update_z``): position P (sqrt-limited) + velocity PID + acceleration
   feed-forward -> acceleration target -> lean angles (limited by ANGLE_MAX / PSC_ANGLE_MAX and the
   throttle headroom); vertical acceleration PID + hover throttle -> collective thrust.

Horizontal axes are north/east; the vertical axis is **up** (altitude, climb rate), as ArduPilot's
NEU, so climb limits keep their natural signs. Callers convert from NED.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from autopilot_bridge.control.pid import PID, PIDGains
from autopilot_bridge.control.shaping import (
    inv_sqrt_controller,
    limit_length_xy,
    shape_accel,
    shape_accel_xy,
    shape_pos_vel_accel,
    shape_pos_vel_accel_xy,
    shape_vel_accel,
    shape_vel_accel_xy,
    sqrt_controller,
    sqrt_controller_xy,
)

GRAVITY = 9.80665
ANGLE_LIMIT_THROTTLE_MAX = 0.8  # AC_ATTITUDE_CONTROL_ANGLE_LIMIT_THROTTLE_MAX
ANGLE_LIMIT_TC = 1.0
THST_HOVER_TC = 10.0  # AP_MOTORS_THST_HOVER_TC: hover-throttle learning time constant, s
OVERSPEED_GAIN_Z = 2.0  # POSCONTROL_OVERSPEED_GAIN_Z


def kinematic_limit(dn: float, de: float, du: float, max_xy: float, max_up: float,
                    max_down: float) -> float:
    """Fastest speed along the unit direction (dn, de, du up) within the xy/up/down limits."""
    if max_xy <= 0.0 or max_up <= 0.0 or max_down <= 0.0:
        return 0.0
    xy = math.hypot(dn, de)
    if xy <= 0.0:
        return max_up if du > 0.0 else max_down
    if du == 0.0:
        return max_xy
    slope = du / xy
    limit_z = max_up if slope > 0.0 else max_down
    if abs(slope) < limit_z / max_xy:
        return max_xy / xy
    return abs(limit_z / du)


@dataclass(slots=True)
class PosConfig:
    """Limits and gains in SI, from the WPNAV_* / PSC_* / ANGLE_MAX parameters."""

    speed_xy: float = 10.0
    accel_xy: float = 2.5
    jerk_xy: float = 5.0
    speed_up: float = 2.5
    speed_down: float = 1.5  # positive number, interpreted as a descent speed
    accel_z: float = 1.0
    jerk_z: float = 5.0
    angle_max: float = math.radians(30.0)
    pos_xy_p: float = 1.0
    vel_xy: PIDGains = None  # type: ignore[assignment]
    pos_z_p: float = 1.0
    vel_z_p: float = 5.0
    vel_z_ff: float = 0.0
    accel_z_pid: PIDGains = None  # type: ignore[assignment]

    def __post_init__(self) -> None:
        if self.vel_xy is None:
            self.vel_xy = PIDGains(2.0, 1.0, 0.5, imax=10.0, filt_e_hz=5.0, filt_d_hz=5.0)
        if self.accel_z_pid is None:
            self.accel_z_pid = PIDGains(0.05, 0.1, 0.0, imax=0.8, filt_e_hz=20.0)


class PosControl:
    """Horizontal + vertical position control; the output is lean angles and collective thrust."""

    def __init__(self, config: PosConfig, throttle_hover: float) -> None:
        self._set_limits(config)
        # desired trajectory (shaped) and tracking targets, horizontal NE
        self.pos_n = self.pos_e = 0.0
        self.vel_des_n = self.vel_des_e = 0.0
        self.acc_des_n = self.acc_des_e = 0.0
        self.vel_tgt_n = self.vel_tgt_e = 0.0
        self.acc_tgt_n = self.acc_tgt_e = 0.0
        self._lim_n = self._lim_e = 0.0  # lean-limit vector (update_pos_vel_accel_xy)
        self._perr_n = self._perr_e = 0.0
        self._vel_n = PID(config.vel_xy)
        self._vel_e = PID(config.vel_xy)
        # vertical, up positive
        self.pos_z = 0.0
        self.vel_des_z = 0.0
        self.acc_des_z = 0.0
        self.vel_tgt_z = 0.0
        self.acc_tgt_z = 0.0
        self._lim_z = 0.0
        self._perr_z = 0.0
        self._verr_z = 0.0
        self._acc_z = PID(config.accel_z_pid)
        # outputs
        self.roll_target = 0.0
        self.pitch_target = 0.0
        self.throttle = 0.0  # before angle boost
        self.throttle_hover = throttle_hover
        self._althold_lean_max = config.angle_max

    def _set_limits(self, config: PosConfig) -> None:
        """Keep the config and the error limits derived from it (AC_P_1D/2D::set_limits)."""
        self.cfg = c = config
        self._emax_xy = inv_sqrt_controller(c.speed_xy, c.pos_xy_p, c.accel_xy) if c.pos_xy_p > 0.0 else 0.0
        self._emax_up = inv_sqrt_controller(c.speed_up, c.pos_z_p, c.accel_z) if c.pos_z_p > 0.0 else 0.0
        self._emax_dn = inv_sqrt_controller(c.speed_down, c.pos_z_p, c.accel_z) if c.pos_z_p > 0.0 else 0.0

    def set_config(self, config: PosConfig) -> None:
        self._set_limits(config)
        self._vel_n.set_gains(config.vel_xy)
        self._vel_e.set_gains(config.vel_xy)
        self._acc_z.set_gains(config.accel_z_pid)

    # --- initialisation -------------------------------------------------------------------------
    def init_xy(self, pn: float, pe: float, vn: float, ve: float, an: float, ae: float,
                roll: float, pitch: float, yaw: float) -> None:
        """Start from the vehicle's own state, I term from the current lean (init_xy_controller)."""
        self.pos_n, self.pos_e = pn, pe
        self.vel_des_n, self.vel_des_e = vn, ve
        self.vel_tgt_n, self.vel_tgt_e = vn, ve
        an, ae, _ = limit_length_xy(an, ae, self.cfg.accel_xy)
        self.acc_des_n, self.acc_des_e = an, ae
        ln, le = self.lean_angles_to_accel(roll, pitch, yaw)
        self.acc_tgt_n, self.acc_tgt_e = ln, le
        self._lim_n = self._lim_e = 0.0
        for pid, i in ((self._vel_n, ln - an), (self._vel_e, le - ae)):
            pid.reset_filter()
            pid.integrator = max(-pid.g.imax, min(pid.g.imax, i))

    def init_z(self, alt: float, climb: float, accel_up: float, throttle_in: float) -> None:
        """Start from the vehicle's altitude and climb, I term from the throttle (init_z_controller)."""
        self.pos_z = alt
        self.vel_des_z = climb
        self.vel_tgt_z = climb
        self.acc_des_z = max(-self.cfg.accel_z, min(self.cfg.accel_z, accel_up))
        self._lim_z = 0.0
        self._acc_z.reset_filter()
        self._acc_z.integrator = throttle_in - self.throttle_hover
        self.throttle = throttle_in

    def soften_xy_for_landing(self) -> None:
        """Shrink the horizontal integrators on touchdown (soften_for_landing_xy)."""
        self._vel_n.integrator *= 0.5
        self._vel_e.integrator *= 0.5

    # --- shaping inputs (horizontal) ------------------------------------------------------------
    def _advance_xy(self, dt: float) -> None:
        """update_pos_vel_accel_xy on the desired trajectory, respecting the lean limit."""
        dpn = self.vel_des_n * dt + self.acc_des_n * 0.5 * dt * dt
        dpe = self.vel_des_e * dt + self.acc_des_e * 0.5 * dt * dt
        ln, le = self._lim_n, self._lim_e
        if ln != 0.0 or le != 0.0:
            if dpn * ln + dpe * le > 0.0 and self._perr_n * ln + self._perr_e * le > 0.0:
                dpn = dpe = 0.0
        self.pos_n += dpn
        self.pos_e += dpe
        dvn, dve = self.acc_des_n * dt, self.acc_des_e * dt
        if ln != 0.0 or le != 0.0:
            norm = math.hypot(ln, le)
            un, ue = ln / norm, le / norm
            along = dvn * un + dve * ue
            if along > 0.0 and (self._vel_n.error * un + self._vel_e.error * ue) > 0.0:
                dvn -= un * along
                dve -= ue * along
        self.vel_des_n += dvn
        self.vel_des_e += dve

    def input_vel_accel_xy(self, vn: float, ve: float, an: float, ae: float, dt: float,
                           limit_output: bool = True) -> tuple[float, float]:
        """Shape toward a velocity (+accel feed-forward); returns the input velocity moved by dt."""
        c = self.cfg
        self._advance_xy(dt)
        self.acc_des_n, self.acc_des_e = shape_vel_accel_xy(
            vn, ve, an, ae, self.vel_des_n, self.vel_des_e, self.acc_des_n, self.acc_des_e,
            c.accel_xy, c.jerk_xy, dt, limit_output)
        return vn + an * dt, ve + ae * dt

    def input_pos_vel_accel_xy(self, pn: float, pe: float, vn: float, ve: float, an: float,
                               ae: float, dt: float, limit_output: bool = True
                               ) -> tuple[float, float, float, float]:
        """Shape toward a position (+vel/accel feed-forward) at <= speed_xy; inputs move by dt."""
        c = self.cfg
        self._advance_xy(dt)
        self.acc_des_n, self.acc_des_e = shape_pos_vel_accel_xy(
            pn, pe, vn, ve, an, ae, self.pos_n, self.pos_e, self.vel_des_n, self.vel_des_e,
            self.acc_des_n, self.acc_des_e, c.speed_xy, c.accel_xy, c.jerk_xy, dt, limit_output)
        pn += vn * dt + an * 0.5 * dt * dt
        pe += ve * dt + ae * 0.5 * dt * dt
        return pn, pe, vn + an * dt, ve + ae * dt

    def relax_velocity_xy(self, pn: float, pe: float, vn: float, ve: float, roll: float,
                          pitch: float, yaw: float) -> None:
        """Hold the trajectory on the vehicle (relax_velocity_controller_xy): on the ground."""
        self.init_xy(pn, pe, vn, ve, 0.0, 0.0, roll, pitch, yaw)
        self._vel_n.integrator *= 0.0
        self._vel_e.integrator *= 0.0

    def stopping_point_xy(self, pn: float, pe: float, vn: float, ve: float) -> tuple[float, float]:
        """Where the shaped trajectory can stop from the current velocity (get_stopping_point_xy)."""
        c = self.cfg
        speed = math.hypot(vn, ve)
        if speed <= 0.0 or c.pos_xy_p <= 0.0 or c.accel_xy <= 0.0:
            return pn, pe
        d = inv_sqrt_controller(min(speed, c.speed_xy), c.pos_xy_p, c.accel_xy)
        return pn + d * vn / speed, pe + d * ve / speed

    # --- shaping inputs (vertical, up) ----------------------------------------------------------
    def _accel_z_limits(self) -> tuple[float, float, float]:
        c = self.cfg
        gain = self._overspeed_gain()
        accel = c.accel_z * gain
        return -min(accel, 7.5), accel, c.jerk_z * gain

    def _overspeed_gain(self) -> float:
        """calculate_overspeed_gain: allow harder braking when faster than the climb/descent limits."""
        c = self.cfg
        v = self.vel_des_z
        if v < -c.speed_down and c.speed_down > 0.0:
            return OVERSPEED_GAIN_Z * v / -c.speed_down
        if v > c.speed_up and c.speed_up > 0.0:
            return OVERSPEED_GAIN_Z * v / c.speed_up
        return 1.0

    def _advance_z(self, dt: float) -> None:
        dp = self.vel_des_z * dt + self.acc_des_z * 0.5 * dt * dt
        lim = self._lim_z
        if not (dp * lim > 0.0 and self._perr_z * lim > 0.0):
            self.pos_z += dp
        dv = self.acc_des_z * dt
        if not (dv * lim > 0.0 and self._verr_z * lim > 0.0):
            self.vel_des_z += dv

    def input_vel_accel_z(self, climb: float, accel: float, dt: float,
                          limit_output: bool = True) -> float:
        """Shape toward a climb rate (up +); returns the input climb moved by dt."""
        amin, amax, jerk = self._accel_z_limits()
        self._advance_z(dt)
        self.acc_des_z = shape_vel_accel(climb, accel, self.vel_des_z, self.acc_des_z, amin, amax,
                                         jerk, dt, limit_output)
        return climb + accel * dt

    def input_pos_vel_accel_z(self, alt: float, climb: float, accel: float, dt: float,
                              limit_output: bool = True) -> tuple[float, float]:
        """Shape toward an altitude at <= speed_up/speed_down; returns the inputs moved by dt."""
        c = self.cfg
        amin, amax, jerk = self._accel_z_limits()
        self._advance_z(dt)
        self.acc_des_z = shape_pos_vel_accel(alt, climb, accel, self.pos_z, self.vel_des_z,
                                             self.acc_des_z, -c.speed_down, c.speed_up, amin, amax,
                                             jerk, dt, limit_output)
        return alt + climb * dt + accel * 0.5 * dt * dt, climb + accel * dt

    def set_pos_target_z_from_climb_rate(self, climb: float, dt: float) -> None:
        self.input_vel_accel_z(climb, 0.0, dt, False)

    def land_at_climb_rate(self, climb: float, ignore_descent_limit: bool, dt: float) -> None:
        """Descend at ``climb`` (negative); optionally let the trajectory push into the ground."""
        if ignore_descent_limit:
            self._lim_z = max(self._lim_z, 0.0)
        self.input_vel_accel_z(climb, 0.0, dt, True)

    def input_accel_xy(self, an: float, ae: float, dt: float) -> None:
        """Jerk-limited acceleration input, integrated into the trajectory (input_accel_xy)."""
        self._advance_xy(dt)
        self.acc_des_n, self.acc_des_e = shape_accel_xy(an, ae, self.acc_des_n, self.acc_des_e,
                                                        self.cfg.jerk_xy, dt)

    def input_accel_z(self, accel: float, dt: float) -> None:
        _, _, jerk = self._accel_z_limits()
        self._advance_z(dt)
        self.acc_des_z = shape_accel(accel, self.acc_des_z, jerk, dt)

    def input_pos_xyz(self, pn: float, pe: float, alt: float, dt: float) -> None:
        """Straight line to a 3-D position within the speed limits (AC_PosControl::input_pos_xyz)."""
        c = self.cfg
        amin, amax, jerk = self._accel_z_limits()
        self._advance_xy(dt)
        self._advance_z(dt)
        dn, de, du = pn - self.pos_n, pe - self.pos_e, alt - self.pos_z
        length = math.sqrt(dn * dn + de * de + du * du)
        vmax_xy = vmax_z = 0.0
        if length > 0.0:
            dn, de, du = dn / length, de / length, du / length
            vmax = kinematic_limit(dn, de, du, c.speed_xy, c.speed_up, c.speed_down)
            vmax_xy = vmax * math.hypot(dn, de)
            vmax_z = abs(vmax * du)
        self.acc_des_n, self.acc_des_e = shape_pos_vel_accel_xy(
            pn, pe, 0.0, 0.0, 0.0, 0.0, self.pos_n, self.pos_e, self.vel_des_n, self.vel_des_e,
            self.acc_des_n, self.acc_des_e, vmax_xy, c.accel_xy, c.jerk_xy, dt, False)
        self.acc_des_z = shape_pos_vel_accel(alt, 0.0, 0.0, self.pos_z, self.vel_des_z, self.acc_des_z,
                                             -vmax_z, vmax_z, amin, amax, jerk, dt, False)

    # --- tracking -------------------------------------------------------------------------------
    def lean_angles_to_accel(self, roll: float, pitch: float, yaw: float) -> tuple[float, float]:
        """Horizontal NE acceleration that the current lean produces at 1 g of thrust."""
        sy, cy = math.sin(yaw), math.cos(yaw)
        cp = math.cos(pitch)
        a_fwd = -math.tan(pitch) * GRAVITY
        a_right = math.tan(roll) * GRAVITY / max(cp, 1e-3)
        return a_fwd * cy - a_right * sy, a_fwd * sy + a_right * cy

    def lean_angle_max(self) -> float:
        return min(self.cfg.angle_max, self._althold_lean_max)

    def update_althold_lean_max(self, throttle_in: float, throttle_thrust_max: float, dt: float) -> None:
        """Lean limit that keeps enough thrust to hold altitude (update_althold_lean_angle_max)."""
        if throttle_thrust_max <= 0.0:
            self._althold_lean_max = 0.0
            return
        target = math.acos(max(0.0, min(1.0, throttle_in / (ANGLE_LIMIT_THROTTLE_MAX * throttle_thrust_max))))
        self._althold_lean_max += dt / (dt + ANGLE_LIMIT_TC) * (target - self._althold_lean_max)

    def update_xy(self, pn: float, pe: float, vn: float, ve: float, yaw: float, dt: float) -> None:
        """Track the desired trajectory; sets ``roll_target`` / ``pitch_target`` (rad)."""
        c = self.cfg
        # position P with the error limited to what speed_xy/accel_xy allow (AC_P_2D moves the target)
        en, ee = self.pos_n - pn, self.pos_e - pe
        if c.pos_xy_p > 0.0:
            en, ee, limited = limit_length_xy(en, ee, self._emax_xy)
            if limited:
                self.pos_n, self.pos_e = pn + en, pe + ee
        self._perr_n, self._perr_e = en, ee
        cvn, cve = sqrt_controller_xy(en, ee, c.pos_xy_p, c.accel_xy, dt)
        self.vel_tgt_n = cvn + self.vel_des_n
        self.vel_tgt_e = cve + self.vel_des_e
        # velocity PID; the integrator stops in the direction the lean limit holds
        lim_n = self._lim_n != 0.0
        lim_e = self._lim_e != 0.0
        an = self._vel_n.update(self.vel_tgt_n, vn, dt, lim_n) + self.acc_des_n
        ae = self._vel_e.update(self.vel_tgt_e, ve, dt, lim_e) + self.acc_des_e
        # lean limit
        amax = GRAVITY * math.tan(self.lean_angle_max())
        ln, le = an, ae
        an, ae, limited = limit_length_xy(an, ae, amax)
        if limited:
            self._lim_n, self._lim_e = ln, le
        else:
            self._lim_n = self._lim_e = 0.0
        self.acc_tgt_n, self.acc_tgt_e = an, ae
        # accel_to_lean_angles in the heading frame
        sy, cy = math.sin(yaw), math.cos(yaw)
        a_fwd = an * cy + ae * sy
        a_right = -an * sy + ae * cy
        pitch = math.atan(-a_fwd / GRAVITY)
        self.pitch_target = pitch
        self.roll_target = math.atan(a_right * math.cos(pitch) / GRAVITY)

    def update_z(self, alt: float, climb: float, accel_up: float, dt: float,
                 throttle_lower: bool, throttle_upper: bool) -> float:
        """Track the vertical trajectory; returns the collective thrust (before angle boost)."""
        c = self.cfg
        # position P limited by the climb/descent speeds and accel_z (AC_P_1D::set_limits)
        err = self.pos_z - alt
        if c.pos_z_p > 0.0:
            up_max, dn_max = self._emax_up, self._emax_dn
            if err > up_max:
                err = up_max
                self.pos_z = alt + err
            elif err < -dn_max:
                err = -dn_max
                self.pos_z = alt + err
        self._perr_z = err
        corr = sqrt_controller(err, c.pos_z_p, c.accel_z, dt)
        corr = max(-c.speed_down, min(c.speed_up, corr))
        self.vel_tgt_z = corr + self.vel_des_z
        # velocity P (PSC_VELZ_P) -> acceleration target
        self._verr_z = self.vel_tgt_z - climb
        self.acc_tgt_z = c.vel_z_p * self._verr_z + c.vel_z_ff * self.vel_tgt_z + self.acc_des_z
        self._lim_z = 0.0
        if throttle_upper and self.acc_tgt_z > 0.0:
            self._lim_z = 1.0
        elif throttle_lower and self.acc_tgt_z < 0.0:
            self._lim_z = -1.0
        # acceleration PID -> throttle around the hover value (IMAX at least the hover throttle)
        pid = self._acc_z
        if pid.g.imax < self.throttle_hover:
            pid.g.imax = self.throttle_hover
        thr = pid.update(self.acc_tgt_z, accel_up, dt, throttle_lower or throttle_upper)
        thr += self.throttle_hover
        self.throttle = thr
        return thr

    def learn_hover(self, throttle: float, climb: float, dt: float) -> None:
        """Track MOT_THST_HOVER in steady flight (AP_MotorsMulticopter::update_throttle_hover)."""
        if abs(climb) < 0.6:
            h = self.throttle_hover
            h += dt / (dt + THST_HOVER_TC) * (throttle - h)
            self.throttle_hover = max(0.125, min(0.6875, h))
