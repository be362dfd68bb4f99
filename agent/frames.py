"""Camera frames for the agent: MAVLink image transmission protocol, or any OpenCV video source.

``FrameReceiver`` is a client of MAVLink's image transmission protocol (common.xml ids 130/131):

- request: DATA_TRANSMISSION_HANDSHAKE {type JPEG, jpg_quality, everything else 0};
- per image the camera sends a handshake {type, size, width, height, packets, payload, quality},
  then ENCAPSULATED_DATA {seqnr 0..packets-1, data[253]}; data is written at seqnr * payload and
  clamped to size (QGC ImageProtocolManager does the same);
- CAMERA_IMAGE_CAPTURED {time_boot_ms, image_index} describes the frame. The protocol does not fix
  its place; our camera sends it just before the frame's handshake (``captured_first=True``, the
  default); ``captured_first=False`` pairs it with the frame completed just before it. Pairing by
  position, not by guessing, so a dropped frame never shifts the indices of the frames after it;
- stop: a handshake with every field 0.

The receiver trusts nothing: a handshake from another system or component, a size above
``max_bytes``, a payload of 0 or above 253, a packet count that does not match size/payload, a
seqnr out of range, or bytes that do not decode are dropped and counted, never raised.
Images are returned as RGB ``uint8`` arrays (H, W, 3), the layout the renderer and detector use.
"""

from __future__ import annotations

import logging
import math
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any, Iterator

import cv2
import numpy as np

from agent.vision.ego_motion import matrix_from_quaternion

log = logging.getLogger(__name__)

DATA_STREAM_IMG_JPEG = 0  # MAVLINK_DATA_STREAM_IMG_JPEG
ENCAPSULATED_DATA_LEN = 253  # the data[] field of ENCAPSULATED_DATA
CAMERA_COMPID = 100  # MAV_COMP_ID_CAMERA


@dataclass(slots=True)
class Frame:
    """One decoded camera image.

    capture_time_s: the camera's time_boot_ms / 1000 from CAMERA_IMAGE_CAPTURED (None until known).
    index: CAMERA_IMAGE_CAPTURED.image_index (or the receiver's own count when unknown).
    attitude_q: CAMERA_IMAGE_CAPTURED.q, the camera's attitude at capture (None when not sent).
    """

    image: np.ndarray
    index: int
    capture_time_s: float | None = None
    received_wall_s: float = 0.0
    attitude_q: tuple[float, float, float, float] | None = None  # CAMERA_IMAGE_CAPTURED.q (w, x, y, z)

    @property
    def height(self) -> int:
        return int(self.image.shape[0])

    @property
    def width(self) -> int:
        return int(self.image.shape[1])


@dataclass(slots=True)
class FrameStats:
    """What the receiver has seen; ``dropped`` + ``corrupt`` + ``rejected`` are the losses."""

    started: int = 0  # valid handshakes that opened a frame
    completed: int = 0  # frames decoded and delivered
    dropped: int = 0  # incomplete frames abandoned (a packet never came)
    corrupt: int = 0  # all packets came but the bytes did not decode
    rejected: int = 0  # hostile or malformed handshakes refused
    packets: int = 0  # ENCAPSULATED_DATA accepted into a frame
    packets_ignored: int = 0  # data with no open frame, out of range, or from another source

    @property
    def lost(self) -> int:
        return self.dropped + self.corrupt

    @property
    def loss_fraction(self) -> float:
        total = self.completed + self.lost
        return self.lost / total if total else 0.0


@dataclass(slots=True)
class _Pending:
    size: int
    width: int
    height: int
    packets: int
    payload: int
    buffer: bytearray
    received: set[int] = field(default_factory=set)
    captured: Any = None  # a CAMERA_IMAGE_CAPTURED seen since this frame's handshake


# The quality `chase dataset` writes its training frames at: asking for less (75, the old default)
# cost the shipped detector 4 points of chase-view recall (MODEL_CARD, "JPEG quality").
DEFAULT_JPEG_QUALITY = 90


