"""The Mode base class and the shared helpers of ArduCopter's mode.cpp."""

from __future__ import annotations

import math

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

from autopilot_bridge.control.motors import DesiredSpool, SpoolState
from autopilot_bridge.control.position import PosConfig
from autopilot_bridge.modes import MODE_NAMES, NOT_ARMABLE, ModeNumber

if TYPE_CHECKING:
    from autopilot_bridge.autopilot import Autopilot


@dataclass(slots=True)
class NavState:
    """The estimator's view of the vehicle for one outer-loop tick, as plain floats (SI).

    Position/velocity NED about the EKF origin; ``alt``/``climb`` are the same, up positive.
    ``acc_*`` is the earth-frame acceleration with gravity removed (what ArduPilot's accel_ef gives).
    """

    pn: float = 0.0
    pe: float = 0.0
    pd: float = 0.0
    vn: float = 0.0
    ve: float = 0.0
    vd: float = 0.0
    roll: float = 0.0
    pitch: float = 0.0
    yaw: float = 0.0
    qw: float = 1.0
    qx: float = 0.0
    qy: float = 0.0
    qz: float = 0.0
    acc_n: float = 0.0
    acc_e: float = 0.0
    acc_up: float = 0.0
    cos_tilt: float = 1.0

    @property
    def alt(self) -> float:
        return -self.pd

    @property
    def climb(self) -> float:
        return -self.vd


class SpeedOverrides:
    """DO_CHANGE_SPEED's overrides of WPNAV_SPEED / _UP / _DN, for the modes that take them (GUIDED,
    AUTO: ``Mode.set_speed_*`` refuse elsewhere). Mix in before ``Mode``."""

    _speed_xy: float | None = None
    _speed_up: float | None = None
    _speed_down: float | None = None
    ap: "Autopilot"

    def clear_speed_overrides(self) -> None:
        self._speed_xy = self._speed_up = self._speed_down = None

    def pos_config(self, base: PosConfig) -> PosConfig:
        return replace(base,
                       speed_xy=self._speed_xy if self._speed_xy is not None else base.speed_xy,
                       speed_up=self._speed_up if self._speed_up is not None else base.speed_up,
                       speed_down=self._speed_down if self._speed_down is not None else base.speed_down)

    def set_speed_xy(self, speed: float) -> bool:
        self._speed_xy = speed
        self.ap.apply_pos_config()
        return True

    def set_speed_up(self, speed: float) -> bool:
        self._speed_up = speed
        self.ap.apply_pos_config()
        return True

    def set_speed_down(self, speed: float) -> bool:
        self._speed_down = speed
        self.ap.apply_pos_config()
        return True


