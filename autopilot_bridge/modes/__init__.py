"""Flight modes, one module each as ArduCopter keeps one file per mode (mode_*.cpp).

``ModeNumber`` carries ArduCopter's numbers (AC/mode.h ``Mode::Number``, pymavlink
``mode_mapping_acm``); ``MODE_NAMES`` the names ``Mode::name()`` prints in status texts.
"""

from __future__ import annotations

from enum import IntEnum


class ModeNumber(IntEnum):
    STABILIZE = 0
    ACRO = 1
    ALT_HOLD = 2
    AUTO = 3
    GUIDED = 4
    LOITER = 5
    RTL = 6
    CIRCLE = 7
    LAND = 9
    DRIFT = 11
    SPORT = 13
    FLIP = 14
    AUTOTUNE = 15
    POSHOLD = 16
    BRAKE = 17
    THROW = 18
    AVOID_ADSB = 19
    GUIDED_NOGPS = 20
    SMART_RTL = 21
    FLOWHOLD = 22
    FOLLOW = 23
    ZIGZAG = 24
    SYSTEMID = 25
    AUTOROTATE = 26
    AUTO_RTL = 27
    TURTLE = 28


# Mode::name() strings (what "Mode change to X failed" prints)
MODE_NAMES: dict[int, str] = {
    0: "STABILIZE", 1: "ACRO", 2: "ALT_HOLD", 3: "AUTO", 4: "GUIDED", 5: "LOITER", 6: "RTL",
    7: "CIRCLE", 9: "LAND", 11: "DRIFT", 13: "SPORT", 14: "FLIP", 15: "AUTOTUNE", 16: "POSHOLD",
    17: "BRAKE", 18: "THROW", 19: "AVOID_ADSB", 20: "GUIDED_NOGPS", 21: "SMARTRTL", 22: "FLOWHOLD",
    23: "FOLLOW", 24: "ZIGZAG", 25: "SYSTEMID", 26: "AUTOROTATE", 27: "AUTO RTL", 28: "TURTLE",
}

# Modes that refuse arming (AC/mode.h allows_arming() false): "%s mode not armable"
NOT_ARMABLE = frozenset({ModeNumber.LAND, ModeNumber.RTL, ModeNumber.BRAKE, ModeNumber.CIRCLE,
                         ModeNumber.SMART_RTL, ModeNumber.FOLLOW, ModeNumber.AUTOTUNE,
                         ModeNumber.AUTO, ModeNumber.AUTO_RTL, ModeNumber.THROW,
                         ModeNumber.AVOID_ADSB, ModeNumber.AUTOROTATE})

from autopilot_bridge.modes.yaw import YawRequest  # noqa: E402  (re-export)

__all__ = ["MODE_NAMES", "NOT_ARMABLE", "ModeNumber", "YawRequest"]
