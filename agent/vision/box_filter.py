"""A constant-velocity Kalman filter on the intruder's box, the paper's "filtered" step.

State [cx, cy, w, h, vcx, vcy, vw, vh] in pixels and pixels per frame. It
- smooths detector jitter (measurement noise proportional to the box size: a 5 px box jitters by a
  fraction of a pixel, a 100 px one by several),
- bridges short misses by predicting ("coasting") for up to ``max_coast`` frames (``long_coast`` for a
  track matched ``long_coast_hits`` times: an intruder behind a tree crown), then drops the track;
  while coasting the size is held and the centre's velocity decays,
- rejects implausible jumps: a detection whose Mahalanobis distance to the prediction exceeds the
  gate, and whose centre is farther than ``gate_floor_px`` from the predicted one, is ignored
  (treated as a miss), so one false alarm elsewhere in the image does not yank the box; after the
  track is dropped the next detection starts a new one. The floor matters for small boxes: their
  covariance gate is a few pixels, and without it the filter coasted away from a 5 px intruder the
  chaser's own yaw had moved 20-40 px, while the detector still had it. The floor admits only a
  detection of about the track's size (and can widen while the track coasts: off by default),
- does not lock onto a false alarm: a track that has not yet been confirmed by a second matched
  detection (``confirm_hits``) is replaced at once by a detection outside its gate (measured in the
  vision chase: a first-frame false alarm on the grass held the box for 5 frames while the true
  detections were gated out),
- can take weak detections second (after ByteTrack's low-score association, Zhang et al. 2022):
  when no detection above the detector's threshold matches a confirmed track, one below it
  (``weak``, down to the caller's low threshold) inside the covariance gate steers the coasting
  track. It stays a coast: weak boxes never renew the track (the coast limit still ends it), start
  or replace one, and do not use the pixel floor. Both were measured worse: a weak match renewing
  the track held it on a weak-scoring tree for whole episodes, one taken through the floor pulled a
  coasting track onto clutter 20 px off. Even so the vision chase held the intruder less with weak
  boxes (agent/vision/MODEL_CARD.md), so the vision source passes none by default,
- can be told the camera's own rotation (``apply_warp`` before ``update``), so its velocity models
  the intruder's motion, not the chaser's yaw,
- can refuse, once confirmed, a detection of another size through the covariance gate as through
  the floor (``gate_size_ratio``), and let a challenger track, started on the detections outside
  the gate while the track coasts, replace it once matched ``takeover_hits`` frames running (a
  coasting track otherwise ignores the intruder detected elsewhere until its coast runs out).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, fields, replace

import numpy as np

from agent.vision.types import Box, Detection

_H = np.hstack([np.eye(4), np.zeros((4, 4))])


@dataclass(frozen=True)
class BoxFilterConfig:
    max_coast: int = 5  # frames predicted without a matched detection before the track is dropped
    gate_chi2: float = 16.0  # squared Mahalanobis gate on (cx, cy, w, h); chi2(4) 99.7 % ~ 16
    confirm_hits: int = 2  # matched detections (the first included) before an out-of-gate one is ignored
    # matched detections (the first included) before a track is reported at all, so a one-frame
    # false alarm, coasted for ``max_coast`` frames, never reaches the policy (the vision chase,
    # seed 2026 episodes 1-100: of the new boxes while the intruder was in view 140 were off it,
    # 38 of those for one control step). Off (1): at 2, episodes 1-60 tracked 32 by the truth
    # against 34, truly in view level (0.861 / 0.860); it removes the flickers, not the persistent
    # clutter the lost episodes turned to
    report_hits: int = 1
    meas_rel: float = 0.08  # measurement std as a fraction of the box size (plus meas_abs px)
    meas_abs: float = 0.5
    accel_rel: float = 0.02  # process (acceleration) std per frame, fraction of box size (plus accel_abs px)
    accel_abs: float = 0.5
    init_vel_std: float = 8.0  # px/frame: the velocity is unknown when a track starts
    min_size: float = 1.0
    # A detection whose centre is this near the predicted centre is in the gate whatever the
    # covariance says: a small box's Kalman gate is a few pixels, while a yawing chaser moves the
    # intruder 10-40 px a frame (90 deg/s at 15 fps is ~21 px at 320 px / 90 deg). Measured in the
    # vision chase (seed 2026 eps 1-10): 0 -> 40 px raised the truly-in-view share 64 -> 75 %.
    gate_floor_px: float = 40.0
    # ... but only for a detection of about the track's size (geometric mean of w and h within this
    # factor): the vision chase, seed 2026 episodes 23 and 29, had the intruder missed for one
    # frame and a 3 px clutter speck 20 px from it taken in its place (16 px), then coasted away
    # from the intruder's true detections. With floor_growth_per_miss the floor widens by that share
    # per coasted frame (up to floor_growth_max times). Off: in the chase (episodes 1-60) 0.5 held the
    # intruder less (34 of 60 tracked by the truth against 40 without; its own box 53 against 52).
    floor_size_ratio: float = 2.0
    floor_growth_per_miss: float = 0.0
    floor_growth_max: float = 3.0
    # A track that has been matched this often is an intruder, not a flicker: when it vanishes it
    # is most often behind a tree crown (the vision chase, seed 2026 episodes 1-60: 13 of 29 losses
    # began with the intruder hidden, `chase losses`), so it coasts up to ``long_coast`` frames.
    long_coast_hits: int = 15
    long_coast: int = 15
    # per frame while coasting: the centre's velocity decays (a miss says nothing about a turn);
    # the size's velocity is dropped at the first miss (extrapolated over a few frames it shrank a
    # 16 px box to nothing, which the policy read as "far away": full speed ahead)
    coast_velocity_decay: float = 0.9
    hold_size_when_coasting: bool = True
    # A confirmed track takes, through the covariance gate as through the floor, only a detection
    # of about its size (geometric mean within this factor; 0: any size). After a long coast the
    # covariance gate is wide: the vision chase, seed 2026 episode 18, had a 34 px intruder's track
    # take an 11 px speck 150 px away after 15 coasted frames, then hold it while the intruder was
    # detected every frame elsewhere.
    gate_size_ratio: float = 2.0
    # While the track coasts, detections outside its gate start a challenger track; one matched in
    # this many frames in a row (the track still unmatched) replaces it (0: off). The same episode
    # 18: the intruder was detected in 10 frames running while the track coasted on the speck.
    # Both together (against 0 / 0), shipped policy, episodes 1-60: tracked by the truth 39 against
    # 36, truly in view +3.4 points per episode (se 1.6), mean distance -2.1 m (se 1.0).
    takeover_hits: int = 3
    # Frames a tentative track (fewer than ``confirm_hits`` matched detections: as likely a false
    # alarm as the intruder) may coast before it is dropped; capped at ``max_coast``.
    tentative_coast: int = 5
    # A confirmed track whose last matched box was near (wider than ``exit_width`` of the image) or
    # touched an image edge (within ``exit_margin`` of it) and is then missed is the intruder passing
    # the chaser or leaving the view, not a miss mid-image: it coasts at most ``exit_coast`` frames
    # (``exit_width`` 0: off; needs the image size, ``update(image_size=)``). Why: the vision chase's
    # close passes (seed 2026, 151-350, level-box runs) were 5x as often lost as the onboard
    # tracker's (12-20 % of approaches within 2 m against 3 %), and in the step logs the long coast
    # held a ghost box for 9-21 control steps after the intruder had gone, carried inward by the
    # ego-motion warp while the chaser turned, so the policy's search began a second late and, from
    # a box that vanished mid-image, often towards the wrong side. The tracker's box just ends.
    exit_width: float = 0.0
    exit_margin: float = 0.02
    exit_coast: int = 2

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool):
                continue
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"BoxFilterConfig.{f.name} must be finite and >= 0, got {value!r}")
        for name in ("gate_chi2", "min_size"):
            if getattr(self, name) <= 0:
                raise ValueError(f"BoxFilterConfig.{name} must be > 0, got {getattr(self, name)!r}")
        for name in ("confirm_hits", "report_hits"):
            if getattr(self, name) < 1:
                raise ValueError(f"BoxFilterConfig.{name} must be >= 1, got {getattr(self, name)!r}")
        if self.coast_velocity_decay > 1:
            raise ValueError(f"BoxFilterConfig.coast_velocity_decay must be within 0..1, got {self.coast_velocity_decay!r}")
        if self.exit_width > 1 or self.exit_margin >= 0.5:
            raise ValueError(f"BoxFilterConfig.exit_width must be within 0..1 and exit_margin below 0.5, got "
                             f"{self.exit_width!r} / {self.exit_margin!r}")
        for name in ("floor_size_ratio", "gate_size_ratio"):
            if 0 < getattr(self, name) < 1:
                raise ValueError(f"BoxFilterConfig.{name} must be 0 (off) or >= 1, got {getattr(self, name)!r}")


@dataclass(frozen=True)
class FilteredBox:
    box_px: Box
    score: float  # the matched detection's score, decayed while coasting
    coasted: bool  # True when no strong detection was matched this frame (a weak one may have steered it)
    misses: int  # consecutive frames without a matched strong detection


class BoxFilter:
    def __init__(self, config: BoxFilterConfig | None = None):
        self.config = config or BoxFilterConfig()
        self.reset()

    def reset(self) -> None:
        self.x: np.ndarray | None = None
        self.P: np.ndarray | None = None
        self.misses = 0
        self.hits = 0  # matched detections of the current track, the one that started it included
        self.weak_matches = 0  # weak detections that steered the current track's coasts (not in ``hits``)
        self.score = 0.0
        self._challenger: BoxFilter | None = None  # a track on other detections while this one coasts
        self._exiting = False  # the last matched box was near or at an edge (BoxFilterConfig.exit_width)

    @property
    def active(self) -> bool:
        return self.x is not None

    # -- Kalman pieces -------------------------------------------------------------------------
    def _scale(self) -> float:
        return float(max(np.sqrt(max(self.x[2], 1.0) * max(self.x[3], 1.0)), self.config.min_size))

    def _R(self, size: float) -> np.ndarray:
        c = self.config
        s = c.meas_rel * size + c.meas_abs
        return np.diag([s * s, s * s, s * s, s * s])

    def _predict(self, dt: float) -> None:
        c = self.config
        F = np.eye(8)
        F[:4, 4:] = dt * np.eye(4)
        q = c.accel_rel * self._scale() + c.accel_abs
        # white-acceleration model, per axis: [[dt^4/4, dt^3/2], [dt^3/2, dt^2]] q^2
        G = np.vstack([0.5 * dt * dt * np.eye(4), dt * np.eye(4)])
        self.x = F @ self.x
        self.P = F @ self.P @ F.T + (G @ G.T) * q * q
        self.x[2:4] = np.maximum(self.x[2:4], self.config.min_size)

    def _mark_exit(self, image_size: tuple[float, float] | None) -> None:
        """Whether the box just matched would leave the view rather than be missed in it."""
        c = self.config
        if c.exit_width <= 0 or image_size is None:
            self._exiting = False
            return
        width, height = image_size
        cx, cy, w, h = self.x[:4]
        mx, my = c.exit_margin * width, c.exit_margin * height
        self._exiting = bool(w > c.exit_width * width or cx - w / 2 <= mx or cx + w / 2 >= width - mx
                             or cy - h / 2 <= my or cy + h / 2 >= height - my)

    def _start(self, det: Detection) -> None:
        z = _measurement(det)
        size = float(np.sqrt(max(z[2], 1.0) * max(z[3], 1.0)))
        self.x = np.concatenate([z, np.zeros(4)])
        self.P = np.zeros((8, 8))
        self.P[:4, :4] = self._R(size)
        self.P[4:, 4:] = np.eye(4) * self.config.init_vel_std**2
        self.misses = 0
        self.hits = 1
        self.weak_matches = 0
        self.score = det.score

    def mahalanobis2(self, det: Detection) -> float:
        """Squared distance of a detection from the current (predicted) box, in its covariance."""
        z = _measurement(det)
        S = _H @ self.P @ _H.T + self._R(self._scale())
        y = z - _H @ self.x
        return float(y @ np.linalg.solve(S, y))

    def _near(self, det: Detection) -> bool:
        """Inside the pixel floor: near the predicted centre (a floor that widens while the track
        coasts) and of about the track's size (a clutter speck next to a missed intruder is not it)."""
        c = self.config
        if c.gate_floor_px <= 0:
            return False
        cx, cy = det.center
        floor = c.gate_floor_px * min(1.0 + c.floor_growth_per_miss * self.misses, c.floor_growth_max)
        if math.hypot(cx - self.x[0], cy - self.x[1]) > floor:
            return False
        return self._size_consistent(det, c.floor_size_ratio)

    def _size_consistent(self, det: Detection, ratio: float) -> bool:
        if ratio <= 0:
            return True
        z = _measurement(det)
        size = math.sqrt(max(z[2], self.config.min_size) * max(z[3], self.config.min_size))
        return 1.0 / ratio <= size / self._scale() <= ratio

    def _correct(self, det: Detection, weak: bool = False) -> None:
        z = _measurement(det)
        S = _H @ self.P @ _H.T + self._R(self._scale())
        K = self.P @ _H.T @ np.linalg.inv(S)
        self.x = self.x + K @ (z - _H @ self.x)
        self.P = (np.eye(8) - K @ _H) @ self.P
        if weak:  # steers the coast; only a strong detection renews the track
            self.weak_matches += 1
        else:
            self.misses = 0
            self.hits += 1
        self.score = det.score

    def _gated(self, dets: list[Detection], floor: bool = True) -> Detection | None:
        """The detection nearest the prediction among those in the gate (or, with ``floor``, the
        pixel floor), or None."""
        c = self.config
        if c.gate_size_ratio > 0 and self.hits >= c.confirm_hits:
            dets = [d for d in dets if self._size_consistent(d, c.gate_size_ratio)]
        gated = [(self.mahalanobis2(d), d) for d in dets]
        gated = [(m, d) for m, d in gated if m <= c.gate_chi2 or (floor and self._near(d))]
        return min(gated, key=lambda md: md[0])[1] if gated else None

    # -- public --------------------------------------------------------------------------------
    def apply_warp(self, warp: Callable[[float, float], tuple[float, float] | None]) -> None:
        """Move the track's centre by the camera's own motion since the last frame
        (``agent.vision.ego_motion.PixelWarp``); a centre carried behind the camera drops the track."""
        if self.x is None:
            return
        moved = warp(float(self.x[0]), float(self.x[1]))
        if moved is None or not all(math.isfinite(v) for v in moved):
            self.reset()
            return
        self.x[0], self.x[1] = moved

    def predicted_box(self, dt: float = 1.0) -> Box | None:
        """Where the track expects the box ``dt`` frames on (the state is left as it is)."""
        if self.x is None:
            return None
        cx, cy, w, h = self.x[:4] + dt * self.x[4:8]
        w, h = max(w, self.config.min_size), max(h, self.config.min_size)
        return (float(cx - w / 2), float(cy - h / 2), float(cx + w / 2), float(cy + h / 2))

    def update(self, detections: list[Detection] | Detection | None, dt: float = 1.0,
               weak: list[Detection] | None = None,
               image_size: tuple[float, float] | None = None) -> FilteredBox | None:
        """Feed one frame's detections (any number, or None) and, optionally, the frame's weak ones
        (below the detector's threshold: they only steer a coasting confirmed track) and the image's
        (width, height) in the detections' pixels (for the exit rule); return the filtered box or None."""
        if isinstance(detections, Detection):
            dets = [detections]
        else:
            dets = list(detections or [])
        if self.x is None:
            return self._start_on_best(dets, image_size) if dets else None
        self._predict(dt)
        matched = self._gated(dets)
        if matched is not None:
            self._correct(matched)
            self._mark_exit(image_size)
            self._challenger = None
            return self._reported(coasted=False)
        if dets and self.hits < self.config.confirm_hits:
            # an unconfirmed track (one detection so far) is as likely the false alarm: follow the new one
            return self._start_on_best(dets, image_size)
        if self._challenger_took_over(dets, dt):
            self._mark_exit(image_size)
            return self._reported(coasted=False)
        self.misses += 1
        if self.misses > self._coast_limit():
            self.reset()
            # the old track is gone: the best detection now starts a new one
            return self._start_on_best(dets, image_size) if dets else None
        if weak and self.hits >= self.config.confirm_hits:
            matched = self._gated(list(weak), floor=False)
            if matched is not None:
                self._correct(matched, weak=True)
                return self._reported(coasted=True)
        self.score *= 0.8
        self.x[4:6] *= self.config.coast_velocity_decay ** dt
        if self.config.hold_size_when_coasting:
            self.x[6:8] = 0.0
        return self._reported(coasted=True)

    def _challenger_took_over(self, dets: list[Detection], dt: float) -> bool:
        """Feed this frame's (unmatched) detections to the challenger track; True when it has been
        matched ``takeover_hits`` frames running and has become this track."""
        c = self.config
        if c.takeover_hits <= 0:
            return False
        if self._challenger is None:
            if not dets:
                return False
            self._challenger = BoxFilter(_challenger_config(c))
        challenger = self._challenger
        challenger.update(dets, dt=dt)
        if not challenger.active or challenger.misses > 0:
            self._challenger = None  # a challenger must be matched every frame
            return False
        if challenger.hits < c.takeover_hits:
            return False
        self.x, self.P = challenger.x.copy(), challenger.P.copy()
        self.hits, self.misses, self.weak_matches, self.score = challenger.hits, 0, 0, challenger.score
        self._challenger = None
        return True

    def _coast_limit(self) -> int:
        c = self.config
        if self.hits < c.confirm_hits:
            return min(c.max_coast, c.tentative_coast)
        limit = max(c.max_coast, c.long_coast) if self.hits >= c.long_coast_hits else c.max_coast
        return min(limit, c.exit_coast) if self._exiting else limit

    def _start_on_best(self, dets: list[Detection], image_size: tuple[float, float] | None = None) -> FilteredBox | None:
        self._start(max(dets, key=lambda d: d.score))
        self._mark_exit(image_size)
        return self._reported(coasted=False)

    def _reported(self, coasted: bool) -> FilteredBox | None:
        """The track's box once it has ``report_hits`` matched detections; None while it is tentative."""
        return self.output(coasted) if self.hits >= self.config.report_hits else None

    def output(self, coasted: bool) -> FilteredBox:
        cx, cy, w, h = self.x[:4]
        box = (float(cx - w / 2), float(cy - h / 2), float(cx + w / 2), float(cy + h / 2))
        return FilteredBox(box, float(self.score), coasted, self.misses)


def _challenger_config(config: BoxFilterConfig) -> BoxFilterConfig:
    """A challenger is a plain short-coast track: no challenger of its own, no long coast."""
    return replace(config, takeover_hits=0, long_coast_hits=1 << 30, report_hits=1)


def _measurement(det: Detection) -> np.ndarray:
    x0, y0, x1, y1 = det.box_px
    return np.array([(x0 + x1) / 2, (y0 + y1) / 2, x1 - x0, y1 - y0], dtype=np.float64)
