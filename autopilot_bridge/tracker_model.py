"""The simulated onboard tracker: ground-truth boxes turned into detector-like reports.

Smart gimbal cameras track on board and report CAMERA_TRACKING_IMAGE_STATUS. Ours derives the
report from the renderer's ground truth (a projection, no GL) and spoils it the way a good detector
is spoilt: centre and size jitter, misses (more likely for tiny or clipped boxes), and rare false
alarms. That lets training run without rendering, while evaluation uses the full render + detect path.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flightsim.render.truth import TruthBox


@dataclass(frozen=True, slots=True)
class TrackerModel:
    """Noise, miss and false-alarm model. The defaults are a good detector's, not the shipped one's:
    that misses ~12 % of in-view frames in a vision chase, in streaks (against the treeline), and
    holds false alarms for many frames (agent/vision/MODEL_CARD.md), so tracker mode is the
    optimistic proxy. Independent misses alone are not what hurts: the shipped policy and the PID
    still track 10/10 and 9/10 of ``chase eval --seed 2026`` episodes 1-10 at ``--tracker-miss 0.15``.

    miss_probability: chance a visible, well-sized target is not reported in a frame.
    small_box_px: boxes narrower than this (pixels) are missed with ``small_miss_probability``.
    min_box_px: boxes narrower than this are never reported (below any detector's reach).
    min_visible_fraction: a box clipped by the image edge to less than this is missed.
    false_alarm_probability: chance per frame of a spurious box when nothing true is reported.
    max_hidden_share: a target with more than this share of it behind the scene's tree crowns is
        missed (the caller measures the share: ``CameraComponentConfig.tracker_occlusion``).
    centre_sigma_px / size_sigma_fraction: Gaussian jitter on the centre and on width/height.
    """

    miss_probability: float = 0.02
    small_box_px: float = 4.0
    small_miss_probability: float = 0.3
    min_box_px: float = 1.5
    min_visible_fraction: float = 0.25
    false_alarm_probability: float = 0.002
    centre_sigma_px: float = 0.6
    size_sigma_fraction: float = 0.05
    max_hidden_share: float = 0.5

    def __post_init__(self) -> None:
        for name in ("miss_probability", "small_miss_probability", "false_alarm_probability",
                     "min_visible_fraction", "max_hidden_share"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise ValueError(f"TrackerModel.{name} must be within 0..1, got {v}")
        for name in ("small_box_px", "min_box_px", "centre_sigma_px", "size_sigma_fraction"):
            if getattr(self, name) < 0:
                raise ValueError(f"TrackerModel.{name} must be >= 0")


@dataclass(frozen=True, slots=True)
class TrackerReport:
    """What the tracker says about one frame: a normalised box (x0, y0, x1, y1) or None."""

    box: tuple[float, float, float, float] | None
    false_alarm: bool = False


def track(model: TrackerModel, truth: TruthBox, width: int, height: int, rng: np.random.Generator,
          hidden_share: float = 0.0) -> TrackerReport:
    """One frame's report; ``hidden_share``: how much of the target the scene hides (0: none, or not
    looked at). Draws a fixed number of random values per call, so a seed gives one sequence."""
    u_miss, u_fa = rng.random(2)
    noise = rng.standard_normal(4)
    fa = rng.random(3)
    if truth.in_view and truth.box_px is not None:
        x0, y0, x1, y1 = truth.box_px
        w, h = x1 - x0, y1 - y0
        miss_p = model.miss_probability
        if w < model.small_box_px:
            miss_p = max(miss_p, model.small_miss_probability)
        reported = (w >= model.min_box_px and truth.visible_fraction >= model.min_visible_fraction
                    and u_miss >= miss_p and not hidden_share > model.max_hidden_share)
        if reported:
            cx = (x0 + x1) / 2 + noise[0] * model.centre_sigma_px
            cy = (y0 + y1) / 2 + noise[1] * model.centre_sigma_px
            w *= max(0.2, 1.0 + noise[2] * model.size_sigma_fraction)
            h *= max(0.2, 1.0 + noise[3] * model.size_sigma_fraction)
            return TrackerReport(_normalised(cx, cy, w, h, width, height))
    if u_fa < model.false_alarm_probability:
        side = 3.0 + 20.0 * fa[2]
        return TrackerReport(_normalised(fa[0] * width, fa[1] * height, side, side, width, height), True)
    return TrackerReport(None)


def _normalised(cx: float, cy: float, w: float, h: float, width: int, height: int) -> tuple[float, float, float, float] | None:
    x0 = min(max((cx - w / 2) / width, 0.0), 1.0)
    x1 = min(max((cx + w / 2) / width, 0.0), 1.0)
    y0 = min(max((cy - h / 2) / height, 0.0), 1.0)
    y1 = min(max((cy + h / 2) / height, 0.0), 1.0)
    if x1 <= x0 or y1 <= y0:
        return None
    return (x0, y0, x1, y1)
