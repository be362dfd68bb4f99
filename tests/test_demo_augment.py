"""Made-up views for behaviour cloning (agent.demo_augment): closer, and with the box lost."""

from __future__ import annotations

import numpy as np
import pytest

from agent.demo_augment import closer_views, lost_views
from agent.observation import NO_BOX, box_perimeter, decode_box
from agent.pid import PidPolicy


def _stack(box: tuple[float, float, float, float] | None, forward: float = 0.3) -> np.ndarray:
    row = [NO_BOX] * 4 if box is None else list(box)
    return np.array([row + [forward, 0.0, 0.0, 0.1]] * 5, dtype=np.float32)


def test_boxes_grow_about_their_centres_and_the_rest_is_kept() -> None:
    stacks = np.stack([_stack((0.45, 0.47, 0.55, 0.53)), _stack(None)])
    out = closer_views(stacks, np.random.default_rng(0), scale_range=(2.0, 2.0), shift=(0.0, 0.0))
    assert out.shape == (1, 5, 8)  # the stack without a box is not a close view
    for row in out[0]:
        box = decode_box(row)
        assert box == pytest.approx((0.4, 0.44, 0.6, 0.56), abs=1e-6)
        assert row[4:] == pytest.approx([0.3, 0.0, 0.0, 0.1])
    assert stacks[0, -1, 0] == pytest.approx(0.45)  # the input is not changed


def test_boxes_are_clipped_and_scales_stay_in_range() -> None:
    rng = np.random.default_rng(1)
    stacks = np.stack([_stack((0.85, 0.4, 0.95, 0.5))] * 200)
    out = closer_views(stacks, rng, scale_range=(1.5, 4.0), shift=(0.0, 0.0))
    assert len(out) == 200
    widths_before = 0.1
    for s in out:
        x0, y0, x1, y1 = decode_box(s[-1])
        assert 0.0 <= x0 < x1 <= 1.0 and 0.0 <= y0 < y1 <= 1.0
        height_scale = (y1 - y0) / 0.1  # vertical extent is not clipped here
        assert 1.5 - 1e-5 <= height_scale <= 4.0 + 1e-5
        assert x1 - x0 <= widths_before * 4.0 + 1e-6
    with pytest.raises(ValueError):
        closer_views(stacks, rng, scale_range=(0.5, 2.0))


def test_the_pid_label_of_a_close_view_backs_off() -> None:
    """What the views are for: the demonstrator's label for a nearer intruder is to back away."""
    far = _stack((0.48, 0.49, 0.52, 0.51))
    near = closer_views(far[None], np.random.default_rng(0), scale_range=(5.0, 5.0), shift=(0.0, 0.0))[0]
    pid = PidPolicy()
    assert pid.act(far)[0] > 0.0  # small box: close in
    pid.reset()
    assert box_perimeter(decode_box(near[-1])) > 0.25 and pid.act(near)[0] < -0.3


def test_the_offset_moves_every_box_of_a_stack_alike() -> None:
    rows = [(0.40 + 0.01 * k, 0.45, 0.44 + 0.01 * k, 0.48) for k in range(5)]  # drifting right
    stack = np.array([list(b) + [0.2, 0.0, 0.0, 0.0] for b in rows], dtype=np.float32)
    out = closer_views(np.stack([stack] * 300), np.random.default_rng(2), scale_range=(1.0, 1.0), shift=(0.2, 0.1))
    moved = []
    for s in out:
        centres = [0.5 * (r[0] + r[2]) for r in s]
        steps = np.diff(centres)
        if all(decode_box(r) is not None and 0.0 < r[0] and r[2] < 1.0 for r in s):
            assert steps == pytest.approx([0.01] * 4, abs=1e-5)  # the motion is kept
            moved.append(centres[-1] - 0.5 * (rows[-1][0] + rows[-1][2]))
    assert len(moved) > 250 and max(moved) > 0.15 and min(moved) < -0.15 and max(np.abs(moved)) <= 0.2 + 1e-5


def test_lost_views_lose_the_newest_boxes_and_turn_the_heading_at_one_rate() -> None:
    stacks = np.stack([_stack((0.45, 0.47, 0.55, 0.53)) for _ in range(400)] + [_stack(None)])
    out = lost_views(stacks, np.random.default_rng(3), yaw_step_at_limit=0.05)
    assert out.shape == (400, 5, 8)  # a stack without a box to lose is not used
    counts = set()
    for stack in out:
        missing = [row[0] == NO_BOX for row in stack]
        k = sum(missing)
        counts.add(k)
        assert missing == [False] * (5 - k) + [True] * k  # the newest k steps, no gaps
        turns = np.diff(stack[4 - k:, 7]) if k < 5 else np.diff(stack[:, 7])
        turns = (turns + 1.0) % 2.0 - 1.0
        assert np.allclose(turns, turns[0], atol=1e-5) and abs(turns[0]) <= 0.05 + 1e-6
        for row in stack[:5 - k]:  # the older boxes moved sideways alike, their size kept
            assert row[1] == pytest.approx(0.47) and row[3] == pytest.approx(0.53)
            assert row[4:] == pytest.approx([0.3, 0.0, 0.0, 0.1])
    assert counts == {1, 2, 3, 4, 5}


def test_the_pid_label_of_a_lost_view_searches_the_way_it_turns_or_the_box_went() -> None:
    rng = np.random.default_rng(4)
    right = np.stack([_stack((0.80, 0.47, 0.95, 0.53))] * 200)
    for stack in lost_views(right, rng, yaw_step_at_limit=0.05, shift=0.0):
        pid = PidPolicy()
        yaw = pid.act(stack)[3]
        if stack[-2, 0] != NO_BOX:
            assert yaw > 0.9  # left by the right edge: turn right at once
        elif (stack[:-1, 0] != NO_BOX).any():
            assert yaw > 0  # the box still in the stack says where it went
        else:
            turn = (stack[-1, 7] - stack[-2, 7] + 1.0) % 2.0 - 1.0
            if abs(turn) > 1e-3:
                assert np.sign(yaw) == np.sign(turn)  # keep turning the way the heading turns
