"""Import QGC WPL 110 ``.waypoints`` files (Mission Planner, MAVProxy, QGroundControl) as intruder routes.

Format: a ``QGC WPL 110`` header, then one item per line, tab-separated::

    seq  current  frame  command  p1  p2  p3  p4  lat  lon  alt  autocontinue

Item 0 is the home (frame 0, altitude AMSL). Supported commands: NAV_WAYPOINT (16, p1 = hold s),
NAV_LOITER_TIME (19, p1 = s), NAV_RETURN_TO_LAUNCH (20), NAV_LAND (21), NAV_TAKEOFF (22) and
DO_CHANGE_SPEED (178, p2 = m/s). Other DO_/CONDITION_ items are skipped with a warning; other NAV
items are an error (the route would not mean what the file says). Frames: 0 GLOBAL (alt AMSL),
3 GLOBAL_RELATIVE_ALT (alt above home), 10 GLOBAL_TERRAIN_ALT (alt above terrain; flat ground at the
home's height unless a terrain function is given); the ``_INT`` twins 5/6/11 are read the same. A
latitude and longitude of 0 mean "where the vehicle is", as ArduPilot reads them.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from flightsim.geodesy import GeoPoint, geodetic_to_ned
from missions.errors import Issue, MissionError
from missions.schema import MAX_ALT_M, MAX_RANGE_M, MAX_SPEED_MPS

log = logging.getLogger(__name__)

HEADER = "QGC WPL 110"
FIELDS = ("seq", "current", "frame", "command", "p1", "p2", "p3", "p4", "lat", "lon", "alt", "autocontinue")
_INT_FIELDS = {"seq", "current", "frame", "command", "autocontinue"}

NAV_WAYPOINT = 16
NAV_LOITER_TIME = 19
NAV_RETURN_TO_LAUNCH = 20
NAV_LAND = 21
NAV_TAKEOFF = 22
DO_CHANGE_SPEED = 178
SUPPORTED = {NAV_WAYPOINT, NAV_LOITER_TIME, NAV_RETURN_TO_LAUNCH, NAV_LAND, NAV_TAKEOFF, DO_CHANGE_SPEED}

FRAME_GLOBAL = 0
FRAME_RELATIVE = 3
FRAME_TERRAIN = 10
_FRAMES = {0: FRAME_GLOBAL, 5: FRAME_GLOBAL, 3: FRAME_RELATIVE, 6: FRAME_RELATIVE, 10: FRAME_TERRAIN,
           11: FRAME_TERRAIN}

RTL_ALT_M = 15.0  # ArduCopter RTL_ALT default: climb to at least this before flying home

# Ground height above home (m, positive up) at (north, east); None means flat ground at home height.
Terrain = Callable[[float, float], float]


@dataclass(frozen=True, slots=True)
class WaypointItem:
    """One line of the file, as written (after frame normalisation)."""

    line: int
    seq: int
    frame: int
    command: int
    params: tuple[float, float, float, float]
    lat: float
    lon: float
    alt: float

    @property
    def here(self) -> bool:
        """lat = lon = 0: the vehicle's position when the item starts."""
        return self.lat == 0.0 and self.lon == 0.0


@dataclass(frozen=True, slots=True)
class RouteStep:
    """One intruder action in NED about the chosen origin.

    kind: ``goto`` (``north``/``east`` None: stay over the current point), ``hover`` (``hold_s``),
    ``takeoff`` (climb vertically to ``alt_m``), ``speed`` (``speed_mps`` from now on), ``rtl``
    (climb to at least ``alt_m``, fly home, land) or ``land`` (descend vertically to the ground).
    ``alt_m`` is metres above home (positive up).
    """

    kind: str
    line: int
    north: float | None = None
    east: float | None = None
    alt_m: float | None = None
    hold_s: float = 0.0
    speed_mps: float | None = None


