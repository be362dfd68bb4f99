"""Local NED <-> geodetic conversion about a home point (flat-earth, WGS-84 radii).

Over the few kilometres a chase covers, the flat-earth error is well under a centimetre per
hundred metres, which is what ArduPilot's own Location::offset_bearing uses too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

_A = 6378137.0  # WGS-84 semi-major axis, m
_E2 = 6.69437999014e-3  # first eccentricity squared


@dataclass(frozen=True, slots=True)
class GeoPoint:
    """A home or origin: latitude/longitude in degrees, altitude in metres AMSL, heading in degrees."""

    lat_deg: float
    lon_deg: float
    alt_m: float
    heading_deg: float = 0.0

    @classmethod
    def parse(cls, text: str) -> "GeoPoint":
        """Parse ``LAT,LON,ALT,HDG`` as sim_vehicle.py's ``--custom-location`` and SITL ``--home`` do."""
        parts = [p.strip() for p in text.split(",")]
        if len(parts) not in (3, 4):
            raise ValueError(f"home must be LAT,LON,ALT[,HDG], got {text!r}")
        try:
            values = [float(p) for p in parts]
        except ValueError as exc:
            raise ValueError(f"home must be numbers LAT,LON,ALT[,HDG], got {text!r}") from exc
        if not all(math.isfinite(v) for v in values):
            raise ValueError(f"home values must be finite, got {text!r}")
        lat, lon, alt = values[:3]
        hdg = values[3] if len(values) == 4 else 0.0
        if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
            raise ValueError(f"home latitude/longitude out of range: {text!r}")
        return cls(lat, lon, alt, hdg % 360.0)


# ArduPilot SITL's default location (Tools/autotest/locations.txt: CMAC).
CMAC = GeoPoint(-35.363261, 149.165230, 584.0, 353.0)


def _radii(lat_rad: float) -> tuple[float, float]:
    s = math.sin(lat_rad)
    d = 1.0 - _E2 * s * s
    r_n = _A / math.sqrt(d)  # prime vertical
    r_m = _A * (1.0 - _E2) / d**1.5  # meridian
    return r_m, r_n


def ned_to_geodetic(home: GeoPoint, north: float, east: float, down: float) -> tuple[float, float, float]:
    """Return (lat_deg, lon_deg, alt_m AMSL) of a point given in metres NED from ``home``."""
    lat0 = math.radians(home.lat_deg)
    r_m, r_n = _radii(lat0)
    lat = home.lat_deg + math.degrees(north / r_m)
    lon = home.lon_deg + math.degrees(east / (r_n * max(math.cos(lat0), 1e-9)))
    return lat, lon, home.alt_m - down


def geodetic_to_ned(home: GeoPoint, lat_deg: float, lon_deg: float, alt_m: float) -> tuple[float, float, float]:
    """Inverse of :func:`ned_to_geodetic`."""
    lat0 = math.radians(home.lat_deg)
    r_m, r_n = _radii(lat0)
    north = math.radians(lat_deg - home.lat_deg) * r_m
    east = math.radians(lon_deg - home.lon_deg) * r_n * math.cos(lat0)
    return north, east, home.alt_m - alt_m
