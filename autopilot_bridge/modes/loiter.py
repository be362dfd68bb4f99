"""LOITER (AC/mode_loiter.cpp + AC_Loiter) without a pilot: brake to a stop, then hold position.

Simplification (documented): there is no simulated pilot in the autopilot-assisted modes, so the
sticks count as centred: no horizontal demand, climb rate zero, no yaw input. (A real SITL with its
default RC3 = 1000 would descend in LOITER.) Braking uses LOIT_BRK_ACCEL / LOIT_BRK_JERK, the speed
limit LOIT_SPEED. A NAV_TAKEOFF in LOITER climbs at PILOT_SPEED_UP.
"""

from __future__ import annotations

from dataclasses import replace

from autopilot_bridge.control.position import PosConfig
from autopilot_bridge.modes import ModeNumber
from autopilot_bridge.modes.base import Mode
from autopilot_bridge.modes.takeoff import AutoTakeoff
from autopilot_bridge.modes.yaw import AutoYawMode


class ModeLoiter(Mode):
    number = ModeNumber.LOITER
    requires_position = True
    has_user_takeoff = True

    def __init__(self, ap) -> None:
        super().__init__(ap)
        self.takeoff = AutoTakeoff(self)

    def pos_config(self, base: PosConfig) -> PosConfig:
        p = self.ap.params
        return replace(base, speed_xy=p["LOIT_SPEED"] * 0.01, accel_xy=p["LOIT_BRK_ACCEL"] * 0.01,
                       jerk_xy=p["LOIT_BRK_JERK"] * 0.01, speed_up=p["PILOT_SPEED_UP"] * 0.01)

    def init(self, ignore_checks: bool) -> str | None:
        ap = self.ap
        ap.apply_pos_config()
        self.init_pos_controllers()
        ap.auto_yaw.set_mode(AutoYawMode.HOLD)
        self.takeoff.stop()
        return None

    def is_taking_off(self) -> bool:
        return self.takeoff.running and not self.takeoff.complete

    def do_user_takeoff_start(self, alt_target_up: float) -> bool:
        s = self.ap.nav
        self.ap.pos.init_z(s.alt, s.climb, s.acc_up, self.ap.att.throttle_in)
        self.takeoff.start(alt_target_up)
        return True

    def run(self, dt: float) -> None:
        if self.takeoff.running and not self.takeoff.complete:
            self.takeoff.run(dt, (True, 0.0, 0.0))
            return
        self.run_hold(dt)
