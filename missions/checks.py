"""Checks across fields that a per-field validator cannot make: the route files a mission references, and
whether any leg would take the intruder below the ground (or the terrain) or to an absurd height.

Heights are tracked as a band [lowest, highest] metres above home through the legs, so relative legs
(a dive, a descending velocity) are caught whatever the random start height within its range.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from missions.errors import Issue, MissionError
from missions.schema import (
    MAX_ALT_M,
    ClimbLeg,
    GotoLeg,
    IntruderStartHome,
    Mission,
    RandomWalkLeg,
    RepeatLeg,
    RouteLeg,
    VelocityLeg,
)
from missions.start import StartUnsatisfiable, draw_start
from missions.waypoints import Terrain, load_waypoints
from missions.yaml_source import YamlDocument

Band = tuple[float, float]
Loc = tuple[int | str, ...]

__all__ = ["Terrain", "check_mission"]


def check_mission(mission: Mission, doc: YamlDocument, base_dir: Path, terrain: Terrain | None) -> list[Issue]:
    issues: list[Issue] = []

    def issue(loc: Loc, message: str) -> None:
        where = doc.locate(loc)
        issues.append(Issue(doc.path, where.line, where.field, message))

    _load_routes(mission.legs, ("legs",), base_dir, terrain, doc, issue)
    if issues:
        return issues
    band = _start_band(mission, issue)
    try:
        draw_start(mission.start, np.random.default_rng(0))
    except StartUnsatisfiable as exc:
        issue(("start",), f"{exc}: the start ranges cannot meet min_separation_m / max_separation_m / "
                          f"max_elevation_deg (do the two start at the same point?)")
    _walk(mission.legs, ("legs",), band, terrain, issue)
    return issues


def _start_band(mission: Mission, issue: Callable[[Loc, str], None]) -> Band:
    intruder = mission.start.intruder
    if isinstance(intruder, IntruderStartHome):
        return intruder.alt.lo, intruder.alt.hi
    chaser = mission.start.chaser.alt
    band = (chaser.lo + intruder.up.lo, chaser.hi + intruder.up.hi)
    if band[0] < 0:
        issue(("start", "intruder", "up"),
              f"the intruder would start below ground ({band[0]:g} m above home: chaser alt + up)")
    return band


def _load_routes(legs: list, prefix: Loc, base_dir: Path, terrain: Terrain | None, doc: YamlDocument,
                 issue: Callable[[Loc, str], None]) -> None:
    for i, leg in enumerate(legs):
        loc = prefix + (i,)
        if isinstance(leg, RepeatLeg):
            _load_routes(leg.legs, loc + ("legs",), base_dir, terrain, doc, issue)
        elif isinstance(leg, RouteLeg):
            file = (base_dir / leg.file) if not Path(leg.file).is_absolute() else Path(leg.file)
            if not file.is_file():
                issue(loc + ("file",), f"no such .waypoints file: {file}")
                continue
            try:
                route = load_waypoints(file)
                route.steps(None, terrain)  # below-ground and absurd checks about the file's own home
            except MissionError as exc:
                where = doc.locate(loc + ("file",))
                raise MissionError(exc.issues + [Issue(doc.path, where.line, where.field,
                                                       "the route file referenced here has the errors above")])
            leg._route = route


def _walk(legs: list, prefix: Loc, band: Band, terrain: Terrain | None,
          issue: Callable[[Loc, str], None]) -> Band:
    for i, leg in enumerate(legs):
        loc = prefix + (i,)
        band = _leg_band(leg, loc, band, terrain, issue)
        lo, hi = band
        if lo < -1e-9:
            issue(loc, f"this leg takes the intruder below ground (down to {lo:.1f} m above home)")
            band = (0.0, max(hi, 0.0))  # report once, not again for every later leg
        if hi > MAX_ALT_M:
            issue(loc, f"this leg takes the intruder to an absurd height ({hi:.0f} m above home, "
                       f"at most {MAX_ALT_M:g} m)")
            band = (min(lo, MAX_ALT_M), MAX_ALT_M)
    return band


def _leg_band(leg, loc: Loc, band: Band, terrain: Terrain | None, issue: Callable[[Loc, str], None]) -> Band:
    lo, hi = band
    if isinstance(leg, GotoLeg):
        alt = leg.altitude_m
        if terrain is not None:
            ground = terrain(leg.north, leg.east)
            if alt < ground:
                issue(loc + ("alt" if leg.alt is not None else "down",),
                      f"waypoint below terrain: {alt:g} m above home, terrain at {ground:.1f} m")
        return alt, alt
    if isinstance(leg, VelocityLeg):
        up = -leg.velocity_ned[2] if leg.velocity_ned is not None else leg.climb_mps
        return lo + up * leg.duration_s, hi + up * leg.duration_s
    if isinstance(leg, ClimbLeg):
        if leg.to_alt_m is not None:
            return leg.to_alt_m, leg.to_alt_m
        return lo + leg.altitude_change_m, hi + leg.altitude_change_m
    if isinstance(leg, RandomWalkLeg):
        return min(lo, leg.alt_m.lo), max(hi, leg.alt_m.hi)
    if isinstance(leg, RouteLeg):
        for step in leg.route.steps(None, terrain):
            if step.kind == "rtl":
                lo = hi = 0.0  # lands at home
            elif step.alt_m is not None:
                lo = hi = step.alt_m
        return lo, hi
    if isinstance(leg, RepeatLeg):
        first = _walk(leg.legs, loc + ("legs",), band, terrain, issue)
        if leg.count == 1:
            return first
        second = _walk(leg.legs, loc + ("legs",), first, terrain, lambda *_: None)
        drift = (second[0] - first[0], second[1] - first[1])
        if max(abs(drift[0]), abs(drift[1])) < 1e-9:
            return second
        if leg.count == "forever":
            issue(loc + ("count",), f"repeat forever with a net height change of {drift[0]:+.1f} m per loop "
                                    f"would leave the air space (end each loop at the height it began)")
            return first
        loops = int(leg.count) - 1
        return first[0] + loops * drift[0], first[1] + loops * drift[1]
    return band  # hover, circle, figure-eight, zigzag: level
