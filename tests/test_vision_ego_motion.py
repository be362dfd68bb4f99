"""Ego-motion warp: checked against the renderer's own projection, and its effect on the box filter."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from agent.frames import FrameReceiver
from agent.vision.box_filter import BoxFilter
from agent.vision.ego_motion import EgoMotionConfig, PixelWarp, matrix_from_euler, matrix_from_quaternion
from agent.vision.types import Detection
from autopilot_bridge.mavlink.view import euler_to_quaternion as _quaternion
from flightsim.render.camera import CameraConfig, camera_pose, project_gl
from flightsim.state import Pose


def _pixel(camera: CameraConfig, euler: tuple[float, float, float], point_ned: np.ndarray) -> np.ndarray:
    """Where the renderer's camera (mount pitch and offset included) sees a world point."""
    cam = camera_pose(camera, Pose(np.zeros(3), np.array(euler)))
    return project_gl(camera, cam.world_to_gl(point_ned[None, :]))[0]


@pytest.mark.parametrize("hfov, mount_pitch", [(90.0, 0.0), (70.0, 15.0), (110.0, -20.0)])
def test_warp_moves_a_distant_point_as_the_renderer_sees_it(hfov: float, mount_pitch: float) -> None:
    camera = CameraConfig(hfov_deg=hfov, mount_pitch_deg=mount_pitch)
    ego = EgoMotionConfig(hfov_deg=hfov, mount_pitch_deg=mount_pitch)
    rng = np.random.default_rng(3)
    for _ in range(30):
        then = tuple(rng.uniform([-0.4, -0.4, -math.pi], [0.4, 0.4, math.pi]))
        now = tuple(np.array(then) + rng.uniform(-0.15, 0.15, 3))
        # a point 400 m out along a ray inside the first view: far enough that the 0.1 m mount
        # offset does not matter, so only the rotation moves it
        R_then = matrix_from_euler(*then)
        p = math.radians(mount_pitch)
        axis_body = np.array([math.cos(p), rng.uniform(-0.3, 0.3), -math.sin(p) + rng.uniform(-0.2, 0.2)])
        point = R_then @ axis_body / np.linalg.norm(axis_body) * 400.0
        before, after = _pixel(camera, then, point), _pixel(camera, now, point)
        warped = PixelWarp(R_then, matrix_from_euler(*now), camera.width, camera.height, ego)(*before)
        assert warped is not None and np.allclose(warped, after, atol=0.05), (before, after, warped)


def test_yaw_right_moves_the_image_left_by_f_tan() -> None:
    warp = PixelWarp(matrix_from_euler(0, 0, 0), matrix_from_euler(0, 0, math.radians(10)), 320, 240)
    u, v = warp(160.0, 120.0)
    assert u == pytest.approx(160.0 - 160.0 * math.tan(math.radians(10))) and v == pytest.approx(120.0)
    # a quarter turn carries the image centre out of the camera's half-space
    assert PixelWarp(matrix_from_euler(0, 0, 0), matrix_from_euler(0, 0, math.pi / 2 + 0.1), 320, 240)(160, 120) is None


def test_quaternion_the_camera_sends_is_the_attitude() -> None:
    rng = np.random.default_rng(0)
    for _ in range(20):
        euler = tuple(rng.uniform([-0.8, -0.8, -math.pi], [0.8, 0.8, math.pi]))
        assert np.allclose(matrix_from_quaternion(_quaternion(euler)), matrix_from_euler(*euler), atol=1e-9)
    for bad in ([0, 0, 0, 0], [math.nan, 0, 0, 1], [1, 0, 0], [5, 0, 0, 0]):
        assert matrix_from_quaternion(bad) is None


def test_config_rejects_impossible_cameras() -> None:
    with pytest.raises(ValueError, match="hfov"):
        EgoMotionConfig(hfov_deg=0.0)
    with pytest.raises(ValueError, match="mount pitch"):
        EgoMotionConfig(mount_pitch_deg=math.nan)


