"""The shipped chaser policy's behaviour on hand-made observations (no simulator).

What a chaser must do whatever its training: close in on a small centred intruder, back away from
one that fills the view (a head-on intruder otherwise flies into it), and turn towards the side the
intruder is on, near or far. The policy shipped before 2026-12-18 failed the last two (forward
+0.15 for a centred box 17 % of the image wide; a turn away from a near box right of centre).
"""

from __future__ import annotations

import numpy as np
import pytest

from agent.observation import clip_box
from agent.pid import PidPolicy
from agent.policy import load_policy


@pytest.fixture(scope="module")
def shipped():
    return load_policy("shipped", torch_threads=1)


def _stack(cx: float, width: float, forward: float = 0.1) -> np.ndarray:
    """Five identical steps: a box ``width`` of the image wide (4:7 aspect) centred at (cx, 0.5)."""
    h = 0.55 * width
    box = clip_box((cx - width / 2, 0.5 - h / 2, cx + width / 2, 0.5 + h / 2))
    return np.array([list(box) + [forward, 0.0, 0.0, 0.0]] * 5, dtype=np.float32)


def _act(policy, stack: np.ndarray) -> np.ndarray:
    policy.reset()
    return policy.act(stack)


@pytest.mark.parametrize("forward", [0.0, 0.2])
def test_closes_in_when_far_and_backs_off_when_near(shipped, forward: float) -> None:
    assert _act(shipped, _stack(0.5, 0.03, forward))[0] > 0.3  # ~20 m: close in
    for width in (0.17, 0.22, 0.3, 0.4):  # ~1-2.5 m: back away
        assert _act(shipped, _stack(0.5, width, forward))[0] < -0.2, width


@pytest.mark.parametrize("width", [0.03, 0.08, 0.15, 0.25])
def test_turns_towards_the_intruder_near_or_far(shipped, width: float) -> None:
    for cx in (0.15, 0.3, 0.7, 0.85):
        yaw = _act(shipped, _stack(cx, width))[3]
        assert np.sign(yaw) == np.sign(cx - 0.5) and abs(yaw) > 0.05, (cx, width, yaw)


def test_stays_near_its_teacher_over_the_image_and_the_range(shipped) -> None:
    """The actor is a DDPG-tuned clone of the PID: over a grid of box places and sizes its forward
    and yaw commands stay within 0.15 (rms, normalised units) of the PID's."""
    pid = PidPolicy()
    diffs = []
    for width in (0.03, 0.08, 0.15, 0.25, 0.35):
        for cx in (0.1, 0.25, 0.4, 0.6, 0.75, 0.9):
            s = _stack(cx, width)
            diffs.append(_act(shipped, s)[[0, 3]] - _act(pid, s)[[0, 3]])
    rms = np.sqrt(np.mean(np.square(diffs), axis=0))
    assert rms[0] < 0.15 and rms[1] < 0.15, rms


def _searching(rate: float) -> np.ndarray:
    """Five steps without a box, the heading turning at ``rate`` of the 90 deg/s limit per 0.1 s step."""
    per_step = rate * 0.05  # heading change per step in units of pi at the limit: 9 deg = 0.05 pi
    return np.array([[-1.0] * 4 + [0.3, 0.0, 0.0, per_step * k] for k in range(5)], dtype=np.float32)


def test_the_pid_search_keeps_turning_the_way_the_heading_turns() -> None:
    for rate in (-1.0, -0.2, 0.2, 1.0):
        assert np.sign(_act(PidPolicy(), _searching(rate))[3]) == np.sign(rate)


@pytest.mark.xfail(strict=True, reason="known flaw of the policy shipped 2026-12-18: once the box has left "
                   "the stack it turns clockwise for a heading turning anticlockwise at 0.2 of the limit "
                   "(docs/policy.md, 'Searching after a loss': --bc-lost-copies fixed the clone's search, "
                   "but that clone tracked fewer vision episodes)")
def test_the_shipped_search_keeps_turning_the_way_the_heading_turns(shipped) -> None:
    for rate in (-1.0, -0.2, 0.2, 1.0):
        assert np.sign(_act(shipped, _searching(rate))[3]) == np.sign(rate), rate
