"""Hold a distant intruder above the image centre, so the camera sees it against the sky.

The policies centre the box. In forward flight the nose, and the body-fixed camera with it, points
5-10 deg down, so a centred intruder is below the chaser: in the vision chase (``chase eval
--source vision --seed 2026``, episodes 1-60) the line of sight ran a median 4 deg downwards and
only 8 % of the steps 5 deg or more upwards. The detector then sees a dark drone against grass,
forest and road, where it misses most (agent/vision/MODEL_CARD.md: level views recall 0.65-0.81,
against the sky 0.97), and those misses were half of the episodes lost.

``AimOffset`` wraps a policy (``reset()``, ``act(stack)``) and moves every box of the observation
stack down by ``offset(perimeter)`` image heights before the policy reads it, so the policy, still
centring what it sees, holds the real box ``offset`` above the centre: the chaser flies below the
intruder. The offset is ``far_offset`` for a small box (``far_perimeter`` and less: the Iris-like
intruder ~10 m away and farther, at any image size of the 90 deg camera) and falls linearly to 0 at
``near_perimeter`` (~3.5 m): near, where the detector finds the intruder against any background,
the two are kept level, because an intruder held above a close chaser passes over it and leaves by
the top of the view (a camera tilted up instead, ``--camera-pitch 15``, had exactly that: fewer
misses, more close passes lost). Velocities, yaw and steps without a box are passed through; the
policy's action is returned unchanged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from agent.observation import STEP_SIZE, box_perimeter, decode_box
from agent.policy_layer import PolicyLayer


@dataclass(frozen=True)
class AimOffsetConfig:
    far_offset: float = 0.1  # image heights the far box is held above the centre (0.1: ~8.5 deg at 74 deg)
    far_perimeter: float = 0.1  # boxes this small and smaller get the whole offset
    near_perimeter: float = 0.3  # boxes this large and larger get none

    def __post_init__(self) -> None:
        for name in ("far_offset", "far_perimeter", "near_perimeter"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"AimOffsetConfig.{name} must be finite and >= 0, got {value!r}")
        if self.far_offset >= 0.5:
            raise ValueError(f"AimOffsetConfig.far_offset must be below 0.5 (half the image), got {self.far_offset!r}")
        if self.near_perimeter <= self.far_perimeter:
            raise ValueError("AimOffsetConfig.near_perimeter must exceed far_perimeter, got "
                             f"{self.near_perimeter!r} <= {self.far_perimeter!r}")

    def offset(self, perimeter: float) -> float:
        """Image heights to hold a box of this perimeter above the centre."""
        share = (self.near_perimeter - perimeter) / (self.near_perimeter - self.far_perimeter)
        return self.far_offset * min(1.0, max(0.0, share))


def shifted_stack(obs_stack: np.ndarray, config: AimOffsetConfig) -> np.ndarray:
    """The stack with every box moved down by its offset (clipped to the image); a copy."""
    rows = np.array(obs_stack, dtype=np.float32, copy=True).reshape(-1, STEP_SIZE)
    for row in rows:
        box = decode_box(row)
        if box is None:
            continue
        dy = config.offset(box_perimeter(box))
        row[1] = min(box[1] + dy, 1.0)
        row[3] = min(box[3] + dy, 1.0)
        if row[3] <= row[1]:  # pushed wholly off the bottom: keep a sliver on the edge, not "no box"
            row[1] = np.nextafter(np.float32(1.0), np.float32(0.0))
    return rows.reshape(np.shape(obs_stack))


class AimOffset(PolicyLayer):
    """``policy`` reading boxes moved down by ``config.offset``: it holds them above the centre."""

    def __init__(self, policy: Any, config: AimOffsetConfig | None = None) -> None:
        super().__init__(policy)
        self.config = config or AimOffsetConfig()

    def act(self, obs_stack: np.ndarray) -> np.ndarray:
        return self.policy.act(shifted_stack(obs_stack, self.config))
