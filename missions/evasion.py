"""Evasion: when the chaser comes within a distance, sprint along the path or jink sideways.

Both act on the reference, not on the geometry of the path:

- a sprint speeds up the path clock (``TimeWarp``): path time runs ``factor`` times faster, ramped in
  and out so the added acceleration stays within a budget;
- a jink adds a smooth side-step across the chaser's line of sight (``Jink``): rise, hold, return,
  with a raised-cosine profile whose peak acceleration is ``JINK_ACCEL_MPS2``.

Every event is kept, so the reference at any past time is exact, and the whole thing depends only on
the times ``update`` is called at (lockstep: deterministic).
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np

from missions.schema import EvasionRule, JinkRule, SprintRule

RATE_ACCEL_BUDGET_MPS2 = 1.0  # the extra along-path acceleration a sprint ramp may add
JINK_ACCEL_MPS2 = 2.0  # peak lateral acceleration of a jink
MIN_JINK_RISE_S = 0.8


@dataclass(frozen=True, slots=True)
class _Segment:
    t0: float
    tau0: float
    r0: float
    slope: float
    t_ramp: float  # end of the ramp; constant rate r1 after
    r1: float

    def tau(self, t: float) -> float:
        dt = min(t, self.t_ramp) - self.t0
        tau = self.tau0 + self.r0 * dt + 0.5 * self.slope * dt * dt
        return tau + self.r1 * max(t - self.t_ramp, 0.0)

    def rate(self, t: float) -> float:
        return self.r0 + self.slope * (min(t, self.t_ramp) - self.t0)

    def rate_dot(self, t: float) -> float:
        return self.slope if t < self.t_ramp else 0.0


class TimeWarp:
    """Path time tau(t): starts at 0 at ``t0`` with rate 1; ``schedule`` ramps the rate to a target."""

    def __init__(self, t0: float, max_rate_change: float) -> None:
        self.max_rate_change = max_rate_change
        self._segments = [_Segment(t0, 0.0, 1.0, 0.0, t0, 1.0)]
        self._starts = [t0]

    def _segment(self, t: float) -> _Segment:
        return self._segments[max(0, bisect.bisect_right(self._starts, t) - 1)]

    def tau(self, t: float) -> float:
        return max(self._segment(t).tau(t), 0.0) if t >= self._starts[0] else 0.0

    def rate(self, t: float) -> float:
        return self._segment(t).rate(t) if t >= self._starts[0] else 0.0

    def rate_dot(self, t: float) -> float:
        return self._segment(t).rate_dot(t) if t >= self._starts[0] else 0.0

    def schedule(self, t: float, target: float) -> float:
        """Ramp the rate from its value at ``t`` to ``target``; later scheduled changes are dropped.
        Returns the time the ramp ends."""
        while len(self._starts) > 1 and self._starts[-1] > t:
            self._segments.pop()
            self._starts.pop()
        r = self.rate(t)
        ramp = abs(target - r) / self.max_rate_change
        slope = math.copysign(self.max_rate_change, target - r) if ramp > 0 else 0.0
        self._segments.append(_Segment(t, self.tau(t), r, slope, t + ramp, target))
        self._starts.append(t)
        return t + ramp


@dataclass(frozen=True, slots=True)
class Jink:
    t0: float
    vector: np.ndarray  # full offset, NED (horizontal)
    rise_s: float
    hold_s: float

    @property
    def end(self) -> float:
        return self.t0 + 2 * self.rise_s + self.hold_s

    def offset(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Offset, its rate and its acceleration at ``t``."""
        tr, th = self.rise_s, self.hold_s
        dt = t - self.t0
        if dt <= 0 or dt >= 2 * tr + th:
            z = np.zeros(3)
            return z, z, z
        if dt < tr:
            u, sign = dt / tr, 1.0
        elif dt <= tr + th:
            return self.vector.copy(), np.zeros(3), np.zeros(3)
        else:
            u, sign = (dt - tr - th) / tr, -1.0
        g = 0.5 * (1 - math.cos(math.pi * u))
        gd = 0.5 * math.pi * math.sin(math.pi * u) / tr
        gdd = 0.5 * math.pi**2 * math.cos(math.pi * u) / tr**2
        if sign < 0:
            g = 1 - g
        return self.vector * g, self.vector * (sign * gd), self.vector * (sign * gdd)


def jink_rise_s(offset_m: float) -> float:
    # Peak acceleration of a raised-cosine step of D metres over T seconds is D pi^2 / (2 T^2).
    return max(MIN_JINK_RISE_S, math.pi * math.sqrt(offset_m / (2 * JINK_ACCEL_MPS2)))


class EvasionController:
    """Watches the chaser's distance; fires one rule at a time, each with its own cooldown."""

    def __init__(self, rules: list[EvasionRule], warp: TimeWarp, rng: np.random.Generator,
                 max_factor: float) -> None:
        self.rules = rules
        self.warp = warp
        self.rng = rng
        self.max_factor = max_factor  # sprints are capped so the path's fastest piece stays in limits
        self.jinks: list[Jink] = []
        self.events: list[tuple[float, str]] = []  # (time, action), for logs and tests
        self._active_until = -math.inf
        self._next_allowed = [-math.inf] * len(rules)
        self._alternate = 1.0

    def active(self, t: float) -> bool:
        return t < self._active_until

    def update(self, t: float, intruder: np.ndarray, chaser: np.ndarray) -> bool:
        if self.active(t):
            return True
        los = np.asarray(intruder, dtype=float) - np.asarray(chaser, dtype=float)
        distance = float(np.linalg.norm(los))
        for k, rule in enumerate(self.rules):
            if t >= self._next_allowed[k] and distance < rule.within_m:
                end = self._fire(rule, t, los)
                self._active_until = end
                self._next_allowed[k] = end + rule.cooldown_s
                self.events.append((t, rule.action))
                return True
        return False

    def _fire(self, rule: EvasionRule, t: float, los: np.ndarray) -> float:
        if isinstance(rule, SprintRule):
            factor = max(1.0, min(rule.speed_factor, self.max_factor))
            self.warp.schedule(t, factor)
            return self.warp.schedule(t + rule.duration_s, 1.0)
        assert isinstance(rule, JinkRule)
        horizontal = np.array([los[0], los[1], 0.0])
        n = np.linalg.norm(horizontal)
        direction = horizontal / n if n > 0.1 else np.array([1.0, 0.0, 0.0])
        right = np.array([-direction[1], direction[0], 0.0])  # to the right as the chaser sees it
        if rule.side == "right":
            sign = 1.0
        elif rule.side == "left":
            sign = -1.0
        elif rule.side == "alternate":
            sign = self._alternate
            self._alternate = -self._alternate
        else:
            sign = 1.0 if self.rng.random() < 0.5 else -1.0
        rise = jink_rise_s(rule.offset_m)
        jink = Jink(t, sign * rule.offset_m * right, rise, max(rule.duration_s - 2 * rise, 0.0))
        self.jinks.append(jink)
        return jink.end

    def offset(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        pos, vel, acc = np.zeros(3), np.zeros(3), np.zeros(3)
        for jink in self.jinks:
            if jink.t0 < t < jink.end:
                p, v, a = jink.offset(t)
                pos, vel, acc = pos + p, vel + v, acc + a
        return pos, vel, acc
