"""ChaseEnv over real UDP MAVLink against a kinematic lockstep peer (fast; the SITL versions are slow-marked)."""

from __future__ import annotations

import socket

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from fake_lockstep_sim import FakeLockstepSim

from agent.env import ChaseEnv, EnvConfig
from agent.reward import RewardConfig


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture()
def env():
    port = _free_port()
    e = ChaseEnv(EnvConfig(url=f"udpin:127.0.0.1:{port}", reward=RewardConfig(max_steps=60)))
    sim = FakeLockstepSim(port).start()
    yield e
    e.close()
    sim.close()


def _rollout(env: ChaseEnv, seed: int, n: int = 40) -> tuple[np.ndarray, list[float]]:
    obs, info = env.reset(options={"sim_seed": seed})
    frames, rewards = [obs], []
    for i in range(n):
        obs, r, term, trunc, info = env.step(np.array([0.2, 0.0, 0.0, 0.1 * np.sin(i / 5)], np.float32))
        frames.append(obs)
        rewards.append(r)
        if term or trunc:
            break
    return np.array(frames), rewards


def test_spaces_and_first_observation(env) -> None:
    obs, info = env.reset(seed=4)
    assert obs.shape == (5, 8) and obs.dtype == np.float32 and env.observation_space.contains(obs)
    assert info["in_view"] and info["distance_m"] > 1 and info["intruder_position_ned"] is not None
    obs, r, term, trunc, info = env.step(env.action_space.sample())
    assert env.observation_space.contains(obs) and isinstance(r, float)
    assert set(info) >= {"align", "track", "penalty", "distance_m", "box", "failure", "step"}


def test_deterministic_for_a_seed_in_lockstep(env) -> None:
    a_obs, a_r = _rollout(env, 11)
    b_obs, b_r = _rollout(env, 12)
    c_obs, c_r = _rollout(env, 11)
    assert np.array_equal(a_obs, c_obs) and a_r == c_r
    assert not np.array_equal(a_obs[: len(b_obs)], b_obs[: len(a_obs)])


def test_truncates_at_max_steps_and_passes_env_checker(env) -> None:
    env.reset(seed=1)
    steps, trunc = 0, False
    while not trunc:
        _, _, term, trunc, _ = env.step(np.zeros(4, np.float32))
        steps += 1
        if term:
            break
    assert (steps, trunc) == (60, True) or term
    check_env(env, skip_render_check=True)


class DarkBlobDetector:
    """The test peer draws the intruder as a dark rectangle on a blue sky: threshold it."""

    def detect(self, image):
        import cv2

        from agent.vision.types import Detection

        mask = (image.max(axis=2) < 80).astype(np.uint8)
        x, y, w, h = cv2.boundingRect(mask)
        return [Detection((float(x), float(y), float(x + w), float(y + h)), 0.9)] if w and h else []


def _vision_boxes(roi_zoom: float, *, ego_motion: bool = True, yaw_action: float = 0.0,
                  camera_attitude: bool = True) -> tuple[list, int]:
    port = _free_port()
    env = ChaseEnv(EnvConfig(url=f"udpin:127.0.0.1:{port}", source="vision", roi_zoom=roi_zoom,
                             ego_motion=ego_motion), detector=DarkBlobDetector())
    sim = FakeLockstepSim(port)
    sim.camera_sends_attitude = camera_attitude
    sim.start()
    try:
        obs, info = env.reset(options={"sim_seed": 5})
        boxes = []
        for _ in range(10):
            obs, r, term, trunc, info = env.step(np.array([0, 0, 0, yaw_action], np.float32))
            boxes.append(info["box"])
        stats = env.source.receiver.stats
        assert stats.completed >= 10 and stats.lost == 0 and env.source.frames_processed >= 10
        if yaw_action:
            return boxes, env.source.warps_applied
        return boxes, env.source.zoomed_passes
    finally:
        env.close()
        sim.close()


def test_vision_source_reassembles_frames_and_detects() -> None:
    boxes, zoomed = _vision_boxes(0.0)
    assert all(b is not None for b in boxes[2:]) and zoomed == 0
    x0, y0, x1, y1 = boxes[-1]
    assert 0 <= x0 < x1 <= 1 and 0 <= y0 < y1 <= 1


def test_vision_source_turns_the_track_by_the_cameras_attitude() -> None:
    # the peer's CAMERA_IMAGE_CAPTURED carries its yaw: each processed frame warps the filter's track,
    # and the box still follows the intruder across the turning image
    boxes, warps = _vision_boxes(0.0, yaw_action=0.3)
    assert warps >= 8 and all(b is not None for b in boxes[2:])
    _, off = _vision_boxes(0.0, ego_motion=False, yaw_action=0.3)
    assert off == 0
    centres = [(b[0] + b[2]) / 2 for b in boxes[2:]]
    assert centres[-1] < centres[0] - 0.02  # yawing right moves the intruder left in the image
    # a camera that sends no attitude (q NaN): the autopilot's ATTITUDE stands in
    boxes, warps = _vision_boxes(0.0, yaw_action=0.3, camera_attitude=False)
    assert warps >= 8 and all(b is not None for b in boxes[2:])


def test_vision_source_zoomed_pass_agrees_with_the_full_frame() -> None:
    # --roi-zoom 2: the detector also sees the 2x region around the tracked (small) box; its boxes,
    # mapped back to the frame, land where the full-frame pass put them
    plain, _ = _vision_boxes(0.0)
    zoomed_boxes, zoomed = _vision_boxes(2.0)
    assert zoomed >= 5
    for a, b in zip(plain[2:], zoomed_boxes[2:]):
        assert b is not None and np.allclose(a, b, atol=0.02), (a, b)
