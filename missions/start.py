"""Draw the chaser's and the intruder's start poses from a mission's ranges (rejection-sampled)."""

from __future__ import annotations

import math

import numpy as np

from flightsim.state import Pose
from missions.schema import IntruderStartHome, Spread, Start

MAX_TRIES = 10000


class StartUnsatisfiable(ValueError):
    pass


def wrap_pi(angle: float) -> float:
    """Wrap to [-pi, pi)."""
    return (angle + math.pi) % (2 * math.pi) - math.pi


def _yaw(spec: Spread | str, rng: np.random.Generator) -> float | None:
    return None if isinstance(spec, str) else math.radians(spec.draw(rng))


def draw_start(start: Start, rng: np.random.Generator) -> tuple[Pose, Pose]:
    """(chaser, intruder) poses in NED about home, satisfying the separation and elevation limits."""
    for _ in range(MAX_TRIES):
        c = start.chaser
        chaser = np.array([c.north.draw(rng), c.east.draw(rng), -c.alt.draw(rng)])
        chaser_yaw = _yaw(c.yaw_deg, rng)  # None: face_intruder, resolved below
        i = start.intruder
        if isinstance(i, IntruderStartHome):
            intruder = np.array([i.north.draw(rng), i.east.draw(rng), -i.alt.draw(rng)])
            rel = intruder - chaser
            if chaser_yaw is None:
                chaser_yaw = math.atan2(rel[1], rel[0]) if math.hypot(rel[0], rel[1]) > 1e-6 else 0.0
            intruder_yaw = _yaw(i.yaw_deg, rng)
            if intruder_yaw is None:  # away_from_chaser
                intruder_yaw = math.atan2(rel[1], rel[0]) if math.hypot(rel[0], rel[1]) > 1e-6 else chaser_yaw
        else:
            if chaser_yaw is None:
                chaser_yaw = 0.0  # documented: offsets are in the chaser's frame, so "facing" is implicit
            fwd = np.array([math.cos(chaser_yaw), math.sin(chaser_yaw), 0.0])
            right = np.array([-math.sin(chaser_yaw), math.cos(chaser_yaw), 0.0])
            intruder = (chaser + i.forward.draw(rng) * fwd + i.right.draw(rng) * right
                        + np.array([0.0, 0.0, -i.up.draw(rng)]))
            intruder_yaw = chaser_yaw + math.radians(i.yaw_deg.draw(rng))
        if _acceptable(start, chaser, intruder):
            return (Pose(tuple(map(float, chaser)), (0.0, 0.0, wrap_pi(chaser_yaw))),
                    Pose(tuple(map(float, intruder)), (0.0, 0.0, wrap_pi(intruder_yaw))))
    raise StartUnsatisfiable(f"no start pair met the separation/elevation limits in {MAX_TRIES} draws")


def _acceptable(start: Start, chaser: np.ndarray, intruder: np.ndarray) -> bool:
    rel = intruder - chaser
    dist = float(np.linalg.norm(rel))
    if dist < start.min_separation_m:
        return False
    if start.max_separation_m is not None and dist > start.max_separation_m:
        return False
    if start.max_elevation_deg is not None:
        elevation = math.degrees(math.atan2(-rel[2], math.hypot(rel[0], rel[1])))
        if abs(elevation) > start.max_elevation_deg:
            return False
    return True