class FrameReceiver:
    """Reassembles image-transmission-protocol frames from MAVLink messages fed to ``handle``.

    ``camera_sysid``/``camera_compid`` name the camera; None accepts any (e.g. camera compid 100..105).
    Completed frames go to ``latest`` and a short queue (``pop_frames``).
    """

    def __init__(
        self,
        camera_sysid: int | None = 1,
        camera_compid: int | None = CAMERA_COMPID,
        *,
        jpg_quality: int = DEFAULT_JPEG_QUALITY,
        max_bytes: int = 4 * 1024 * 1024,
        max_pixels: int = 4096 * 4096,
        queue_len: int = 8,
        captured_first: bool = True,
    ) -> None:
        if not 1 <= jpg_quality <= 100:
            raise ValueError(f"jpg_quality must be in 1..100, got {jpg_quality}")
        self.camera_sysid = camera_sysid
        self.camera_compid = camera_compid
        self.jpg_quality = jpg_quality
        self.max_bytes = max_bytes
        self.max_pixels = max_pixels
        self.captured_first = captured_first
        self.stats = FrameStats()
        self.latest: Frame | None = None
        self._queue: deque[Frame] = deque(maxlen=queue_len)
        self._pending: _Pending | None = None
        self._next_captured: Any = None  # captured_first: the CAPTURED for the next handshake
        self._count = 0

    # -- requests -----------------------------------------------------------------------------
    def start(self, mav: Any) -> None:
        """Ask the camera to stream JPEG frames (``mav``: a pymavlink MAVLink object, e.g. conn.mav)."""
        mav.data_transmission_handshake_send(DATA_STREAM_IMG_JPEG, 0, 0, 0, 0, 0, self.jpg_quality)

    @staticmethod
    def stop(mav: Any) -> None:
        """A zeroed handshake stops the stream (QGC ``cancelRequest``)."""
        mav.data_transmission_handshake_send(0, 0, 0, 0, 0, 0, 0)

    # -- input --------------------------------------------------------------------------------
    def _from_camera(self, msg: Any) -> bool:
        sysid, compid = msg.get_srcSystem(), msg.get_srcComponent()
        if self.camera_sysid is not None and sysid != self.camera_sysid:
            return False
        return self.camera_compid is None or compid == self.camera_compid

    def handle(self, msg: Any) -> Frame | None:
        """Feed one MAVLink message; returns a Frame when this message completed one."""
        mtype = msg.get_type()
        if mtype == "ENCAPSULATED_DATA":
            if not self._from_camera(msg):
                self.stats.packets_ignored += 1
                return None
            return self._on_data(msg)
        if mtype == "DATA_TRANSMISSION_HANDSHAKE":
            if self._from_camera(msg):
                self._on_handshake(msg)
            return None
        if mtype == "CAMERA_IMAGE_CAPTURED" and self._from_camera(msg):
            self._on_captured(msg)
        return None

    def _on_handshake(self, msg: Any) -> None:
        size, payload, packets = int(msg.size), int(msg.payload), int(msg.packets)
        width, height = int(msg.width), int(msg.height)
        if size == 0 and packets == 0:
            return  # a request or a stop echoed by someone: not a frame
        self._abandon_pending()
        reason = None
        if int(msg.type) != DATA_STREAM_IMG_JPEG:
            reason = f"type {msg.type} is not JPEG"
        elif not 0 < size <= self.max_bytes:
            reason = f"size {size} outside 1..{self.max_bytes}"
        elif not 0 < payload <= ENCAPSULATED_DATA_LEN:
            reason = f"payload {payload} outside 1..{ENCAPSULATED_DATA_LEN}"
        elif packets != math.ceil(size / payload) or packets > 65536:
            reason = f"packets {packets} != ceil({size}/{payload})"
        elif width * height > self.max_pixels:
            reason = f"{width}x{height} too large"
        if reason:
            self.stats.rejected += 1
            log.debug("rejected image handshake: %s", reason)
            return
        self.stats.started += 1
        self._pending = _Pending(size, width, height, packets, payload, bytearray(size))
        if self.captured_first:
            self._pending.captured, self._next_captured = self._next_captured, None

    def _on_data(self, msg: Any) -> Frame | None:
        p = self._pending
        seq = int(msg.seqnr)
        if p is None or seq >= p.packets:
            self.stats.packets_ignored += 1
            return None
        start = seq * p.payload
        chunk = bytes(msg.data[: min(p.payload, p.size - start)])  # clamp to size
        p.buffer[start : start + len(chunk)] = chunk
        p.received.add(seq)
        self.stats.packets += 1
        if len(p.received) < p.packets:
            return None
        self._pending = None
        return self._finish(p)

    def _on_captured(self, msg: Any) -> None:
        if self.captured_first:
            self._next_captured = msg  # belongs to the next handshake
        elif self.latest is not None and self.latest.capture_time_s is None:
            _attach(self.latest, msg)  # describes the frame just completed

    def _finish(self, p: _Pending) -> Frame | None:
        bgr = cv2.imdecode(np.frombuffer(bytes(p.buffer), np.uint8), cv2.IMREAD_COLOR)
        if bgr is None or (p.width and p.height and bgr.shape[:2] != (p.height, p.width)):
            self.stats.corrupt += 1
            log.debug("frame of %d bytes did not decode to %dx%d", p.size, p.width, p.height)
            return None
        self._count += 1
        frame = Frame(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), self._count, received_wall_s=time.monotonic())
        if p.captured is not None:
            _attach(frame, p.captured)
        self.stats.completed += 1
        self.latest = frame
        self._queue.append(frame)
        return frame

    def _abandon_pending(self) -> None:
        if self._pending is not None:
            self.stats.dropped += 1
            log.debug("dropped incomplete frame: %d of %d packets", len(self._pending.received), self._pending.packets)
            self._pending = None

    def flush(self) -> None:
        """Give up on a frame still open (e.g. the stream stopped mid-frame); it counts as dropped."""
        self._abandon_pending()

    def pop_frames(self) -> list[Frame]:
        """The frames completed since the last call, oldest first."""
        frames = list(self._queue)
        self._queue.clear()
        return frames

    def reset(self) -> None:
        """Forget frames (e.g. at an episode reset); statistics are kept."""
        self._pending = None
        self._next_captured = None
        self.latest = None
        self._queue.clear()


