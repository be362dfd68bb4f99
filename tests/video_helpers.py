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


def red_frames(n: int, w: int = 160, h: int = 120) -> list[np.ndarray]:
    frames = []
    for i in range(n):
        f = np.zeros((h, w, 3), np.uint8)
        f[:, :, 2] = 255  # red in OpenCV's BGR
        f[40:60, 5 * i:5 * i + 20] = (255, 0, 0)  # a blue block moving right
        frames.append(f)
    return frames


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


class MjpegServer:
    """A live camera as IP cameras and mjpg-streamer serve one: multipart JPEG over HTTP on
    loopback, ``frames`` red frames at ``fps``, then the stream closes."""

    def __init__(self, frames: int = 100, fps: float = 20.0) -> None:
        import http.server
        import threading
        import time

        outer = self

        class Handler(http.server.BaseHTTPRequestHandler):
            def log_message(self, *args) -> None:  # quiet
                pass

            def do_GET(self) -> None:
                self.send_response(200)
                self.send_header("Content-Type", "multipart/x-mixed-replace; boundary=frame")
                self.end_headers()
                for bgr in red_frames(frames):
                    ok, buf = cv2.imencode(".jpg", bgr)
                    try:
                        self.wfile.write(b"--frame\r\nContent-Type: image/jpeg\r\nContent-Length: %d\r\n\r\n"
                                         % len(buf) + buf.tobytes() + b"\r\n")
                    except (BrokenPipeError, ConnectionResetError):
                        return
                    outer.sent += 1
                    time.sleep(1.0 / fps)

        self.sent = 0
        self._server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self._server.server_address[1]}/stream.mjpg"
        self._thread = threading.Thread(target=self._server.serve_forever, daemon=True)

    def __enter__(self) -> "MjpegServer":
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._server.shutdown()
        self._server.server_close()
