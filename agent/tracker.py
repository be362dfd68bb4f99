"""The camera's onboard tracker: CAMERA_TRACKING_IMAGE_STATUS -> the intruder's normalised box.

Smart gimbal cameras (and our simulated camera, compid 100 on sysid 1) report the tracked target as
CAMERA_TRACKING_IMAGE_STATUS (275): coordinates normalised to 0..1 (x: 0 = left, y: 0 = top), NaN
when unknown. This module turns that into the box format the detector path ends in: a normalised
``(x_low, y_low, x_high, y_high)`` float tuple, or None when nothing is tracked.

Rules:
- tracking_status must have ACTIVE (1) or COASTING (8); IDLE (0) or ERROR (2) means no target.
- RECTANGLE mode uses rec_top_* / rec_bottom_*; POINT mode makes a square of ``radius`` about
  point_x/point_y (radius is normalised to the image width, as the field's definition says).
- Any NaN/inf in the fields used, or a box with no area after clipping to 0..1, means no target.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from agent.frames import CAMERA_COMPID

Box = tuple[float, float, float, float]

STATUS_ACTIVE = 1  # CAMERA_TRACKING_STATUS_FLAGS_ACTIVE
STATUS_ERROR = 2
STATUS_COASTING = 8
MODE_POINT = 1  # CAMERA_TRACKING_MODE_POINT
MODE_RECTANGLE = 2


@dataclass(frozen=True, slots=True)
class TrackedBox:
    """One tracker report: ``box`` normalised (or None), whether the tracker is coasting."""

    box: Box | None
    coasting: bool = False
    status: int = 0


def box_from_status(msg: Any, aspect: float = 4.0 / 3.0) -> TrackedBox:
    """Decode one CAMERA_TRACKING_IMAGE_STATUS. ``aspect`` = width/height, for POINT mode's radius."""
    status = int(msg.tracking_status)
    coasting = bool(status & STATUS_COASTING)
    if not status & (STATUS_ACTIVE | STATUS_COASTING) or status & STATUS_ERROR:
        return TrackedBox(None, coasting, status)
    mode = int(msg.tracking_mode)
    if mode == MODE_RECTANGLE:
        raw = (msg.rec_top_x, msg.rec_top_y, msg.rec_bottom_x, msg.rec_bottom_y)
    elif mode == MODE_POINT:
        px, py, r = float(msg.point_x), float(msg.point_y), float(msg.radius)
        raw = (px - r, py - r * aspect, px + r, py + r * aspect)
    else:
        return TrackedBox(None, coasting, status)
    vals = [float(v) for v in raw]
    if not all(math.isfinite(v) for v in vals):
        return TrackedBox(None, coasting, status)
    x0, x1 = sorted((min(max(vals[0], 0.0), 1.0), min(max(vals[2], 0.0), 1.0)))
    y0, y1 = sorted((min(max(vals[1], 0.0), 1.0), min(max(vals[3], 0.0), 1.0)))
    if x1 <= x0 or y1 <= y0:
        return TrackedBox(None, coasting, status)
    return TrackedBox((x0, y0, x1, y1), coasting, status)


class TrackerReader:
    """Keeps the latest tracker report from one camera; feed it every MAVLink message."""

    def __init__(self, camera_sysid: int | None = 1, camera_compid: int | None = CAMERA_COMPID,
                 aspect: float = 4.0 / 3.0) -> None:
        self.camera_sysid = camera_sysid
        self.camera_compid = camera_compid
        self.aspect = aspect
        self.latest: TrackedBox | None = None
        self.count = 0

    def handle(self, msg: Any) -> TrackedBox | None:
        if msg.get_type() != "CAMERA_TRACKING_IMAGE_STATUS":
            return None
        if self.camera_sysid is not None and msg.get_srcSystem() != self.camera_sysid:
            return None
        if self.camera_compid is not None and msg.get_srcComponent() != self.camera_compid:
            return None
        self.latest = box_from_status(msg, self.aspect)
        self.count += 1
        return self.latest

    def reset(self) -> None:
        self.latest = None
