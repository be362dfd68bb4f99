"""The camera component over real UDP: frames arrive whole and decode to what was rendered; the
tracker reports normalised, NaN-free boxes; hostile handshakes change nothing."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agent.frames import FrameReceiver
from autopilot_bridge import world_control as wc
from autopilot_bridge.mavlink.camera import install
from autopilot_bridge.mavlink.dialect import mavlink as M


def _camera_sitl(sitl_factory, mode: str):
    h = sitl_factory(camera=mode, plugins=[lambda s: install(s, mode)])
    ack = h.command(wc.CMD_RESET, 5, 1, sysid=1, compid=wc.WORLD_CONTROL_COMPID)  # airborne, seed 5
    assert ack.result == M.MAV_RESULT_ACCEPTED
    return h


def test_camera_heartbeat_and_information(sitl_factory) -> None:
    h = _camera_sitl(sitl_factory, "tracker")
    hb = h.wait(lambda m: m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 100, 5, "camera heartbeat")
    assert hb.type == M.MAV_TYPE_CAMERA and hb.autopilot == M.MAV_AUTOPILOT_INVALID
    ack = h.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_CAMERA_INFORMATION, sysid=1, compid=100)
    assert ack.result == M.MAV_RESULT_ACCEPTED and ack.get_srcComponent() == 100
    info = h.wait(lambda m: m.get_type() == "CAMERA_INFORMATION", 3, "CAMERA_INFORMATION")
    assert (info.resolution_h, info.resolution_v) == (320, 240)
    assert h.command(M.MAV_CMD_DO_DIGICAM_CONTROL, sysid=1, compid=100).result == M.MAV_RESULT_UNSUPPORTED


def test_frames_arrive_whole_and_decode_to_the_rendered_image(sitl_factory) -> None:
    h = _camera_sitl(sitl_factory, "frames")
    receiver = FrameReceiver(camera_sysid=1, jpg_quality=80)
    receiver.start(h.mav.mav)
    h.drain(0.1)  # the request reaches the SITL while paused
    frames = []
    for m in h.advance(1000):
        f = receiver.handle(m)
        if f is not None:
            frames.append(f)
    assert 14 <= len(frames) <= 16  # 15 fps of simulated time
    assert receiver.stats.lost == 0
    rendered = h.sitl.camera.last_frame.rgb
    decoded = frames[-1].image
    assert decoded.shape == rendered.shape == (240, 320, 3)
    assert np.abs(decoded.astype(int) - rendered.astype(int)).mean() < 4.0  # JPEG q80
    assert [f.index for f in frames] == list(range(frames[0].index, frames[0].index + len(frames)))
    receiver.stop(h.mav.mav)
    h.drain(0.1)
    assert not any(m.get_type() == "ENCAPSULATED_DATA" for m in h.advance(500))


def test_tracker_reports_are_normalised_and_nan_free_when_active(sitl_factory) -> None:
    h = _camera_sitl(sitl_factory, "tracker")
    reports = [m for m in h.advance(2000) if m.get_type() == "CAMERA_TRACKING_IMAGE_STATUS"]
    assert 28 <= len(reports) <= 32
    active = [r for r in reports if r.tracking_status == M.CAMERA_TRACKING_STATUS_FLAGS_ACTIVE]
    assert len(active) >= 0.9 * len(reports)  # the intruder starts in front of the chaser
    for r in active:
        vals = (r.rec_top_x, r.rec_top_y, r.rec_bottom_x, r.rec_bottom_y, r.point_x, r.point_y)
        assert all(math.isfinite(v) and 0.0 <= v <= 1.0 for v in vals)
        assert r.rec_bottom_x > r.rec_top_x and r.rec_bottom_y > r.rec_top_y


@pytest.mark.parametrize("fields", [
    (0, 2**32 - 1, 65535, 65535, 65535, 253, 80),  # a reply-shaped handshake with a huge size
    (0, 0, 0, 0, 0, 0, 0),  # stop, never started
    (7, 0, 0, 0, 0, 0, 255),  # unknown image type, bad quality
])
def test_hostile_handshakes_are_ignored(sitl_factory, fields) -> None:
    h = _camera_sitl(sitl_factory, "frames")
    h.mav.mav.data_transmission_handshake_send(*fields)
    h.mav.mav.srcSystem = 77  # and one from another system
    h.mav.mav.data_transmission_handshake_send(0, 0, 0, 0, 65535, 0, 0)
    h.mav.mav.srcSystem = 255
    msgs = h.advance(500)
    h.check()
    assert not any(m.get_type() == "ENCAPSULATED_DATA" for m in msgs)
    assert h.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_CAMERA_INFORMATION, sysid=1, compid=100).result == 0
