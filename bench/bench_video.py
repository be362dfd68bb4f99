"""The companion-camera feed (`chase fly --video`, agent.video.VideoFeed): read rate and frame age.

Two figures, each with a baseline measured in the same run:

- read rate: frames/s through VideoFeed (its thread, BGR->RGB, the queue) from an MJPG file of
  rendered-size frames, unpaced, against a bare ``cv2.VideoCapture.read()`` loop on the same file;
- frame age: a live MJPEG stream over HTTP on loopback at the camera's rate (each frame stamped
  with its index, the server keeping when it wrote it), read by a control loop at 10 Hz: how old
  the frame the loop acts on is, through VideoFeed, against the same loop calling ``cap.read()``
  once per step itself (which falls behind the stream: its frames grow old).

    python bench/bench_video.py [--size 640x480] [--frames 300] [--fps 30] [--seconds 8]
"""

from __future__ import annotations

import argparse
import logging
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from agent.video import VideoFeed  # noqa: E402
from video_helpers import MjpegServer, read_stamp, write_video  # noqa: E402

log = logging.getLogger("bench_video")


def textured_frames(n: int, w: int, h: int) -> list[np.ndarray]:
    """Noise-textured frames (JPEG does real work on them, unlike flat colour)."""
    rng = np.random.default_rng(0)
    base = cv2.GaussianBlur(rng.integers(0, 255, (h, w, 3), dtype=np.uint8), (0, 0), 3)
    return [np.roll(base, 4 * i, axis=1) for i in range(n)]


def read_rate(path: Path, frames: int) -> tuple[float, float]:
    cap = cv2.VideoCapture(str(path))
    t0, n = time.perf_counter(), 0
    while cap.read()[0]:
        n += 1
    bare = n / (time.perf_counter() - t0)
    cap.release()
    feed = VideoFeed(str(path), realtime=False, queue_len=frames + 1)
    t0 = time.perf_counter()
    feed.start()
    while not feed.ended:
        time.sleep(0.001)
    fed = feed.stats.completed / (time.perf_counter() - t0)
    feed.stop()
    return fed, bare


def frame_age(seconds: float, fps: float, size: tuple[int, int]) -> tuple[list[float], list[float]]:
    """(ages with VideoFeed, ages with a read per step), seconds: at each step of a 10 Hz control
    loop, now minus the time the server wrote the newest frame the loop has (its stamped index)."""
    frames = int(seconds * fps * 2)
    ages: dict[str, list[float]] = {"feed": [], "step": []}
    for how in ("feed", "step"):
        with MjpegServer(frames=frames, fps=fps, size=size) as server:
            feed = VideoFeed(server.url) if how == "feed" else None
            cap = cv2.VideoCapture(server.url) if how == "step" else None
            if feed is not None:
                feed.start()
            deadline = time.monotonic() + seconds
            while time.monotonic() < deadline:
                time.sleep(0.1)
                if feed is not None:
                    got = feed.pop_frames()
                    rgb = got[-1].image if got else None
                else:
                    ok, bgr = cap.read()  # the oldest frame the stream has buffered
                    rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB) if ok else None
                if rgb is not None:
                    sent = server.sent_at.get(read_stamp(rgb))
                    if sent is not None:
                        ages[how].append(time.monotonic() - sent)
            if feed is not None:
                feed.stop()
            if cap is not None:
                cap.release()
    return ages["feed"], ages["step"]


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--size", default="640x480")
    p.add_argument("--frames", type=int, default=300)
    p.add_argument("--fps", type=float, default=30.0)
    p.add_argument("--seconds", type=float, default=8.0)
    args = p.parse_args()
    logging.basicConfig(level=logging.WARNING)
    w, h = (int(v) for v in args.size.lower().split("x"))
    with tempfile.TemporaryDirectory() as tmp:
        path = write_video(Path(tmp) / "bench.avi", textured_frames(args.frames, w, h), fps=args.fps)
        fed, bare = read_rate(path, args.frames)
    print(f"read rate {w}x{h} MJPG: VideoFeed {fed:.0f} frames/s, bare cv2 read loop {bare:.0f} frames/s "
          f"(ratio {fed / bare:.2f})")
    feed_ages, step_ages = frame_age(args.seconds, args.fps, (w, h))
    q = lambda a, x: 1000 * float(np.quantile(a, x)) if a else float("nan")  # noqa: E731
    print(f"frame age at a 10 Hz loop, live {args.fps:g} fps stream, {args.seconds:g} s: VideoFeed median "
          f"{q(feed_ages, 0.5):.0f} ms, 95 % {q(feed_ages, 0.95):.0f} ms; a read per step (the baseline) median "
          f"{q(step_ages, 0.5):.0f} ms, last {1000 * step_ages[-1] if step_ages else float('nan'):.0f} ms "
          f"(it takes 10 of the {args.fps:g} frames a second, so it falls ever further behind)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
