"""A classical baseline: PID visual servoing on the bounding box (``--policy pid``).

From the newest step of the observation stack (a normalised box, ``agent.observation``):

    e_x = 2 (c_x - 0.5)             horizontal error, -1 (left edge) .. +1 (right edge)
    e_y = 2 (c_y - 0.5)             vertical error,   -1 (top) .. +1 (bottom; image y is down)
    e_s = ln(Pi* / Pi)              size error: > 0 box too small (too far), < 0 too big (too close)

    yaw rate   = PID_yaw(e_x)       box right of centre -> turn right (+, clockwise)
    vertical   = PID_vert(e_y)      box below centre -> descend (+, down)
    forward    = PID_fwd(e_s)       too far -> forward; too close -> back off
                 * max(0, 1 - align_gate |e_x|)  while approaching: don't charge a box near the edge
    lateral    = lateral_kp * e_x   (0 by default: turning does the horizontal work)

All outputs are normalised actions, clipped to [-1, 1] (``agent.action`` scales them). Integrals are
clamped (anti-windup) to +-integral_limit in action units. Derivatives are of the error, by ``dt``.

Box lost: lateral 0, forward at ``lost_forward`` x the last (non-negative) forward
command (coast on after the intruder rather than stop and let it escape), and yaw at ``search_yaw``
(optionally graded: ``PidGains.search_edge``) towards the side the box left by: the side of the
newest box still in the 5-step stack, else the way the heading is already turning (from the
stack's yaw), else the last side seen (clockwise if never seen) - the intruder most likely left
the view on that side. If the last box was near the top or
bottom edge, also climb / descend at ``search_vertical`` while that box is in the stack,
then at ``search_vertical_decay`` x the vertical speed flown (so it dies away); else vertical 0. After a
head-on pass the intruder is often above or below the 74 deg vertical field of view, and a turn
alone sweeps past it. If that edge was nearer than either side (``hold_heading_on_vertical_exit``),
the heading is held while the box is in the stack: the bearing was right, only the elevation was
wrong, and turning at once swung the camera off a diving intruder (2 of the 6 episodes of
``--seed 2026`` 1-200 the PID lost, now tracked). The PID states are reset so a re-acquisition starts clean.

Tuning (closed loop, tracker mode, missions/paper.yaml, default ``ActionScale``: 8 m/s forward,
3 m/s lateral/vertical, 90 deg/s yaw; see docs/policy.md). The camera is fixed to the body, so every
forward acceleration pitches it: a stiff forward loop (kp 1.0-1.5, or a D term on e_s to brake)
pitched the intruder out of the top/bottom of the image when closing or braking, and yaw gains of
1.0-1.5 (with or without D) oscillated against the autopilot's yaw-rate lag. The defaults (yaw kp
0.6, forward kp 0.7, no I/D) tracked 6/6 seeds where the old ones (1.0 / 1.0, yaw kd 0.05, stop and
turn at half rate when lost) tracked 4/6 and drifted to 40 m behind.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from agent.observation import STEP_SIZE, box_centre, box_perimeter, decode_box, newest_earlier_box


@dataclass(frozen=True)
class PidGains:
    yaw_kp: float = 0.6
    yaw_ki: float = 0.0
    yaw_kd: float = 0.0
    vertical_kp: float = 1.0
    vertical_ki: float = 0.0
    vertical_kd: float = 0.0
    forward_kp: float = 0.7
    forward_ki: float = 0.0
    forward_kd: float = 0.0
    lateral_kp: float = 0.0
    align_gate: float = 1.0
    target_perimeter: float = 0.25  # keep equal to RewardConfig.target_perimeter
    search_yaw: float = 1.0  # normalised yaw rate while the box is lost (the most a search turns at)
    # A graded search (off by default: 0 / 0 / 0 turn at search_yaw at once). While the lost box is
    # still in the stack, turn at search_yaw * |e_side| / search_edge (capped; e.g. 0.6): a box that
    # left by a side is turned after at once, one lost mid-image (behind a crown, or missed) is held
    # in view. Once it has left the stack: the yaw rate flown + search_ramp (e.g. 0.15), at least
    # search_min_yaw (e.g. 0.5). Measured 2026-12-18 with 0.6 / 0.15 / 0.5: tracker mode, --seed 2026
    # episodes 1-60, 58/60 as without; a DDPG cloned from it (chase train, the shipped recipe) on
    # the vision path, episodes 1-60, 37 tracked by the truth against the shipped policy's 36: level.
    search_edge: float = 0.0
    search_ramp: float = 0.0
    search_min_yaw: float = 0.0
    search_full_rate_dps: float = 90.0  # the yaw rate one unit of action means (ActionScale.yaw_rate_rads)
    search_vertical: float = 0.5  # normalised climb/descent towards where the box left (top/bottom)
    search_vertical_decay: float = 0.8  # later: this fraction of the vertical speed (it dies away)
    hold_heading_on_vertical_exit: bool = True  # box left by the top/bottom: climb/descend first, turn later
    # ... and for this many steps after the loss, not only while the box is in the 5-step stack:
    # hold the heading and climb / descend at search_vertical towards that edge (0: the stack only,
    # so the search stays a function of the observation). Uses the PID's memory, so a network cloned
    # from it cannot learn it; meant for --search pid (agent/pid_search.py).
    vertical_exit_hold_steps: int = 0
    # ... only when the box was narrower than this (image fractions) as it left: a far intruder that
    # leaves by the top is above the same bearing, a near one is passing the chaser (endurance seed
    # 1001: held 15 steps after a 0.55-wide box left by the bottom at 0.6 m, the chaser descended
    # while the intruder went over it)
    vertical_exit_hold_max_width: float = 0.15
    # ... and only when it was not closing in: its width as it left at most (1 + this) x the oldest
    # box's in the stack (seed 1003: a 0.13-wide box growing 23 % in 0.4 s, 2.8 m away and closing
    # at 3 m/s, left by the bottom; the hold descended while it passed under the chaser and behind)
    vertical_exit_hold_max_growth: float = 0.1
    # Once a search is under way (the PID searched on the step before), keep its direction rather
    # than re-read it from the heading change: the command reversing makes that change small and of
    # either sign, and re-reading it each step flipped the turn every step or two, so the chaser
    # hardly turned (seen in an endurance run, seed 1003: 22 flips in the last 45 steps before the
    # loss). Off: the search is a function of the stack alone, as the policies were cloned from.
    search_keep_direction: bool = False
    lost_forward: float = 0.5  # while lost, keep this fraction of the last forward command (>= 0 only)
    integral_limit: float = 0.5  # |ki * integral| bound, action units
    dt: float = 0.1  # control period (s) for the I and D terms
    derivative_alpha: float = 1.0  # D-term low-pass: d <- alpha * raw + (1 - alpha) * d (1 = unfiltered)


VERTICAL_EXIT = 0.3  # |e_y| of the last box beyond which a loss counts as through the top / bottom


class _Pid:
    def __init__(self, kp: float, ki: float, kd: float, integral_limit: float, dt: float, alpha: float = 1.0) -> None:
        self.kp, self.ki, self.kd, self.limit, self.dt, self.alpha = kp, ki, kd, integral_limit, dt, alpha
        self.reset()

    def reset(self) -> None:
        self.integral = 0.0
        self.previous: float | None = None
        self.derivative = 0.0

    def __call__(self, error: float) -> float:
        if self.ki:
            self.integral = float(np.clip(self.integral + error * self.dt, -self.limit / abs(self.ki), self.limit / abs(self.ki)))
        if self.previous is not None:
            raw = (error - self.previous) / self.dt
            self.derivative = self.alpha * raw + (1.0 - self.alpha) * self.derivative
        self.previous = error
        return self.kp * error + self.ki * self.integral + self.kd * self.derivative


class PidPolicy:
    """Satisfies ``agent.policy.Policy``: ``reset()``, ``act(obs_stack) -> action``."""

    def __init__(self, gains: PidGains | None = None) -> None:
        self.gains = g = gains or PidGains()
        self._yaw = _Pid(g.yaw_kp, g.yaw_ki, g.yaw_kd, g.integral_limit, g.dt, g.derivative_alpha)
        self._vertical = _Pid(g.vertical_kp, g.vertical_ki, g.vertical_kd, g.integral_limit, g.dt, g.derivative_alpha)
        self._forward = _Pid(g.forward_kp, g.forward_ki, g.forward_kd, g.integral_limit, g.dt, g.derivative_alpha)
        self.reset()

    def reset(self) -> None:
        self._reset_pids()
        self.last_direction = 1.0
        self.last_forward = 0.0
        self.lost_steps = 0  # consecutive steps without a box
        self.vertical_exit = 0.0  # -1 / +1: this loss left by the top / bottom edge (0: by a side, or unknown)

    def _reset_pids(self) -> None:
        for pid in (self._yaw, self._vertical, self._forward):
            pid.reset()

    @staticmethod
    def _newest_old_box(rows: np.ndarray) -> tuple[float, float, float] | None:
        """(e_x, e_y, side) of the newest box still in the stack before the newest step, or None;
        side is where its edge nearer a side border was, -1 (left border) .. +1 (right border)."""
        old = newest_earlier_box(rows)
        if old is None:
            return None
        cx, cy = box_centre(old)
        side = 2.0 * ((old[2] if cx >= 0.5 else old[0]) - 0.5)
        return 2.0 * (cx - 0.5), 2.0 * (cy - 0.5), side

    def _search_direction(self, rows: np.ndarray, errors: tuple[float, float, float] | None) -> float:
        """Which way to turn while lost, read from the observation stack where it can be: the side of
        the newest box still in the stack (``errors``, its e_x / e_y), else the way the heading is
        turning (yaw is row index 7, in units of pi), else the remembered side. Reading it from the
        stack makes the search a function of the observation (a network can clone it,
        ``chase train --demo-episodes``)."""
        if errors is not None:
            return math.copysign(1.0, errors[0]) if errors[0] != 0.0 else self.last_direction
        if self.gains.search_keep_direction and self.lost_steps > 1:
            return self.last_direction
        turn = self._heading_turn(rows)
        return math.copysign(1.0, turn) if abs(turn) > 1e-3 else self.last_direction

    @staticmethod
    def _heading_turn(rows: np.ndarray) -> float:
        """The heading change over the newest step (yaw is row index 7, in units of pi), wrapped to [-1, 1)."""
        turn = float(rows[-1, 7] - rows[-2, 7]) if len(rows) > 1 else 0.0
        return (turn + 1.0) % 2.0 - 1.0

    def _search_yaw(self, rows: np.ndarray, errors: tuple[float, float, float] | None) -> float:
        """How fast to turn while lost (a magnitude; ``_search_direction`` gives the sign), from the
        stack alone: proportional to how near a side border the newest box in the stack reached
        (its outer edge, so a near box that slid out by a side is turned after at once), else the
        yaw rate flown now (heading change per step, row index 7 in units of pi) plus a ramp, so a
        search that began slowly mid-image speeds up by itself."""
        g = self.gains
        if errors is not None:
            return g.search_yaw if g.search_edge <= 0 else g.search_yaw * min(1.0, abs(errors[2]) / g.search_edge)
        if g.search_ramp <= 0 and g.search_min_yaw <= 0:
            return g.search_yaw
        flown = abs(self._heading_turn(rows)) * 180.0 / (g.dt * g.search_full_rate_dps)  # normalised yaw rate
        return float(np.clip(flown + g.search_ramp, g.search_min_yaw, g.search_yaw))

    def _far_vertical_exit(self, rows: np.ndarray, errors: tuple[float, float, float] | None) -> float:
        """-1 / +1: the box that just left by the top / bottom was narrower than
        ``vertical_exit_hold_max_width`` and not growing (a far intruder climbing or diving away);
        else 0."""
        if not self._left_vertically(errors):
            return 0.0
        g = self.gains
        last = decode_box(rows[-2])
        if last is None or last[2] - last[0] >= g.vertical_exit_hold_max_width:
            return 0.0
        oldest = next(box for box in map(decode_box, rows[:-1]) if box is not None)
        if last[2] - last[0] > (1.0 + g.vertical_exit_hold_max_growth) * (oldest[2] - oldest[0]):
            return 0.0  # closing in: it is passing the chaser, not escaping above / below it
        return math.copysign(1.0, errors[1])

    @staticmethod
    def _left_vertically(errors: tuple[float, float, float] | None) -> bool:
        """The newest box in the stack was near the top / bottom edge, and nearer it than a side."""
        return errors is not None and abs(errors[1]) > VERTICAL_EXIT and abs(errors[1]) >= abs(errors[0])

    def _search_vertical(self, rows: np.ndarray, errors: tuple[float, float, float] | None) -> float:
        """Climb / descend while lost, from the stack alone (clonable): towards the top / bottom edge
        the newest box in the stack was near, else a decaying share of the vertical speed flown now
        (the chaser does not know its height, so the search must die away by itself)."""
        g = self.gains
        if errors is not None:
            return math.copysign(g.search_vertical, errors[1]) if abs(errors[1]) > VERTICAL_EXIT else 0.0
        return float(np.clip(g.search_vertical_decay * rows[-1, 6], -g.search_vertical, g.search_vertical))

    def act(self, obs_stack: np.ndarray) -> np.ndarray:
        g = self.gains
        rows = np.asarray(obs_stack, dtype=np.float32).reshape(-1, STEP_SIZE)
        box = decode_box(rows[-1])
        if box is None:
            self._reset_pids()
            self.lost_steps += 1
            exit_errors = self._newest_old_box(rows)  # where the box was last seen, if still in the stack
            if self.lost_steps == 1:
                self.vertical_exit = self._far_vertical_exit(rows, exit_errors)
            self.last_direction = self._search_direction(rows, exit_errors)
            forward = g.lost_forward * max(self.last_forward, 0.0)
            vertical = self._search_vertical(rows, exit_errors)
            held = g.hold_heading_on_vertical_exit and self._left_vertically(exit_errors)
            if (g.hold_heading_on_vertical_exit and self.vertical_exit and exit_errors is None
                    and self.lost_steps <= g.vertical_exit_hold_steps):
                held, vertical = True, self.vertical_exit * g.search_vertical
            yaw = 0.0 if held else self._search_yaw(rows, exit_errors)
            return np.array([forward, 0.0, vertical, yaw * self.last_direction], dtype=np.float32)
        self.lost_steps = 0

        cx, cy = box_centre(box)
        e_x, e_y = 2.0 * (cx - 0.5), 2.0 * (cy - 0.5)
        e_s = math.log(g.target_perimeter / max(box_perimeter(box), 1e-6))
        if e_x != 0.0:
            self.last_direction = math.copysign(1.0, e_x)

        forward = self._forward(e_s)
        if forward > 0:
            forward *= max(0.0, 1.0 - g.align_gate * abs(e_x))
        self.last_forward = float(np.clip(forward, -1.0, 1.0))
        action = [forward, g.lateral_kp * e_x, self._vertical(e_y), self._yaw(e_x)]
        return np.clip(np.array(action, dtype=np.float32), -1.0, 1.0)
