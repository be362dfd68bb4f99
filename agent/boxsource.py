"""Where the intruder's box comes from: the camera's onboard tracker, or frames + detector + filter.

Both sources end in the same thing: a normalised box ``(x_low, y_low, x_high, y_high)`` in [0, 1]
(``agent.observation``) or None when the intruder is not seen. They listen to every MAVLink message
the vehicle reads (``vehicle.add_listener``) and are asked for the box once per control step.

- ``TrackerSource``: CAMERA_TRACKING_IMAGE_STATUS from the camera component; asks for it with
  SET_MESSAGE_INTERVAL at ``rate_hz`` (how MAVLink cameras are told a rate).
- ``VisionSource``: image transmission protocol frames (``agent.frames.FrameReceiver``; or the
  companion computer's own camera, ``agent.video.VideoFeed``), the newest
  frame of the step through the detector, then ``BoxFilter`` (the paper's filtered box). Optionally
  (``zoom``), while the filter tracks a small box, the detector also looks at a zoomed region around
  the box it expects (``agent.vision.roi_zoom``). With ``ego_motion`` (the default) the filter's
  track is first turned by the camera's rotation since the last frame (``agent.vision.ego_motion``:
  the frame's CAMERA_IMAGE_CAPTURED attitude, else the autopilot's latest ATTITUDE). With a
  ``near_detector`` (the detector at its trained 320x240 when ``detector`` runs at a larger input),
  a frame whose track expects a box wider or taller than ``near_box_px`` (in 320-px-wide pixels)
  goes through the near one instead: a larger input finds far intruders but misses near ones.
  With ``weak_threshold`` the detector's pass also returns up to ``weak_candidates`` more boxes
  scoring above that (below its own threshold, or above it past its box count), which only steer a
  track the filter already follows while it coasts (``BoxFilter.update(weak=)``).

A box is used for at most ``max_age_steps`` steps without a fresh report; after that it is "not
in view" (a camera that stopped talking must not freeze the last box into the observation).
"""

from __future__ import annotations

import logging
import math
from typing import Any, Protocol

from agent.frames import CAMERA_COMPID, DEFAULT_JPEG_QUALITY, Frame, FrameReceiver
from agent.observation import Box, normalise_box
from agent.tracker import TrackerReader
# numpy only: tracker mode stays free of torch and the detector
from agent.vision.ego_motion import EgoMotionConfig, PixelWarp, matrix_from_euler, matrix_from_quaternion

log = logging.getLogger(__name__)

MSG_CAMERA_TRACKING_IMAGE_STATUS = 275
AUTOPILOT_COMPID = 1


class BoxSource(Protocol):
    def attach(self, vehicle: Any) -> None:
        """Subscribe to the vehicle's messages and ask the camera to start."""

    def reset(self) -> None:
        """Forget what was seen (episode reset)."""

    def box(self) -> Box | None:
        """The box for this control step (call once per step)."""

    def seen_anything(self) -> bool:
        """Whether any camera report has arrived at all (for pre-flight checks)."""

    def detach(self, vehicle: Any) -> None:
        """Ask the camera to stop."""


class TrackerSource:
    def __init__(self, camera_sysid: int = 1, camera_compid: int = CAMERA_COMPID, rate_hz: float = 15.0,
                 max_age_steps: int = 1, aspect: float = 4.0 / 3.0) -> None:
        self.reader = TrackerReader(camera_sysid, camera_compid, aspect)
        self.rate_hz = rate_hz
        self.max_age_steps = max_age_steps
        self._last_count = 0
        self._age = 0
        self._box: Box | None = None

    def attach(self, vehicle: Any) -> None:
        vehicle.add_listener(self.reader.handle)
        try:
            result = vehicle.set_message_interval(MSG_CAMERA_TRACKING_IMAGE_STATUS, self.rate_hz,
                                                  sysid=self.reader.camera_sysid or 1,
                                                  compid=self.reader.camera_compid or CAMERA_COMPID,
                                                  timeout_s=0.5, retries=1)
            if result != 0:
                log.warning("camera refused a tracker rate of %.0f Hz (result %d); using whatever it sends",
                            self.rate_hz, result)
        except Exception as exc:  # a camera without the command still may stream on its own
            log.warning("camera did not answer SET_MESSAGE_INTERVAL for the tracker: %s", exc)

    def reset(self) -> None:
        self.reader.reset()
        self._last_count = self.reader.count
        self._age = 0
        self._box = None

    def box(self) -> Box | None:
        if self.reader.count != self._last_count:
            self._last_count = self.reader.count
            self._age = 0
            latest = self.reader.latest
            self._box = latest.box if latest is not None else None
        else:
            self._age += 1
            if self._age > self.max_age_steps:
                self._box = None
        return self._box

    def seen_anything(self) -> bool:
        return self.reader.count > 0

    def detach(self, vehicle: Any) -> None:
        try:
            vehicle.set_message_interval(MSG_CAMERA_TRACKING_IMAGE_STATUS, 0, sysid=self.reader.camera_sysid or 1,
                                         compid=self.reader.camera_compid or CAMERA_COMPID, timeout_s=0.3,
                                         retries=0)
        except Exception:  # leaving: best effort
            pass


