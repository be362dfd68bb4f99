"""Quad-X motor mixer with ArduPilot's spool states, saturation handling and thrust linearisation.

Mirrors AP_MotorsMatrix::output_armed_stabilizing (roll/pitch first, yaw within a headroom, then
throttle moved to keep every motor in range) and AP_MotorsMulticopter::output_logic (shut down ->
ground idle -> spooling up -> throttle unlimited -> spooling down). Motor order and factors are
ArduPilot's Quad-X: 1 front-right CCW, 2 rear-left CCW, 3 front-left CW, 4 rear-right CW.

Outputs are actuator commands 0..1 (ArduPilot's normalised PWM): 0 = stopped, MOT_SPIN_ARM at ground
idle, MOT_SPIN_MIN .. MOT_SPIN_MAX mapped through the inverse thrust curve (MOT_THST_EXPO) in flight.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum


class SpoolState(IntEnum):
    SHUT_DOWN = 0
    GROUND_IDLE = 1
    SPOOLING_UP = 2
    THROTTLE_UNLIMITED = 3
    SPOOLING_DOWN = 4


class DesiredSpool(IntEnum):
    SHUT_DOWN = 0
    GROUND_IDLE = 1
    THROTTLE_UNLIMITED = 2


# roll, pitch, yaw factors (normalised to 0.5 as AP_MotorsMatrix::normalise_rpy_factors)
ROLL_FACTORS = (-0.5, 0.5, 0.5, -0.5)
PITCH_FACTORS = (0.5, -0.5, 0.5, -0.5)
YAW_FACTORS = (0.5, 0.5, -0.5, -0.5)  # CCW motors +: speeding them up yaws the body clockwise


@dataclass(slots=True)
class MotorConfig:
    spin_arm: float = 0.10
    spin_min: float = 0.15
    spin_max: float = 0.95
    thrust_expo: float = 0.65
    spool_time_s: float = 0.5
    yaw_headroom: float = 0.2  # MOT_YAW_HEADROOM / 1000


@dataclass(slots=True)
class MotorLimits:
    """Saturation flags the controllers read to stop integrating (AP_Motors::limit)."""

    roll: bool = False
    pitch: bool = False
    yaw: bool = False
    throttle_lower: bool = False
    throttle_upper: bool = False


class Motors:
    """Mixes (roll, pitch, yaw in -1..1, throttle thrust 0..1) into four actuator commands."""

    def __init__(self, config: MotorConfig) -> None:
        self.cfg = config  # property: also caches the thrust-curve constants
        self.limit = MotorLimits()
        self.desired = DesiredSpool.SHUT_DOWN
        self.state = SpoolState.SHUT_DOWN
        self._spin_up_ratio = 0.0
        self._throttle_thrust_max = 0.0
        self.throttle_out = 0.0  # collective thrust actually applied (0..1)
        self.throttle_hover = 0.5  # thrust that hovers (MOT_THST_HOVER, learned)
        self.throttle_rpy_mix = 0.5  # ATC_THR_MIX_MAX in flight, ATC_THR_MIX_MIN when landing
        self.thrust = [0.0, 0.0, 0.0, 0.0]
        self.outputs = [0.0, 0.0, 0.0, 0.0]

    # --- spool logic ----------------------------------------------------------------------------
    def _output_logic(self, dt: float) -> None:
        cfg = self.cfg
        spool_step = dt / cfg.spool_time_s if cfg.spool_time_s > 0.0 else 1.0
        idle_ratio = cfg.spin_arm / cfg.spin_min if cfg.spin_min > 0.0 else 1.0
        s, d = self.state, self.desired
        if s == SpoolState.SHUT_DOWN:
            self._spin_up_ratio = 0.0
            self._throttle_thrust_max = 0.0
            if d != DesiredSpool.SHUT_DOWN:
                self.state = SpoolState.GROUND_IDLE
        elif s == SpoolState.GROUND_IDLE:
            self._throttle_thrust_max = 0.0
            if d == DesiredSpool.SHUT_DOWN:
                self._spin_up_ratio -= spool_step
                if self._spin_up_ratio <= 0.0:
                    self._spin_up_ratio = 0.0
                    self.state = SpoolState.SHUT_DOWN
            elif d == DesiredSpool.THROTTLE_UNLIMITED:
                self._spin_up_ratio += spool_step
                if self._spin_up_ratio >= 1.0:
                    self._spin_up_ratio = 1.0
                    self.state = SpoolState.SPOOLING_UP
            else:  # settle at ground idle
                r = self._spin_up_ratio
                r = min(r + spool_step, idle_ratio) if r < idle_ratio else max(r - spool_step, idle_ratio)
                self._spin_up_ratio = r
        elif s == SpoolState.SPOOLING_UP:
            self._spin_up_ratio = 1.0
            if d != DesiredSpool.THROTTLE_UNLIMITED:
                self.state = SpoolState.SPOOLING_DOWN
            else:
                self._throttle_thrust_max += spool_step
                if self._throttle_thrust_max >= 1.0:
                    self._throttle_thrust_max = 1.0
                    self.state = SpoolState.THROTTLE_UNLIMITED
        elif s == SpoolState.THROTTLE_UNLIMITED:
            self._spin_up_ratio = 1.0
            self._throttle_thrust_max = 1.0
            if d != DesiredSpool.THROTTLE_UNLIMITED:
                self.state = SpoolState.SPOOLING_DOWN
        else:  # SPOOLING_DOWN
            if d == DesiredSpool.THROTTLE_UNLIMITED:
                self.state = SpoolState.SPOOLING_UP
            else:
                self._throttle_thrust_max -= spool_step
                if self._throttle_thrust_max <= 0.0:
                    self._throttle_thrust_max = 0.0
                    self._spin_up_ratio = 1.0
                    self.state = SpoolState.GROUND_IDLE

    def shut_down(self) -> None:
        """Immediate stop (disarm): no spool-down ramp, as ArduPilot cuts the outputs."""
        self.desired = DesiredSpool.SHUT_DOWN
        self.state = SpoolState.SHUT_DOWN
        self._spin_up_ratio = 0.0
        self._throttle_thrust_max = 0.0

    def force_unlimited(self) -> None:
        """Jump straight to full authority (world reset into a hover)."""
        self.desired = DesiredSpool.THROTTLE_UNLIMITED
        self.state = SpoolState.THROTTLE_UNLIMITED
        self._spin_up_ratio = 1.0
        self._throttle_thrust_max = 1.0

    # --- thrust curve ---------------------------------------------------------------------------
    def thrust_to_actuator(self, thrust: float) -> float:
        cfg = self.cfg
        thrust = 0.0 if thrust < 0.0 else 1.0 if thrust > 1.0 else thrust
        e = cfg.thrust_expo
        if e == 0.0:
            ratio = thrust
        else:
            ratio = ((e - 1.0) + math.sqrt((1.0 - e) * (1.0 - e) + 4.0 * e * thrust)) / (2.0 * e)
        return cfg.spin_min + (cfg.spin_max - cfg.spin_min) * ratio

    # --- mixing ---------------------------------------------------------------------------------
    def output(self, roll: float, pitch: float, yaw: float, throttle: float, dt: float) -> list[float]:
        """One physics step: returns the four actuator commands (also kept in ``outputs``)."""
        s = self.state
        if s != SpoolState.THROTTLE_UNLIMITED or self.desired != DesiredSpool.THROTTLE_UNLIMITED:
            self._output_logic(dt)
            s = self.state
        out = self.outputs
        if s == SpoolState.SHUT_DOWN or s == SpoolState.GROUND_IDLE:
            lim = self.limit
            lim.roll = lim.pitch = lim.yaw = lim.throttle_lower = lim.throttle_upper = True
            idle = self.cfg.spin_min * self._spin_up_ratio if s == SpoolState.GROUND_IDLE else 0.0
            self.throttle_out = 0.0
            out[0] = out[1] = out[2] = out[3] = idle
            t = self.thrust
            t[0] = t[1] = t[2] = t[3] = 0.0
            return out
        # --- mixing (output_armed_stabilizing), one block: this runs every physics step ---
        lim = self.limit
        lim.roll = lim.pitch = lim.yaw = lim.throttle_lower = lim.throttle_upper = False
        thr_max = self._throttle_thrust_max
        if throttle <= 0.0:
            throttle = 0.0
            lim.throttle_lower = True
        if throttle >= thr_max:
            throttle = thr_max
            lim.throttle_upper = True
        # AC_AttitudeControl_Multi::update_throttle_rpy_mix: mix toward hover for attitude room
        mix = self.throttle_rpy_mix
        thr_avg_max = throttle * (1.0 - mix) + self.throttle_hover * mix
        if thr_avg_max < throttle:
            thr_avg_max = throttle
        if thr_avg_max > thr_max:
            thr_avg_max = thr_max
        best_rpy = 0.5 if thr_avg_max > 0.5 else thr_avg_max
        # roll + pitch per motor (order 1..4)
        rp0 = -0.5 * roll + 0.5 * pitch
        rp1 = 0.5 * roll - 0.5 * pitch
        rp2 = 0.5 * roll + 0.5 * pitch
        rp3 = -0.5 * roll - 0.5 * pitch
        # yaw room: on the motors yaw speeds up, room above; on the others, room below
        # (only the tightest motor matters; the 0-floor then comes from the headroom minimum)
        if yaw >= 0.0:  # CCW motors (0, 1) go up, CW (2, 3) go down
            up = rp0 if rp0 > rp1 else rp1
            dn = rp2 if rp2 < rp3 else rp3
            a1 = 1.0 - (best_rpy + up)
            a2 = best_rpy + dn
        else:
            up = rp2 if rp2 > rp3 else rp3
            dn = rp0 if rp0 < rp1 else rp1
            a1 = 1.0 - (best_rpy + up)
            a2 = best_rpy + dn
        allowed = 2.0 * (a1 if a1 < a2 else a2)
        if allowed > 1.0:
            allowed = 1.0
        headroom = self._cfg.yaw_headroom
        if allowed < headroom:
            allowed = headroom
        if yaw > allowed:
            yaw, lim.yaw = allowed, True
        elif yaw < -allowed:
            yaw, lim.yaw = -allowed, True
        hy = 0.5 * yaw
        t0, t1, t2, t3 = rp0 + hy, rp1 + hy, rp2 - hy, rp3 - hy
        lo = t0 if t0 < t1 else t1
        lo = lo if lo < t2 else t2
        lo = lo if lo < t3 else t3
        hi = t0 if t0 > t1 else t1
        hi = hi if hi > t2 else t2
        hi = hi if hi > t3 else t3
        scale = 1.0
        if hi - lo > 1.0:
            scale = 1.0 / (hi - lo)
        if thr_avg_max + lo < 0.0:
            s2 = -thr_avg_max / lo
            if s2 < scale:
                scale = s2
        hi *= scale
        lo *= scale
        best_rpy = -lo
        adj = throttle - best_rpy
        if scale < 1.0:
            lim.roll = lim.pitch = lim.yaw = True
            if adj > 0.0:
                lim.throttle_upper = True
            adj = 0.0
        elif adj < 0.0:
            adj = 0.0  # throttle cannot go lower without losing attitude authority
        elif adj > 1.0 - (best_rpy + hi):
            adj = 1.0 - (best_rpy + hi)
            lim.throttle_upper = True
        base = best_rpy + adj
        self.throttle_out = base
        t = self.thrust
        t[0] = m0 = base + scale * t0
        t[1] = m1 = base + scale * t1
        t[2] = m2 = base + scale * t2
        t[3] = m3 = base + scale * t3
        t0, t1, t2, t3 = m0, m1, m2, m3
        # thrust_to_actuator, inlined: 4 motors per physics step
        e, lo, span, ca, cb, cc, cinv = self._curve
        sqrt = math.sqrt
        if e == 0.0:
            out[0] = lo + span * (0.0 if t0 < 0.0 else 1.0 if t0 > 1.0 else t0)
            out[1] = lo + span * (0.0 if t1 < 0.0 else 1.0 if t1 > 1.0 else t1)
            out[2] = lo + span * (0.0 if t2 < 0.0 else 1.0 if t2 > 1.0 else t2)
            out[3] = lo + span * (0.0 if t3 < 0.0 else 1.0 if t3 > 1.0 else t3)
        else:
            out[0] = lo + span * (ca + sqrt(cb + cc * (0.0 if t0 < 0.0 else 1.0 if t0 > 1.0 else t0))) * cinv
            out[1] = lo + span * (ca + sqrt(cb + cc * (0.0 if t1 < 0.0 else 1.0 if t1 > 1.0 else t1))) * cinv
            out[2] = lo + span * (ca + sqrt(cb + cc * (0.0 if t2 < 0.0 else 1.0 if t2 > 1.0 else t2))) * cinv
            out[3] = lo + span * (ca + sqrt(cb + cc * (0.0 if t3 < 0.0 else 1.0 if t3 > 1.0 else t3))) * cinv
        return out

    @property
    def cfg(self) -> MotorConfig:
        return self._cfg

    @cfg.setter
    def cfg(self, config: MotorConfig) -> None:
        self._cfg = config
        e = config.thrust_expo
        self._curve = (e, config.spin_min, config.spin_max - config.spin_min, e - 1.0,
                       (1.0 - e) * (1.0 - e), 4.0 * e, 0.5 / e if e != 0.0 else 0.0)
