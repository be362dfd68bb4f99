"""--search pid: the wrapped policy flies while the box is in view, the PID's search while it is lost."""

from __future__ import annotations

import argparse

import numpy as np
import pytest

from agent.action import ActionScale
from agent.config import add_pid_gain_argument, add_search_argument, search_gains_from_args
from agent.observation import encode_step
from agent.pid import PidGains, PidPolicy
from agent.pid_search import SEARCH_MEMORY, PidSearch
from agent.policy import DDPGPolicy, load_policy


def _stack(boxes: list[tuple[float, float, float, float] | None], yaws: list[float] | None = None) -> np.ndarray:
    yaws = yaws or [0.0] * len(boxes)
    return np.stack([encode_step(b, (0.0, 0.0, 0.0), y, ActionScale()) for b, y in zip(boxes, yaws)])


CENTRED = (0.45, 0.45, 0.55, 0.55)
AT_TOP = (0.45, 0.0, 0.55, 0.06)  # leaving by the top edge
AT_RIGHT = (0.93, 0.45, 1.0, 0.55)


class _Constant:
    def __init__(self, action: tuple[float, float, float, float]) -> None:
        self.action = np.array(action, np.float32)
        self.calls = 0
        self.resets = 0
        self.metadata = {"note": "passed through"}

    def reset(self) -> None:
        self.resets += 1

    def act(self, obs_stack: np.ndarray) -> np.ndarray:
        self.calls += 1
        return self.action


def test_the_policy_flies_while_the_box_is_in_view() -> None:
    inner = _Constant((0.3, -0.1, 0.2, 0.4))
    wrapped = PidSearch(inner)
    action = wrapped.act(_stack([CENTRED] * 5))
    assert action.tolist() == pytest.approx([0.3, -0.1, 0.2, 0.4])
    assert inner.calls == 1 and wrapped.search_steps == 0
    assert wrapped.metadata == {"note": "passed through"}  # attributes of the wrapped policy


def test_a_box_lost_by_the_top_holds_the_heading_and_climbs() -> None:
    inner = _Constant((0.3, -0.1, 0.9, 0.9))  # would dive and turn: not flown while lost
    wrapped = PidSearch(inner)
    stack = _stack([CENTRED, CENTRED, CENTRED, AT_TOP, None])
    action = wrapped.act(stack)
    assert inner.calls == 0 and wrapped.search_steps == 1
    assert action[3] == pytest.approx(0.0)  # heading held: the bearing was right
    assert action[2] == pytest.approx(-PidGains().search_vertical)  # up (the vertical action is +down)
    # the same as the PID itself on that stack
    assert action.tolist() == pytest.approx(PidPolicy().act(stack).tolist())


def test_a_box_lost_by_a_side_turns_towards_that_side() -> None:
    wrapped = PidSearch(_Constant((0.0, 0.0, 0.0, -1.0)))  # the policy would turn left
    action = wrapped.act(_stack([CENTRED, CENTRED, CENTRED, AT_RIGHT, None]))
    assert action[3] > 0.5  # right (clockwise)


def test_the_pid_follows_the_chase_while_the_policy_flies() -> None:
    """The PID sees every step, so a loss after a long chase starts from the side last seen, even
    when the box has left the stack."""
    wrapped = PidSearch(_Constant((0.0, 0.0, 0.0, 0.0)))
    left = (0.0, 0.45, 0.08, 0.55)
    for _ in range(3):
        wrapped.act(_stack([left] * 5))
    action = wrapped.act(_stack([None] * 5))  # nothing in the stack, no turn flown
    assert action[3] < -0.5  # left, where the box was last seen
    wrapped.reset()
    assert wrapped.search_steps == 0 and wrapped.policy.resets == 1
    assert wrapped.act(_stack([None] * 5))[3] > 0.5  # after a reset: clockwise, the PID's default


def test_load_policy_wraps_only_when_asked() -> None:
    gains = PidGains()
    assert isinstance(load_policy("pid", search_gains=gains), PidPolicy)  # the PID searches as it is
    shipped = load_policy("shipped", search_gains=gains)
    assert isinstance(shipped, PidSearch) and isinstance(shipped.policy, DDPGPolicy)
    assert "action_scale" in shipped.metadata  # the checkpoint's metadata reaches eval / fly
    assert isinstance(load_policy("shipped"), DDPGPolicy)


def test_the_search_gains_are_the_memory_over_the_pid_defaults_and_pid_gain_wins() -> None:
    parser = argparse.ArgumentParser()
    add_search_argument(parser)
    add_pid_gain_argument(parser)
    parser.add_argument("--control-period", type=float, default=0.1)
    assert search_gains_from_args(parser.parse_args([])) is None
    gains = search_gains_from_args(parser.parse_args(["--search", "pid", "--control-period", "0.05"]))
    assert gains == PidGains(dt=0.05, **SEARCH_MEMORY)
    assert gains.vertical_exit_hold_steps > 0 and gains.search_keep_direction
    tuned = search_gains_from_args(parser.parse_args(["--search", "pid", "--pid-gain", "vertical_exit_hold_steps=0",
                                                      "--pid-gain", "search_yaw=0.8"]))
    assert tuned.vertical_exit_hold_steps == 0 and tuned.search_yaw == 0.8 and tuned.search_keep_direction


