"""The paper's reward R = R_align + R_track + P, with its ranges, and the episode's end conditions.

Boxes are normalised image boxes ``(x_low, y_low, x_high, y_high)`` in [0, 1] (``agent.observation``).
Both shaped terms use one "flat-top" map of a normalised error x in [0, 1]:

    shape(x) = r_max - (r_max - r_min) * max(min(x, 1), x_floor) ** p      (r_max 5, r_min -100)

so they lie in [-100, 5): -100 at the worst error, approaching (never reaching, thanks to the floor
x_floor = 1e-3) +5 at zero error. p = 2 by default: a quadratic bowl, near +5 over the well-tracked
region and steep only near the extremes. Why not linear: with the paper's ranges almost every in-view
step would be negative, while an out-of-view step is worth 0, so losing the intruder on purpose
(0 per step and one -200) would beat following it; with p = 2 a chaser holding the box within ~20 %
of the centre and near the target size earns positive reward every step.

- R_align (in view, else 0): x = |box centre - image centre| / sqrt(0.5), the Euclidean distance in
  image fractions (each axis by its own size) over the centre-to-corner distance: 0 at the centre,
  1 in a corner.
- R_track (box perimeter Pi > 0, else 0): the paper's perimeter Pi = 2 (w + h) in image fractions,
  compared in log ratio with a target perimeter Pi* (the box size at the wanted following distance;
  Pi is about proportional to 1 / distance, so the log ratio is the log of the distance ratio):
      x = ln(Pi* / Pi) / ln(far_ratio)    when the box is smaller than the target (too far),
      x = ln(Pi / Pi*) / ln(near_ratio)   when it is bigger (too close: back off, don't ram).
  Defaults: Pi* = 0.25 (about 3 m for a 0.5 x 0.2 m quad in a 90-degree 4:3 camera, see
  ``perimeter_at_distance``), far_ratio 8 (-100 at ~24 m), near_ratio 4 (-100 at ~0.75 m).
- P: -100 on every step whose true distance (ground truth) is <= 0.5 m (the episode goes on);
  -200 on the 50th consecutive step out of view, which ends the episode (terminated). Penalties that
  hold together add up. ``out_of_view_penalty`` (an extension, 0 = the paper) is charged on every
  out-of-view step.
- Episodes are truncated (not terminated: the learner bootstraps) after ``max_steps`` = 750 steps;
  a step that both terminates and reaches the limit is reported as terminated only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from agent.observation import Box, box_centre, box_perimeter

_CENTRE_TO_CORNER = math.sqrt(0.5)


@dataclass(frozen=True)
class RewardConfig:
    reward_max: float = 5.0  # supremum of R_align and R_track (never attained)
    reward_min: float = -100.0  # their value at the worst error
    align_power: float = 2.0
    track_power: float = 2.0
    error_floor: float = 1e-3  # keeps the shaped terms strictly below reward_max
    target_perimeter: float = 0.25  # normalised perimeter at the wanted following distance
    far_ratio: float = 8.0  # Pi*/Pi where R_track reaches reward_min (box too small: too far)
    near_ratio: float = 4.0  # Pi/Pi* where R_track reaches reward_min (box too big: too close)
    collision_distance_m: float = 0.5
    collision_penalty: float = -100.0
    lost_steps: int = 50
    lost_penalty: float = -200.0
    out_of_view_penalty: float = 0.0  # extension: per out-of-view step; the paper's value is 0
    max_steps: int = 750

    def __post_init__(self) -> None:
        if not self.reward_min < self.reward_max:
            raise ValueError("reward_min must be below reward_max")
        if self.target_perimeter <= 0 or self.far_ratio <= 1 or self.near_ratio <= 1:
            raise ValueError("target_perimeter must be > 0 and far_ratio, near_ratio > 1")
        if not 0 < self.error_floor < 1 or self.align_power <= 0 or self.track_power <= 0:
            raise ValueError("error_floor must be in (0, 1) and the powers > 0")
        if self.lost_steps < 1 or self.max_steps < 1:
            raise ValueError("lost_steps and max_steps must be >= 1")


def shape(error: float, power: float, cfg: RewardConfig) -> float:
    """Flat-top map of a normalised error in [0, 1] (clipped) into [reward_min, reward_max)."""
    x = max(min(float(error), 1.0), cfg.error_floor)
    return cfg.reward_max - (cfg.reward_max - cfg.reward_min) * x**power


def align_error(box: Box) -> float:
    """Distance of the box centre from the image centre: 0 at the centre, 1 in a corner."""
    cx, cy = box_centre(box)
    return math.hypot(cx - 0.5, cy - 0.5) / _CENTRE_TO_CORNER


def track_error(box: Box, cfg: RewardConfig) -> float:
    """Log-ratio size error of the box against the target perimeter: 0 at the target, 1 at a limit."""
    perimeter = box_perimeter(box)
    if perimeter <= 0:
        return 1.0
    log_ratio = math.log(perimeter / cfg.target_perimeter)
    if log_ratio < 0:
        return -log_ratio / math.log(cfg.far_ratio)
    return log_ratio / math.log(cfg.near_ratio)


def align_reward(box: Box | None, cfg: RewardConfig) -> float:
    return 0.0 if box is None else shape(align_error(box), cfg.align_power, cfg)


def track_reward(box: Box | None, cfg: RewardConfig) -> float:
    if box is None or box_perimeter(box) <= 0:
        return 0.0
    return shape(track_error(box, cfg), cfg.track_power, cfg)


def penalty(distance_m: float | None, steps_out_of_view: int, cfg: RewardConfig) -> float:
    """P for one step. ``distance_m`` None (no ground truth, e.g. a real flight) skips the collision term."""
    p = 0.0
    if distance_m is not None and distance_m <= cfg.collision_distance_m:
        p += cfg.collision_penalty
    if steps_out_of_view > 0:
        p += cfg.out_of_view_penalty
    if steps_out_of_view >= cfg.lost_steps:
        p += cfg.lost_penalty
    return p


@dataclass(frozen=True)
class RewardTerms:
    align: float
    track: float
    penalty: float
    collision: bool
    lost: bool

    @property
    def total(self) -> float:
        return self.align + self.track + self.penalty


def reward_terms(box: Box | None, distance_m: float | None, steps_out_of_view: int, cfg: RewardConfig) -> RewardTerms:
    """All components of one step's reward. ``steps_out_of_view`` counts this step (0 when in view)."""
    return RewardTerms(
        align=align_reward(box, cfg),
        track=track_reward(box, cfg),
        penalty=penalty(distance_m, steps_out_of_view, cfg),
        collision=distance_m is not None and distance_m <= cfg.collision_distance_m,
        lost=steps_out_of_view >= cfg.lost_steps,
    )


