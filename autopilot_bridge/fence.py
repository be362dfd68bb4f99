"""The geofence (libraries/AC_Fence, AC/fence.cpp) and its avoidance in GUIDED velocity control
(libraries/AC_Avoid), with ArduCopter's defaults: off unless FENCE_ENABLE = 1.

- Fences (FENCE_TYPE bits): 1 maximum altitude (FENCE_ALT_MAX above home), 2 a circle of
  FENCE_RADIUS round home. Checked at 25 Hz (Copter's scheduler), armed or not (a breach on the
  ground fails the pre-arm check). A breach is fresh when that fence was not breached, or when
  the vehicle passes a backup fence set 20 m beyond where it was at the last fresh breach; it
  clears once back inside.
- A fresh breach while armed: "<fences> breached" (NOTICE), then FENCE_ACTION: 0 report only,
  1 RTL else LAND (default), 2 LAND, 3 and 5 SmartRTL (not built here, so RTL / LAND), 4 BRAKE
  else LAND; landed (or in a manual-throttle mode at zero throttle, unless the ceiling was broken):
  disarm; more than 100 m out: LAND. Back inside: "Fence breach cleared".
- Any mode change while a fence is breached (the fence's own RTL too, as in ArduCopter) starts a
  10 s "manual recovery" during which no fresh breach is acted on ("Manual recovery started").
- Pre-arm (while FENCE_ENABLE = 1): "Fence requires position" (a circle, no position estimate),
  "Circle FENCE_MARGIN is greater than FENCE_RADIUS", "Vehicle breaching <fences>".
- Avoidance (AVOID_ENABLE bit 0, "stop at fence", on by default; AVOID_BEHAVE 0, slide): GUIDED
  velocity targets are redirected so the stopping point (at PSC_POSXY_P and min(WPNAV_ACCEL,
  1 m/s^2)) stays inside FENCE_RADIUS - FENCE_MARGIN, sliding along the circle, and a climb is
  capped to stop at FENCE_ALT_MAX - FENCE_MARGIN. So a chase towards the fence stops short of it
  (as on a real copter) and only an overshoot breaches it.

Not modelled: polygon and minimum-altitude fences (fence mission items are stored only),
FENCE_AUTOENABLE, FENCE_OPTIONS, AVOID_BEHAVE 1 (stop), backing away from inside the margin
(AVOID_BACKUP_SPD), and avoidance in other modes (LOITER).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from autopilot_bridge.modes import ModeNumber

if TYPE_CHECKING:
    from autopilot_bridge.autopilot import Autopilot

TYPE_ALT_MAX, TYPE_CIRCLE, TYPE_POLYGON, TYPE_ALT_MIN = 1, 2, 4, 8
MODELLED = TYPE_ALT_MAX | TYPE_CIRCLE
CHECK_HZ = 25.0
BACKUP_DISTANCE_M = 20.0  # AC_FENCE_ALT_MAX_BACKUP_DISTANCE, AC_FENCE_CIRCLE_RADIUS_BACKUP_DISTANCE
GIVE_UP_DISTANCE_M = 100.0  # AC_FENCE_GIVE_UP_DISTANCE: farther out, LAND
MANUAL_RECOVERY_S = 10.0  # AC_FENCE_MANUAL_RECOVERY_TIME_MIN
AVOID_ACCEL_MAX = 1.0  # AC_AVOID_ACCEL_CMSS_MAX, m/s^2
AVOID_STOP_AT_FENCE = 1  # AVOID_ENABLE bit
LIMIT_ACTIVE_S = 0.5  # AC_AVOID_ACTIVE_LIMIT_TIMEOUT_MS
ACTION_REPORT_ONLY, ACTION_RTL_AND_LAND, ACTION_ALWAYS_LAND, ACTION_SMART_RTL, ACTION_BRAKE, \
    ACTION_SMART_RTL_OR_LAND = range(6)
SEVERITY_NOTICE, SEVERITY_INFO = 5, 6
# MAVLink FENCE_BREACH
BREACH_NONE, BREACH_MAXALT, BREACH_BOUNDARY = 0, 2, 3

_NAMES = ((TYPE_ALT_MAX, "Max Alt"), (TYPE_CIRCLE, "Circle"), (TYPE_POLYGON, "Polygon"), (TYPE_ALT_MIN, "Min Alt"))


def fence_names(fences: int) -> str:
    """AC_Fence::get_fence_names: "Circle fence", "Max Alt and Circle fences"."""
    names = [name for bit, name in _NAMES if fences & bit]
    if not names:
        return ""
    text = names[0] if len(names) == 1 else ", ".join(names[:-1]) + " and " + names[-1]
    return text + (" fences" if len(names) > 1 else " fence")


def sqrt_controller(error: float, p: float, second_ord_lim: float, dt: float) -> float:
    """AC_AttitudeControl::sqrt_controller: linear near zero, sqrt(2 a d) beyond, no overshoot in dt."""
    if second_ord_lim <= 0.0:
        rate = error * p
    elif p == 0.0:
        rate = math.copysign(math.sqrt(2.0 * second_ord_lim * abs(error)), error)
    else:
        linear = second_ord_lim / (p * p)
        if error > linear:
            rate = math.sqrt(2.0 * second_ord_lim * (error - linear / 2.0))
        elif error < -linear:
            rate = -math.sqrt(2.0 * second_ord_lim * (-error - linear / 2.0))
        else:
            rate = error * p
    return max(-abs(error) / dt, min(abs(error) / dt, rate)) if dt > 0 else rate


def stopping_distance(kp: float, accel: float, speed: float) -> float:
    """AC_Avoid::get_stopping_distance (m, m/s)."""
    if kp <= 0.0 or accel <= 0.0 or speed == 0.0:
        return 0.0
    if speed < accel / kp:
        return speed / kp
    return accel / (2.0 * kp * kp) + speed * speed / (2.0 * accel)


class Fence:
    def __init__(self, ap: "Autopilot") -> None:
        self.ap = ap
        self.reset()

    def reset(self) -> None:
        self.breaches = 0  # bitmask of breached fences
        self.breach_count = 0
        self.breach_time_ms = 0
        self._backup: dict[int, float] = {}  # per fence: the backup fence beyond the last fresh breach
        self._outside: dict[int, float] = {}  # per fence: how far outside (negative: inside), m
        self._recovery_start: float | None = None
        self._next_check = -math.inf
        self._last_limit = -math.inf  # when avoidance last changed a GUIDED velocity target

    # --- configuration ----------------------------------------------------------------------
    @property
    def enabled(self) -> bool:
        return int(self.ap.params["FENCE_ENABLE"]) == 1

    @property
    def present(self) -> int:
        """The configured fences this emulator models (AC_Fence::present, polygons aside)."""
        return int(self.ap.params["FENCE_TYPE"]) & MODELLED

    @property
    def active(self) -> int:
        """The fences being checked (AC_Fence::get_enabled_fences)."""
        return self.present if self.enabled else 0

    @property
    def sys_status_enabled(self) -> bool:
        """AC_Fence::sys_status_enabled: SYS_STATUS's GEOFENCE enabled bit (on, with an action)."""
        return bool(self.present) and self.enabled and int(self._p("FENCE_ACTION")) != ACTION_REPORT_ONLY

    def _p(self, name: str) -> float:
        return float(self.ap.params[name])

    # --- the check (25 Hz) ------------------------------------------------------------------
    def update(self, now_s: float) -> None:
        if self._next_check - now_s > 1.0 / CHECK_HZ:
            self._next_check = now_s  # the clock went back (a world reset)
        if now_s < self._next_check:
            return
        self._next_check = now_s + 1.0 / CHECK_HZ
        before = self.breaches
        self.breaches &= self.active  # a fence switched off is no longer breached
        fresh = self._check(now_s)
        ap = self.ap
        if not ap.armed:
            return
        if fresh:
            if not ap.land_complete:
                ap.send_text(SEVERITY_NOTICE, f"{fence_names(fresh)} breached")
            self._act(fresh)
        elif before and not self.breaches and not ap.land_complete:
            ap.send_text(SEVERITY_NOTICE, "Fence breach cleared")

    def _check(self, now_s: float) -> int:
        """AC_Fence::check: the fences freshly breached (none during a manual recovery)."""
        fresh = 0
        if self.active & TYPE_ALT_MAX:
            fresh |= self._check_one(TYPE_ALT_MAX, self.ap.alt_above_home(), self._p("FENCE_ALT_MAX"), now_s)
        if self.active & TYPE_CIRCLE:
            fresh |= self._check_one(TYPE_CIRCLE, self.home_distance(), self._p("FENCE_RADIUS"), now_s)
        if self._recovery_start is not None:
            if now_s - self._recovery_start < MANUAL_RECOVERY_S:
                return 0
            self._recovery_start = None
        return fresh

    def _check_one(self, fence: int, value: float, limit: float, now_s: float) -> int:
        """check_fence_alt_max / check_fence_circle: ``fence`` if freshly breached (or its backup,
        20 m beyond the last fresh breach), else 0; a breach clears back inside."""
        self._outside[fence] = value - limit
        if value >= limit:
            backup = self._backup.get(fence, 0.0)
            if not self.breaches & fence or (backup and value >= backup):
                self._record(fence, now_s)
                self._backup[fence] = value + BACKUP_DISTANCE_M
                return fence
            return 0
        if self.breaches & fence:
            self.breaches &= ~fence
            self._backup[fence] = 0.0
        return 0

    def _record(self, fence: int, now_s: float) -> None:
        if not self.breaches:
            self.breach_time_ms = int(max(0.0, now_s - self.ap.boot_time_s) * 1000) & 0xFFFFFFFF
        self.breach_count = min(self.breach_count + 1, 65500)
        self.breaches |= fence

    def _act(self, fresh: int) -> None:
        """Copter::fence_check's response to a fresh breach."""
        ap = self.ap
        action = int(self._p("FENCE_ACTION"))
        if action == ACTION_REPORT_ONLY:
            return
        throttle_zero = ap.rc[2] <= 1000 + 25  # RC3 at its bottom (the SITL default 1000)
        if ap.land_complete or (ap.flightmode.has_manual_throttle and throttle_zero
                                and not self.breaches & TYPE_ALT_MAX):
            ap.disarm_internal("fence breach")
            return
        if self.breach_distance(fresh) > GIVE_UP_DISTANCE_M:
            ap.set_mode_internal(ModeNumber.LAND)
            return
        chain = {ACTION_ALWAYS_LAND: (ModeNumber.LAND,),
                 ACTION_SMART_RTL: (ModeNumber.RTL, ModeNumber.LAND),  # no SmartRTL here
                 ACTION_BRAKE: (ModeNumber.BRAKE, ModeNumber.LAND),
                 ACTION_SMART_RTL_OR_LAND: (ModeNumber.LAND,)}.get(action, (ModeNumber.RTL, ModeNumber.LAND))
        for mode in chain:
            if ap.set_mode_internal(mode):
                return

    def breach_distance(self, fences: int) -> float:
        """AC_Fence::get_breach_distance: the farthest outside of ``fences`` (m; negative inside)."""
        return max((d for f, d in self._outside.items() if fences & f), default=-math.inf)

    def home_distance(self) -> float:
        n = self.ap.nav
        hn, he, _ = self.ap.home_ned
        return math.hypot(n.pn - hn, n.pe - he)

    def manual_recovery_start(self, now_s: float) -> None:
        """Called on every mode change: after a breach, 10 s in which new breaches are not acted on."""
        if not self.breaches or int(self._p("FENCE_ACTION")) == ACTION_REPORT_ONLY:
            return
        self._recovery_start = now_s
        self.ap.send_text(SEVERITY_INFO, "Manual recovery started")

    # --- pre-arm ----------------------------------------------------------------------------
    def prearm_failure(self, now_s: float) -> str | None:
        if not self.enabled or not int(self.ap.params["FENCE_TYPE"]):
            return None
        if not self.present:
            return "Fences enabled, but none selected"
        if self.present & TYPE_CIRCLE:
            if not self.ap.position_ok(now_s):
                return "Fence requires position"
            if self._p("FENCE_RADIUS") < self._p("FENCE_MARGIN"):
                return "Circle FENCE_MARGIN is greater than FENCE_RADIUS"
        if self.breaches:
            return f"Vehicle breaching {fence_names(self.breaches)}"
        return None

    # --- MAVLink ----------------------------------------------------------------------------
    @property
    def limiting(self) -> bool:
        """AC_Avoid::limits_active: a target was limited within the last 0.5 s (FENCE_STATUS mitigation)."""
        return self.ap.now - self._last_limit < LIMIT_ACTIVE_S

    def avoidance_on(self) -> bool:
        return bool(self.active) and bool(int(self.ap.params["AVOID_ENABLE"]) & AVOID_STOP_AT_FENCE)

    def breach_type(self) -> int:
        if self.breaches & TYPE_CIRCLE:
            return BREACH_BOUNDARY
        return BREACH_MAXALT if self.breaches & TYPE_ALT_MAX else BREACH_NONE

    # --- avoidance in GUIDED velocity control -------------------------------------------------
    def adjust_velocity(self, vn: float, ve: float, vu: float, dt: float) -> tuple[float, float, float]:
        """AC_Avoid::adjust_velocity, its fence part (AVOID_BEHAVE 0, slide)."""
        if not self.active or not int(self.ap.params["AVOID_ENABLE"]) & AVOID_STOP_AT_FENCE:
            return vn, ve, vu
        given = (vn, ve, vu)
        p = self.ap.params
        accel = min(float(p["WPNAV_ACCEL"]) / 100.0, AVOID_ACCEL_MAX)
        kp = float(p["PSC_POSXY_P"])
        if self.active & TYPE_CIRCLE and not self.breaches & TYPE_CIRCLE:
            vn, ve = self._slide_inside_circle(vn, ve, kp, accel, dt)
        if vu > 0.0 and self.active & TYPE_ALT_MAX and not self.breaches & TYPE_ALT_MAX:
            room = self._p("FENCE_ALT_MAX") - self._p("FENCE_MARGIN") - self.ap.alt_above_home()
            accel_z = min(float(p["WPNAV_ACCEL_Z"]) / 100.0, AVOID_ACCEL_MAX)
            vu = 0.0 if room <= 0.0 else min(vu, sqrt_controller(room, float(p["PSC_POSZ_P"]), accel_z, dt))
        if (vn, ve, vu) != given:
            self._last_limit = self.ap.now
        return vn, ve, vu

    def _slide_inside_circle(self, vn: float, ve: float, kp: float, accel: float, dt: float) -> tuple[float, float]:
        speed = math.hypot(vn, ve)
        n = self.ap.nav
        hn, he, _ = self.ap.home_ned
        x, y = n.pn - hn, n.pe - he
        radius = self._p("FENCE_RADIUS")
        if speed == 0.0 or math.hypot(x, y) > radius:
            return vn, ve
        limit = radius - self._p("FENCE_MARGIN")
        stop = stopping_distance(kp, accel, speed) / speed
        sx, sy = x + vn * stop, y + ve * stop
        reach = math.hypot(sx, sy)
        if reach <= limit:
            return vn, ve
        # the stopping point projected radially onto the safe circle: fly towards it, at a speed it can stop from
        tx, ty = sx * limit / reach - x, sy * limit / reach - y
        dist = math.hypot(tx, ty)
        if dist < 1e-6:
            return 0.0, 0.0
        allowed = sqrt_controller(dist, kp, accel, dt)
        return tx * allowed / dist, ty * allowed / dist
