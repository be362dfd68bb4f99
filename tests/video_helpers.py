"""Video files for the `--video` tests: written with OpenCV (MJPG), synthetic or rendered."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np


def write_video(path: Path, frames_bgr: list[np.ndarray], fps: float) -> Path:
    h, w = frames_bgr[0].shape[:2]
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, (w, h))
    assert writer.isOpened(), "OpenCV cannot write MJPG here"
    writer.set(cv2.VIDEOWRITER_PROP_QUALITY, 95)
    for f in frames_bgr:
        writer.write(f)
    writer.release()
    return path


def red_frame(i: int, w: int = 160, h: int = 120) -> np.ndarray:
    f = np.zeros((h, w, 3), np.uint8)
    f[:, :, 2] = 255  # red in OpenCV's BGR
    f[40:60, 5 * i:5 * i + 20] = (255, 0, 0)  # a blue block moving right
    return f


def red_frames(n: int, w: int = 160, h: int = 120) -> list[np.ndarray]:
    return [red_frame(i, w, h) for i in range(n)]


def rendered_chase_video(path: Path, frames: int = 24, fps: float = 12.0) -> tuple[Path, list[tuple[float, float]]]:
    """The chaser's camera (the real renderer) on an intruder 6 m ahead and 1 m above, crossing
    slowly to the right against the sky; with each frame's true box centre (normalised)."""
    from flightsim.render.renderer import ChaseRenderer
    from flightsim.render.scene import SceneConfig
    from flightsim.state import Pose

    renderer = ChaseRenderer(SceneConfig(seed=930_001))
    chaser = Pose((0.0, 0.0, -12.0), (0.0, 0.0, 0.0))
    bgr, truths = [], []
    for i in range(frames):
        intruder = Pose((6.0, -1.2 + 0.1 * i, -13.0), (0.0, 0.0, 0.3))
        frame = renderer.render(chaser, intruder, i / fps)
        assert frame.truth.in_view
        bgr.append(cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2BGR))
        x0, y0, x1, y1 = frame.truth.box_px
        truths.append(((x0 + x1) / 2 / frame.rgb.shape[1], (y0 + y1) / 2 / frame.rgb.shape[0]))
    return write_video(path, bgr, fps), truths


STAMP_BITS = 16


def stamp(frame_bgr: np.ndarray, index: int) -> np.ndarray:
    """The frame with ``index`` written in its top rows as 16 black / white blocks (they survive JPEG)."""
    out = frame_bgr.copy()
    block = out.shape[1] // STAMP_BITS
    for bit in range(STAMP_BITS):
        out[:8, bit * block:(bit + 1) * block] = 255 if (index >> bit) & 1 else 0
    return out


def read_stamp(frame_rgb: np.ndarray) -> int:
    block = frame_rgb.shape[1] // STAMP_BITS
    return sum(1 << bit for bit in range(STAMP_BITS)
               if frame_rgb[2:6, bit * block + block // 4:(bit + 1) * block - block // 4].mean() > 127)


class MjpegServer:
    """A live camera as IP cameras and mjpg-streamer serve one: multipart JPEG over HTTP on
    loopback, ``frames`` red frames of ``size`` at ``fps`` per connection, each stamped with its
    index (``read_stamp``) and the time it was written kept in ``sent_at``; then the stream closes."""

    def __init__(self, frames: int = 100, fps: float = 20.0, size: tuple[int, int] = (160, 120)) -> None:
        import http.server
        import threading
        import time

        outer = self
        w, h = size

        class Handler(http.server.BaseHTTPRequestHandler):
            def log_message(self, *args) -> None:  # quiet
                pass

            def do_GET(self) -> None:
                self.send_response(200)
                self.send_header("Content-Type", "multipart/x-mixed-replace; boundary=frame")
                self.end_headers()
                start = time.monotonic()
                for i in range(frames):
                    ok, buf = cv2.imencode(".jpg", stamp(red_frame(i, w, h), i))
                    try:
                        self.wfile.write(b"--frame\r\nContent-Type: image/jpeg\r\nContent-Length: %d\r\n\r\n"
                                         % len(buf) + buf.tobytes() + b"\r\n")
                    except (BrokenPipeError, ConnectionResetError):
                        return
                    outer.sent_at[i] = time.monotonic()
                    outer.sent += 1
                    wait = start + (i + 1) / fps - time.monotonic()
                    if wait > 0:
                        time.sleep(wait)

        self.sent = 0
        self.sent_at: dict[int, float] = {}
        self._server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self._server.server_address[1]}/stream.mjpg"
        self._thread = threading.Thread(target=self._server.serve_forever, daemon=True)

    def __enter__(self) -> "MjpegServer":
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._server.shutdown()
        self._server.server_close()