def test_the_search_option_parses() -> None:
    parser = argparse.ArgumentParser()
    add_search_argument(parser)
    assert parser.parse_args([]).search == "policy"
    assert parser.parse_args(["--search", "pid"]).search == "pid"
    with pytest.raises(SystemExit):
        parser.parse_args(["--search", "spiral"])


def test_a_box_lost_mid_image_can_be_coasted_on_for_mid_image_steps() -> None:
    """A detector miss or a crown in front: the intruder is still about where the box was, and both
    searches may turn away from it; with the coast the PID servos on the last box seen; after
    ``mid_image_steps`` without a box, the PID searches."""
    inner = _Constant((0.2, 0.0, 0.0, -0.9))  # the policy would turn hard left
    wrapped = PidSearch(inner, mid_image_steps=6, mid_image_hold="coast")
    right = (0.575, 0.475, 0.625, 0.525)  # last seen right of centre (e_x = +0.2), far (perimeter 0.2)
    servo = PidPolicy().act(_stack([right] * 5))
    for k in range(1, 7):  # the box has left the stack after step 5: still coasted on, to step 6
        stack = _stack([right] * max(0, 5 - k) + [None] * min(5, k))
        assert wrapped.act(stack).tolist() == pytest.approx(servo.tolist()), k
    assert inner.calls == 0 and wrapped.coast_steps == 6 and wrapped.search_steps == 0
    assert servo[3] == pytest.approx(0.6 * 0.2, abs=1e-6) and servo[0] > 0  # towards the box, closing
    gone = wrapped.act(_stack([None] * 5))
    assert wrapped.search_steps == 1 and abs(gone[3]) > 0.5
    # a box back for one step ends the loss, but one box is a flicker, not a track lost mid-image:
    # the policy flies while it is in the stack, the PID as soon as it has left
    wrapped.act(_stack([None, None, None, None, CENTRED]))
    assert wrapped.act(_stack([None, None, None, CENTRED, None])).tolist() == pytest.approx([0.2, 0.0, 0.0, -0.9])
    wrapped.act(_stack([None] * 5))
    assert wrapped.search_steps == 2 and wrapped.coast_steps == 6
    wrapped.reset()
    assert wrapped.coast_steps == 0 and wrapped.search_steps == 0


def test_by_default_the_hold_is_left_to_the_policy() -> None:
    inner = _Constant((0.2, 0.0, 0.0, 0.05))
    wrapped = PidSearch(inner, mid_image_steps=6)
    for k in range(1, 7):
        stack = _stack([CENTRED] * max(0, 5 - k) + [None] * min(5, k))
        assert wrapped.act(stack).tolist() == pytest.approx([0.2, 0.0, 0.0, 0.05]), k
    assert wrapped.coast_steps == 0 and inner.calls == 6
    wrapped.act(_stack([None] * 5))
    assert wrapped.search_steps == 1
    with pytest.raises(ValueError, match="mid_image_hold"):
        PidSearch(inner, mid_image_hold="sweep")


def test_a_box_lost_by_an_edge_goes_to_the_pid_at_once_whatever_the_hold() -> None:
    inner = _Constant((0.2, 0.0, 0.0, 0.05))
    wrapped = PidSearch(inner, mid_image_steps=50)
    wrapped.act(_stack([CENTRED, CENTRED, CENTRED, AT_RIGHT, None]))
    assert wrapped.search_steps == 1 and inner.calls == 0
    with pytest.raises(ValueError, match="mid_image_steps"):
        PidSearch(inner, mid_image_steps=-1)


def test_a_box_moving_out_fast_is_an_exit_not_a_miss() -> None:
    """Tracker episode 70: a flat box 0.16 below the top edge, moving up 0.11 per step, then gone.
    Its motion carries it past the margin by the next step, so the PID searches at once; the same
    box standing still is a miss and is held."""
    inner = _Constant((0.2, 0.0, 0.0, 0.05))
    rising = [(0.37, 0.16 + 0.11 * k, 0.59, 0.24 + 0.11 * k) for k in (3, 2, 1, 0)]
    wrapped = PidSearch(inner, mid_image_steps=50)
    wrapped.act(_stack(rising + [None]))
    assert wrapped.search_steps == 1 and inner.calls == 0
    still = PidSearch(inner, mid_image_steps=50)
    assert still.act(_stack([rising[-1]] * 4 + [None])).tolist() == pytest.approx([0.2, 0.0, 0.0, 0.05])
    assert still.search_steps == 0