def _attach(frame: Frame, captured: Any) -> None:
    frame.capture_time_s = float(captured.time_boot_ms) / 1000.0
    frame.index = int(captured.image_index)
    q = tuple(float(v) for v in getattr(captured, "q", ()) or ())
    # a camera that does not know its attitude sends NaN or zeros; keep only a real quaternion
    if matrix_from_quaternion(q) is not None:
        frame.attitude_q = q  # type: ignore[assignment]


class OpenCVFrameSource:
    """Frames from a video file, a device index or a stream URL through ``cv2.VideoCapture``.

    For a real camera later (e.g. the RTP/H.264 stream SITL/Gazebo sends to UDP 5600 through a
    GStreamer pipeline string). ``read()`` returns None at the end of a file or on a dropped read.
    """

    def __init__(self, url_or_path: str | int, *, backend: int = cv2.CAP_ANY) -> None:
        self.source = url_or_path
        self._cap = cv2.VideoCapture(url_or_path, backend)
        if not self._cap.isOpened():
            raise OSError(f"cannot open video source {url_or_path!r}")
        self._count = 0
        self.stats = FrameStats()

    def read(self) -> Frame | None:
        ok, bgr = self._cap.read()
        if not ok or bgr is None:
            return None
        self._count += 1
        self.stats.completed += 1
        pos_ms = self._cap.get(cv2.CAP_PROP_POS_MSEC)
        t = pos_ms / 1000.0 if pos_ms and pos_ms > 0 else None
        return Frame(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), self._count, t, time.monotonic())

    def __iter__(self) -> Iterator[Frame]:
        while (frame := self.read()) is not None:
            yield frame

    @property
    def fps(self) -> float:
        return float(self._cap.get(cv2.CAP_PROP_FPS) or 0.0)

    def close(self) -> None:
        self._cap.release()

    def __enter__(self) -> "OpenCVFrameSource":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
