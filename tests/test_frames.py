"""Frame reassembly over a real UDP socket pair with real pymavlink-encoded messages."""

from __future__ import annotations

import math
import random
import time

import cv2
import numpy as np
import pytest
from agent.frames import ENCAPSULATED_DATA_LEN, FrameReceiver, OpenCVFrameSource
from agent.mavconn import connect


def _free_udp_port() -> int:
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture()
def link():
    port = _free_udp_port()
    rx = connect(f"udpin:127.0.0.1:{port}")
    camera = connect(f"udpout:127.0.0.1:{port}", source_system=1, source_component=100)
    other = connect(f"udpout:127.0.0.1:{port}", source_system=7, source_component=100)
    yield rx, camera, other
    for c in (rx, camera, other):
        c.close()


def _image(seed: int = 0, w: int = 160, h: int = 120) -> np.ndarray:
    rng = np.random.default_rng(seed)
    img = np.zeros((h, w, 3), np.uint8)
    img[:] = (40, 90, 160)
    cv2.rectangle(img, (50, 30), (90, 70), (250, 20, 20), -1)
    img += rng.integers(0, 8, img.shape, dtype=np.uint8)
    return img


def _jpeg(rgb: np.ndarray, quality: int = 90) -> bytes:
    ok, buf = cv2.imencode(".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, quality])
    assert ok
    return buf.tobytes()


def _captured(cam, index: int) -> None:
    cam.mav.camera_image_captured_send(1000 * index, 0, 0, 0, 0, 0, 0, [1, 0, 0, 0], index, 1, b"")


def _send_frame(cam, jpeg: bytes, w: int, h: int, index: int, *, skip: set[int] = frozenset(), shuffle=False,
                captured_first: bool = True):
    payload = ENCAPSULATED_DATA_LEN
    packets = math.ceil(len(jpeg) / payload)
    if captured_first:  # the order our camera uses
        _captured(cam, index)
    cam.mav.data_transmission_handshake_send(0, len(jpeg), w, h, packets, payload, 90)
    order = list(range(packets))
    if shuffle:
        random.Random(index).shuffle(order)
    for seq in order:
        if seq in skip:
            continue
        chunk = jpeg[seq * payload : (seq + 1) * payload]
        cam.mav.encapsulated_data_send(seq, list(chunk.ljust(payload, b"\0")))
    if not captured_first:
        _captured(cam, index)
    return packets


def _pump(rx, receiver: FrameReceiver, until, timeout: float = 3.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        msg = rx.recv_match(blocking=True, timeout=0.05)
        if msg is not None:
            receiver.handle(msg)
        if until():
            return
    raise AssertionError("timed out waiting on the UDP link")


@pytest.mark.parametrize("captured_first", [True, False])
def test_whole_frame_arrives_and_decodes(link, captured_first) -> None:
    rx, cam, _ = link
    img = _image()
    jpeg = _jpeg(img)
    r = FrameReceiver(captured_first=captured_first)
    _send_frame(cam, jpeg, 160, 120, index=5, shuffle=True, captured_first=captured_first)
    _pump(rx, r, lambda: r.latest is not None and r.latest.capture_time_s is not None)
    f = r.latest
    assert f.image.shape == (120, 160, 3) and f.image.dtype == np.uint8
    local = cv2.cvtColor(cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
    assert np.array_equal(f.image, local)  # byte-exact reassembly
    assert f.image[50, 70, 0] > 170 and f.image[50, 70, 2] < 60  # RGB order (red box)
    assert (f.index, f.capture_time_s) == (5, 5.0)
    assert r.stats.completed == 1 and r.stats.lost == 0
    assert [x.index for x in r.pop_frames()] == [5] and r.pop_frames() == []


@pytest.mark.parametrize("captured_first", [True, False])
def test_missing_packet_drops_frame_and_counts(link, captured_first) -> None:
    rx, cam, _ = link
    jpeg = _jpeg(_image(1))
    r = FrameReceiver(captured_first=captured_first)
    _send_frame(cam, jpeg, 160, 120, index=1, skip={2}, captured_first=captured_first)
    _send_frame(cam, jpeg, 160, 120, index=2, captured_first=captured_first)
    _pump(rx, r, lambda: r.stats.completed == 1 and r.latest.capture_time_s is not None)
    assert r.stats.dropped == 1 and r.latest.index == 2
    _send_frame(cam, jpeg, 160, 120, index=3, captured_first=captured_first)
    _pump(rx, r, lambda: r.stats.completed == 2 and r.latest.capture_time_s is not None)
    assert (r.latest.index, r.latest.capture_time_s) == (3, 3.0)  # a drop does not shift later pairings
    _send_frame(cam, jpeg, 160, 120, index=4, skip={0}, captured_first=captured_first)
    _pump(rx, r, lambda: r._pending is not None and len(r._pending.received) > 0)
    r.flush()
    assert r.stats.dropped == 2


def test_hostile_handshakes_do_not_crash(link) -> None:
    rx, cam, other = link
    r = FrameReceiver(max_bytes=1 << 20)
    cam.mav.data_transmission_handshake_send(0, 2**32 - 1, 65535, 65535, 65535, 253, 50)  # huge size
    cam.mav.data_transmission_handshake_send(0, 5000, 160, 120, 20, 0, 50)  # zero payload
    cam.mav.data_transmission_handshake_send(0, 5000, 160, 120, 3, 253, 50)  # packets inconsistent
    cam.mav.data_transmission_handshake_send(9, 5000, 160, 120, 20, 253, 50)  # unknown type
    for seq in (0, 1, 65535):
        cam.mav.encapsulated_data_send(seq, [0xFF] * 253)  # data with no open frame
    _pump(rx, r, lambda: r.stats.rejected == 4 and r.stats.packets_ignored == 3)
    # Another system sends a frame while ours is in progress: ignored, ours completes.
    jpeg = _jpeg(_image(2))
    payload, packets = 253, math.ceil(len(jpeg) / 253)
    cam.mav.data_transmission_handshake_send(0, len(jpeg), 160, 120, packets, payload, 90)
    other.mav.data_transmission_handshake_send(0, 10**6, 1000, 1000, math.ceil(10**6 / 253), 253, 90)
    for seq in range(packets):
        other.mav.encapsulated_data_send(seq, [0] * 253)
        cam.mav.encapsulated_data_send(seq, list(jpeg[seq * 253 : (seq + 1) * 253].ljust(253, b"\0")))
    _pump(rx, r, lambda: r.stats.completed == 1)
    assert r.stats.rejected == 4 and r.stats.dropped == 0
    # Garbage bytes that do not decode as JPEG: counted as corrupt.
    cam.mav.data_transmission_handshake_send(0, 600, 0, 0, 3, 253, 90)
    for seq in range(3):
        cam.mav.encapsulated_data_send(seq, [seq] * 253)
    _pump(rx, r, lambda: r.stats.corrupt == 1)
    assert r.stats.completed == 1


def test_request_and_stop_handshakes(link) -> None:
    rx, cam, _ = link
    r = FrameReceiver(jpg_quality=60)
    cam.mav.heartbeat_send(30, 8, 0, 0, 0)  # so rx knows where to reply
    assert rx.recv_match(type="HEARTBEAT", blocking=True, timeout=2) is not None
    r.start(rx.mav)
    req = cam.recv_match(type="DATA_TRANSMISSION_HANDSHAKE", blocking=True, timeout=2)
    assert (req.type, req.size, req.packets, req.jpg_quality) == (0, 0, 0, 60)
    r.stop(rx.mav)
    stop = cam.recv_match(type="DATA_TRANSMISSION_HANDSHAKE", blocking=True, timeout=2)
    assert [getattr(stop, f) for f in stop.get_fieldnames()] == [0] * 7


def test_opencv_source_reads_a_video_file(tmp_path) -> None:
    path = str(tmp_path / "clip.avi")
    writer = cv2.VideoWriter(path, cv2.VideoWriter_fourcc(*"MJPG"), 10, (160, 120))
    for i in range(5):
        writer.write(cv2.cvtColor(_image(i), cv2.COLOR_RGB2BGR))
    writer.release()
    with OpenCVFrameSource(path) as src:
        frames = list(src)
    assert len(frames) == 5 and frames[0].image.shape == (120, 160, 3)
    with pytest.raises(OSError):
        OpenCVFrameSource(str(tmp_path / "missing.avi"))
