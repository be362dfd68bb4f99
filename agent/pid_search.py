"""The PID's search for any policy: once the intruder has left the view, fly ``agent.pid.PidPolicy``.

Every loss of the shipped policy in tracker mode is a close pass: the intruder leaves the view
near the chaser, and what follows is a search. The policy, a fine-tuned clone of the PID, met few
such states in training; the PID's search is written out (``agent/pid.py``: turn towards the side
the box left by, or hold the heading and climb / descend after one that left by the top / bottom).
The step log of the policy's loss on endurance seed 1002 (the intruder passed 1.5 m away and left
by the top left corner) shows it: its yaw command after the loss went -0.35, +0.46, -0.18 over 25
steps, never a committed turn, where the PID turns left at full rate.

Endurance (``missions/paper_endurance.yaml``, tracker mode, 2026-12-21): the shipped policy flew all
30 000 steps on seed 1000 only of 1000-1005; with the PID searching for it (``SEARCH_MEMORY``
on), all six (docs/policy.md, "The PID searching for the policy").

``PidSearch`` wraps a policy (``reset()``, ``act(stack)``): while the newest step of the stack has
a box the wrapped policy acts; on a step without one, the PID's action is flown if the intruder
left the view (the newest box still in the stack reached within ``exit_margin`` of an image edge,
or its last step's motion carries it there by the next step).
A box lost mid-image after a steady track (the detector missed, a crown hid the intruder) is left
to the policy for ``mid_image_steps`` (or, ``mid_image_hold="coast"``, the PID servos on the box
where it was last seen): the intruder is still about where the box was, and the PID's search would
turn away from it at once. After that, or with no box seen since the episode began, the PID
searches. The PID sees every step (its last side, last forward command and PID states
follow the chase), so its search starts from what the chase was doing. The policy is unchanged: a
run-time option (``--search pid``).

The mid-image hold (2026-12-24): before it, a loss mid-image went to the PID once the box had left
the 5-step stack (0.5 s). On the vision path that spun the chaser away from intruders the detector
had only missed (episode 159 of ``--seed 2026``: the box lost at 12 m, 12 deg right of the axis;
the PID turned at full rate and swept the intruder out of the view, where the policy alone kept it).
Coasting on the last box rather than handing the hold to the policy (2026-12-24, twenty-fourth
session): in the vision endurance run of seed 1000 the detector missed a centred intruder at 8.7 m
(step 9 994), the policy flew the hold with a full-rate left turn (yaw -0.56, -0.85, -0.95), the
intruder drifted out of the right edge, and the run lost it by the truth; a servo on the last box
(cx 0.47) would have turned at -0.04. Over 200 vision episodes the coast tracked 2 fewer (HOLDS,
below), so the policy keeps the hold by default.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from agent.observation import STEP_SIZE, decode_box
from agent.pid import PidGains, PidPolicy
from agent.policy_layer import PolicyLayer

# The searching PID's settings for --search pid, over the PID's defaults (``--pid-gain`` still wins):
# its memory, which a policy cloned from the PID cannot have (agent/pid.py, PidGains). Measured
# 2026-12-21, tracker mode, endurance (missions/paper_endurance.yaml): the plain PID search lost seed
# 1001 at step 2 820 (it turned away 0.5 s after the intruder climbed out of the top at 5 m, when it
# was about to come back into view; held 15 steps it did) and seed 1003 at 20 745 (its turn flipped
# 22 times in the last 45 steps; kept, none).
SEARCH_MEMORY = {"vertical_exit_hold_steps": 15, "search_keep_direction": True}
EXIT_MARGIN = 0.1  # a box whose edge came this near an image border (image fractions) left the view
MID_IMAGE_STEPS = 20  # steps a steady box lost mid-image is held before the PID searches (2 s)
STEADY_BOXES = 3  # boxes in the stack before a loss that make it a track lost, not a flicker
# What flies a steady track lost mid-image for mid_image_steps: "policy" the wrapped policy, or
# "coast" the PID servoing on the last box seen. Measured 2026-12-24 (vision, --seed 2026 151-350,
# by the truth): coast 188/200 against the policy's 190 (3 / 5, sign p = 0.73; truly in view -0.6
# points, se 0.3); tracker 1-200 195 against 196. Kept as an option, not the default.
HOLDS = ("policy", "coast")


class PidSearch(PolicyLayer):
    """``policy`` while the intruder is in view, the PID once it has left the view."""

    def __init__(self, policy: Any, gains: PidGains | None = None, exit_margin: float = EXIT_MARGIN,
                 mid_image_steps: int = MID_IMAGE_STEPS, mid_image_hold: str = "policy") -> None:
        super().__init__(policy)
        if mid_image_steps < 0:
            raise ValueError(f"mid_image_steps must be >= 0, got {mid_image_steps}")
        if mid_image_hold not in HOLDS:
            raise ValueError(f"mid_image_hold must be one of {HOLDS}, got {mid_image_hold!r}")
        self.pid = PidPolicy(gains)
        self._coaster = PidPolicy(gains)  # servos on the last box seen; its memory is never read
        self.exit_margin = exit_margin
        self.mid_image_steps = mid_image_steps
        self.mid_image_hold = mid_image_hold
        self.search_steps = 0  # steps the PID's search was flown (this episode)
        self.coast_steps = 0  # steps flown on the last box seen, a steady track lost mid-image (this episode)
        self._lost_mid_image = False  # this loss: a steady track's box vanished away from the edges
        self._last_box: tuple[float, float, float, float] | None = None  # this loss: where it was seen last

    def reset(self) -> None:
        super().reset()
        self.pid.reset()
        self._coaster.reset()
        self.search_steps = 0
        self.coast_steps = 0
        self._lost_mid_image = False
        self._last_box = None

    def act(self, obs_stack: np.ndarray) -> np.ndarray:
        searching = self.pid.act(obs_stack)  # every step: the PID's memory follows the chase
        rows = np.asarray(obs_stack, dtype=np.float32).reshape(-1, STEP_SIZE)
        if self._searching(rows):
            self.search_steps += 1
            return np.asarray(searching, dtype=np.float32)
        if self.pid.lost_steps and self._lost_mid_image and self.mid_image_hold == "coast":
            self.coast_steps += 1
            coasted = rows.copy()
            coasted[-1, 0:4] = self._last_box
            return np.asarray(self._coaster.act(coasted), dtype=np.float32)
        return np.asarray(self.policy.act(obs_stack), dtype=np.float32)

    def _searching(self, rows: np.ndarray) -> bool:
        """No box now, and it left the view by an edge, or it vanished mid-image more than
        ``mid_image_steps`` ago, or none has been seen. Called after the PID has seen this stack, so
        its ``lost_steps`` counts this step."""
        lost_steps = self.pid.lost_steps
        if lost_steps == 0:
            return False
        earlier = [decode_box(row) for row in rows[:-1]]  # each row decoded once per step
        seen = [i for i, box in enumerate(earlier) if box is not None]
        leaving = self._leaving(earlier, seen[-1]) if seen else None
        if lost_steps == 1:
            self._lost_mid_image = len(seen) >= STEADY_BOXES and leaving is False
            self._last_box = earlier[seen[-1]] if seen else None
        if self._lost_mid_image:
            return lost_steps > self.mid_image_steps
        return leaving is not False

    def _leaving(self, earlier: list, newest: int) -> bool:
        """Whether the newest earlier box (``earlier[newest]``) left the view: at an edge, or where
        its step's motion carries it to one by the next step (a close pass: an intruder passing 1.5 m
        above moved its flat box up 0.11 of the image per step and was gone from mid-image one step
        later, tracker episode 70 of ``--seed 2026``)."""
        box = earlier[newest]
        if self._at_edge(box):
            return True
        before = earlier[newest - 1] if newest > 0 else None
        if before is None:
            return False
        ahead = tuple(2.0 * b - a for a, b in zip(before, box))
        return self._at_edge(ahead)

    def _at_edge(self, box: tuple[float, ...]) -> bool:
        return min(box[0], box[1], 1.0 - box[2], 1.0 - box[3]) < self.exit_margin
