"""Camera frames from the companion computer's own camera, for ``chase fly --video`` on a real drone.

ArduPilot does not implement MAVLink's image transmission protocol (it only routes it), so on a
real vehicle the frames usually come from a camera the companion computer reads itself: a V4L2
device (``0`` = /dev/video0), a network stream OpenCV's FFmpeg backend opens (``rtsp://...``,
``http://...``), or a recorded file. ``VideoFeed`` reads one through ``cv2.VideoCapture`` on a
background thread and hands ``VisionSource`` the frames completed since its last step, as
``agent.frames.FrameReceiver`` does for MAVLink frames, so the rest of the vision path is the same.

Why a thread: a live source buffers frames while nobody reads, and a control loop that reads one
frame per step would then act on ever older images; the thread keeps reading at the camera's own
rate and only the newest few frames are kept. A file has no rate of its own, so by default it is
played at its frame rate (``CAP_PROP_FPS``, else ``DEFAULT_FILE_FPS``) as a camera would deliver
it, and ends there (or, with ``loop``, starts again: a recorded clip for a dry run). The camera's
attitude at capture is not known: the vision path then turns its track by the autopilot's latest
ATTITUDE (``VisionSource``), right for a camera fixed to the body.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from pathlib import Path
from typing import Any

import cv2

from agent.frames import Frame, FrameStats

log = logging.getLogger(__name__)

DEFAULT_FILE_FPS = 30.0  # a file that does not say its rate
RETRY_S = 0.05  # a live source that returned no frame is read again after this
REOPEN_S = 1.0  # ... and opened again after this long without one (a network camera that dropped)


def video_source_arg(text: str) -> str | int:
    """``--video`` as ``cv2.VideoCapture`` wants it: a bare number is a device index."""
    text = text.strip()
    if not text:
        raise ValueError("a video source must not be empty")
    return int(text) if text.isdigit() else text


class VideoFeed:
    """Frames from ``cv2.VideoCapture(source)``, read on a thread from ``start()`` to ``stop()``.

    ``camera_sysid``: the vehicle that carries the camera (whose ATTITUDE turns the track).
    ``realtime`` None: a file is played at its frame rate, a device or stream as it comes.
    ``loop``: a file starts again at its end instead of ending.
    """

    def __init__(self, source: str | int, *, camera_sysid: int | None = 1, queue_len: int = 8,
                 realtime: bool | None = None, loop: bool = False) -> None:
        self.source = source
        self.camera_sysid = camera_sysid
        self.is_file = isinstance(source, str) and Path(source).is_file()
        self._cap = cv2.VideoCapture(source)
        if not self._cap.isOpened():
            raise OSError(f"cannot open video source {source!r} (a device index, a file, or a stream URL "
                          "OpenCV's FFmpeg backend reads)")
        self.realtime = self.is_file if realtime is None else realtime
        self.loop = loop and self.is_file
        self.plays = 1  # times a looping file has started
        self.reopened = 0  # times a live source that stopped giving frames was opened again
        fps = float(self._cap.get(cv2.CAP_PROP_FPS) or 0.0)
        self.fps = fps if fps > 0 else DEFAULT_FILE_FPS
        self.stats = FrameStats()
        self.latest: Frame | None = None
        self.ended = False  # a file played to its end (a live source is never over: it is reopened)
        self._queue: deque[Frame] = deque(maxlen=queue_len)
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._count = 0

    # -- the FrameReceiver interface VisionSource uses -------------------------------------------
    def handle(self, msg: Any) -> None:
        """MAVLink carries no frames here."""
        return None

    def start(self, mav: Any = None) -> None:
        if self._thread is None:
            self._thread = threading.Thread(target=self._read_loop, name="video-feed", daemon=True)
            self._thread.start()

    def stop(self, mav: Any = None) -> None:
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)
        if self._thread is None or not self._thread.is_alive():
            self._cap.release()  # else the thread, stuck in a read or an open, releases it when it returns

    def pop_frames(self) -> list[Frame]:
        """The frames completed since the last call, oldest first."""
        with self._lock:
            frames = list(self._queue)
            self._queue.clear()
        return frames

    def reset(self) -> None:
        with self._lock:
            self._queue.clear()
            self.latest = None

    def flush(self) -> None:
        """Nothing is ever half received."""

    # -- the reader thread -----------------------------------------------------------------------
    def _read_loop(self) -> None:
        start = time.monotonic()
        failures = 0
        outage = False  # no frame since the last failure: warn once per outage, not once per retry
        rewound = False  # the read before this one rewound the file: a second failure ends it
        while not self._stop.is_set():
            if self.realtime:  # frame n is due at n / fps after the first
                wait = start + self._count / self.fps - time.monotonic()
                if wait > 0 and self._stop.wait(wait):
                    break
            ok, bgr = self._cap.read()
            if not ok or bgr is None:
                if self.loop and not rewound and self._cap.set(cv2.CAP_PROP_POS_FRAMES, 0):
                    rewound = True
                    self.plays += 1
                    continue
                if self.is_file:
                    break
                failures += 1
                if not outage:
                    outage = True
                    log.warning("video source %r returned no frame; retrying, reopening it every %.0f s",
                                self.source, REOPEN_S)
                self.stats.dropped += 1
                if self._stop.wait(RETRY_S):
                    break
                if failures * RETRY_S >= REOPEN_S:
                    failures = 0
                    self._reopen()
                continue
            if outage:
                log.info("video source %r is back", self.source)
            failures, outage, rewound = 0, False, False
            self._count += 1
            rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB) if bgr.ndim == 3 else cv2.cvtColor(bgr, cv2.COLOR_GRAY2RGB)
            frame = Frame(rgb, self._count, received_wall_s=time.monotonic())
            with self._lock:
                self._queue.append(frame)
                self.latest = frame
                self.stats.started += 1
                self.stats.completed += 1
        self.ended = not self._stop.is_set()
        if self.ended:
            log.info("video source %r ended after %d frames", self.source, self._count)
        if self._stop.is_set():
            self._cap.release()

    def _reopen(self) -> None:
        self._cap.release()
        self._cap = cv2.VideoCapture(self.source)
        self.reopened += 1
        if self.reopened in (1, 10) or self.reopened % 100 == 0:
            log.warning("video source %r reopened %d times (now %s)", self.source, self.reopened,
                        "open" if self._cap.isOpened() else "not there")
