"""BRAKE (AC/mode_brake.cpp): stop as hard as the limits allow (7.5 m/s^2) and hold position."""

from __future__ import annotations

from dataclasses import replace

from autopilot_bridge.control.position import PosConfig
from autopilot_bridge.modes import ModeNumber
from autopilot_bridge.modes.base import Mode

BRAKE_DECEL = 7.5  # BRAKE_MODE_DECEL_RATE, m/s^2
BRAKE_SPEED_Z = 2.5  # BRAKE_MODE_SPEED_Z, m/s


class ModeBrake(Mode):
    number = ModeNumber.BRAKE
    requires_position = True

    def __init__(self, ap) -> None:
        super().__init__(ap)
        self._entry_speed = 0.0

    def pos_config(self, base: PosConfig) -> PosConfig:
        return replace(base, speed_xy=max(self._entry_speed, 0.1), accel_xy=BRAKE_DECEL,
                       speed_up=BRAKE_SPEED_Z, speed_down=BRAKE_SPEED_Z, accel_z=BRAKE_DECEL)

    def init(self, ignore_checks: bool) -> str | None:
        ap = self.ap
        s = ap.nav
        self._entry_speed = (s.vn * s.vn + s.ve * s.ve) ** 0.5
        ap.apply_pos_config()
        ap.pos.init_xy(s.pn, s.pe, s.vn, s.ve, s.acc_n, s.acc_e, s.roll, s.pitch, s.yaw)
        self.init_pos_controllers(xy=False)
        return None

    def run(self, dt: float) -> None:
        self.run_hold(dt)
