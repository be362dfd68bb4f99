"""Yaw requests and ArduCopter's auto-yaw (AC/autoyaw.cpp) for the autopilot-controlled modes.

``YawRequest`` is what the GUIDED API takes (the MAVLink layer builds it from a type_mask):
- ``none``: no yaw in the message -> the mode default, WP_YAW_BEHAVIOR 2 = face the direction of
  travel once the desired horizontal speed exceeds 5 % of WPNAV_SPEED (AC_PosControl
  calculate_yaw_and_rate_yaw), otherwise hold.
- ``angle``: absolute heading (or, with ``relative``, an offset from the current yaw target slewed at
  the yaw slew limit - AutoYaw FIXED).
- ``rate``: turn at ``rate_rads`` (+ = clockwise seen from above).
- ``angle_rate``: go to ``angle_rad`` and keep integrating ``rate_rads`` from there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum
from typing import TYPE_CHECKING, Literal

from autopilot_bridge.control.shaping import wrap_pi

if TYPE_CHECKING:
    from autopilot_bridge.control.attitude import AttitudeControl
    from autopilot_bridge.control.position import PosControl

YawKind = Literal["none", "angle", "rate", "angle_rate"]
MAX_YAW_RATE = math.radians(1000.0)  # envelope guard on requested rates


@dataclass(frozen=True, slots=True)
class YawRequest:
    kind: YawKind = "none"
    angle_rad: float = 0.0
    rate_rads: float = 0.0
    relative: bool = False

    def is_valid(self) -> bool:
        return (self.kind in ("none", "angle", "rate", "angle_rate")
                and math.isfinite(self.angle_rad) and math.isfinite(self.rate_rads)
                and abs(self.rate_rads) <= MAX_YAW_RATE and abs(self.angle_rad) <= 100.0)


NO_YAW = YawRequest()


class AutoYawMode(Enum):
    HOLD = "hold"
    LOOK_AT_NEXT_WP = "look_at_next_wp"
    FIXED = "fixed"
    ANGLE_RATE = "angle_rate"
    RATE = "rate"


class AutoYaw:
    """The yaw source of an autopilot mode; ``heading(dt)`` gives (rate_only, angle, rate)."""

    def __init__(self, att: "AttitudeControl", pos: "PosControl") -> None:
        self._att = att
        self._pos = pos
        self.mode = AutoYawMode.HOLD
        self.angle = 0.0  # rad, the heading this source asks for
        self.rate = 0.0  # rad/s
        self._fixed_offset = 0.0
        self._fixed_slew = 0.0

    def set_mode(self, mode: AutoYawMode) -> None:
        if mode is self.mode:
            return
        self.mode = mode
        if mode is AutoYawMode.RATE:
            self.rate = 0.0

    def set_mode_to_default(self, wp_yaw_behavior: int) -> None:
        """WP_YAW_BEHAVIOR: 0 = never change yaw (hold), else look along the travel direction."""
        self.angle = self._att.yaw_t
        self.set_mode(AutoYawMode.HOLD if wp_yaw_behavior == 0 else AutoYawMode.LOOK_AT_NEXT_WP)

    def set_fixed_yaw(self, angle_deg: float, rate_dps: float, direction: int, relative: bool) -> None:
        """CONDITION_YAW / relative yaw: slew from the current yaw target to the new heading."""
        if self.mode is not AutoYawMode.FIXED:
            self.angle = self._att.yaw_t
        if relative:
            self._fixed_offset = math.radians(angle_deg) * (-1.0 if direction < 0 else 1.0)
        else:
            off = wrap_pi(math.radians(angle_deg) - self.angle)
            if direction < 0 and off > 0.0:
                off -= 2.0 * math.pi
            elif direction > 0 and off < 0.0:
                off += 2.0 * math.pi
            self._fixed_offset = off
        slew_max = self._att.cfg.slew_yaw_max
        self._fixed_slew = slew_max if rate_dps <= 0.0 else min(slew_max, math.radians(rate_dps))
        self.set_mode(AutoYawMode.FIXED)

    def set_yaw_angle_rate(self, angle: float, rate: float) -> None:
        self.angle = angle
        self.rate = rate
        self.set_mode(AutoYawMode.ANGLE_RATE)

    def set_rate(self, rate: float) -> None:
        self.set_mode(AutoYawMode.RATE)
        self.rate = rate

    def apply_request(self, req: YawRequest, wp_yaw_behavior: int) -> None:
        """ModeGuided::set_yaw_state."""
        if req.kind in ("angle", "angle_rate") and req.relative:
            self.set_fixed_yaw(math.degrees(req.angle_rad), 0.0, 0, True)
        elif req.kind == "angle_rate":
            self.set_yaw_angle_rate(req.angle_rad, req.rate_rads)
        elif req.kind == "angle":
            self.set_yaw_angle_rate(req.angle_rad, 0.0)
        elif req.kind == "rate":
            self.set_rate(req.rate_rads)
        else:
            self.set_mode_to_default(wp_yaw_behavior)

    def timeout(self) -> None:
        """GUID_TIMEOUT: a turning rate stops (RATE -> HOLD, ANGLE_RATE keeps its angle)."""
        if self.mode is AutoYawMode.RATE:
            self.set_mode(AutoYawMode.HOLD)
        elif self.mode is AutoYawMode.ANGLE_RATE:
            self.rate = 0.0

    def heading(self, dt: float) -> tuple[bool, float, float]:
        m = self.mode
        if m is AutoYawMode.HOLD:
            self.angle = self._att.yaw_t
            return True, self.angle, 0.0
        if m is AutoYawMode.RATE:
            self.angle = self._att.yaw_t
            return True, self.angle, self.rate
        if m is AutoYawMode.FIXED:
            step = self._fixed_slew * dt
            s = max(-step, min(step, self._fixed_offset))
            self._fixed_offset -= s
            self.angle = wrap_pi(self.angle + s)
            return False, self.angle, 0.0
        if m is AutoYawMode.ANGLE_RATE:
            self.angle = wrap_pi(self.angle + self.rate * dt)
            return False, self.angle, self.rate
        # LOOK_AT_NEXT_WP: along the desired velocity once above 5 % of the max speed
        angle, rate = self._travel_heading()
        self.angle = angle
        return False, angle, rate

    def _travel_heading(self) -> tuple[float, float]:
        pos = self._pos
        vn, ve = pos.vel_des_n, pos.vel_des_e
        an, ae = pos.acc_des_n, pos.acc_des_e
        speed = math.hypot(vn, ve)
        if speed > pos.cfg.speed_xy * 0.05:
            fwd = (an * vn + ae * ve) / speed
            tn, te = an - vn * fwd / speed, ae - ve * fwd / speed
            turn = math.hypot(tn, te) / speed
            if te * vn - tn * ve < 0.0:
                turn = -turn
            return math.atan2(ve, vn), turn
        return self._att.yaw_t, 0.0
