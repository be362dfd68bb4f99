"""Turn a mission's legs into path pieces (lines, arcs, holds), then plan them into a Trajectory.

Every leg starts where the previous one ended and, where it has a direction of its own choosing
(circle, figure-eight, a zigzag or velocity without a heading), continues the current heading, so the
pieces join tangentially. ``repeat: forever`` (and long counts) are unrolled up to a horizon a little
past the longest the mission can run, so the whole path is planned once, up front.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from typing import Protocol

import numpy as np

from flightsim.geodesy import GeoPoint
from missions.path import Arc, Hold, Limits, Line, Piece, Trajectory, plan
from missions.schema import (
    CircleLeg,
    ClimbLeg,
    FigureEightLeg,
    GotoLeg,
    HoverLeg,
    Mission,
    RandomWalkLeg,
    RepeatLeg,
    RouteLeg,
    Spread,
    VelocityLeg,
    ZigzagLeg,
)
from missions.waypoints import RouteStep

LAND_SPEED_MPS = 0.8  # final descent, about ArduCopter's LAND_SPEED 50 cm/s .. LAND_SPEED_HIGH


def limits_of(mission: Mission) -> Limits:
    d = mission.dynamics
    return Limits(d.accel_mps2, d.lateral_accel_mps2, d.max_climb_mps, d.max_descent_mps, d.max_speed_mps)


class Obstacles(Protocol):
    """What a generated path steers round (``flightsim.render.obstacles.TreeObstacles``): NED metres."""

    def blocked(self, p0_ned: np.ndarray, p1_ned: np.ndarray, clearance_m: float) -> bool: ...

    def corner_blocked(self, a_ned: np.ndarray, vertex_ned: np.ndarray, b_ned: np.ndarray,
                       clearance_m: float) -> bool: ...

    def ceiling_up(self, p0_ned: np.ndarray, p1_ned: np.ndarray, clearance_m: float) -> float: ...


# Headings a blocked random-walk step tries, in order, off the drawn one (turning the drawn way first),
# at the drawn length, then shorter (no shorter than DETOUR_MIN_STEP_M), before it climbs over.
DETOUR_DEG = (0, 20, -20, 40, -40, 60, -60, 80, -80, 100, -100, 120, -120, 140, -140, 160, -160, 180)
DETOUR_STEP_FRACTIONS = (1.0, 0.5, 0.25)
DETOUR_MIN_STEP_M = 3.0


def _unit(heading: float) -> np.ndarray:
    return np.array([math.cos(heading), math.sin(heading), 0.0])


def _right(heading: float) -> np.ndarray:
    return np.array([-math.sin(heading), math.cos(heading), 0.0])


class PathBuilder:
    """Builds the intruder's path for one episode; all randomness comes from ``rng``, in leg order."""

    def __init__(self, mission: Mission, rng: np.random.Generator, episode_speed: float, *,
                 home: GeoPoint, horizon_s: float, obstacles: Obstacles | None = None) -> None:
        self.mission = mission
        self.obstacles = obstacles
        self.rng = rng
        self.episode_speed = episode_speed
        self.home = home
        self.horizon_s = horizon_s
        self.pos = np.zeros(3)
        self.heading = 0.0
        self._approx_t = 0.0  # time of the pieces so far at their nominal speeds

    def build(self, start_position: np.ndarray, start_yaw: float) -> Trajectory:
        self.pos = np.array(start_position, dtype=float)
        self.heading = float(start_yaw)
        self._approx_t = 0.0
        pieces: list[Piece] = []
        complete = True
        for piece in self._legs(self.mission.legs, None):
            pieces.append(piece)
            self._approx_t += piece.duration if isinstance(piece, Hold) else piece.length / max(piece.speed, 0.1)
            if self._approx_t >= self.horizon_s:
                complete = False
                break
        return plan(pieces, limits_of(self.mission), complete=complete)

    # --- traversal -------------------------------------------------------------------------------

    def _legs(self, legs: list, top: int | None) -> Iterator[Piece]:
        for i, leg in enumerate(legs):
            index = i if top is None else top  # pieces report the top-level leg they belong to
            if isinstance(leg, RepeatLeg):
                count = math.inf if leg.count == "forever" else int(leg.count)
                k = 0
                while k < count:
                    before = self._approx_t
                    yield from self._legs(leg.legs, index)
                    k += 1
                    if self._approx_t - before < 1e-3:
                        break  # a loop that goes nowhere (e.g. a goto to where it already is)
            else:
                yield from self._leg(leg, index)

    def _leg(self, leg, index: int) -> Iterator[Piece]:
        yaw = math.radians(leg.yaw_deg) if leg.yaw_deg is not None else None
        handler = {
            GotoLeg: self._goto, VelocityLeg: self._velocity, HoverLeg: self._hover, CircleLeg: self._circle,
            FigureEightLeg: self._figure_eight, ZigzagLeg: self._zigzag, ClimbLeg: self._climb,
            RandomWalkLeg: self._random_walk, RouteLeg: self._route,
        }[type(leg)]
        yield from handler(leg, index, yaw)

    def _speed(self, spec: Spread | None) -> float:
        return self.episode_speed if spec is None else spec.draw(self.rng)

    def _line_to(self, target: np.ndarray, speed: float, index: int, yaw: float | None) -> Line:
        line = Line(self.pos.copy(), np.array(target, dtype=float), speed, index, yaw)
        d = line.p1 - line.p0
        if math.hypot(d[0], d[1]) > 1e-3:
            self.heading = math.atan2(d[1], d[0])
        self.pos = line.p1.copy()
        return line

    def _arc(self, radius: float, turn: float, speed: float, index: int, yaw: float | None) -> Arc:
        """A level arc from here, tangent to the heading; ``turn`` radians, positive clockwise (right)."""
        side = 1.0 if turn > 0 else -1.0
        u = -side * _right(self.heading)
        arc = Arc(center=self.pos - radius * u, u=u, w=_unit(self.heading), radius=radius, angle=abs(turn),
                  speed=speed, leg_index=index, yaw=yaw)
        self.pos = arc.p1.copy()
        self.heading = math.remainder(self.heading + turn, 2 * math.pi)
        return arc

    # --- legs ------------------------------------------------------------------------------------

    def _goto(self, leg: GotoLeg, index: int, yaw: float | None) -> Iterator[Piece]:
        yield self._line_to(np.array([leg.north, leg.east, -leg.altitude_m]), self._speed(leg.speed_mps), index, yaw)
        if leg.stop:
            yield Hold(self.pos.copy(), 0.0, index, yaw)

    def _velocity(self, leg: VelocityLeg, index: int, yaw: float | None) -> Iterator[Piece]:
        if leg.velocity_ned is not None:
            v = np.array(leg.velocity_ned, dtype=float)
        else:
            heading = math.radians(leg.heading_deg) if leg.heading_deg is not None else self.heading
            v = self._speed(leg.speed_mps) * _unit(heading) + np.array([0.0, 0.0, -leg.climb_mps])
        yield self._line_to(self.pos + v * leg.duration_s, float(np.linalg.norm(v)), index, yaw)

    def _hover(self, leg: HoverLeg, index: int, yaw: float | None) -> Iterator[Piece]:
        yield Hold(self.pos.copy(), leg.duration_s, index, yaw)

    def _circle(self, leg: CircleLeg, index: int, yaw: float | None) -> Iterator[Piece]:
        side = 1.0 if leg.direction == "cw" else -1.0
        yield self._arc(leg.radius_m, side * 2 * math.pi * leg.turns, self._speed(leg.speed_mps), index, yaw)

    def _figure_eight(self, leg: FigureEightLeg, index: int, yaw: float | None) -> Iterator[Piece]:
        side = 1.0 if leg.first_turn == "cw" else -1.0
        speed = self._speed(leg.speed_mps)
        for _ in range(leg.loops):
            yield self._arc(leg.radius_m, side * 2 * math.pi, speed, index, yaw)
            yield self._arc(leg.radius_m, -side * 2 * math.pi, speed, index, yaw)

    def _zigzag(self, leg: ZigzagLeg, index: int, yaw: float | None) -> Iterator[Piece]:
        mean = math.radians(leg.heading_deg) if leg.heading_deg is not None else self.heading
        angle = math.radians(leg.angle_deg)
        speed = self._speed(leg.speed_mps)
        for k in range(leg.count):
            # Half-length first and last legs keep the zigzag centred on the mean track.
            length = leg.leg_length_m if leg.count == 1 or 0 < k < leg.count - 1 else leg.leg_length_m / 2
            heading = mean + (angle if k % 2 == 0 else -angle)
            yield self._line_to(self.pos + length * _unit(heading), speed, index, yaw)

    def _climb(self, leg: ClimbLeg, index: int, yaw: float | None) -> Iterator[Piece]:
        change = leg.altitude_change_m if leg.altitude_change_m is not None else leg.to_alt_m + self.pos[2]
        if abs(change) < 1e-2:
            return
        duration = abs(change) / leg.climb_speed_mps
        heading = math.radians(leg.heading_deg) if leg.heading_deg is not None else self.heading
        step = leg.speed_mps * duration * _unit(heading) + np.array([0.0, 0.0, -change])
        keep = self.heading
        yield self._line_to(self.pos + step, math.hypot(leg.speed_mps, leg.climb_speed_mps), index, yaw)
        if leg.speed_mps == 0.0:
            self.heading = keep

    def _random_walk(self, leg: RandomWalkLeg, index: int, yaw: float | None) -> Iterator[Piece]:
        rng = np.random.default_rng(leg.seed) if leg.seed is not None else self.rng
        speed = self._speed(leg.speed_mps)
        centre = self.pos[:2].copy()
        max_turn = math.radians(leg.max_turn_deg)
        remaining = speed * leg.duration_s
        heading = self.heading
        clearance = leg.tree_clearance_m if self.obstacles is not None else None
        came_from: np.ndarray | None = None  # the previous step's start: its corner with the next is rounded
        while remaining > 1e-6:
            step = min(leg.step_m.draw(rng), remaining) if remaining > leg.step_m.lo else remaining
            turn = float(rng.uniform(-max_turn, max_turn))
            heading += turn
            target = self.pos[:2] + step * _unit(heading)[:2]
            if np.linalg.norm(target - centre) > leg.radius_m:
                # Turn back towards the centre (still within the turn limit's spirit: a random offset).
                back = centre - self.pos[:2]
                to_centre = math.atan2(back[1], back[0])
                heading = to_centre + float(rng.uniform(-0.5, 0.5)) * max_turn
                target = self.pos[:2] + step * _unit(heading)[:2]
            alt = leg.alt_m.draw(rng)
            climb = float(np.clip(alt - (-self.pos[2]), -0.25 * step, 0.25 * step))  # gentle slopes
            remaining -= step
            end = np.array([target[0], target[1], self.pos[2] - climb])
            if clearance is not None:
                heading, end, over = self._detour(heading, end, step, centre, leg.radius_m, clearance,
                                                  1.0 if turn >= 0 else -1.0, came_from)
                if over is not None:  # no way round within the walk's radius: stop, climb over, go on
                    yield Hold(self.pos.copy(), 0.0, index, yaw)  # (a stop: no corner to round)
                    yield from self._vertical(-over, speed, index, yaw)
                    yield Hold(self.pos.copy(), 0.0, index, yaw)
                    came_from = None
                else:
                    came_from = self.pos.copy()
            yield self._line_to(end, speed, index, yaw)

    def _detour(self, heading: float, end: np.ndarray, step: float, centre: np.ndarray, radius: float,
                clearance: float, side: float, came_from: np.ndarray | None
                ) -> tuple[float, np.ndarray, float | None]:
        """The first heading off the drawn one whose step, and the rounded corner into it, clear the trees
        (staying within ``radius``), trying shorter steps when no full one does: (heading, end point,
        None); if none does, the drawn step at a height over its trees (up, m) as the third value.
        The remaining walk length is counted as drawn, so a short step only slows the walk's progress."""
        assert self.obstacles is not None
        climb = end[2] - self.pos[2]
        for fraction in DETOUR_STEP_FRACTIONS:
            if fraction < 1.0 and step * fraction < DETOUR_MIN_STEP_M:
                break
            for offset in DETOUR_DEG:
                h = heading + side * math.radians(offset)
                if offset == 0 and fraction == 1.0:
                    candidate = end  # the drawn step, already kept within the radius by the walk
                else:
                    xy = self.pos[:2] + fraction * step * _unit(h)[:2]
                    if np.linalg.norm(xy - centre) > radius:
                        continue
                    down = end[2] if fraction == 1.0 else self.pos[2] + fraction * climb
                    candidate = np.array([xy[0], xy[1], down])
                if self.obstacles.blocked(self.pos, candidate, clearance):
                    continue
                # path.smooth rounds the corner within 45 % of either line: inside this triangle
                if came_from is not None and self.obstacles.corner_blocked(
                        self.pos + 0.45 * (came_from - self.pos), self.pos,
                        self.pos + 0.45 * (candidate - self.pos), clearance):
                    continue
                return h, candidate, None
        over = max(self.obstacles.ceiling_up(self.pos, end, clearance), -float(self.pos[2]), -float(end[2]))
        return heading, np.array([end[0], end[1], -over]), over

    def _route(self, leg: RouteLeg, index: int, yaw: float | None) -> Iterator[Piece]:
        speed = self._speed(leg.speed_mps)
        origin = self.home if leg.origin == "sim_home" else None
        for step in leg.route.steps(origin):
            yield from self._route_step(step, speed, index, yaw)
            if step.kind == "speed":
                speed = float(step.speed_mps)

    def _route_step(self, step: RouteStep, speed: float, index: int, yaw: float | None) -> Iterator[Piece]:
        here = self.pos
        if step.kind == "goto":
            target = np.array([here[0] if step.north is None else step.north,
                               here[1] if step.east is None else step.east,
                               here[2] if step.alt_m is None else -step.alt_m])
            yield self._line_to(target, speed, index, yaw)
        elif step.kind == "hover":
            yield Hold(here.copy(), step.hold_s, index, yaw)
        elif step.kind == "takeoff":
            yield from self._vertical(-step.alt_m, speed, index, yaw)
        elif step.kind == "land":
            yield from self._vertical(-(step.alt_m or 0.0), LAND_SPEED_MPS, index, yaw)
            yield Hold(self.pos.copy(), 0.0, index, yaw)
        elif step.kind == "rtl":
            yield from self._vertical(min(here[2], -float(step.alt_m)), speed, index, yaw)
            yield self._line_to(np.array([0.0, 0.0, self.pos[2]]), speed, index, yaw)
            yield from self._vertical(0.0, LAND_SPEED_MPS, index, yaw)
            yield Hold(self.pos.copy(), 0.0, index, yaw)

    def _vertical(self, down: float, speed: float, index: int, yaw: float | None) -> Iterator[Piece]:
        if abs(down - self.pos[2]) > 1e-3:
            keep = self.heading
            yield self._line_to(np.array([self.pos[0], self.pos[1], down]), speed, index, yaw)
            self.heading = keep
