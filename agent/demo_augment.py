"""Made-up views for behaviour cloning: demonstration states seen nearer, or with the intruder lost.

The PID demonstrator seldom lets the intruder come near, so its demonstrations hold few states with
a big box, and a clone of it extrapolates there: the policy shipped 2026-12-13 to 17 commanded about
zero forward speed for a centred box 10-30 % of the image wide, where the PID backs off at 15-90 %
of the limit. In the vision chase that showed as close passes (the intruder turning back along the
line of sight and flying into the chaser: 11 of 38 lost episodes of ``--seed 2026`` 1-100), in
tracker mode as collision steps in 14 % of the episodes (the PID 2.5 %).

``closer_views`` makes such states from the recorded ones: every box of a stack is scaled about its
own centre by one factor per stack (log-uniform), as if the same flight happened nearer, then the
whole stack's boxes are moved by one random offset (the chaser keeps the intruder centred, so
without it a big box would only ever be seen in the middle, and a close fly-by puts it at the
edge), and clipped to the image. The caller labels them with the demonstrator (the PID is a function of the stack, so
its label for a made-up stack is what it would have done there).

``lost_views`` makes the states of a search: the newest 1-5 steps of a stack lose their box (the
older boxes moved by one random offset, so the box is lost near a side as well as mid-image), and
the heading turns at one random rate through those steps. The PID's search is a function of them
(the side the last box was on, the rate the heading turns at), but its demonstrations hold few
searches: once the box had left the stack, the policy shipped 2026-12-18 turned clockwise (+0.27
of the limit) for a heading turning anticlockwise at 0.2 of it (tests/test_policy_shipped.py).
"""

from __future__ import annotations

import numpy as np

from agent.observation import NO_BOX, STEP_SIZE, clip_box

YAW_INDEX = 7  # heading relative to the reset's, in units of pi


def closer_views(obs: np.ndarray, rng: np.random.Generator, scale_range: tuple[float, float] = (1.3, 5.0),
                 shift: tuple[float, float] = (0.35, 0.25)) -> np.ndarray:
    """(N, history, 8) stacks -> the stacks whose newest step holds a box, every box scaled up and
    the stack's boxes moved by one offset drawn uniformly within +-``shift`` (x, y image fractions).

    Velocities and yaw are kept. A box scaled off the image becomes NO_BOX in that step; stacks
    whose newest box would vanish so are dropped.
    """
    lo, hi = scale_range
    if not 1.0 <= lo <= hi:
        raise ValueError(f"scale_range must satisfy 1 <= low <= high, got {scale_range}")
    stacks = np.asarray(obs, dtype=np.float32).reshape(len(obs), -1, STEP_SIZE)
    with_box = stacks[:, -1, 0] != NO_BOX
    out = stacks[with_box].copy()
    scales = np.exp(rng.uniform(np.log(lo), np.log(hi), size=len(out)))
    offsets = rng.uniform(-1.0, 1.0, size=(len(out), 2)) * np.asarray(shift, dtype=np.float64)
    keep = np.ones(len(out), dtype=bool)
    for i, (s, (dx, dy)) in enumerate(zip(scales, offsets)):
        for row in out[i]:
            if row[0] == NO_BOX:
                continue
            cx, cy = 0.5 * (row[0] + row[2]) + dx, 0.5 * (row[1] + row[3]) + dy
            hw, hh = 0.5 * s * (row[2] - row[0]), 0.5 * s * (row[3] - row[1])
            box = clip_box((cx - hw, cy - hh, cx + hw, cy + hh))
            row[0:4] = NO_BOX if box is None else box
        keep[i] = out[i, -1, 0] != NO_BOX
    return out[keep]


def lost_views(obs: np.ndarray, rng: np.random.Generator, yaw_step_at_limit: float = 0.05,
               shift: float = 0.45) -> np.ndarray:
    """(N, history, 8) stacks -> stacks whose newest 1..history steps have lost the box.

    Per stack: k newest steps (uniform in 1..history) become NO_BOX, the boxes left in the older
    steps are moved by one x offset within +-``shift`` (and clipped), and the heading turns through
    the k steps at one rate drawn uniformly within +-1 of the limit (``yaw_step_at_limit``: the
    heading change per step at the limit, units of pi; 0.05 = 90 deg/s over 0.1 s). Velocities are
    kept from the newest step with a box.
    """
    stacks = np.asarray(obs, dtype=np.float32).reshape(len(obs), -1, STEP_SIZE)
    out = stacks[stacks[:, -1, 0] != NO_BOX].copy()
    history = out.shape[1]
    lost = rng.integers(1, history + 1, size=len(out))
    rates = rng.uniform(-1.0, 1.0, size=len(out)) * yaw_step_at_limit
    offsets = rng.uniform(-shift, shift, size=len(out))
    for stack, k, rate, dx in zip(out, lost, rates, offsets):
        first_lost = history - k
        for row in stack[:first_lost]:
            if row[0] != NO_BOX:
                box = clip_box((row[0] + dx, row[1], row[2] + dx, row[3]))
                row[0:4] = NO_BOX if box is None else box
        kept = stack[first_lost - 1] if first_lost > 0 else stack[-1].copy()
        for j, row in enumerate(stack[first_lost:], start=1):
            row[:] = kept
            row[0:4] = NO_BOX
            row[YAW_INDEX] = (kept[YAW_INDEX] + rate * j + 1.0) % 2.0 - 1.0
    return out
