"""AUTO (AC/mode_auto.cpp with AP_Mission): fly the uploaded mission, one command after another.

Commands (mission_items.py):
- NAV_TAKEOFF (22): climb to the item's altitude;
- NAV_WAYPOINT (16), then hold param1 s; NAV_SPLINE_WAYPOINT (82) flies as one, straight;
- NAV_LOITER_UNLIM (17): fly there and hold; NAV_LOITER_TIME (19): hold param1 s;
- NAV_RETURN_TO_LAUNCH (20): RTL's climb, return and landing;
- NAV_LAND (21): at the item's location if it has one, else here;
- DO_CHANGE_SPEED (178): param2 m/s for the legs that follow (param1 2: climb, 3: descent, else
  horizontal);
- DO_JUMP (177): to item param1, param2 times (-1: for ever), "Mission: N Jump k/n".
Any other command is skipped with a warning. Item 0 is home and is never flown. Each command
started says "Mission: N <type>"; a navigation command is reached when the shaped target has
arrived and the vehicle is within WPNAV_RADIUS, then "Reached command #N" and MISSION_ITEM_REACHED.
After the last command the vehicle holds where it is, still in AUTO (or disarms if it has landed).

Entering AUTO (ModeAuto::init): fails ("init failed") with no items beyond home; armed on the ground,
the first command must be a takeoff ("Auto: Missing Takeoff Cmd"). Re-entering resumes at the
current command (MIS_RESTART 0), or at the first once it has completed. AUTO cannot be armed in
(AUTO_OPTIONS 0).
Simplifications: straight legs at WPNAV_SPEED (ArduPilot flies S-curves through AC_WPNav and
blends corners), do-commands run when reached rather than alongside the preceding leg.
"""

from __future__ import annotations

import math

from autopilot_bridge import mission_items as mi
from autopilot_bridge.arming import SEVERITY_CRITICAL, SEVERITY_INFO, SEVERITY_WARNING
from autopilot_bridge.modes import ModeNumber
from autopilot_bridge.modes.base import Mode, SpeedOverrides
from autopilot_bridge.modes.land import LandController
from autopilot_bridge.modes.rtl import ModeRTL
from autopilot_bridge.modes.takeoff import AutoTakeoff
from autopilot_bridge.modes.yaw import AutoYawMode


