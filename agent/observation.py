"""The paper's observation: 8 values per step, the last 5 steps stacked into a (5, 8) float32 array.

One step, ``<x_low, y_low, x_high, y_high, vx, vy, vz, yaw>``:

- Box (indices 0-3): the intruder's bounding box as fractions of the image, x to the right and y
  down from the top-left corner (so y_low is the top edge), each in [0, 1] after clipping to the
  image. When the intruder is not in view all four are ``NO_BOX = -1.0``: a value no real box takes
  (a zero box would be a real box in the top-left corner), easy for a network to separate.
- Velocities (4-6): the chaser's own velocity in its heading frame (forward, right, down; see
  ``agent.kinematics``), each divided by the matching ``ActionScale`` limit (forward_mps,
  lateral_mps, vertical_mps) so 1.0 means "moving at the command limit", and clipped to
  [-VELOCITY_CLIP, VELOCITY_CLIP] (wind or a chase can push past the limit).
- Yaw (7): heading relative to the heading at the episode's reset, wrapped to [-pi, pi) and divided
  by pi, so in [-1, 1). Relative, because the absolute compass heading carries no information about
  the chase and would differ between the simulator and a real field. (sin/cos would need 9 values.)

Stacking: row 0 is the oldest step, row 4 the newest. On reset every row is filled with the first
step (no fake zero rows that would look like a box in the corner or a sudden stop). The paper writes
the state as "8 x 5"; we keep (history, 8) and the networks flatten it to 40.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from agent.action import ActionScale
from agent.kinematics import ned_to_body, wrap_pi

STEP_SIZE = 8
HISTORY = 5
NO_BOX = -1.0
VELOCITY_CLIP = 2.0

Box = tuple[float, float, float, float]  # normalised (x_low, y_low, x_high, y_high)


def normalise_box(box_px: Sequence[float] | None, width: float, height: float) -> Box | None:
    """Pixel box (x0, y0, x1, y1) -> normalised box clipped to the image; None if empty or missing."""
    if box_px is None:
        return None
    x0, y0, x1, y1 = (float(v) for v in box_px)
    if not all(math.isfinite(v) for v in (x0, y0, x1, y1)):
        return None
    return clip_box((x0 / width, y0 / height, x1 / width, y1 / height))


def clip_box(box: Sequence[float] | None) -> Box | None:
    """Clip a normalised box to [0, 1]; None when nothing of it is left inside the image."""
    if box is None:
        return None
    x0, x1 = sorted((float(box[0]), float(box[2])))
    y0, y1 = sorted((float(box[1]), float(box[3])))
    x0, x1 = min(max(x0, 0.0), 1.0), min(max(x1, 0.0), 1.0)
    y0, y1 = min(max(y0, 0.0), 1.0), min(max(y1, 0.0), 1.0)
    if x1 <= x0 or y1 <= y0:
        return None
    return (x0, y0, x1, y1)


def box_centre(box: Box) -> tuple[float, float]:
    return (0.5 * (box[0] + box[2]), 0.5 * (box[1] + box[3]))


def box_perimeter(box: Box) -> float:
    """The paper's Pi(E, FoV(D)) = 2 * ((x_high - x_low) + (y_high - y_low)), normalised units (0..4)."""
    return 2.0 * ((box[2] - box[0]) + (box[3] - box[1]))


def encode_step(box: Box | None, velocity_body: Sequence[float], yaw_relative: float, scale: ActionScale) -> np.ndarray:
    """One 8-value step. ``velocity_body`` is (forward, right, down) m/s; ``yaw_relative`` in rad."""
    out = np.empty(STEP_SIZE, dtype=np.float32)
    clipped = clip_box(box)
    out[0:4] = NO_BOX if clipped is None else clipped
    limits = np.array([scale.forward_mps, scale.lateral_mps, scale.vertical_mps])
    vel = np.asarray(velocity_body, dtype=np.float64).reshape(3)
    vel = np.where(np.isfinite(vel), vel, 0.0)  # a telemetry glitch must not poison the network
    out[4:7] = np.clip(vel / limits, -VELOCITY_CLIP, VELOCITY_CLIP)
    out[7] = wrap_pi(yaw_relative) / math.pi
    return out


def decode_box(step: np.ndarray) -> Box | None:
    """The box of one encoded step, or None when the step says "not in view"."""
    x0, y0, x1, y1 = (float(v) for v in step[0:4])
    if x0 < 0.0 or x1 <= x0 or y1 <= y0:
        return None
    return (x0, y0, x1, y1)


def newest_earlier_box(rows: np.ndarray) -> Box | None:
    """The newest box of a (history, STEP_SIZE) stack before its newest step (where a box that is
    gone now was last seen), or None when none of them has one."""
    for row in rows[-2::-1]:
        box = decode_box(row)
        if box is not None:
            return box
    return None


def observation_bounds(history: int = HISTORY) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) arrays of shape (history, 8) for a gymnasium Box space."""
    low = np.array([NO_BOX] * 4 + [-VELOCITY_CLIP] * 3 + [-1.0], dtype=np.float32)
    high = np.array([1.0] * 4 + [VELOCITY_CLIP] * 3 + [1.0], dtype=np.float32)
    return np.tile(low, (history, 1)), np.tile(high, (history, 1))


class ObservationStacker:
    """Keeps the last ``history`` steps; ``reset`` fills every row with the first step."""

    def __init__(self, history: int = HISTORY, step_size: int = STEP_SIZE) -> None:
        if history < 1:
            raise ValueError("history must be >= 1")
        self._stack = np.zeros((history, step_size), dtype=np.float32)

    def reset(self, step: np.ndarray) -> np.ndarray:
        self._stack[:] = np.asarray(step, dtype=np.float32)
        return self.stack

    def push(self, step: np.ndarray) -> np.ndarray:
        self._stack[:-1] = self._stack[1:]
        self._stack[-1] = np.asarray(step, dtype=np.float32)
        return self.stack

    @property
    def stack(self) -> np.ndarray:
        """A copy (callers keep it in replay buffers; it must not change under them)."""
        return self._stack.copy()


class ObservationBuilder:
    """From raw telemetry (normalised box, NED velocity, yaw) to the stacked observation.

    Remembers the heading at ``reset`` for the relative-yaw component.
    """

    def __init__(self, scale: ActionScale, history: int = HISTORY) -> None:
        self.scale = scale
        self._stacker = ObservationStacker(history)
        self._yaw0 = 0.0

    def encode(self, box: Box | None, velocity_ned: Sequence[float], yaw: float) -> np.ndarray:
        return encode_step(box, ned_to_body(velocity_ned, yaw), yaw - self._yaw0, self.scale)

    def reset(self, box: Box | None, velocity_ned: Sequence[float], yaw: float) -> np.ndarray:
        self._yaw0 = float(yaw)
        return self._stacker.reset(self.encode(box, velocity_ned, yaw))

    def step(self, box: Box | None, velocity_ned: Sequence[float], yaw: float) -> np.ndarray:
        return self._stacker.push(self.encode(box, velocity_ned, yaw))
