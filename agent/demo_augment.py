"""Close-range views for behaviour cloning: demonstration states with the intruder's box enlarged.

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
"""

from __future__ import annotations

import numpy as np

from agent.observation import NO_BOX, STEP_SIZE, clip_box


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
