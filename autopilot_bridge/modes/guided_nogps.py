"""GUIDED_NOGPS (AC/mode_guided_nogps.cpp): GUIDED's attitude sub-mode alone, needing no position.

What a companion computer without GPS flies (DroneKit's ``set_attitude`` example): arm in
GUIDED_NOGPS, then SET_ATTITUDE_TARGET; a thrust above 0.5 lifts off. Position and velocity
targets have no effect here. A bad attitude message re-initialises GUIDED in ArduPilot, not this
mode, so the last good target flies on until GUID_TIMEOUT levels it.
"""

from __future__ import annotations

from autopilot_bridge.modes import ModeNumber
from autopilot_bridge.modes.base import Mode
from autopilot_bridge.modes.guided_angle import AngleTarget, GuidedAngle


class ModeGuidedNoGPS(Mode):
    number = ModeNumber.GUIDED_NOGPS
    requires_position = False

    def __init__(self, ap) -> None:
        super().__init__(ap)
        self.angle = GuidedAngle(self)

    def init(self, ignore_checks: bool) -> str | None:
        self.angle.start()
        return None

    def set_angle(self, target: AngleTarget) -> bool:
        self.angle.set(target)
        return True

    def run(self, dt: float) -> None:
        self.angle.run(dt)
