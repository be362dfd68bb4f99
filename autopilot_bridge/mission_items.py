"""The uploaded mission as the core flies it: one MissionCommand per item (AP_Mission's Mission_Command).

The MAVLink layer decodes MISSION_ITEM(_INT) into these on upload; AUTO (modes/auto.py) resolves a
command's location to NED about the EKF origin when it starts it, as ArduPilot does (home may move
between the upload and the flight).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from flightsim.geodesy import GeoPoint, geodetic_to_ned

# MAV_CMD numbers (common.xml)
NAV_WAYPOINT = 16
NAV_LOITER_UNLIM = 17
NAV_LOITER_TIME = 19
NAV_RETURN_TO_LAUNCH = 20
NAV_LAND = 21
NAV_TAKEOFF = 22
NAV_SPLINE_WAYPOINT = 82
DO_JUMP = 177
DO_CHANGE_SPEED = 178
NAV_COMMANDS = frozenset({NAV_WAYPOINT, NAV_LOITER_UNLIM, NAV_LOITER_TIME, NAV_RETURN_TO_LAUNCH, NAV_LAND,
                          NAV_TAKEOFF, NAV_SPLINE_WAYPOINT})
SUPPORTED = NAV_COMMANDS | {DO_CHANGE_SPEED, DO_JUMP}
# Mission_Command::type(): what "Mission: N <type>" says when AP_Mission starts a command
TYPE_NAMES = {NAV_WAYPOINT: "WP", NAV_SPLINE_WAYPOINT: "SplineWP", NAV_LOITER_UNLIM: "LoitUnlim",
              NAV_LOITER_TIME: "LoitTime", NAV_RETURN_TO_LAUNCH: "RTL", NAV_LAND: "Land", NAV_TAKEOFF: "Takeoff",
              DO_CHANGE_SPEED: "ChangeSpeed"}

MAX_ABS_POS_M = 1.0e6  # a location farther than this from the origin is a bad item, not a destination

# MAV_FRAME numbers for locations
FRAME_GLOBAL = (0, 5)  # GLOBAL, GLOBAL_INT: AMSL
FRAME_RELATIVE = (3, 6)  # GLOBAL_RELATIVE_ALT(_INT): above home
FRAME_TERRAIN = (10, 11)  # GLOBAL_TERRAIN_ALT(_INT): above the ground (flat: the origin's)


@dataclass(frozen=True, slots=True)
class MissionCommand:
    seq: int
    command: int
    frame: int
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    lat_deg: float = 0.0
    lon_deg: float = 0.0
    alt_m: float = 0.0

    @property
    def type_name(self) -> str:
        return TYPE_NAMES.get(self.command, "?")

    @property
    def is_nav(self) -> bool:
        return self.command in NAV_COMMANDS

    @property
    def has_latlon(self) -> bool:
        """lat = lon = 0 means "here" (Location::sanitize substitutes the current position)."""
        return not (self.lat_deg == 0.0 and self.lon_deg == 0.0)

    def target_ned(self, origin: GeoPoint, home: GeoPoint, here_ned: tuple[float, float, float]
                   ) -> tuple[float, float, float] | None:
        """The command's location as NED about ``origin``; lat/lon 0 keep ``here_ned``'s north/east and
        an altitude of 0 its height (ModeAuto::loc_from_cmd's defaults).
        None for an unknown frame or a non-finite value."""
        if not all(math.isfinite(v) for v in (self.lat_deg, self.lon_deg, self.alt_m)):
            return None
        if self.frame in FRAME_GLOBAL:
            amsl = self.alt_m
        elif self.frame in FRAME_RELATIVE:
            amsl = home.alt_m + self.alt_m
        elif self.frame in FRAME_TERRAIN:
            amsl = origin.alt_m + self.alt_m
        else:
            return None
        if self.has_latlon:
            if abs(self.lat_deg) > 90.0 or abs(self.lon_deg) > 180.0:
                return None
            n, e, d = geodetic_to_ned(origin, self.lat_deg, self.lon_deg, amsl)
        else:
            n, e = here_ned[0], here_ned[1]
            d = origin.alt_m - amsl
        if self.alt_m == 0.0:
            d = here_ned[2]
        if not all(math.isfinite(v) and abs(v) <= MAX_ABS_POS_M for v in (n, e, d)):
            return None
        return float(n), float(e), float(d)
