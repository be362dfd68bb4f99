"""RTL (AC/mode_rtl.cpp): climb, fly home, loiter, then land (or hold at RTL_ALT_FINAL).

Return altitude as compute_return_target: RTL_ALT, reduced near home by the cone RTL_CONE_SLOPE
(but at least 2.5 m above the current altitude), raised by RTL_CLIMB_MIN, never below the current
altitude. Legs are straight lines shaped by the position controller at RTL_SPEED (0 = WPNAV_SPEED),
WPNAV_SPEED_UP/DN and WPNAV_ACCEL; a leg ends when the shaped target has arrived and the vehicle is
within WPNAV_RADIUS. Simplification: ArduPilot flies these legs as S-curves through AC_WPNav.
"""

from __future__ import annotations

import math
from dataclasses import replace
from enum import Enum

from autopilot_bridge.control.position import PosConfig
from autopilot_bridge.modes import ModeNumber
from autopilot_bridge.modes.base import Mode
from autopilot_bridge.modes.land import LandController
from autopilot_bridge.modes.yaw import AutoYawMode

RTL_ABS_MIN_CLIMB = 2.5  # m
RTL_MIN_CONE_SLOPE = 0.5
RTL_ALT_MIN = 2.0  # m


class RtlState(Enum):
    INITIAL_CLIMB = "climb"
    RETURN_HOME = "return"
    LOITER_AT_HOME = "loiter"
    FINAL_DESCENT = "final_descent"
    LAND = "land"


class ModeRTL(Mode):
    number = ModeNumber.RTL
    requires_position = True

    def __init__(self, ap) -> None:
        super().__init__(ap)
        self.state = RtlState.INITIAL_CLIMB
        self.lander = LandController(self)
        self._target = (0.0, 0.0, 0.0)  # n, e, up
        self._return_alt = 0.0
        self._loiter_until = 0.0

    def pos_config(self, base: PosConfig) -> PosConfig:
        speed = self.ap.params["RTL_SPEED"] * 0.01
        return replace(base, speed_xy=speed) if speed > 0.0 else base

    def init(self, ignore_checks: bool) -> str | None:
        ap = self.ap
        if not ignore_checks and not ap.home_set:
            return "init failed"  # ModeRTL::init refuses without home
        ap.apply_pos_config()
        self.init_pos_controllers()
        s = ap.nav
        p = ap.params
        hn, he, hd = ap.home_ned
        home_up = -hd
        curr = s.alt - home_up
        dist = math.hypot(s.pn - hn, s.pe - he)
        target = max(p["RTL_ALT"] * 0.01, RTL_ALT_MIN)
        slope = p["RTL_CONE_SLOPE"]
        if slope >= RTL_MIN_CONE_SLOPE:
            target = min(target, max(dist * slope, curr + RTL_ABS_MIN_CLIMB))
        target = max(target, curr + max(0.0, p["RTL_CLIMB_MIN"] * 0.01))
        target = max(target, curr)
        self._return_alt = home_up + target
        sn, se = ap.pos.stopping_point_xy(s.pn, s.pe, s.vn, s.ve)
        self._target = (sn, se, self._return_alt)
        self.state = RtlState.INITIAL_CLIMB
        ap.auto_yaw.set_mode(AutoYawMode.HOLD)
        return None

    def is_landing(self) -> bool:
        return self.state is RtlState.LAND

    def _reached(self) -> bool:
        return self.reached_position(self._target)

    def run(self, dt: float) -> None:
        ap = self.ap
        st = self.state
        if st is RtlState.LAND:
            self.lander.run(dt)
            return
        if self.is_disarmed_or_landed():
            self.make_safe_ground_handling(dt)
            return
        self.fly_to(self._target, dt)
        if st is RtlState.INITIAL_CLIMB and self._reached():
            hn, he, _ = ap.home_ned
            self._target = (hn, he, self._return_alt)
            self.state = RtlState.RETURN_HOME
            ap.auto_yaw.set_mode_to_default(int(ap.params["WP_YAW_BEHAVIOR"]) if
                                            int(ap.params["WP_YAW_BEHAVIOR"]) != 2 else 0)
        elif st is RtlState.RETURN_HOME and self._reached():
            self.state = RtlState.LOITER_AT_HOME
            self._loiter_until = ap.now + max(ap.params["RTL_LOIT_TIME"], 0.0) * 0.001
            ap.auto_yaw.set_mode(AutoYawMode.HOLD)
        elif st is RtlState.LOITER_AT_HOME and ap.now >= self._loiter_until:
            final = ap.params["RTL_ALT_FINAL"] * 0.01
            if final > 0.0:
                hn, he, hd = ap.home_ned
                self._target = (hn, he, -hd + final)
                self.state = RtlState.FINAL_DESCENT
            else:
                self.state = RtlState.LAND
                self.lander.pause_until = -1.0
