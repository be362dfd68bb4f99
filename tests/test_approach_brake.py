"""The approach brake: the box's growth rate from the stack, and a cap that only ever backs off."""

from __future__ import annotations

import argparse
import math

import numpy as np
import pytest

from agent.action import ActionScale
from agent.approach_brake import ApproachBrake, ApproachBrakeConfig, growth_rate
from agent.config import add_approach_brake_argument, approach_brake_from_args
from agent.observation import encode_step
from agent.policy import load_policy


def _stack(widths: list[float | None], cx: float = 0.5, cy: float = 0.5) -> np.ndarray:
    rows = []
    for w in widths:
        box = None if w is None else (cx - w / 2, cy - 0.375 * w, cx + w / 2, cy + 0.375 * w)
        rows.append(encode_step(box, (0.0, 0.0, 0.0), 0.0, ActionScale()))
    return np.stack(rows)


class _Forward:
    """A policy that always asks for the same action."""

    def __init__(self, action: tuple[float, float, float, float]) -> None:
        self.action = np.array(action, np.float32)
        self.resets = 0

    def reset(self) -> None:
        self.resets += 1

    def act(self, obs_stack: np.ndarray) -> np.ndarray:
        return self.action


def test_growth_rate_is_the_log_perimeter_slope_per_second() -> None:
    assert growth_rate(_stack([0.05] * 5), 0.1) == pytest.approx(0.0, abs=1e-9)
    # the box doubling in 0.4 s: ln 2 / 0.4 per second
    assert growth_rate(_stack([0.05 * 2 ** (k / 4) for k in range(5)]), 0.1) == pytest.approx(math.log(2) / 0.4)
    assert growth_rate(_stack([0.08, 0.07, 0.06, 0.05, 0.04]), 0.1) < 0  # receding
    # no box in one step, or a box touching the image edge (cut by it): no rate
    assert growth_rate(_stack([0.05, None, 0.05, 0.05, 0.05]), 0.1) is None
    assert growth_rate(_stack([0.05] * 5, cx=0.03), 0.1) is None


def test_the_brake_caps_forward_beyond_the_deadband_and_leaves_the_rest() -> None:
    brake = ApproachBrake(_Forward((0.5, 0.1, -0.2, 0.3)), ApproachBrakeConfig(gain=1.0, deadband_per_s=0.3))
    steady = brake.act(_stack([0.05] * 5))
    assert steady.tolist() == pytest.approx([0.5, 0.1, -0.2, 0.3])
    closing = _stack([0.05 * math.exp(0.1 * k) for k in range(5)])  # growth 1.0/s
    assert brake.act(closing).tolist() == pytest.approx([-0.7, 0.1, -0.2, 0.3])
    assert brake.brake_steps == 1
    fast = _stack([0.02 * math.exp(0.5 * k) for k in range(5)])  # 5/s: capped at full reverse
    assert brake.act(fast)[0] == pytest.approx(-1.0)
    slow = _stack([0.05 * math.exp(0.02 * k) for k in range(5)])  # 0.2/s: inside the deadband
    assert brake.act(slow)[0] == pytest.approx(0.5)
    brake.reset()
    assert brake.brake_steps == 0 and brake.policy.resets == 1


def test_the_brake_never_raises_a_command_already_backing_off() -> None:
    brake = ApproachBrake(_Forward((-0.9, 0.0, 0.0, 0.0)))
    assert brake.act(_stack([0.05 * math.exp(0.1 * k) for k in range(5)]))[0] == pytest.approx(-0.9)
    assert brake.brake_steps == 0


def test_the_option_wraps_the_policy_only_when_asked() -> None:
    parser = argparse.ArgumentParser()
    add_approach_brake_argument(parser)
    assert approach_brake_from_args(parser.parse_args([])) is None
    assert isinstance(load_policy("pid"), type(load_policy("pid", approach_brake=None)))
    cfg = approach_brake_from_args(parser.parse_args(["--approach-brake", "0.8"]))
    assert cfg == ApproachBrakeConfig(gain=0.8, dt=0.1)
    wrapped = load_policy("pid", approach_brake=cfg)
    assert isinstance(wrapped, ApproachBrake) and wrapped.act(_stack([0.05] * 5)).shape == (4,)
    assert wrapped.gains == wrapped.policy.gains and not hasattr(wrapped, "agent")  # the PID's, passed through
    shipped = load_policy("shipped", approach_brake=cfg)
    assert "action_scale" in shipped.metadata and hasattr(shipped, "agent")  # what chase eval reads
    for bad in ("-1", "nan", "inf"):
        with pytest.raises(SystemExit):
            parser.parse_args(["--approach-brake", bad])
    with pytest.raises(ValueError, match="dt"):
        ApproachBrakeConfig(dt=0.0)
