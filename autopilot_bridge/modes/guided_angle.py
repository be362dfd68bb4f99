"""GUIDED's attitude sub-mode (AC/mode_guided.cpp ``angle_control_start/run``, SET_ATTITUDE_TARGET).

The target is an attitude (roll, pitch, yaw) or, with the attitude ignored, body rates; vertically
either a climb rate (the message's thrust 0.5 = hold, mapped in mavlink/guided.py) held by the
altitude controller, or, with GUID_OPTIONS bit 3, a raw collective thrust. No horizontal position
or velocity control: the vehicle goes where its lean takes it. After GUID_TIMEOUT without a new
target it levels (roll = pitch = 0 at the target heading) and holds its altitude, but drifts on.
Landed and armed, a positive climb rate or thrust spools the motors up and lifts off (unlike a
velocity target, which never takes off).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

from autopilot_bridge.control.attitude import body_to_euler_rates
from autopilot_bridge.control.motors import DesiredSpool, SpoolState

if TYPE_CHECKING:
    from autopilot_bridge.modes.base import Mode


@dataclass(slots=True)
class AngleTarget:
    """One SET_ATTITUDE_TARGET, decoded. ``attitude`` None: fly ``body_rates`` alone."""

    attitude: tuple[float, float, float] | None = None  # roll, pitch, yaw (rad, NED)
    body_rates: tuple[float, float, float] = (0.0, 0.0, 0.0)  # rad/s, also a feed-forward
    climb: float = 0.0  # m/s up, when not use_thrust
    thrust: float = 0.0  # collective 0..1, when use_thrust
    use_thrust: bool = False


def quaternion_to_euler(q: tuple[float, float, float, float]) -> tuple[float, float, float]:
    """(w, x, y, z) body->NED -> roll, pitch, yaw (Quaternion::to_euler)."""
    w, x, y, z = q
    n = math.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / n, x / n, y / n, z / n
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


class GuidedAngle:
    """The state and the per-tick run of the attitude sub-mode, owned by ModeGuided."""

    def __init__(self, mode: "Mode") -> None:
        self._mode = mode
        self.target = AngleTarget()
        self.update_time = -math.inf

    def start(self) -> None:
        """angle_control_start: level at the current target heading, climb 0, z controller running."""
        mode = self._mode
        ap = mode.ap
        ap.apply_pos_config()
        mode.init_pos_controllers(xy=False, z=True)
        self.target = AngleTarget(attitude=(0.0, 0.0, ap.att.yaw_t))
        self.update_time = ap.now

    def set(self, target: AngleTarget) -> None:
        ap = self._mode.ap
        if not target.use_thrust and self.target.use_thrust:
            s = ap.nav  # from raw thrust back to climb rate: restart the altitude controller
            ap.pos.init_z(s.alt, s.climb, s.acc_up, ap.att.throttle_in)
        self.target = target
        self.update_time = ap.now

    def run(self, dt: float) -> None:
        mode = self._mode
        ap = mode.ap
        s = ap.nav
        t = self.target
        climb = 0.0
        if not t.use_thrust:
            climb = max(-ap.pos.cfg.speed_down, min(ap.pos.cfg.speed_up, t.climb))
        if ap.now - self.update_time > ap.guid_timeout:
            # level at the target heading and hold the altitude (the quaternion from_euler(0, 0, yaw))
            t.attitude = (0.0, 0.0, ap.att.yaw_t)
            t.body_rates = (0.0, 0.0, 0.0)
            climb = 0.0
            if t.use_thrust:
                ap.pos.init_z(s.alt, s.climb, s.acc_up, ap.att.throttle_in)
                t.use_thrust = False
        positive = (t.thrust if t.use_thrust else climb) > 0.0
        if not ap.armed or (ap.land_complete and not positive):
            mode.make_safe_ground_handling(dt)
            return
        if ap.land_complete:  # armed on the ground with a climb demanded: spool up, then lift off
            ap.motors.desired = DesiredSpool.THROTTLE_UNLIMITED
            ap.rate.reset()
            ap.att.reset_yaw(s.yaw)
            ap.att.input_euler_roll_pitch_yaw_rate(0.0, 0.0, 0.0, dt)
            ap.att.set_throttle_out(0.0, s.cos_tilt)
            if ap.motors.state == SpoolState.THROTTLE_UNLIMITED:
                ap.set_land_complete(False)
                ap.pos.init_z(s.alt, 0.0, 0.0, 0.0)
            return
        ap.motors.desired = DesiredSpool.THROTTLE_UNLIMITED
        p, q, r = t.body_rates
        if t.attitude is None:
            ap.att.input_rate_bf_roll_pitch_yaw(p, q, r, dt)
        else:
            roll, pitch, yaw = t.attitude
            er, ep, ey = body_to_euler_rates(roll, pitch, p, q, r)
            # input_quaternion turns the stored target by the body rates every tick
            t.attitude = (roll + er * dt, pitch + ep * dt, yaw + ey * dt)
            ap.att.input_euler_roll_pitch_heading(roll, pitch, yaw, ey, dt)
        if t.use_thrust:
            ap.att.set_throttle_out(max(0.0, min(1.0, t.thrust)), s.cos_tilt)
        else:
            lim = ap.motors.limit
            ap.pos.set_pos_target_z_from_climb_rate(climb, dt)
            ap.pos.update_z(s.alt, s.climb, s.acc_up, dt, lim.throttle_lower, lim.throttle_upper)
            ap.att.set_throttle_out(ap.pos.throttle, s.cos_tilt)
        # no horizontal control: keep the xy controller on the vehicle for a clean switch back
        ap.pos.relax_velocity_xy(s.pn, s.pe, s.vn, s.ve, s.roll, s.pitch, s.yaw)
        ap.pos_active_until = ap.now + 0.2
