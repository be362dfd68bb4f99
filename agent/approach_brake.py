"""A safety layer over any policy: back off when the intruder's box grows fast (it is closing in).

In tracker mode the shipped policy lost 6 of its 8 losses in ``chase eval --episodes 500 --seed
2026`` to close passes: the intruder flew straight at the chaser (closing at 2-5 m/s from 6 m), the
box stayed centred and grew from 5 % to 30 % of the image in 2.5 s, while the policy, which reads
the box's size as a range to hold, still commanded forward until ~3 m and backed off too late; the
intruder then passed within 0.5-1.5 m and left the view sideways. The rate at which the box grows
says it directly: d ln(perimeter)/dt is the closing speed over the range, the inverse of the time
to contact (the looming cue flies and pilots use).

``ApproachBrake`` wraps a policy (``reset()``, ``act(stack)``) and, when every step of the stack
holds a box clear of the image edge (an edge cuts a box, which then grows as it comes in), fits
that rate over the stack by least squares; above ``deadband_per_s`` it caps the forward command at
``-gain * (rate - deadband_per_s)``. It only ever lowers the forward command; the other three
outputs are the policy's. The policy is unchanged, so it is a run-time option, not retraining.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from agent.observation import STEP_SIZE, box_perimeter, decode_box
from agent.policy_layer import PolicyLayer

EDGE_MARGIN = 0.005  # a box this near an image edge may be cut by it: its size says nothing of range


@dataclass(frozen=True)
class ApproachBrakeConfig:
    gain: float = 1.0  # normalised backward command per 1/s of growth beyond the deadband
    # growth tolerated: the box's noise (the tracker's 5 % size jitter: ~0.11/s standard error over
    # the 5-step stack) and a slow approach (2 m/s at 7 m is 0.29/s)
    deadband_per_s: float = 0.3
    dt: float = 0.1  # the stack's step (the control period)

    def __post_init__(self) -> None:
        for name in ("gain", "deadband_per_s", "dt"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"ApproachBrakeConfig.{name} must be finite and >= 0, got {value!r}")
        if self.dt <= 0:
            raise ValueError(f"ApproachBrakeConfig.dt must be > 0, got {self.dt!r}")


def growth_rate(obs_stack: np.ndarray, dt: float) -> float | None:
    """d ln(box perimeter)/dt over the stack (1/s; > 0: growing), or None when a step has no box or
    a box touches the image edge."""
    rows = np.asarray(obs_stack, dtype=np.float64).reshape(-1, STEP_SIZE)
    logs = []
    for row in rows:
        box = decode_box(row)
        if box is None or min(box[0], box[1]) < EDGE_MARGIN or max(box[2], box[3]) > 1.0 - EDGE_MARGIN:
            return None
        logs.append(math.log(max(box_perimeter(box), 1e-6)))
    if len(logs) < 2:
        return None
    t = np.arange(len(logs)) * dt
    return float(np.polyfit(t, np.asarray(logs), 1)[0])


class ApproachBrake(PolicyLayer):
    """``policy`` with its forward command capped while the box grows faster than the deadband."""

    def __init__(self, policy: Any, config: ApproachBrakeConfig | None = None) -> None:
        super().__init__(policy)
        self.config = config or ApproachBrakeConfig()
        self.brake_steps = 0  # steps the cap lowered the policy's forward command (this episode)

    def reset(self) -> None:
        super().reset()
        self.brake_steps = 0

    def act(self, obs_stack: np.ndarray) -> np.ndarray:
        action = np.array(self.policy.act(obs_stack), dtype=np.float32, copy=True)
        cfg = self.config
        rate = growth_rate(obs_stack, cfg.dt)
        if rate is not None and rate > cfg.deadband_per_s and cfg.gain > 0:
            cap = max(-1.0, -cfg.gain * (rate - cfg.deadband_per_s))
            if action[0] > cap:
                action[0] = cap
                self.brake_steps += 1
        return action