def _det(cx: float, cy: float, size: float = 5.0) -> Detection:
    return Detection((cx - size / 2, cy - size / 2, cx + size / 2, cy + size / 2), 0.9)


def _coast_error(with_warp: bool) -> float:
    """A 5 px intruder at a fixed bearing while the chaser's yaw rate swings (0.1 s frames);
    the detector misses frames 20-24. The worst distance of the coasted box from the truth."""
    f = BoxFilter()
    target = matrix_from_euler(0, 0, 0.3) @ np.array([1.0, 0.0, 0.05])  # a world ray, 0.3 rad right
    prev = None
    worst = 0.0
    yaw = 0.0
    for k in range(25):
        yaw += 0.1 * 1.2 * math.sin(k / 3.0)  # up to ~70 deg/s, changing sign
        R = matrix_from_euler(0, 0, yaw)
        ray = R.T @ target
        truth = (160 + 160 * ray[1] / ray[0], 120 + 160 * ray[2] / ray[0])
        if with_warp and prev is not None:
            f.apply_warp(PixelWarp(prev, R, 320, 240))
        prev = R
        out = f.update([_det(*truth)] if k < 20 else [])
        assert out is not None
        if k >= 20:
            cx, cy = (out.box_px[0] + out.box_px[2]) / 2, (out.box_px[1] + out.box_px[3]) / 2
            worst = max(worst, math.hypot(cx - truth[0], cy - truth[1]))
    return worst


def test_warp_keeps_a_coasted_box_on_the_intruder_while_the_chaser_turns() -> None:
    with_warp, without = _coast_error(True), _coast_error(False)
    assert with_warp < 2.0, with_warp  # the intruder does not move in the world: nothing to coast
    assert without > 10.0, without  # the raw-pixel filter extrapolates the chaser's old yaw rate


def test_apply_warp_moves_the_track_or_drops_it_behind_the_camera() -> None:
    f = BoxFilter()
    f.apply_warp(lambda u, v: (u + 1, v))  # no track: nothing to move
    assert not f.active
    f.update([_det(100, 100)])
    f.apply_warp(lambda u, v: (u + 7, v - 3))
    assert f.predicted_box(0.0) == pytest.approx((104.5, 94.5, 109.5, 99.5))
    f.apply_warp(lambda u, v: None)
    assert not f.active


def _captured(q: list[float]) -> mavlink.MAVLink_message:
    msg = mavlink.MAVLink_camera_image_captured_message(1000, 0, 1, 0, 0, 0, 0, q, 7, 1, b"")
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=100)
    return mav.parse_char(msg.pack(mav))


def _frame_with(q: list[float]):
    import cv2

    receiver = FrameReceiver(1, 100)
    receiver.handle(_captured(q))
    data = cv2.imencode(".jpg", np.zeros((24, 32, 3), np.uint8))[1].tobytes()
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=100)
    receiver.handle(mav.parse_char(mavlink.MAVLink_data_transmission_handshake_message(
        0, len(data), 32, 24, -(-len(data) // 253), 253, 75).pack(mav)))
    frame = None
    for seq in range(-(-len(data) // 253)):
        chunk = list(data[seq * 253:(seq + 1) * 253].ljust(253, b"\0"))
        frame = receiver.handle(mav.parse_char(mavlink.MAVLink_encapsulated_data_message(seq, chunk).pack(mav))) or frame
    return frame


def test_frame_carries_the_captured_attitude_or_none() -> None:
    q = _quaternion((0.1, -0.2, 1.0))
    frame = _frame_with(q)
    assert frame is not None and frame.index == 7 and np.allclose(frame.attitude_q, q, atol=1e-6)
    assert _frame_with([math.nan] * 4).attitude_q is None
    assert _frame_with([0.0] * 4).attitude_q is None