@dataclass(frozen=True)
class StepOutcome:
    terms: RewardTerms
    terminated: bool  # lost for lost_steps in a row: a true end, no bootstrapping
    truncated: bool  # reached max_steps: a time limit, bootstrap from the next state
    step: int  # 1-based index of this step in the episode
    steps_out_of_view: int


class EpisodeRewards:
    """Counts steps and consecutive out-of-view steps over one episode; the env calls it once a step."""

    def __init__(self, cfg: RewardConfig | None = None) -> None:
        self.cfg = cfg or RewardConfig()
        self.reset()

    def reset(self) -> None:
        self.step_count = 0
        self.steps_out_of_view = 0

    def step(self, box: Box | None, distance_m: float | None) -> StepOutcome:
        self.step_count += 1
        self.steps_out_of_view = 0 if box is not None else self.steps_out_of_view + 1
        terms = reward_terms(box, distance_m, self.steps_out_of_view, self.cfg)
        terminated = terms.lost
        truncated = not terminated and self.step_count >= self.cfg.max_steps
        return StepOutcome(terms, terminated, truncated, self.step_count, self.steps_out_of_view)


def perimeter_at_distance(
    distance_m: float,
    width_m: float = 0.5,
    height_m: float = 0.2,
    hfov_rad: float = math.radians(90.0),
    aspect: float = 4.0 / 3.0,
) -> float:
    """Normalised perimeter of a width x height target seen square-on at ``distance_m`` by a pinhole camera.

    For choosing ``RewardConfig.target_perimeter`` from a wanted following distance.
    """
    tan_h = math.tan(hfov_rad / 2.0)
    tan_v = tan_h / aspect
    return 2.0 * (width_m / (2.0 * distance_m * tan_h) + height_m / (2.0 * distance_m * tan_v))