class Mode:
    """One flight mode. Subclasses set the class attributes and implement ``run``."""

    number: ModeNumber = ModeNumber.STABILIZE
    requires_position = False  # Mode::requires_GPS(): refused while armed without a position
    has_manual_throttle = False
    has_user_takeoff = False
    is_autopilot = True  # FS_OPTIONS "pilot controlled" modes are the others

    def __init__(self, ap: "Autopilot") -> None:
        self.ap = ap

    @property
    def name(self) -> str:
        return MODE_NAMES[int(self.number)]

    @property
    def allows_arming(self) -> bool:
        return self.number not in NOT_ARMABLE

    # --- life cycle -----------------------------------------------------------------------------
    def init(self, ignore_checks: bool) -> str | None:
        """Prepare to run; returns a failure reason ("init failed", ...) or None."""
        return None

    def exit(self) -> None:
        pass

    def run(self, dt: float) -> None:
        raise NotImplementedError

    # --- queries --------------------------------------------------------------------------------
    def is_landing(self) -> bool:
        return False

    def is_taking_off(self) -> bool:
        return False

    def set_speed_xy(self, speed: float) -> bool:
        return False

    def set_speed_up(self, speed: float) -> bool:
        return False

    def set_speed_down(self, speed: float) -> bool:
        return False

    def do_user_takeoff_start(self, alt_target_up: float) -> bool:
        """Start a takeoff to ``alt_target_up`` (m up, EKF-origin frame); False if unsupported."""
        return False

    # --- helpers shared by the modes ------------------------------------------------------------
    def is_disarmed_or_landed(self) -> bool:
        ap = self.ap
        return not ap.armed or ap.land_complete

    def make_safe_ground_handling(self, dt: float) -> None:
        """On the ground: motors to idle, controllers relaxed onto the vehicle (Mode::make_safe_*)."""
        ap = self.ap
        s = ap.nav
        ap.motors.desired = DesiredSpool.GROUND_IDLE if ap.armed else DesiredSpool.SHUT_DOWN
        ap.rate.reset_i_smoothly(0.5 ** (dt / 0.1))  # ~0.1 s half-life, as the smooth reset
        if ap.motors.state in (SpoolState.SHUT_DOWN, SpoolState.GROUND_IDLE):
            ap.att.reset_yaw(s.yaw)
        ap.pos.relax_velocity_xy(s.pn, s.pe, s.vn, s.ve, s.roll, s.pitch, s.yaw)
        ap.pos.init_z(s.alt, 0.0, 0.0, 0.0)  # throttle decays to zero (relax_z_controller(0))
        ap.att.input_euler_roll_pitch_yaw_rate(0.0, 0.0, 0.0, dt)
        ap.att.set_throttle_out(0.0, s.cos_tilt)

    def attitude_from_pos(self, dt: float, rate_only: bool, heading: float, rate: float) -> None:
        """Pass the position controller's lean and thrust to the attitude controller."""
        ap = self.ap
        if rate_only:
            ap.att.input_euler_roll_pitch_yaw_rate(ap.pos.roll_target, ap.pos.pitch_target, rate, dt)
        else:
            ap.att.input_euler_roll_pitch_heading(ap.pos.roll_target, ap.pos.pitch_target, heading,
                                                  rate, dt)
        ap.att.set_throttle_out(ap.pos.throttle, ap.nav.cos_tilt)

    def run_hold(self, dt: float) -> None:
        """Hold the current point with zero velocity and climb targets (BRAKE, and LOITER with
        centred sticks); on the ground, the safe ground handling instead."""
        ap = self.ap
        if self.is_disarmed_or_landed():
            self.make_safe_ground_handling(dt)
            return
        ap.motors.desired = DesiredSpool.THROTTLE_UNLIMITED
        if ap.land_complete_maybe:
            ap.pos.soften_xy_for_landing()
        ap.pos.input_vel_accel_xy(0.0, 0.0, 0.0, 0.0, dt)
        ap.pos.set_pos_target_z_from_climb_rate(0.0, dt)
        self.update_pos_controllers(dt)
        self.attitude_from_pos(dt, True, 0.0, 0.0)

    def update_pos_controllers(self, dt: float) -> None:
        """Run the xy and z tracking loops on the current estimate."""
        ap = self.ap
        s = ap.nav
        lim = ap.motors.limit
        # lean angles in the frame of the attitude *target* heading, which the target quaternion
        # uses: with the measured yaw a turn would tilt the thrust the wrong way (ArduPilot avoids
        # this by passing a thrust vector)
        ap.pos.update_xy(s.pn, s.pe, s.vn, s.ve, ap.att.yaw_t, dt)
        ap.pos.update_z(s.alt, s.climb, s.acc_up, dt, lim.throttle_lower, lim.throttle_upper)
        ap.pos_active_until = ap.now + 0.2

    def fly_to(self, target: tuple[float, float, float], dt: float) -> None:
        """One tick of a straight leg to ``target`` (n, e, up) at the position controller's limits,
        heading from auto-yaw (RTL's legs, AUTO's waypoints)."""
        ap = self.ap
        ap.motors.desired = DesiredSpool.THROTTLE_UNLIMITED
        ap.pos.input_pos_xyz(*target, dt)
        self.update_pos_controllers(dt)
        self.attitude_from_pos(dt, *ap.auto_yaw.heading(dt))

    def reached_position(self, target: tuple[float, float, float], tol: float = 0.05) -> bool:
        """A leg to ``target`` (n, e, up) is done: the shaped trajectory has arrived and stopped there,
        and the vehicle is within WPNAV_RADIUS of it (RTL's legs, AUTO's waypoints)."""
        ap = self.ap
        pos = ap.pos
        n, e, u = target
        s = ap.nav
        shaped_there = (math.hypot(pos.pos_n - n, pos.pos_e - e) < tol and abs(pos.pos_z - u) < tol
                        and math.hypot(pos.vel_des_n, pos.vel_des_e) < tol and abs(pos.vel_des_z) < tol)
        radius = max(ap.params["WPNAV_RADIUS"] * 0.01, 0.05)
        return shaped_there and math.dist((s.pn, s.pe, s.alt), (n, e, u)) <= radius

    def init_pos_controllers(self, *, xy: bool = True, z: bool = True) -> None:
        """Start the position controller from the vehicle state unless it is already running."""
        ap = self.ap
        s = ap.nav
        active = ap.now <= ap.pos_active_until
        if xy and not active:
            ap.pos.init_xy(s.pn, s.pe, s.vn, s.ve, s.acc_n, s.acc_e, s.roll, s.pitch, s.yaw)
        if z and not active:
            ap.pos.init_z(s.alt, s.climb, s.acc_up, ap.att.throttle_in)
