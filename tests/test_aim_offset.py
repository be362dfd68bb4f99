"""The aim offset: far boxes read lower by the policy (so it holds them above the centre), near ones as they are."""

from __future__ import annotations

import argparse

import numpy as np
import pytest

from agent.action import ActionScale
from agent.aim_offset import AimOffset, AimOffsetConfig, shifted_stack
from agent.config import add_aim_offset_argument, add_approach_brake_argument, aim_offset_from_args
from agent.observation import NO_BOX, decode_box, encode_step
from agent.pid import PidPolicy
from agent.policy import load_policy


def _stack(box: tuple[float, float, float, float] | None, n: int = 5) -> np.ndarray:
    return np.stack([encode_step(box, (1.0, 0.0, 0.0), 0.1, ActionScale()) for _ in range(n)])


def test_the_offset_falls_from_far_to_near_by_box_perimeter() -> None:
    cfg = AimOffsetConfig(far_offset=0.15, far_perimeter=0.1, near_perimeter=0.3)
    assert cfg.offset(0.02) == cfg.offset(0.1) == pytest.approx(0.15)
    assert cfg.offset(0.2) == pytest.approx(0.075)  # half way
    assert cfg.offset(0.3) == cfg.offset(1.5) == 0.0


def test_boxes_move_down_and_nothing_else_changes() -> None:
    cfg = AimOffsetConfig(far_offset=0.15)
    far = (0.45, 0.30, 0.48, 0.32)  # perimeter 0.1: the whole offset
    stack = _stack(far)
    stack[0, 0:4] = NO_BOX  # a step without a box stays without one
    out = shifted_stack(stack, cfg)
    assert out.shape == stack.shape and out is not stack
    assert decode_box(out[0]) is None
    assert decode_box(out[-1]) == pytest.approx((0.45, 0.45, 0.48, 0.47), abs=1e-6)
    assert np.array_equal(out[:, 4:], stack[:, 4:])  # velocities and yaw
    assert np.array_equal(stack[-1, 0:4], np.array(far, np.float32))  # the caller's stack is untouched
    low = shifted_stack(_stack((0.45, 0.92, 0.48, 0.94)), cfg)[-1]  # pushed past the bottom: a sliver on the edge
    assert decode_box(low) is not None and low[3] == 1.0 and low[1] < 1.0
    near = (0.40, 0.40, 0.52, 0.49)  # perimeter 0.42: as it is
    assert np.array_equal(shifted_stack(_stack(near), cfg), _stack(near))


def test_the_pid_holds_a_far_box_above_the_centre_and_a_near_one_on_it() -> None:
    plain, aimed = PidPolicy(), AimOffset(PidPolicy(), AimOffsetConfig(far_offset=0.15))
    held_above = (0.485, 0.34, 0.515, 0.36)  # centred 0.15 above the middle, perimeter 0.1
    assert plain.act(_stack(held_above))[2] < -0.2  # the PID alone climbs to centre it
    assert aimed.act(_stack(held_above))[2] == pytest.approx(0.0, abs=1e-5)  # through the offset: held there
    near = (0.40, 0.455, 0.60, 0.545)  # centred, perimeter 0.58
    plain.reset(), aimed.reset()
    assert np.array_equal(aimed.act(_stack(near)), plain.act(_stack(near)))


def test_bad_configs_are_refused() -> None:
    for kwargs in ({"far_offset": 0.5}, {"far_offset": -0.1}, {"far_offset": float("nan")},
                   {"far_perimeter": 0.3, "near_perimeter": 0.2}):
        with pytest.raises(ValueError):
            AimOffsetConfig(**kwargs)


def _args(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    add_aim_offset_argument(parser)
    add_approach_brake_argument(parser)
    return parser.parse_args(list(argv))


def test_the_option_wraps_the_policy_under_the_brake(capsys) -> None:
    assert aim_offset_from_args(_args()) is None
    cfg = aim_offset_from_args(_args("--aim-offset", "0.15"))
    assert cfg == AimOffsetConfig(far_offset=0.15)
    policy = load_policy("pid", aim_offset=cfg)
    assert isinstance(policy, AimOffset) and isinstance(policy.policy, PidPolicy)
    from agent.approach_brake import ApproachBrake, ApproachBrakeConfig

    both = load_policy("shipped", aim_offset=cfg, approach_brake=ApproachBrakeConfig(gain=1.0))
    assert isinstance(both, ApproachBrake) and isinstance(both.policy, AimOffset)
    assert both.metadata == both.policy.policy.metadata  # the DDPG's metadata reaches through both
    for bad in ("0.5", "-0.1", "nan", "high"):
        with pytest.raises(SystemExit):
            _args("--aim-offset", bad)
        assert "error: argument --aim-offset" in capsys.readouterr().err
