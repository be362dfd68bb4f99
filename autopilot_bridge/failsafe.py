"""Failsafes (AC/events.cpp, AP_BattMonitor, AC/crash_check.cpp) with ArduCopter's defaults.

- GCS: FS_GCS_ENABLE (default 0 = off). Armed only after the first heartbeat from SYSID_MYGCS (the
  MAVLink layer calls ``gcs_heartbeat``); trips after FS_GCS_TIMEOUT without one. Disarmed: text
  only. Landed: disarm. Otherwise the FS_GCS_ENABLE action, unless FS_OPTIONS says continue
  (bit 2 landing, bit 3 AUTO, bit 4 pilot-controlled modes; GUIDED is an autopilot mode).
- Battery: low below BATT_LOW_VOLT for BATT_LOW_TIMER s, critical below BATT_CRT_VOLT (0 = off);
  actions BATT_FS_LOW_ACT / BATT_FS_CRT_ACT (default 0 = warn only).
- Crash check (FS_CRASH_CHECK): leaning > 15 deg, attitude error > 30 deg, filtered acceleration
  < 3 m/s^2 for 2 s while armed and flying -> disarm.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from autopilot_bridge.arming import SEVERITY_CRITICAL, SEVERITY_EMERGENCY, SEVERITY_WARNING
from autopilot_bridge.modes import ModeNumber

if TYPE_CHECKING:
    from autopilot_bridge.autopilot import Autopilot

CRASH_TRIGGER_S = 2.0
CRASH_ANGLE_DEVIATION = math.radians(30.0)
CRASH_ANGLE_MIN = math.radians(15.0)
CRASH_ACCEL_MAX = 3.0

# Failsafe_Action
ACTION_NONE, ACTION_LAND, ACTION_RTL, ACTION_SMARTRTL, ACTION_SMARTRTL_LAND, ACTION_TERMINATE, \
    ACTION_AUTO_DO_LAND_START, ACTION_BRAKE_LAND = range(8)

_GCS_ACTIONS = {1: ACTION_RTL, 2: ACTION_RTL, 3: ACTION_SMARTRTL, 4: ACTION_SMARTRTL_LAND,
                5: ACTION_LAND, 6: ACTION_AUTO_DO_LAND_START, 7: ACTION_BRAKE_LAND}
_BATT_ACTIONS = {0: ACTION_NONE, 1: ACTION_LAND, 2: ACTION_RTL, 3: ACTION_SMARTRTL,
                 4: ACTION_SMARTRTL_LAND, 5: ACTION_TERMINATE, 6: ACTION_AUTO_DO_LAND_START}

FS_OPT_CONTINUE_IF_LANDING = 4
FS_OPT_GCS_CONTINUE_IF_AUTO = 8
FS_OPT_GCS_CONTINUE_IF_PILOT_CONTROL = 16


class Failsafes:
    def __init__(self, ap: "Autopilot") -> None:
        self.ap = ap
        self.reset()

    def reset(self) -> None:
        self.gcs_last_seen: float | None = None
        self.gcs = False
        self.battery_level = 0  # 0 ok, 1 low, 2 critical
        self._low_since: float | None = None
        self._crash_s = 0.0

    def active(self) -> bool:
        return self.gcs or self.battery_level > 0

    def gcs_heartbeat(self, now_s: float) -> None:
        self.gcs_last_seen = now_s

    # --- checks (outer loop) --------------------------------------------------------------------
    def update(self, now_s: float, dt: float) -> None:
        self._gcs_check(now_s)
        self._battery_check(now_s)
        self._crash_check(dt)

    def _gcs_check(self, now_s: float) -> None:
        ap = self.ap
        p = ap.params
        if p["FS_GCS_ENABLE"] == 0 or self.gcs_last_seen is None:
            if self.gcs:
                self.gcs = False
            return
        late = now_s - self.gcs_last_seen > p["FS_GCS_TIMEOUT"]
        if not late and self.gcs:
            self.gcs = False
            ap.send_text(SEVERITY_WARNING, "GCS Failsafe Cleared")
        elif late and not self.gcs:
            self.gcs = True
            self._gcs_on_event()

    def _gcs_on_event(self) -> None:
        ap = self.ap
        p = ap.params
        options = int(p["FS_OPTIONS"])
        action = _GCS_ACTIONS.get(int(p["FS_GCS_ENABLE"]), ACTION_RTL)
        if not ap.armed:
            action = ACTION_NONE
            ap.send_text(SEVERITY_WARNING, "GCS Failsafe")
        elif ap.land_complete:
            ap.disarm_internal("GCSFAILSAFE")
            action = ACTION_NONE
            ap.send_text(SEVERITY_WARNING, "GCS Failsafe - Disarming")
        elif ap.flightmode.is_landing() and options & FS_OPT_CONTINUE_IF_LANDING:
            ap.send_text(SEVERITY_WARNING, "GCS Failsafe - Continuing Landing")
            action = ACTION_LAND
        elif ap.flightmode.number == ModeNumber.AUTO and options & FS_OPT_GCS_CONTINUE_IF_AUTO:
            ap.send_text(SEVERITY_WARNING, "GCS Failsafe - Continuing Auto Mode")
            action = ACTION_NONE
        elif options & FS_OPT_GCS_CONTINUE_IF_PILOT_CONTROL and not ap.flightmode.is_autopilot:
            ap.send_text(SEVERITY_WARNING, "GCS Failsafe - Continuing Pilot Control")
            action = ACTION_NONE
        else:
            ap.send_text(SEVERITY_WARNING, "GCS Failsafe")
        self.do_action(action)

    def _battery_check(self, now_s: float) -> None:
        ap = self.ap
        p = ap.params
        if p["BATT_MONITOR"] == 0:
            return
        v = ap.battery.voltage_v
        level = self.battery_level
        crt = p["BATT_CRT_VOLT"]
        low = p["BATT_LOW_VOLT"]
        new = level
        if crt > 0.0 and v < crt:
            new = 2
        elif low > 0.0 and v < low:
            if self._low_since is None:
                self._low_since = now_s
            if now_s - self._low_since >= p["BATT_LOW_TIMER"]:
                new = max(level, 1)
        else:
            self._low_since = None
        if new > level:
            self.battery_level = new
            kind = "critical" if new == 2 else "low"
            ap.send_text(SEVERITY_CRITICAL, f"Battery 1 is {kind} {v:.2f}V used "
                                            f"{ap.battery.consumed_mah:.0f} mAh")
            act = _BATT_ACTIONS.get(int(p["BATT_FS_CRT_ACT" if new == 2 else "BATT_FS_LOW_ACT"]),
                                    ACTION_NONE)
            if act != ACTION_NONE and ap.armed:
                if ap.land_complete:
                    ap.disarm_internal("BATTERYFAILSAFE")
                else:
                    self.do_action(act)

    def _crash_check(self, dt: float) -> None:
        ap = self.ap
        if (not ap.armed or ap.land_complete or ap.params["FS_CRASH_CHECK"] == 0
                or ap.flightmode.number in (ModeNumber.ACRO, ModeNumber.FLIP)):
            self._crash_s = 0.0
            return
        acc = ap.land_detector.filtered_accel
        lean = math.acos(max(-1.0, min(1.0, ap.nav.cos_tilt)))
        err = ap.att.angle_error
        if acc >= CRASH_ACCEL_MAX or lean <= CRASH_ANGLE_MIN or err <= CRASH_ANGLE_DEVIATION:
            self._crash_s = 0.0
            return
        self._crash_s += dt
        if self._crash_s >= CRASH_TRIGGER_S:
            ap.send_text(SEVERITY_EMERGENCY,
                         f"Crash: Disarming: AngErr={math.degrees(err):.0f}>30, Accel={acc:.1f}<3.0")
            ap.disarm_internal("CRASH")
            self._crash_s = 0.0

    # --- actions (do_failsafe_action) -----------------------------------------------------------
    def do_action(self, action: int) -> None:
        ap = self.ap
        if action == ACTION_NONE:
            return
        if action == ACTION_TERMINATE:
            ap.disarm_internal("TERMINATION")
            return
        if action == ACTION_BRAKE_LAND:
            if not ap.set_mode_internal(ModeNumber.BRAKE):
                ap.set_mode_land_with_pause()
            return
        if action == ACTION_LAND:
            ap.set_mode_land_with_pause()
            return
        # RTL, SmartRTL (not emulated: falls back to RTL), DO_LAND_START (no mission: RTL)
        if not ap.set_mode_internal(ModeNumber.RTL):
            ap.set_mode_land_with_pause()