@dataclass(frozen=True, slots=True)
class WaypointRoute:
    path: str
    home: GeoPoint
    items: tuple[WaypointItem, ...]  # without the home item

    def steps(self, origin: GeoPoint | None = None, terrain: Terrain | None = None) -> list[RouteStep]:
        """The route as NED steps about ``origin`` (default: the file's own home)."""
        origin = origin or self.home
        steps: list[RouteStep] = []
        issues: list[Issue] = []
        for item in self.items:
            try:
                steps.extend(self._convert(item, origin, terrain))
            except _ItemError as exc:
                issues.append(Issue(self.path, item.line, exc.field, str(exc)))
        if issues:
            raise MissionError(issues)
        return steps

    def _convert(self, item: WaypointItem, origin: GeoPoint, terrain: Terrain | None) -> list[RouteStep]:
        p1, p2 = item.params[0], item.params[1]
        if item.command == DO_CHANGE_SPEED:
            if p2 <= 0:  # -1 (or 0) means "no change" in MAVLink
                return []
            if p2 > MAX_SPEED_MPS:
                raise _ItemError("p2", f"DO_CHANGE_SPEED {p2:g} m/s is absurd (at most {MAX_SPEED_MPS:g} m/s)")
            return [RouteStep("speed", item.line, speed_mps=p2)]
        if item.command == NAV_RETURN_TO_LAUNCH:
            return [RouteStep("rtl", item.line, alt_m=RTL_ALT_M)]

        north = east = None
        if not item.here:
            north, east, _ = geodetic_to_ned(origin, item.lat, item.lon, origin.alt_m)
            if math.hypot(north, east) > MAX_RANGE_M:
                raise _ItemError("lat", f"waypoint {math.hypot(north, east):.0f} m from home is absurd "
                                        f"(at most {MAX_RANGE_M:g} m)")
        ground = terrain(north or 0.0, east or 0.0) if terrain is not None else 0.0
        alt = self._altitude(item, origin, ground)

        if item.command == NAV_LAND:
            return [RouteStep("goto", item.line, north, east, None), RouteStep("land", item.line, alt_m=ground)]
        if alt < ground - 1e-9:
            what = "terrain" if terrain is not None else "ground"
            raise _ItemError("alt", f"waypoint below {what}: {alt:.1f} m above home, {what} at {ground:.1f} m")
        if alt > MAX_ALT_M:
            raise _ItemError("alt", f"altitude {alt:g} m above home is absurd (at most {MAX_ALT_M:g} m)")
        if item.command == NAV_TAKEOFF:
            if alt <= ground:
                raise _ItemError("alt", "NAV_TAKEOFF needs an altitude above the ground")
            return [RouteStep("takeoff", item.line, alt_m=alt)]
        steps = [RouteStep("goto", item.line, north, east, alt)]
        hold = p1 if item.command in (NAV_WAYPOINT, NAV_LOITER_TIME) else 0.0
        if hold < 0:
            raise _ItemError("p1", f"hold time must be >= 0, got {hold:g}")
        if hold > 0:
            steps.append(RouteStep("hover", item.line, hold_s=hold))
        return steps

    def _altitude(self, item: WaypointItem, origin: GeoPoint, ground: float) -> float:
        if item.frame == FRAME_GLOBAL:
            return item.alt - origin.alt_m
        if item.frame == FRAME_TERRAIN:
            return ground + item.alt
        return item.alt


class _ItemError(ValueError):
    def __init__(self, field: str, message: str) -> None:
        super().__init__(message)
        self.field = field


