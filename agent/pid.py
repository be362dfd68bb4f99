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

Box lost: hold still (forward, lateral, vertical 0) and yaw at ``search_yaw`` in the direction the
box was last seen (the sign of the last non-zero e_x; clockwise if never seen) - the intruder most
likely left the view on that side. The PID states are reset so a re-acquisition starts clean.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from agent.observation import STEP_SIZE, box_centre, box_perimeter, decode_box


@dataclass(frozen=True)
class PidGains:
    yaw_kp: float = 1.0
    yaw_ki: float = 0.0
    yaw_kd: float = 0.05
    vertical_kp: float = 1.0
    vertical_ki: float = 0.0
    vertical_kd: float = 0.0
    forward_kp: float = 1.0
    forward_ki: float = 0.0
    forward_kd: float = 0.0
    lateral_kp: float = 0.0
    align_gate: float = 1.0
    target_perimeter: float = 0.25  # keep equal to RewardConfig.target_perimeter
    search_yaw: float = 0.5  # normalised yaw rate while the box is lost
    integral_limit: float = 0.5  # |ki * integral| bound, action units
    dt: float = 0.1  # control period (s) for the I and D terms


class _Pid:
    def __init__(self, kp: float, ki: float, kd: float, integral_limit: float, dt: float) -> None:
        self.kp, self.ki, self.kd, self.limit, self.dt = kp, ki, kd, integral_limit, dt
        self.reset()

    def reset(self) -> None:
        self.integral = 0.0
        self.previous: float | None = None

    def __call__(self, error: float) -> float:
        if self.ki:
            self.integral = float(np.clip(self.integral + error * self.dt, -self.limit / abs(self.ki), self.limit / abs(self.ki)))
        derivative = 0.0 if self.previous is None else (error - self.previous) / self.dt
        self.previous = error
        return self.kp * error + self.ki * self.integral + self.kd * derivative


class PidPolicy:
    """Satisfies ``agent.policy.Policy``: ``reset()``, ``act(obs_stack) -> action``."""

    def __init__(self, gains: PidGains | None = None) -> None:
        self.gains = g = gains or PidGains()
        self._yaw = _Pid(g.yaw_kp, g.yaw_ki, g.yaw_kd, g.integral_limit, g.dt)
        self._vertical = _Pid(g.vertical_kp, g.vertical_ki, g.vertical_kd, g.integral_limit, g.dt)
        self._forward = _Pid(g.forward_kp, g.forward_ki, g.forward_kd, g.integral_limit, g.dt)
        self.reset()

    def reset(self) -> None:
        self._reset_pids()
        self.last_direction = 1.0

    def _reset_pids(self) -> None:
        for pid in (self._yaw, self._vertical, self._forward):
            pid.reset()

    def act(self, obs_stack: np.ndarray) -> np.ndarray:
        g = self.gains
        box = decode_box(np.asarray(obs_stack, dtype=np.float32).reshape(-1, STEP_SIZE)[-1])
        if box is None:
            self._reset_pids()
            return np.array([0.0, 0.0, 0.0, g.search_yaw * self.last_direction], dtype=np.float32)

        cx, cy = box_centre(box)
        e_x, e_y = 2.0 * (cx - 0.5), 2.0 * (cy - 0.5)
        e_s = math.log(g.target_perimeter / max(box_perimeter(box), 1e-6))
        if e_x != 0.0:
            self.last_direction = math.copysign(1.0, e_x)

        forward = self._forward(e_s)
        if forward > 0:
            forward *= max(0.0, 1.0 - g.align_gate * abs(e_x))
        action = [forward, g.lateral_kp * e_x, self._vertical(e_y), self._yaw(e_x)]
        return np.clip(np.array(action, dtype=np.float32), -1.0, 1.0)