# The box filter's pixel constants (gate floor, noise) were tuned on 320 px wide frames: it works
# in pixels of a frame that wide whatever the camera sends, so a 640x480 camera tracks the same way.
FILTER_WIDTH_PX = 320.0
# Above this (320-px-wide pixels: an intruder nearer than ~3 m) a 640x480 input misses it (held-out
# chase views, 0-2 m: recall 0.54 at 640x480, 0.99 at 320x240) and the near detector takes over.
NEAR_BOX_PX = 32.0
# The low threshold of the box filter's second association (None: off; see agent/vision/box_filter.py).
WEAK_THRESHOLD: float | None = None


def filter_scale(frame: Frame) -> float:
    return FILTER_WIDTH_PX / frame.width


def scaled_detection(detection: Any, scale: float) -> Any:
    if scale == 1.0:
        return detection
    return type(detection)(tuple(v * scale for v in detection.box_px), detection.score)


class VisionSource:
    """Frames over MAVLink -> detector -> BoxFilter. ``detector`` has ``detect(rgb) -> [Detection]``."""

    def __init__(self, detector: Any, *, camera_sysid: int = 1, camera_compid: int = CAMERA_COMPID,
                 jpg_quality: int = DEFAULT_JPEG_QUALITY, max_age_steps: int = 1, box_filter: Any = None,
                 zoom: Any = None, ego_motion: EgoMotionConfig | None = EgoMotionConfig(),
                 near_detector: Any = None, near_box_px: float = NEAR_BOX_PX,
                 weak_threshold: float | None = None, weak_candidates: int = 5, receiver: Any = None) -> None:
        from agent.vision.box_filter import BoxFilter  # vision pieces only when frames are used

        self.detector = detector
        self.near_detector = near_detector  # None: ``detector`` for every frame
        self.near_box_px = near_box_px
        self.weak_threshold = weak_threshold  # None: the detector's own threshold only
        self.weak_candidates = weak_candidates
        self.near_passes = 0
        self.zoom = zoom  # an agent.vision.roi_zoom.ZoomConfig, or None: the full-frame pass only
        self.ego_motion = ego_motion  # None: the filter sees raw pixel motion
        self._attitude: tuple[float, float, float] | None = None  # latest ATTITUDE (roll, pitch, yaw)
        self._last_rotation: Any = None  # world-from-body at the last processed frame
        self.warps_applied = 0
        self.zoomed_passes = 0
        # frames over MAVLink unless given another feed with the same interface (agent.video.VideoFeed)
        self.receiver = receiver if receiver is not None else FrameReceiver(camera_sysid, camera_compid,
                                                                            jpg_quality=jpg_quality)
        self.filter = box_filter if box_filter is not None else BoxFilter()
        self.max_age_steps = max_age_steps
        self._age = 0
        self._box: Box | None = None
        self._last_index: int | None = None
        self.frames_processed = 0
        self.last_frame: Frame | None = None
        self.last_detections: list = []
        self.last_weak: list = []  # this frame's boxes below the detector's threshold (weak_threshold)

    def attach(self, vehicle: Any) -> None:
        vehicle.add_listener(self.receiver.handle)
        vehicle.add_listener(self._on_message)
        self.receiver.start(vehicle.mav)

    def _on_message(self, msg: Any) -> None:
        # the autopilot of the vehicle that carries the camera (the camera's sysid, as retargeted)
        sysid = self.receiver.camera_sysid
        if (msg.get_type() == "ATTITUDE" and msg.get_srcComponent() == AUTOPILOT_COMPID
                and (sysid is None or msg.get_srcSystem() == sysid)):
            self._attitude = (float(msg.roll), float(msg.pitch), float(msg.yaw))

    def reset(self) -> None:
        self.receiver.reset()
        self.filter.reset()
        self._age = 0
        self._box = None
        self._last_index = None
        self._last_rotation = None

    def _compensate_ego_motion(self, frame: Frame) -> None:
        """Turn the filter's track by the camera's rotation since the last processed frame."""
        rotation = matrix_from_quaternion(frame.attitude_q) if frame.attitude_q is not None else None
        if rotation is None and self._attitude is not None and all(map(math.isfinite, self._attitude)):
            rotation = matrix_from_euler(*self._attitude)
        if rotation is not None and self._last_rotation is not None and self.filter.active:
            scale = filter_scale(frame)
            self.filter.apply_warp(PixelWarp(self._last_rotation, rotation, frame.width * scale,
                                             frame.height * scale, self.ego_motion))
            self.warps_applied += 1
        self._last_rotation = rotation

    def _detector_for(self, predicted: Box | None) -> Any:
        """The near detector when the track expects a big box (``predicted``, filter pixels), else the main one."""
        if self.near_detector is None:
            return self.detector
        if predicted is None or max(predicted[2] - predicted[0], predicted[3] - predicted[1]) <= self.near_box_px:
            return self.detector
        self.near_passes += 1
        return self.near_detector

    def _detect(self, detector: Any, image: Any) -> tuple[list, list]:
        """(detections, weak ones): one pass; the weak only when asked for and the detector can
        lower its threshold for a call (``detect(image, score_threshold=, max_detections=)``)."""
        threshold = getattr(detector, "score_threshold", None)
        if self.weak_threshold is None or threshold is None or self.weak_threshold >= threshold:
            return detector.detect(image), []
        if hasattr(detector, "detect_split"):  # CnnDetector: thresholds per stage (agent.vision.refiner)
            return detector.detect_split(image, self.weak_threshold, self.weak_candidates)
        count = int(getattr(detector, "max_detections", 1))
        candidates = detector.detect(image, score_threshold=self.weak_threshold,
                                     max_detections=count + self.weak_candidates)
        # best first: the first ``count`` above the threshold are what a plain pass returns
        strong = [d for d in candidates if d.score > threshold][:count]
        return strong, [d for d in candidates if d not in strong][:self.weak_candidates]

    def box(self) -> Box | None:
        frames = self.receiver.pop_frames()
        if not frames:
            self._age += 1
            if self._age > self.max_age_steps:
                self._box = None
            return self._box
        frame = frames[-1]  # only the newest frame is worth a detector pass
        gap = 1 if self._last_index is None else max(1, frame.index - self._last_index)
        self._last_index = frame.index
        self.last_frame = frame
        if self.ego_motion is not None:
            self._compensate_ego_motion(frame)
        scale = filter_scale(frame)
        predicted = self.filter.predicted_box(float(gap))
        self.last_detections, self.last_weak = self._detect(self._detector_for(predicted), frame.image)
        if self.zoom is not None:
            from agent.vision.roi_zoom import merge, wants_zoom, zoom_detect

            if wants_zoom(predicted, self.zoom):
                centre = ((predicted[0] + predicted[2]) / 2 / scale, (predicted[1] + predicted[3]) / 2 / scale)
                zoomed = zoom_detect(self.detector, frame.image, centre, self.zoom)
                self.last_detections = merge(self.last_detections, zoomed, self.zoom.merge_iou)
                self.zoomed_passes += 1
        filtered = self.filter.update([scaled_detection(d, scale) for d in self.last_detections], dt=float(gap),
                                      weak=[scaled_detection(d, scale) for d in self.last_weak],
                                      image_size=(frame.width * scale, frame.height * scale))
        self.frames_processed += 1
        self._age = 0
        self._box = (None if filtered is None
                     else normalise_box(filtered.box_px, frame.width * scale, frame.height * scale))
        return self._box

    def seen_anything(self) -> bool:
        return self.receiver.stats.completed > 0

    def detach(self, vehicle: Any) -> None:
        try:
            self.receiver.stop(vehicle.mav)
        except Exception:
            pass
