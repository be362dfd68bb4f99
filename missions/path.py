"""A smooth, time-parametrised reference path from straight lines, arcs and holds.

The builder hands over pieces: lines, arcs (circles, figure-eights) and holds (hover, stops). This
module makes them flyable by a multirotor with ArduCopter-like limits:

- corners between two lines are rounded with a tangent arc whose radius lets the corner be flown at
  speed within the lateral acceleration limit (v^2 / r <= a_lat), shrunk where the lines are short;
- where two pieces still meet at an angle (after an arc, at a reversal) the path stops there;
- speeds are planned with a forward-backward pass so every speed change stays within the
  along-path acceleration, then each piece gets a trapezoidal speed profile.

Sampling gives position, velocity (the feed-forward) and acceleration at any path time; all closed form.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field

import numpy as np

_EPS = 1e-9
MAX_CORNER_RAD = math.radians(170.0)  # sharper than this: stop and turn rather than loop round
TANGENT_TOL_RAD = math.radians(2.0)  # pieces meeting within this angle count as tangent


@dataclass(eq=False)
class Line:
    p0: np.ndarray
    p1: np.ndarray
    speed: float
    leg_index: int = 0
    yaw: float | None = None

    @property
    def length(self) -> float:
        return float(np.linalg.norm(self.p1 - self.p0))

    @property
    def direction(self) -> np.ndarray:
        d = self.p1 - self.p0
        n = np.linalg.norm(d)
        return d / n if n > _EPS else np.zeros(3)

    def point(self, s: float) -> np.ndarray:
        return self.p0 + self.direction * s

    def tangent(self, s: float) -> np.ndarray:
        return self.direction

    def curvature(self, s: float) -> np.ndarray:
        return np.zeros(3)

    def end_tangent(self) -> np.ndarray:
        return self.direction

    def start_tangent(self) -> np.ndarray:
        return self.direction


@dataclass(eq=False)
class Arc:
    """``center + r (cos(s/r) u + sin(s/r) w)`` for s in [0, r * angle]; u, w orthonormal, w the start tangent."""

    center: np.ndarray
    u: np.ndarray
    w: np.ndarray
    radius: float
    angle: float
    speed: float
    leg_index: int = 0
    yaw: float | None = None

    @property
    def length(self) -> float:
        return self.radius * self.angle

    def point(self, s: float) -> np.ndarray:
        th = s / self.radius
        return self.center + self.radius * (math.cos(th) * self.u + math.sin(th) * self.w)

    def tangent(self, s: float) -> np.ndarray:
        th = s / self.radius
        return -math.sin(th) * self.u + math.cos(th) * self.w

    def curvature(self, s: float) -> np.ndarray:
        th = s / self.radius
        return -(math.cos(th) * self.u + math.sin(th) * self.w) / self.radius

    def start_tangent(self) -> np.ndarray:
        return self.w

    def end_tangent(self) -> np.ndarray:
        return self.tangent(self.length)

    @property
    def p0(self) -> np.ndarray:
        return self.point(0.0)

    @property
    def p1(self) -> np.ndarray:
        return self.point(self.length)


@dataclass(eq=False)
class Hold:
    """Stay at ``p`` for ``duration`` seconds (0: just come to rest here)."""

    p: np.ndarray
    duration: float
    leg_index: int = 0
    yaw: float | None = None

    length = 0.0
    speed = 0.0

    @property
    def p0(self) -> np.ndarray:
        return self.p

    @property
    def p1(self) -> np.ndarray:
        return self.p


Piece = Line | Arc | Hold


@dataclass(frozen=True, slots=True)
class Limits:
    accel: float = 1.5  # along the path, m/s^2
    lateral_accel: float = 1.5  # in turns, m/s^2
    max_climb: float = 2.0  # m/s
    max_descent: float = 1.2  # m/s
    max_speed: float = 12.0  # m/s


@dataclass(frozen=True, slots=True)
class Sample:
    position: np.ndarray
    velocity: np.ndarray
    accel: np.ndarray
    leg_index: int
    yaw: float | None
    piece: int
    done: bool  # past the end of the path


@dataclass(eq=False)
class _Timed:
    piece: Piece
    t0: float
    duration: float
    v0: float
    v1: float
    vp: float  # peak speed
    t_acc: float
    t_cruise: float
    accel: float


@dataclass(eq=False)
class Trajectory:
    """The planned path. ``complete`` is False when a ``forever`` loop was cut at the planning horizon."""

    timed: list[_Timed]
    complete: bool = True
    _starts: list[float] = field(default_factory=list)

    def __post_init__(self) -> None:
        self._starts = [t.t0 for t in self.timed]

    @property
    def duration(self) -> float:
        if not self.timed:
            return 0.0
        last = self.timed[-1]
        return last.t0 + last.duration

    @property
    def pieces(self) -> list[Piece]:
        return [t.piece for t in self.timed]

    def sample(self, t: float) -> Sample:
        if not self.timed:
            raise ValueError("empty trajectory")
        if t >= self.duration:
            last = self.timed[-1]
            return Sample(np.array(last.piece.p1, dtype=float), np.zeros(3), np.zeros(3), last.piece.leg_index,
                          last.piece.yaw, len(self.timed) - 1, self.complete)
        i = max(0, bisect.bisect_right(self._starts, t) - 1)
        tp = self.timed[i]
        piece = tp.piece
        tau = min(max(t - tp.t0, 0.0), tp.duration)
        if isinstance(piece, Hold):
            return Sample(np.array(piece.p, dtype=float), np.zeros(3), np.zeros(3), piece.leg_index, piece.yaw,
                          i, False)
        s, v, a = _profile(tp, tau)
        s = min(max(s, 0.0), piece.length)
        tangent = piece.tangent(s)
        pos = piece.point(s)
        vel = v * tangent
        acc = a * tangent + v * v * piece.curvature(s)
        return Sample(pos, vel, acc, piece.leg_index, piece.yaw, i, False)


def _profile(tp: _Timed, tau: float) -> tuple[float, float, float]:
    """Distance, speed and along-path acceleration ``tau`` seconds into a trapezoidal piece."""
    a = tp.accel
    if tau <= tp.t_acc:
        return tp.v0 * tau + 0.5 * a * tau * tau, tp.v0 + a * tau, a
    s_acc = tp.v0 * tp.t_acc + 0.5 * a * tp.t_acc**2
    tau2 = tau - tp.t_acc
    if tau2 <= tp.t_cruise:
        return s_acc + tp.vp * tau2, tp.vp, 0.0
    tau3 = min(tau2 - tp.t_cruise, tp.duration - tp.t_acc - tp.t_cruise)
    v = max(tp.vp - a * tau3, 0.0)
    return s_acc + tp.vp * tp.t_cruise + tp.vp * tau3 - 0.5 * a * tau3 * tau3, v, -a


def _angle(a: np.ndarray, b: np.ndarray) -> float:
    return math.acos(max(-1.0, min(1.0, float(np.dot(a, b)))))


def fillet(a: Line, b: Line, limits: Limits, max_trim_a: float, max_trim_b: float) -> Arc | None:
    """A tangent arc rounding the corner between ``a`` and ``b`` (which meet at a.p1 == b.p0), trimming both.

    The radius is the one that flies the corner at the slower line's speed within the lateral limit,
    or smaller where the lines are too short; returns None for a straight joint or a near reversal.
    """
    d1, d2 = a.direction, b.direction
    phi = _angle(d1, d2)
    if phi < 1e-3 or phi > MAX_CORNER_RAD:
        return None
    v = min(a.speed, b.speed)
    radius = v * v / limits.lateral_accel
    half = math.tan(phi / 2.0)
    trim = min(radius * half, max_trim_a, max_trim_b)
    if trim < 1e-3:
        return None
    radius = trim / half
    corner = a.p1.copy()
    start = corner - d1 * trim
    normal = d2 - float(np.dot(d2, d1)) * d1
    normal /= np.linalg.norm(normal)
    center = start + radius * normal
    a.p1 = start
    b.p0 = corner + d2 * trim
    return Arc(center=center, u=-normal, w=d1.copy(), radius=radius, angle=phi, speed=v,
               leg_index=a.leg_index, yaw=a.yaw if a.yaw == b.yaw else None)


def smooth(pieces: list[Piece], limits: Limits) -> list[Piece]:
    """Round line-line corners, drop empty lines and put a stop wherever pieces still meet at an angle."""
    pieces = [p for p in pieces if not (isinstance(p, Line) and p.length < 1e-6)]
    original = {id(p): p.length for p in pieces if isinstance(p, Line)}
    out: list[Piece] = []
    for piece in pieces:
        prev = out[-1] if out else None
        if isinstance(prev, Line) and isinstance(piece, Line):
            # Each end of a line may give up at most 45% of it, so both ends' trims always fit.
            arc = fillet(prev, piece, limits, 0.45 * original[id(prev)], 0.45 * original[id(piece)])
            if arc is not None:
                out.append(arc)
        prev = out[-1] if out else None
        if prev is not None and not isinstance(prev, Hold) and not isinstance(piece, Hold):
            if _angle(prev.end_tangent(), piece.start_tangent()) > TANGENT_TOL_RAD:
                out.append(Hold(np.array(prev.p1, dtype=float), 0.0, prev.leg_index, prev.yaw))
        out.append(piece)
    return out


def _arc_vertical_extremes(arc: Arc) -> tuple[float, float]:
    """(most downward, most upward) vertical tangent component over the arc, both >= 0 when reached.

    The tangent's z is -sin(th) u_z + cos(th) w_z = r cos(th + phi): extremes at the ends or where
    th + phi is a multiple of pi inside [0, angle].
    """
    a, b = float(arc.u[2]), float(arc.w[2])
    r, phi = math.hypot(a, b), math.atan2(a, b)
    values = [b, -math.sin(arc.angle) * a + math.cos(arc.angle) * b]
    k = math.ceil(phi / math.pi)
    while k * math.pi - phi <= arc.angle:
        values.append(r if k % 2 == 0 else -r)
        k += 1
    return max(values), -min(values)


def _speed_cap(piece: Piece, limits: Limits) -> float:
    if isinstance(piece, Hold):
        return 0.0
    cap = min(piece.speed, limits.max_speed)
    if isinstance(piece, Arc):
        cap = min(cap, math.sqrt(limits.lateral_accel * piece.radius))
        # A fillet between two lines of different slope that nearly reverse lies in a steep plane:
        # its tangent can point far more up or down than either line, so it obeys the climb and
        # descent limits too (the steepest tangent over the arc, NED: + is down).
        down, up = _arc_vertical_extremes(piece)
        if down > _EPS:
            cap = min(cap, limits.max_descent / down)
        if up > _EPS:
            cap = min(cap, limits.max_climb / up)
        return cap
    dz = float(piece.direction[2])  # NED: negative is climbing
    if dz < -_EPS:
        cap = min(cap, limits.max_climb / -dz)
    elif dz > _EPS:
        cap = min(cap, limits.max_descent / dz)
    return cap


def plan(pieces: list[Piece], limits: Limits, *, complete: bool = True) -> Trajectory:
    """Smooth the pieces and time them: starting and ending at rest, every speed change within limits."""
    pieces = smooth(pieces, limits)
    n = len(pieces)
    caps = [_speed_cap(p, limits) for p in pieces]
    # Junction speeds: junction j is the start of piece j (n + 1 junctions, at rest at both ends).
    v = [0.0] * (n + 1)
    for j in range(1, n):
        v[j] = min(caps[j - 1], caps[j])
    a = limits.accel
    for j in range(n):  # forward: cannot speed up faster than a over the piece
        v[j + 1] = min(v[j + 1], math.sqrt(v[j] ** 2 + 2 * a * pieces[j].length))
    for j in range(n - 1, -1, -1):  # backward: must be able to slow down in time
        v[j] = min(v[j], math.sqrt(v[j + 1] ** 2 + 2 * a * pieces[j].length))
    timed: list[_Timed] = []
    t = 0.0
    for j, piece in enumerate(pieces):
        if isinstance(piece, Hold):
            timed.append(_Timed(piece, t, piece.duration, 0.0, 0.0, 0.0, 0.0, 0.0, a))
            t += piece.duration
            continue
        tp = _trapezoid(piece, t, piece.length, v[j], v[j + 1], caps[j], a)
        timed.append(tp)
        t += tp.duration
    return Trajectory(timed, complete)


def _trapezoid(piece: Piece, t0: float, length: float, v0: float, v1: float, cap: float, a: float) -> _Timed:
    vp = min(cap, math.sqrt(a * length + 0.5 * (v0 * v0 + v1 * v1)))
    vp = max(vp, v0, v1, 1e-6)
    t_acc = (vp - v0) / a
    t_dec = (vp - v1) / a
    d_acc = (vp * vp - v0 * v0) / (2 * a)
    d_dec = (vp * vp - v1 * v1) / (2 * a)
    t_cruise = max(length - d_acc - d_dec, 0.0) / vp
    return _Timed(piece, t0, t_acc + t_cruise + t_dec, v0, v1, vp, t_acc, t_cruise, a)