def load_waypoints(path: str | Path) -> WaypointRoute:
    """Read and check a QGC WPL 110 file; ``MissionError`` names the file, line and field of a problem."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise MissionError.single(path, None, "", "no such .waypoints file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise MissionError.single(path, None, "", f"cannot read: {exc}") from None
    return parse_waypoints(text, str(path))


def parse_waypoints(text: str, path: str = "<waypoints>") -> WaypointRoute:
    lines = text.splitlines()
    if not lines or lines[0].strip() != HEADER:
        got = lines[0].strip()[:40] if lines else ""
        raise MissionError.single(path, 1, "", f"not a QGC WPL 110 file: the first line must be {HEADER!r}, "
                                               f"got {got!r}")
    items: list[WaypointItem] = []
    issues: list[Issue] = []
    for number, raw in enumerate(lines[1:], start=2):
        if not raw.strip():
            continue
        try:
            items.append(_parse_line(raw, number, expected_seq=len(items)))
        except _ItemError as exc:
            issues.append(Issue(path, number, exc.field, str(exc)))
            items.append(None)  # type: ignore[arg-type]  # keep seq counting past a bad line
    if issues:
        raise MissionError(issues)
    if not items:
        raise MissionError.single(path, 1, "", "no items: a route needs the home line (seq 0) and waypoints")
    home_item = items[0]
    if home_item.here:
        raise MissionError.single(path, home_item.line, "lat", "the home (seq 0) has no position")
    home = GeoPoint(home_item.lat, home_item.lon, home_item.alt)
    route = WaypointRoute(path, home, tuple(items[1:]))
    for item in route.items:
        if item.command not in SUPPORTED:
            if item.command < 100:
                issues.append(Issue(path, item.line, "command",
                                    f"NAV command {item.command} is not supported for an intruder route "
                                    f"(supported: 16 WAYPOINT, 19 LOITER_TIME, 20 RTL, 21 LAND, 22 TAKEOFF, "
                                    f"178 DO_CHANGE_SPEED)"))
            else:
                log.warning("%s:%d: skipping command %d (not a navigation command)", path, item.line, item.command)
        elif item.command != DO_CHANGE_SPEED and item.frame not in (FRAME_GLOBAL, FRAME_RELATIVE, FRAME_TERRAIN):
            issues.append(Issue(path, item.line, "frame",
                                f"frame {item.frame} is not supported (0 GLOBAL, 3 GLOBAL_RELATIVE_ALT, "
                                f"10 GLOBAL_TERRAIN_ALT)"))
    if issues:
        raise MissionError(issues)
    return WaypointRoute(path, home, tuple(i for i in route.items if i.command in SUPPORTED))


def _parse_line(raw: str, number: int, expected_seq: int) -> WaypointItem:
    # Tabs per the format; any whitespace accepted since hand-edited files often use spaces.
    cols = raw.split("\t") if "\t" in raw else raw.split()
    cols = [c.strip() for c in cols]
    if len(cols) != len(FIELDS):
        raise _ItemError("", f"expected {len(FIELDS)} tab-separated fields ({' '.join(FIELDS)}), got {len(cols)}")
    values: dict[str, float] = {}
    for name, col in zip(FIELDS, cols):
        try:
            v = float(col)
        except ValueError:
            raise _ItemError(name, f"{name} must be a number, got {col!r}") from None
        if not math.isfinite(v):
            raise _ItemError(name, f"{name} must be finite, got {col!r}")
        if name in _INT_FIELDS and v != int(v):
            raise _ItemError(name, f"{name} must be a whole number, got {col!r}")
        values[name] = v
    if int(values["seq"]) != expected_seq:
        raise _ItemError("seq", f"seq {int(values['seq'])} out of order (expected {expected_seq})")
    if not -90.0 <= values["lat"] <= 90.0:
        raise _ItemError("lat", f"latitude {values['lat']:g} out of range -90..90")
    if not -180.0 <= values["lon"] <= 180.0:
        raise _ItemError("lon", f"longitude {values['lon']:g} out of range -180..180")
    frame = int(values["frame"])
    return WaypointItem(
        line=number,
        seq=int(values["seq"]),
        frame=_FRAMES.get(frame, frame),
        command=int(values["command"]),
        params=(values["p1"], values["p2"], values["p3"], values["p4"]),
        lat=values["lat"],
        lon=values["lon"],
        alt=values["alt"],
    )
