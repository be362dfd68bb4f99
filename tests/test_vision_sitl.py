"""The vision path against the real SITL camera (`chase sitl --camera frames --lockstep`): rendered
JPEG frames over MAVLink, the shipped detector, and the ego-motion warp from the camera's own
CAMERA_IMAGE_CAPTURED attitude."""

from __future__ import annotations

import numpy as np
import pytest

from sitl_helpers import sitl, sitl_available

from agent.env import ChaseEnv, EnvConfig
from agent.vision.ego_motion import matrix_from_euler, matrix_from_quaternion
from agent.reward import RewardConfig

pytestmark = pytest.mark.slow


def test_vision_env_turns_the_track_by_the_frames_attitude(tmp_path) -> None:
    sitl_available()
    proc = sitl(tmp_path, camera="frames")
    env = ChaseEnv(EnvConfig(url=proc.url, source="vision", reward=RewardConfig(max_steps=40)))
    proc.start()
    try:
        env.connect()
        env.reset(options={"sim_seed": 4})
        seen, gaps = 0, []
        for i in range(25):
            _, _, term, trunc, info = env.step(np.array([0.0, 0.0, 0.0, 0.6], np.float32))  # yawing right
            seen += info["box"] is not None
            frame, attitude = env.source.last_frame, env.vehicle.telemetry.attitude
            assert frame is not None and frame.attitude_q is not None
            # the camera's attitude at capture is the chaser's (within one control period of yaw)
            R_frame, R_tel = matrix_from_quaternion(frame.attitude_q), matrix_from_euler(*attitude)
            gaps.append(float(np.degrees(np.arccos(np.clip((np.trace(R_frame.T @ R_tel) - 1) / 2, -1, 1)))))
            if term or trunc:
                break
        source = env.source
        assert source.frames_processed >= 20 and source.receiver.stats.lost == 0
        assert source.warps_applied >= 10, source.warps_applied
        assert max(gaps) < 12.0, gaps  # 90 deg/s x 0.1 s at most, plus the frame's place in the step
        assert seen >= 5  # the shipped detector found the intruder the mission put in front
    finally:
        env.close()
        proc.stop()


def test_vision_env_with_a_640x480_camera_detects_at_that_size(tmp_path) -> None:
    """A larger camera and detector input (the MODEL_CARD's "input size"): the frames arrive at
    640x480, the detector runs on them unshrunk, and the box filter (tuned in 320 px pixels) tracks."""
    sitl_available()
    proc = sitl(tmp_path, camera="frames", extra=["--camera-width", "640", "--camera-height", "480"])
    env = ChaseEnv(EnvConfig(url=proc.url, source="vision", detector_input=(640, 480),
                             reward=RewardConfig(max_steps=40)))
    proc.start()
    try:
        env.connect()
        env.reset(options={"sim_seed": 4})
        seen = 0
        for _ in range(20):
            _, _, term, trunc, info = env.step(np.array([0.0, 0.0, 0.0, 0.3], np.float32))
            box = info["box"]
            seen += box is not None
            if box is not None:
                assert all(0.0 <= v <= 1.0 for v in box)  # normalised by the frame, not by 320x240
            if term or trunc:
                break
        source = env.source
        assert source.last_frame is not None and source.last_frame.image.shape == (480, 640, 3)
        assert (source.detector.info.width, source.detector.info.height) == (640, 480)
        assert (source.near_detector.info.width, source.near_detector.info.height) == (320, 240)
        assert source.frames_processed >= 15 and source.receiver.stats.lost == 0
        assert seen >= 5
    finally:
        env.close()
        proc.stop()