class ModeAuto(SpeedOverrides, Mode):
    number = ModeNumber.AUTO
    requires_position = True

    def __init__(self, ap) -> None:
        super().__init__(ap)
        self.current = 0  # seq of the command being flown (0: not started)
        self.takeoff = AutoTakeoff(self)
        self.lander = LandController(self)
        self.rtl = ModeRTL(ap)  # NAV_RETURN_TO_LAUNCH flies RTL's stages inside AUTO
        self._kind = "hold"  # takeoff | wp | wp_to_land | land | rtl | hold
        self._target = (0.0, 0.0, 0.0)  # n, e, up
        self._hold_s = 0.0
        self._arrived_at: float | None = None
        self._jumps: dict[int, int] = {}  # DO_JUMP seq -> times taken (AP_Mission's jump tracking)
        self.complete = False

    @property
    def commands(self) -> list[mi.MissionCommand]:
        return self.ap.mission

    def _first_nav(self, start: int) -> mi.MissionCommand | None:
        return next((c for c in self.commands[start:] if c.is_nav), None)

    # --- life cycle -----------------------------------------------------------------------------
    def init(self, ignore_checks: bool) -> str | None:
        ap = self.ap
        if len(self.commands) <= 1 and not ignore_checks:
            return "init failed"
        if ap.armed and ap.land_complete:
            first = self._first_nav(1)
            if first is None or first.command != mi.NAV_TAKEOFF:
                ap.send_text(SEVERITY_CRITICAL, "Auto: Missing Takeoff Cmd")
                return "init failed"
        ap.apply_pos_config()
        self.init_pos_controllers()
        ap.auto_yaw.set_mode_to_default(int(ap.params["WP_YAW_BEHAVIOR"]))
        # AP_Mission::resume: carry on at the current command, but a completed mission starts over
        start = self.current if 1 <= self.current < len(self.commands) and not self.complete else 1
        if start == 1:
            self._jumps.clear()
        self.complete = False
        self._start_from(start)
        return None

    def restart(self, seq: int = 1) -> None:
        """MAV_CMD_MISSION_START / MISSION_SET_CURRENT: fly from ``seq`` on (from 1: jump counts reset)."""
        self.complete = False
        if seq <= 1:
            self._jumps.clear()
        self._start_from(max(1, seq))

    def mission_changed(self) -> None:
        self._jumps.clear()

    def is_landing(self) -> bool:
        return self._kind == "land" or (self._kind == "rtl" and self.rtl.is_landing())

    def is_taking_off(self) -> bool:
        return self._kind == "takeoff" and not self.takeoff.complete

    # --- command sequencing ---------------------------------------------------------------------
    def _start_from(self, seq: int) -> None:
        """Run do-commands from ``seq`` until a navigation command starts; past the end: complete."""
        ap = self.ap
        budget = 4 * len(self.commands) + 16  # do-commands only, jumping in a circle: not for ever
        while seq < len(self.commands) and budget > 0:
            budget -= 1
            cmd = self.commands[seq]
            if cmd.command == mi.DO_JUMP:
                seq = self._jump(cmd)
                continue
            self.current = seq
            ap.mission_current = seq
            ap.send_text(SEVERITY_INFO, f"Mission: {seq} {cmd.type_name}")
            if cmd.is_nav:
                if self._start_nav(cmd):
                    return
            elif cmd.command == mi.DO_CHANGE_SPEED:
                self._change_speed(cmd)
            else:
                ap.send_text(SEVERITY_WARNING, f"Skipping unsupported command #{seq} ({cmd.command})")
            seq += 1
        if budget <= 0:
            ap.send_text(SEVERITY_WARNING, "Mission: jump loop without a navigation command")
        self._finish()

    def _change_speed(self, cmd: mi.MissionCommand) -> None:
        """DO_CHANGE_SPEED: param1 the speed type (2 climb, 3 descent, else horizontal), param2 m/s."""
        speed = float(cmd.param2)
        if not (math.isfinite(speed) and speed > 0.0):
            return
        if cmd.param1 == 2:
            self.set_speed_up(speed)
        elif cmd.param1 == 3:
            self.set_speed_down(speed)
        else:
            self.set_speed_xy(speed)

    def _jump(self, cmd: mi.MissionCommand) -> int:
        """AP_Mission's DO_JUMP: the next seq to look at (the target while jumps are left)."""
        target = int(cmd.param1) if math.isfinite(cmd.param1) else -1
        times = int(cmd.param2) if math.isfinite(cmd.param2) else 0
        taken = self._jumps.get(cmd.seq, 0)
        if 1 <= target < len(self.commands) and (times < 0 or taken < times):
            self._jumps[cmd.seq] = taken + 1
            self.ap.send_text(SEVERITY_INFO, f"Mission: {cmd.seq} Jump {taken + 1}/{times}")
            return target
        return cmd.seq + 1

    def _here(self) -> tuple[float, float, float]:
        s = self.ap.nav
        return s.pn, s.pe, s.pd

    def _start_nav(self, cmd: mi.MissionCommand) -> bool:
        ap = self.ap
        self._arrived_at = None
        self._hold_s = 0.0
        if cmd.command == mi.NAV_RETURN_TO_LAUNCH:
            self._kind = "rtl"
            self.rtl.init(True)
            return True
        target = cmd.target_ned(ap.origin, ap.home, self._here())
        if target is None:
            ap.send_text(SEVERITY_WARNING, f"Skipping invalid command #{cmd.seq}")
            return False
        n, e, d = target
        if cmd.command == mi.NAV_TAKEOFF:
            self._kind = "takeoff"
            s = ap.nav
            ap.pos.init_z(s.alt, s.climb, s.acc_up, ap.att.throttle_in)
            ap.auto_yaw.set_mode(AutoYawMode.HOLD)
            self.takeoff.start(max(-d, s.alt))
            return True
        if cmd.command == mi.NAV_LAND:
            # fly to the location first (at the current height) when it has one
            self._kind = "wp_to_land" if cmd.has_latlon else "land"
            self._target = (n, e, self.ap.nav.alt)
            if self._kind == "land":
                ap.auto_yaw.set_mode(AutoYawMode.HOLD)
                self.lander.pause_until = -1.0
            return True
        self._kind = "wp"
        self._target = (n, e, -d)
        if cmd.command == mi.NAV_LOITER_TIME:
            self._hold_s = max(0.0, float(cmd.param1))
        elif cmd.command in (mi.NAV_WAYPOINT, mi.NAV_SPLINE_WAYPOINT):
            self._hold_s = max(0.0, float(cmd.param1)) if math.isfinite(cmd.param1) else 0.0
        elif cmd.command == mi.NAV_LOITER_UNLIM:
            self._hold_s = math.inf
        ap.auto_yaw.set_mode_to_default(int(ap.params["WP_YAW_BEHAVIOR"]))
        return True

    def _reached(self, seq: int) -> None:
        self.ap.send_text(SEVERITY_INFO, f"Reached command #{seq}")
        self.ap.mission_reached.append(seq)

    def _advance(self) -> None:
        self._reached(self.current)
        self._start_from(self.current + 1)

    def _finish(self) -> None:
        """AP_Mission complete: hold here (ModeAuto::exit_mission -> loiter), disarm if landed."""
        self.complete = True
        self._kind = "hold"
        if self.ap.armed and self.ap.land_complete:
            self.ap.disarm_internal("MISSIONEXIT")

    # --- run ------------------------------------------------------------------------------------
    def run(self, dt: float) -> None:
        ap = self.ap
        kind = self._kind
        if kind == "takeoff":
            self.takeoff.run(dt, ap.auto_yaw.heading(dt))
            if self.takeoff.complete:
                self._advance()
            return
        if kind in ("rtl", "land"):  # both end disarmed on the ground: the mission is done
            if kind == "rtl":
                self.rtl.run(dt)
            else:
                self.lander.run(dt)
            if not ap.armed:
                self._reached(self.current)
                self._finish()
            return
        if kind == "hold" or self.is_disarmed_or_landed():
            self.run_hold(dt)
            return
        self.fly_to(self._target, dt)
        if self._arrived_at is None and self.reached_position(self._target):
            self._arrived_at = ap.now
            if kind == "wp_to_land":
                self._kind = "land"
                ap.auto_yaw.set_mode(AutoYawMode.HOLD)
                self.lander.pause_until = -1.0
                self._arrived_at = None
                return
        if kind == "wp" and self._arrived_at is not None and ap.now - self._arrived_at >= self._hold_s:
            self._advance()
