"""The replay's MP4: the chaser's camera, the box the policy saw, a HUD line and a top-down inset map.

Frames are composed as the replay runs (memory stays flat however long the mission): each control
step adds the newest camera image (RGB, from the image transmission protocol in vision mode) or, in
tracker mode where no image exists, a synthetic view - a plain background with the image centre and
the tracker's box - labelled as such. The inset shows both trajectories so far seen from above
(north up), chaser green, intruder red; its scale only grows so the map does not jitter.

Written with ``cv2.VideoWriter`` and the 'mp4v' codec (what opencv-python's bundled FFmpeg always
has), at one frame per control step and ``1 / control_period`` frames per second, so it plays in
simulated real time.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from chase.run_folder import StepRecord

log = logging.getLogger(__name__)

# BGR (OpenCV order)
GREEN = (60, 200, 60)
RED = (60, 60, 230)
BOX = (0, 255, 255)
WHITE = (240, 240, 240)
GREY = (150, 150, 150)


@dataclass
class VideoConfig:
    fps: float = 10.0
    min_width: int = 640  # camera images are scaled up (nearest) to at least this width for legibility
    inset_fraction: float = 0.32  # inset side over the frame width
    background: tuple[int, int, int] = (70, 60, 50)  # synthetic view, BGR
    fourcc: str = "mp4v"


def synthetic_view(width: int, height: int, background: tuple[int, int, int] = (70, 60, 50)) -> np.ndarray:
    """A plain BGR frame with a centre cross and a label: what tracker mode draws instead of an image."""
    img = np.empty((height, width, 3), np.uint8)
    img[:] = background
    cx, cy = width // 2, height // 2
    arm = max(4, min(width, height) // 20)
    cv2.line(img, (cx - arm, cy), (cx + arm, cy), GREY, 1)
    cv2.line(img, (cx, cy - arm), (cx, cy + arm), GREY, 1)
    return img


class InsetMap:
    """Top-down map of both trajectories: north up, east right; the scale only ever zooms out."""

    def __init__(self, size: int, margin_m: float = 3.0) -> None:
        self.size = size
        self.margin = margin_m
        self.chaser: list[tuple[float, float]] = []
        self.intruder: list[tuple[float, float]] = []
        self._lo: np.ndarray | None = None  # (north, east) bounds
        self._hi: np.ndarray | None = None

    def add(self, chaser_ne: tuple[float, float] | None, intruder_ne: tuple[float, float] | None) -> None:
        for track, p in ((self.chaser, chaser_ne), (self.intruder, intruder_ne)):
            if p is None or not np.all(np.isfinite(p)):
                continue
            track.append((float(p[0]), float(p[1])))
            q = np.asarray(p, dtype=float)
            self._lo = q - self.margin if self._lo is None else np.minimum(self._lo, q - self.margin)
            self._hi = q + self.margin if self._hi is None else np.maximum(self._hi, q + self.margin)

    def _to_px(self, pts: np.ndarray, lo: np.ndarray, span: float, pad: int) -> np.ndarray:
        inner = self.size - 2 * pad
        north, east = pts[:, 0], pts[:, 1]
        x = pad + (east - lo[1]) / span * inner
        y = pad + (1.0 - (north - lo[0]) / span) * inner
        return np.stack([x, y], axis=1).round().astype(np.int32)

    def draw(self) -> np.ndarray:
        img = np.full((self.size, self.size, 3), 25, np.uint8)
        cv2.rectangle(img, (0, 0), (self.size - 1, self.size - 1), GREY, 1)
        cv2.putText(img, "N", (self.size // 2 - 4, 12), cv2.FONT_HERSHEY_SIMPLEX, 0.35, GREY, 1, cv2.LINE_AA)
        if self._lo is None or self._hi is None:
            return img
        span = float(max(self._hi - self._lo))  # square: same metres per pixel both ways
        centre = (self._lo + self._hi) / 2.0
        lo = centre - span / 2.0
        pad = 6
        for track, colour in ((self.intruder, RED), (self.chaser, GREEN)):
            if not track:
                continue
            px = self._to_px(np.asarray(track), lo, span, pad)
            if len(px) > 1:
                cv2.polylines(img, [px.reshape(-1, 1, 2)], False, colour, 1, cv2.LINE_AA)
            cv2.circle(img, tuple(int(v) for v in px[-1]), 3, colour, -1, cv2.LINE_AA)
        metres = _nice_scale(span / 3.0)
        bar = int(round(metres / span * (self.size - 2 * pad)))
        y = self.size - 8
        cv2.line(img, (pad, y), (pad + bar, y), WHITE, 1)
        cv2.putText(img, f"{metres:g} m", (pad + bar + 3, y + 3), cv2.FONT_HERSHEY_SIMPLEX, 0.3, WHITE, 1,
                    cv2.LINE_AA)
        return img


def _nice_scale(x: float) -> float:
    """1, 2 or 5 x 10^k not above x (a scale bar length)."""
    if x <= 0:
        return 1.0
    k = np.floor(np.log10(x))
    for m in (5.0, 2.0, 1.0):
        if m * 10**k <= x:
            return float(m * 10**k)
    return float(10**k)


class ReplayVideo:
    """``add(record, image_rgb)`` per control step; ``close()`` finishes the file."""

    def __init__(self, path: Path, config: VideoConfig | None = None, *, synthetic_size: tuple[int, int] = (320, 240),
                 synthetic_label: str = "synthetic view (tracker mode: no camera frames)") -> None:
        self.path = Path(path)
        self.config = config or VideoConfig()
        self.synthetic_size = synthetic_size
        self.synthetic_label = synthetic_label
        self.frames = 0
        self.synthetic_frames = 0
        self._writer: cv2.VideoWriter | None = None
        self._size: tuple[int, int] | None = None  # (w, h) of the output, fixed by the first frame
        self._last_image: np.ndarray | None = None
        self.inset: InsetMap | None = None

    def _open(self, w: int, h: int) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fourcc = cv2.VideoWriter_fourcc(*self.config.fourcc)
        self._writer = cv2.VideoWriter(str(self.path), fourcc, float(self.config.fps), (w, h))
        if not self._writer.isOpened():
            raise RuntimeError(f"OpenCV cannot write {self.path} with codec {self.config.fourcc!r}")
        self._size = (w, h)
        self.inset = InsetMap(max(64, int(w * self.config.inset_fraction)))

    def add(self, record: StepRecord, image_rgb: np.ndarray | None = None, *, synthetic: bool | None = None) -> None:
        """One frame. ``image_rgb`` None: the last camera image is repeated, or (tracker mode, or none yet)
        the synthetic view is drawn. ``synthetic`` forces the choice."""
        if image_rgb is not None:
            self._last_image = cv2.cvtColor(np.ascontiguousarray(image_rgb), cv2.COLOR_RGB2BGR)
        use_synthetic = synthetic if synthetic is not None else self._last_image is None
        if use_synthetic:
            base = synthetic_view(*self.synthetic_size, self.config.background)
            self.synthetic_frames += 1
        else:
            base = self._last_image.copy()
        h0, w0 = base.shape[:2]
        scale = max(1, int(np.ceil(self.config.min_width / w0)))
        if self._size is None:
            self._open(w0 * scale, h0 * scale)
        w, h = self._size
        frame = cv2.resize(base, (w, h), interpolation=cv2.INTER_NEAREST)
        if record.box is not None:
            x0, y0, x1, y1 = record.box
            cv2.rectangle(frame, (int(x0 * w), int(y0 * h)), (int(x1 * w), int(y1 * h)), BOX, 2)
        if use_synthetic:
            cv2.putText(frame, self.synthetic_label, (8, h - 10), cv2.FONT_HERSHEY_SIMPLEX, 0.45, GREY, 1,
                        cv2.LINE_AA)
        self._hud(frame, record)
        self._inset(frame, record)
        self._writer.write(frame)
        self.frames += 1

    def _hud(self, frame: np.ndarray, r: StepRecord) -> None:
        t = "-" if r.time_s is None else f"{r.time_s:.1f}"
        d = "-" if r.distance_m is None else f"{r.distance_m:.1f}"
        seen = "in view" if r.in_view else "NOT IN VIEW"
        text = f"t {t} s   d {d} m   {seen}   r {r.reward:+.1f}" + ("   EVADING" if r.evading else "")
        (tw, th), _ = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, 0.5, 1)
        strip = frame[4:12 + th, 4:12 + tw]
        strip[:] = (strip * 0.4).astype(np.uint8)  # darkened backing keeps the text legible on any scene
        cv2.putText(frame, text, (8, 8 + th), cv2.FONT_HERSHEY_SIMPLEX, 0.5, WHITE, 1, cv2.LINE_AA)

    def _inset(self, frame: np.ndarray, r: StepRecord) -> None:
        assert self.inset is not None
        ne = lambda p: None if p is None else (p[0], p[1])  # noqa: E731
        self.inset.add(ne(r.chaser_ned), ne(r.intruder_ned))
        img = self.inset.draw()
        s = img.shape[0]
        w = frame.shape[1]
        frame[4:4 + s, w - s - 4:w - 4] = img

    def close(self) -> None:
        if self._writer is not None:
            self._writer.release()
            self._writer = None
            log.info("wrote %s (%d frames%s)", self.path, self.frames,
                     f", {self.synthetic_frames} synthetic" if self.synthetic_frames else "")

    def __enter__(self) -> "ReplayVideo":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
