"""ChaseEnv and MavlinkVehicle against the real SITL (`chase sitl --lockstep`) over real UDP."""

from __future__ import annotations

import os
import signal
import time

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from sitl_helpers import sitl, sitl_available

from agent.env import ChaseEnv, EnvConfig
from agent.reward import RewardConfig
from agent.vehicle import MavlinkVehicle, VehicleTimeout

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def lockstep_env(tmp_path_factory):
    sitl_available()
    tmp = tmp_path_factory.mktemp("sitl")
    proc = sitl(tmp)
    env = ChaseEnv(EnvConfig(url=proc.url, reward=RewardConfig(max_steps=80)))
    proc.start()
    try:
        env.connect()
    except Exception:
        proc.check_alive()
        raise
    env.sitl = proc
    yield env
    env.close()
    proc.stop()


def _rollout(env: ChaseEnv, seed: int, n: int = 30):
    obs, info = env.reset(options={"sim_seed": seed})
    out = [obs]
    rewards, dist = [], []
    for i in range(n):
        obs, r, term, trunc, info = env.step(np.array([0.1, 0.0, 0.0, 0.2 * np.sin(i / 4)], np.float32))
        out.append(obs)
        rewards.append(r)
        dist.append(info["distance_m"])
        if term or trunc:
            break
    return np.array(out), rewards, dist


def test_reset_gives_a_flying_chaser_and_ground_truth(lockstep_env) -> None:
    obs, info = lockstep_env.reset(seed=3)
    assert lockstep_env.observation_space.contains(obs)
    assert lockstep_env.vehicle.mode == 4 and lockstep_env.vehicle.armed
    assert info["distance_m"] is not None and 1.0 < info["distance_m"] < 30.0
    assert info["sim_time_s"] == pytest.approx(0.1, abs=0.05)


def test_deterministic_for_a_seed(lockstep_env) -> None:
    a, ra, da = _rollout(lockstep_env, 21)
    b, rb, db = _rollout(lockstep_env, 22)
    c, rc, dc = _rollout(lockstep_env, 21)
    assert np.array_equal(a, c) and ra == rc and da == dc
    assert not (len(a) == len(b) and np.array_equal(a, b))


def test_ground_truth_view_agrees_with_the_onboard_tracker(lockstep_env) -> None:
    """``info["truly_in_view"]`` (the camera's geometry from the two vehicles' telemetry) against the
    simulator's own tracker, which projects the intruder's mesh: they differ only by tracker misses."""
    env = lockstep_env
    obs, info = env.reset(options={"sim_seed": 5})
    pairs = []
    for i in range(120):
        yaw_rate = 1.0 if i < 60 else 0.0  # a full turn first: the intruder leaves the view and comes back
        obs, r, term, trunc, info = env.step(np.array([0.0, 0.0, 0.0, yaw_rate], np.float32))
        pairs.append((info["truly_in_view"], info["in_view"]))
        if term or trunc:
            break
    assert all(truth is not None for truth, _ in pairs)
    assert {truth for truth, _ in pairs} == {True, False}
    assert sum(truth == seen for truth, seen in pairs) >= 0.9 * len(pairs)


def test_passes_the_gymnasium_env_checker(lockstep_env) -> None:
    check_env(lockstep_env, skip_render_check=True)


def test_a_frozen_simulator_is_a_timeout_not_a_hang(lockstep_env) -> None:
    env = lockstep_env
    env.reset(seed=1)
    env.vehicle.config.advance_timeout_s = 1.0
    os.kill(env.sitl.proc.pid, signal.SIGSTOP)
    try:
        t0 = time.monotonic()
        with pytest.raises(VehicleTimeout, match="did not finish a 100 ms lockstep span"):
            env.step(np.zeros(4, np.float32))
        assert time.monotonic() - t0 < 3
    finally:
        os.kill(env.sitl.proc.pid, signal.SIGCONT)
        env.vehicle.config.advance_timeout_s = 10.0
    time.sleep(0.2)
    env.vehicle.pump(0.2)  # the late ack of the timed-out span
    env.reset(seed=1)  # and the environment is usable again


def test_guided_workflow_from_the_ground_in_lockstep(tmp_path) -> None:
    """Boot on the ground: GUIDED, arm (retrying through pre-arm), takeoff, body-frame velocity, land."""
    sitl_available()
    proc = sitl(tmp_path, camera="off")
    v = MavlinkVehicle(proc.url, lockstep=True, sysid=1, arm_timeout_s=120, takeoff_timeout_s=60)
    proc.start()
    try:
        v.wait_heartbeat()
        v.reset(7, airborne=False)
        v.request_streams(10)
        v.advance(200)
        assert not v.armed and v.telemetry.altitude_m == pytest.approx(0.0, abs=0.3)
        v.set_mode(4)
        v.arm()
        v.takeoff(5.0)
        assert v.telemetry.altitude_m > 4.7
        yaw0 = v.telemetry.yaw
        for _ in range(30):  # 3 s forward 2 m/s, turning right 20 deg/s
            v.send_velocity_body(2.0, 0.0, 0.0, np.radians(20))
            v.advance(100)
        speed = float(np.linalg.norm(v.telemetry.velocity_ned[:2]))
        assert speed > 1.0 and v.flight_problem() is None
        turned = (v.telemetry.yaw - yaw0 + np.pi) % (2 * np.pi) - np.pi
        assert turned > np.radians(20)
        v.set_mode(5)  # someone switches to LOITER: the agent must notice
        assert "mode changed to LOITER" in v.flight_problem()
    finally:
        v.close()
        proc.stop()


