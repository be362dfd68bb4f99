"""Arming and disarming rules (AP_Arming + AP_Arming_Copter) and the periodic pre-arm report.

- ``arm(force)``: already armed -> ACCEPTED. Mandatory checks run even when forced: the mode must
  allow arming ("LAND mode not armable") and a mode that needs a position needs the estimator
  ("Need Position Estimate"). Unforced, the pre-arm checks run too (estimator settling, battery
  failsafe, throttle high in a manual-throttle mode). Each failure is a CRITICAL "Arm: ..." text.
- ``disarm(force)``: refused while not landed unless forced (MAVLink magic 21196).
- ``update``: while disarmed, failing pre-arm checks are reported as "PreArm: ..." every 30 s.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from autopilot_bridge.modes.stabilize import throttle_control_in

if TYPE_CHECKING:
    from autopilot_bridge.autopilot import Autopilot

# MAV_RESULT / MAV_SEVERITY (mavlink common.xml); tests check them against pymavlink
MAV_RESULT_ACCEPTED = 0
MAV_RESULT_TEMPORARILY_REJECTED = 1
MAV_RESULT_DENIED = 2
MAV_RESULT_UNSUPPORTED = 3
MAV_RESULT_FAILED = 4
SEVERITY_EMERGENCY = 0
SEVERITY_CRITICAL = 2
SEVERITY_WARNING = 4
SEVERITY_INFO = 6

PREARM_DISPLAY_PERIOD_S = 30.0


@dataclass(frozen=True, slots=True)
class CommandOutcome:
    """What a command did: a MAV_RESULT code and, for information, the main status text."""

    result: int
    text: str | None = None

    @property
    def accepted(self) -> bool:
        return self.result == MAV_RESULT_ACCEPTED


ACCEPTED = CommandOutcome(MAV_RESULT_ACCEPTED)


class Arming:
    def __init__(self, ap: "Autopilot") -> None:
        self.ap = ap
        self._next_prearm_report = -1.0

    def reset(self) -> None:
        self._next_prearm_report = -1.0

    def prearm_failures(self, now_s: float) -> list[str]:
        ap = self.ap
        if ap.params["ARMING_CHECK"] == 0:
            return []
        failures: list[str] = []
        est = ap.estimator.prearm_failure(now_s)
        if est is not None:
            failures.append(est)
        if ap.failsafe.battery_level > 0:
            failures.append("Battery failsafe")
        fence = ap.fence.prearm_failure(now_s)
        if fence is not None:
            failures.append(fence)
        if ap.flightmode.has_manual_throttle and throttle_control_in(ap.rc[2]) > 0.0:
            failures.append("Throttle too high")
        return failures

    def prearm_ok(self, now_s: float) -> bool:
        """For SYS_STATUS' MAV_SYS_STATUS_PREARM_CHECK health bit."""
        return not self.prearm_failures(now_s)

    def _mandatory_failures(self, now_s: float) -> list[str]:
        ap = self.ap
        failures = []
        if not ap.flightmode.allows_arming:
            failures.append(f"{ap.flightmode.name} mode not armable")
        if ap.flightmode.requires_position and not ap.position_ok(now_s):
            failures.append("Need Position Estimate")
        return failures

    def update(self, now_s: float) -> None:
        ap = self.ap
        if ap.armed:
            self._next_prearm_report = now_s  # report at once after the next disarm
            return
        if now_s >= self._next_prearm_report:
            self._next_prearm_report = now_s + PREARM_DISPLAY_PERIOD_S
            for text in self.prearm_failures(now_s):
                ap.send_text(SEVERITY_CRITICAL, f"PreArm: {text}")

    def arm(self, force: bool, now_s: float) -> CommandOutcome:
        ap = self.ap
        if ap.armed:
            return ACCEPTED
        failures = self._mandatory_failures(now_s)
        if not force:
            failures = self.prearm_failures(now_s) + [f for f in failures
                                                        if f not in self.prearm_failures(now_s)]
        if failures:
            for text in failures:
                ap.send_text(SEVERITY_CRITICAL, f"Arm: {text}")
            return CommandOutcome(MAV_RESULT_FAILED, f"Arm: {failures[0]}")
        ap.arm_internal()
        return CommandOutcome(MAV_RESULT_ACCEPTED, "Arming motors")

    def disarm(self, force: bool) -> CommandOutcome:
        ap = self.ap
        if not ap.armed:
            return ACCEPTED
        if not force and not ap.land_complete:
            return CommandOutcome(MAV_RESULT_FAILED, None)
        ap.disarm_internal("GCS")
        return CommandOutcome(MAV_RESULT_ACCEPTED, "Disarming motors")
