"""LAND (AC/mode_land.cpp) and the landing controller RTL shares with it.

Descends at LAND_SPEED below LAND_ALT_LOW (above home; no rangefinder), faster above it
(LAND_SPEED_HIGH, 0 = WPNAV_SPEED_DN) with a square-root approach to LAND_ALT_LOW, holding the
horizontal position. The land detector declares touchdown; once the motors have spooled down to
ground idle the vehicle disarms ("LAND from 10 m ... disarms ~2.5 s after touchdown" on the real one).
"""

from __future__ import annotations

from autopilot_bridge.control.motors import DesiredSpool, SpoolState
from autopilot_bridge.control.shaping import sqrt_controller
from autopilot_bridge.modes import ModeNumber
from autopilot_bridge.modes.base import Mode
from autopilot_bridge.modes.yaw import AutoYawMode

LAND_WITH_DELAY_S = 4.0  # LAND_WITH_DELAY_MS: failsafe landings pause before descending


class LandController:
    """Horizontal hold + staged descent + disarm on touchdown, for LAND and RTL's final stage."""

    def __init__(self, mode: Mode) -> None:
        self._mode = mode
        self.pause_until = -1.0

    def descent_rate(self, dt: float) -> tuple[float, bool]:
        """(climb rate m/s up, ignore descent limit) as land_run_vertical_control."""
        ap = self._mode.ap
        p = ap.params
        alt_above_ground = ap.alt_above_home()
        land_alt_low = max(p["LAND_ALT_LOW"], 100.0) * 0.01
        land_speed = abs(p["LAND_SPEED"]) * 0.01
        ignore_limit = land_alt_low > alt_above_ground or ap.land_complete_maybe
        high = p["LAND_SPEED_HIGH"] * 0.01
        max_descent = high if high > 0.0 else ap.pos.cfg.speed_down
        max_descent = max(max_descent, land_speed)  # never slower than LAND_SPEED up high
        rate = sqrt_controller(land_alt_low - alt_above_ground, ap.pos.cfg.pos_z_p, ap.pos.cfg.accel_z, dt)
        rate = max(-max_descent, min(-land_speed, rate))
        return rate, ignore_limit

    def run(self, dt: float, *, disarm_on_land: bool = True) -> None:
        mode = self._mode
        ap = mode.ap
        if disarm_on_land and ap.land_complete and ap.motors.state == SpoolState.GROUND_IDLE:
            ap.disarm_internal("LANDED")
        if mode.is_disarmed_or_landed():
            mode.make_safe_ground_handling(dt)
            return
        ap.motors.desired = DesiredSpool.THROTTLE_UNLIMITED
        pos = ap.pos
        if ap.land_complete_maybe:
            pos.soften_xy_for_landing()
        pos.input_vel_accel_xy(0.0, 0.0, 0.0, 0.0, dt)
        if ap.now < self.pause_until:
            pos.set_pos_target_z_from_climb_rate(0.0, dt)
        else:
            rate, ignore_limit = self.descent_rate(dt)
            pos.land_at_climb_rate(rate, ignore_limit, dt)
        mode.update_pos_controllers(dt)
        mode.attitude_from_pos(dt, *ap.auto_yaw.heading(dt))


class ModeLand(Mode):
    number = ModeNumber.LAND

    def __init__(self, ap) -> None:
        super().__init__(ap)
        self.lander = LandController(self)

    def init(self, ignore_checks: bool) -> str | None:
        ap = self.ap
        ap.apply_pos_config()
        self.init_pos_controllers()
        ap.auto_yaw.set_mode(AutoYawMode.HOLD)
        self.lander.pause_until = -1.0
        return None

    def pause_descent(self, seconds: float = LAND_WITH_DELAY_S) -> None:
        """set_mode_land_with_pause: hover a moment before descending (failsafe landings)."""
        self.lander.pause_until = self.ap.now + seconds

    def is_landing(self) -> bool:
        return True

    def run(self, dt: float) -> None:
        self.lander.run(dt)