def test_altitude_floor_stops_a_full_descent_above_it(lockstep_env) -> None:
    from dataclasses import replace

    from agent.action import AltitudeFloor

    env = lockstep_env
    dive = np.array([0.0, 0.0, 1.0, 0.0], np.float32)  # full speed down (3 m/s)

    def lowest(floor_m: float, steps: int = 45) -> tuple[float, float]:
        env.reset(options={"sim_seed": 11})
        start = env.vehicle.telemetry.altitude_m
        env.config.altitude_floor = AltitudeFloor(min_m=start - floor_m) if floor_m else AltitudeFloor()
        low = start
        for _ in range(steps):
            _, _, term, trunc, _ = env.step(dive)
            low = min(low, env.vehicle.telemetry.altitude_m)
            if term or trunc:
                break
        return start, low

    saved = env.config.altitude_floor
    try:
        start, low = lowest(3.0)  # the floor 3 m below the start (about 6 m above home)
        assert start - 3.0 - 0.5 < low < start - 1.5
        start, low_free = lowest(0.0, steps=30)  # unconstrained, 3 s of it: below that floor
        assert low_free < start - 3.5 and low_free > 0.3
    finally:
        env.config = replace(env.config, altitude_floor=saved)


def test_a_tilted_camera_reaches_the_sitl_and_the_ground_truth(tmp_path) -> None:
    """``--camera-pitch``: the SITL started for the run mounts its camera so (the onboard tracker's
    box), and the ground truth's projection (``info["true_centre"]``) uses the same tilt."""
    import argparse

    from sitl_helpers import free_instance

    from agent.config import add_env_arguments, open_env

    sitl_available()
    parser = argparse.ArgumentParser()
    add_env_arguments(parser)
    args = parser.parse_args(["-I", str(free_instance()), "--camera-pitch", "20", "--max-steps", "60"])
    offsets = []
    with open_env(args, tmp_path) as env:
        assert env.config.camera_mount_pitch_deg == 20.0
        env.reset(options={"sim_seed": 4})
        for i in range(40):
            _, _, term, trunc, info = env.step(np.array([0.0, 0.0, 0.3 if i < 20 else -0.3, 0.0], np.float32))
            if info["box"] is not None and info["true_centre"] is not None:
                (x0, y0, x1, y1), (u, v) = info["box"], info["true_centre"]
                offsets.append((abs((x0 + x1) / 2 - u), abs((y0 + y1) / 2 - v)))
            if term or trunc:
                break
    assert len(offsets) >= 20
    # the box is the intruder's drawn outline, the truth its origin: a few pixels apart at most; a
    # 20 deg tilt left out of the truth would put them ~0.2 of the image height apart
    assert max(dy for _, dy in offsets) < 0.05 and max(dx for dx, _ in offsets) < 0.05


def test_the_level_box_takes_the_chasers_pitch_out_of_the_observation(lockstep_env) -> None:
    """``box_frame="level"`` (``--level-box``): while the chaser pitches to speed up and brake, the
    observation's box stays where a level camera sees the intruder; the logged box is the camera's."""
    import math

    from agent.kinematics import image_position

    env = lockstep_env
    env.config.box_frame = "level"
    try:
        env.reset(options={"sim_seed": 4})
        rows = []
        for i in range(24):
            forward = 1.0 if i < 12 else -1.0  # full speed ahead, then a hard brake: the nose down, then up
            obs, _, term, trunc, info = env.step(np.array([forward, 0.0, 0.0, 0.0], np.float32))
            t = env.vehicle.telemetry
            rel = env.relative_position()
            level_truth = image_position(rel, (0.0, 0.0, t.yaw)) if rel is not None else None
            if info["box"] is not None and level_truth is not None and obs[-1][0] >= 0:
                x0, y0, x1, y1 = (float(v) for v in obs[-1][0:4])
                rows.append((math.degrees(t.attitude[1]), (y0 + y1) / 2, sum(info["box"][1::2]) / 2, level_truth[1]))
            if term or trunc:
                break
    finally:
        env.config.box_frame = "camera"
    tilted = [r for r in rows if abs(r[0]) > 5.0]
    assert len(tilted) >= 8, rows
    assert {r[0] > 0 for r in tilted} == {True, False}  # nose down and nose up both flown
    # the observation's box sits on the level camera's truth; the camera's own is pitched off it
    # the observation's box sits on the level camera's truth (up to a tracker report's lag behind the
    # attitude while the pitch swings 5 deg a step); the camera's own is pitched a quarter image off it
    level_err = [abs(level - truth) for _, level, _, truth in tilted]
    assert max(level_err) < 0.05 and sum(level_err) / len(level_err) < 0.025
    assert max(abs(raw - truth) for _, _, raw, truth in tilted) > 0.15
