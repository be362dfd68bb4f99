"""Observation encoding and stacking, action scaling (agent.observation, agent.action)."""

import math

import numpy as np
import pytest

from agent.action import ACTION_SCALES, ActionScale, VelocityCommand, clip_action, scale_action, unscale_action
from agent.evaluate import EpisodeResult
from agent.kinematics import body_to_ned, image_position, in_camera_view, ned_to_body, ned_to_body_frd, wrap_pi
from agent.observation import (
    NO_BOX,
    ObservationBuilder,
    ObservationStacker,
    box_perimeter,
    decode_box,
    encode_step,
    newest_earlier_box,
    normalise_box,
    observation_bounds,
)

SCALE = ActionScale()


def test_normalise_box_clips_and_drops_empty():
    assert normalise_box((32, 24, 64, 48), 320, 240) == pytest.approx((0.1, 0.1, 0.2, 0.2))
    assert normalise_box((-10, -10, 32, 24), 320, 240) == pytest.approx((0.0, 0.0, 0.1, 0.1))
    assert normalise_box((330, 10, 400, 20), 320, 240) is None  # wholly outside
    assert normalise_box((10, 10, 10, 20), 320, 240) is None  # zero width
    assert normalise_box(None, 320, 240) is None
    assert normalise_box((float("nan"), 0, 1, 1), 320, 240) is None


def test_encode_step_layout():
    step = encode_step((0.1, 0.2, 0.3, 0.4), (4.0, -1.5, 3.0), math.pi / 2, SCALE)
    assert step.dtype == np.float32 and step.shape == (8,)
    np.testing.assert_allclose(step, [0.1, 0.2, 0.3, 0.4, 0.5, -0.5, 1.0, 0.5], rtol=1e-6)


def test_encode_step_sentinel_and_clip():
    step = encode_step(None, (100.0, 0.0, float("nan")), 3 * math.pi / 2, SCALE)
    assert list(step[:4]) == [NO_BOX] * 4
    assert step[4] == 2.0 and step[6] == 0.0  # saturated; NaN -> 0
    assert step[7] == pytest.approx(-0.5)  # 270 degrees wraps to -90
    assert decode_box(step) is None
    assert decode_box(encode_step((0.1, 0.2, 0.3, 0.4), (0, 0, 0), 0.0, SCALE)) == pytest.approx((0.1, 0.2, 0.3, 0.4))


def test_bounds_hold_every_encoding():
    low, high = observation_bounds()
    assert low.shape == high.shape == (5, 8)
    for box in (None, (0.0, 0.0, 1.0, 1.0)):
        for v in ((-50, -50, -50), (50, 50, 50)):
            for yaw in (-math.pi, 0.0, 3.1):
                s = encode_step(box, v, yaw, SCALE)
                assert np.all(s >= low[0]) and np.all(s <= high[0])


def test_stacker_reset_fills_and_push_shifts():
    st = ObservationStacker()
    first = np.arange(8, dtype=np.float32)
    s = st.reset(first)
    assert s.shape == (5, 8) and s.dtype == np.float32
    assert np.all(s == first)
    for k in range(1, 4):
        s = st.push(first + 10 * k)
    np.testing.assert_array_equal(s[:, 0], [0, 0, 10, 20, 30])  # oldest first, newest last
    s[0, 0] = 99  # a copy: the stacker is not changed
    assert st.stack[0, 0] == 0


def test_builder_uses_relative_yaw_and_body_velocity():
    b = ObservationBuilder(SCALE)
    s = b.reset(None, (0.0, 8.0, 0.0), math.pi / 2)  # heading east, flying east at 8 m/s
    np.testing.assert_allclose(s[-1, 4:], [1.0, 0.0, 0.0, 0.0], atol=1e-6)
    s = b.step((0.4, 0.4, 0.6, 0.6), (0.0, 8.0, 0.0), math.pi)  # turned to south: east is now left
    np.testing.assert_allclose(s[-1, 4:], [0.0, -2.0, 0.0, 0.5], atol=1e-6)  # -8/3 saturates at -2
    assert box_perimeter(decode_box(s[-1])) == pytest.approx(0.8)


def test_frames_roundtrip_and_wrap():
    for yaw in (-3.0, -1.0, 0.0, 0.5, 2.9):
        v = np.array([1.0, -2.0, 0.5])
        np.testing.assert_allclose(body_to_ned(ned_to_body(v, yaw), yaw), v, atol=1e-12)
    np.testing.assert_allclose(ned_to_body((1.0, 0.0, 0.0), math.pi / 2), (0.0, -1.0, 0.0), atol=1e-12)
    assert wrap_pi(math.pi) == pytest.approx(-math.pi)
    assert wrap_pi(-math.pi) == pytest.approx(-math.pi)
    assert wrap_pi(3 * math.pi / 2) == pytest.approx(-math.pi / 2)


def test_action_scaling_presets_and_clip():
    cmd = scale_action([0.5, -1.0, 0.25, 2.0], ACTION_SCALES["default"])
    assert cmd.forward_mps == pytest.approx(4.0)
    assert cmd.right_mps == pytest.approx(-3.0)
    assert cmd.down_mps == pytest.approx(0.75)
    assert cmd.yaw_rate_rads == pytest.approx(math.pi / 2)  # clipped to 1
    paper = ActionScale.preset("paper")
    assert paper.vector.tolist() == [1.0, 1.0, 1.0, 1.0]
    np.testing.assert_allclose(unscale_action(VelocityCommand(0.5, 0, -2, 0.5), paper), [0.5, 0, -1, 0.5])
    np.testing.assert_allclose(cmd.velocity_ned(math.pi / 2), [3.0, 4.0, 0.75], atol=1e-12)
    with pytest.raises(ValueError):
        clip_action([0, 0, 0, float("nan")])
    with pytest.raises(ValueError):
        clip_action([0, 0, 0])
    with pytest.raises(ValueError):
        ActionScale.preset("fast")
    with pytest.raises(ValueError):
        ActionScale(forward_mps=0.0)


def test_camera_view_geometry_uses_the_full_attitude():
    np.testing.assert_allclose(ned_to_body_frd((1.0, 0.0, 0.0), 0.0, 0.0, math.pi / 2), [0, -1, 0], atol=1e-12)
    np.testing.assert_allclose(ned_to_body_frd((1.0, 0.0, 0.0), 0.0, math.radians(30), 0.0),
                               [math.cos(math.radians(30)), 0, 0.5], atol=1e-12)  # nose up: ahead is low
    ahead = np.array([10.0, 0.0, 0.0])
    assert in_camera_view(ahead, (0.0, 0.0, 0.0)) and not in_camera_view(-ahead, (0.0, 0.0, 0.0))
    level = (0.0, 0.0, 0.0)
    edge = 0.3 * math.sqrt(2.0)  # the default 0.3 m radius, off the 45 deg side plane
    assert in_camera_view(np.array([10.0, 10.0 + edge - 0.01, 0.0]), level)  # a rim of it still shows
    assert not in_camera_view(np.array([10.0, 10.0 + edge + 0.01, 0.0]), level)
    assert in_camera_view(np.array([10.0, 10.1, 0.0]), level, radius_m=0.0) is False
    assert in_camera_view(np.array([10.0, 0.0, 7.4]), level, radius_m=0.0)  # tan(36.87 deg) = 0.75
    assert not in_camera_view(np.array([10.0, 0.0, 7.6]), level, radius_m=0.0)
    assert not in_camera_view(np.array([10.0, 0.0, 7.4]), (0.0, math.radians(10), 0.0))  # pitched up: now below
    assert not in_camera_view(np.array([41.0, 0.0, 0.0]), level)  # beyond the range a detector reaches


def test_image_position_is_the_pinhole_projection_of_the_truth():
    level = (0.0, 0.0, 0.0)
    assert image_position(np.array([10.0, 0.0, 0.0]), level) == pytest.approx((0.5, 0.5))
    assert image_position(np.array([10.0, 10.0, 0.0]), level) == pytest.approx((1.0, 0.5))  # the 45 deg edge
    assert image_position(np.array([10.0, 0.0, -7.5]), level) == pytest.approx((0.5, 0.0))  # top: tan 36.87 deg
    u, v = image_position(np.array([10.0, 0.0, 0.0]), (0.0, math.radians(10), 0.0))  # nose up: ahead is low
    assert u == pytest.approx(0.5) and v == pytest.approx(0.5 + 0.5 * math.tan(math.radians(10)) / 0.75)
    u, _ = image_position(np.array([0.0, 10.0, 0.0]), (0.0, 0.0, math.radians(90)))  # yawed east: ahead
    assert u == pytest.approx(0.5)
    assert image_position(np.array([-10.0, 0.0, 0.0]), level) is None  # behind
    assert image_position(np.array([10.0, 30.0, 0.0]), level)[0] > 1.0  # out of the frame, still placed
    for rel in (np.array([8.0, 3.0, -2.0]), np.array([5.0, -4.0, 3.0])):  # inside the view <=> inside 0..1
        u, v = image_position(rel, level)
        assert (0 <= u <= 1 and 0 <= v <= 1) == in_camera_view(rel, level, radius_m=0.0)


def test_episode_result_scores_the_ground_truth_view():
    res = EpisodeResult(seed=1, lost_steps=3, truncated=True)
    assert res.tracked and res.tracked_truth is None  # nothing known: no verdict
    for truth in (True, False, False, True, False, False, None):
        res.count_truth(truth)
    assert res.tracked_truth and res.true_in_view_fraction == pytest.approx(2 / 6)
    res.count_truth(False)  # a third step out in a row: truly lost, whatever the policy's boxes said
    assert res.tracked and not res.tracked_truth


def test_altitude_floor_fades_descent_and_climbs_back_below_it():
    from agent.action import AltitudeFloor, min_altitude_arg

    down = VelocityCommand(2.0, 0.5, 3.0, 0.1)
    up = VelocityCommand(2.0, 0.5, -1.5, 0.1)
    off = AltitudeFloor()
    assert not off.active and off.limit(down, 0.5) is down
    floor = AltitudeFloor(min_m=3.0, decel_mps2=0.5, recover_mps=1.0)
    assert floor.limit(down, 12.0) is down  # 9 m of room: 3 m/s can still brake, unchanged
    assert floor.limit(down, None) is down and floor.limit(down, math.nan) is down  # no telemetry yet
    assert floor.limit(down, 4.0).down_mps == pytest.approx(1.0)  # 1 m of room: sqrt(2 * 0.5 * 1)
    assert floor.limit(down, 3.0).down_mps == pytest.approx(-1.0)  # at the floor: climb back
    assert floor.limit(down, 1.0).down_mps == pytest.approx(-1.0)
    assert floor.limit(up, 1.0) is up  # a faster climb is kept
    assert floor.limit(up, 4.0) is up
    limited = floor.limit(down, 2.0)
    assert (limited.forward_mps, limited.right_mps, limited.yaw_rate_rads) == (2.0, 0.5, 0.1)
    with pytest.raises(ValueError, match="min_m"):
        AltitudeFloor(min_m=-1.0)
    assert min_altitude_arg("2.5") == 2.5
    for bad in ("-1", "nan", "inf", "three"):
        with pytest.raises(Exception, match="metres|finite"):
            min_altitude_arg(bad)


@pytest.mark.parametrize("mount_pitch_deg", [0.0, 15.0, -20.0])
def test_truth_with_a_tilted_camera_is_where_the_renderer_draws_it(mount_pitch_deg: float):
    """The ground truth's projection (``--camera-pitch``) against the SITL camera's own."""
    from flightsim.render.camera import CameraConfig, camera_pose, project_world
    from flightsim.state import Pose

    camera = CameraConfig(width=640, height=480, mount_offset_m=(0.0, 0.0, 0.0), mount_pitch_deg=mount_pitch_deg)
    tilt = math.radians(mount_pitch_deg)
    rng = np.random.default_rng(5)
    for _ in range(40):
        attitude = tuple(rng.uniform([-0.4, -0.4, -math.pi], [0.4, 0.4, math.pi]))
        rel = rng.uniform([-30.0, -30.0, -10.0], [30.0, 30.0, 10.0])
        pixels, in_front = project_world(camera, camera_pose(camera, Pose(np.zeros(3), np.array(attitude))), rel[None, :])
        uv = image_position(rel, attitude, mount_pitch_rad=tilt)
        if not in_front[0]:
            assert uv is None or not (0 <= uv[0] <= 1 and 0 <= uv[1] <= 1)
            continue
        assert uv == pytest.approx((pixels[0, 0] / 640, pixels[0, 1] / 480), abs=1e-9)
        inside = 0 < uv[0] < 1 and 0 < uv[1] < 1
        assert in_camera_view(rel, attitude, mount_pitch_rad=tilt, radius_m=0.0, max_range_m=1e3) == inside


def test_a_camera_tilted_up_sees_ahead_low_in_the_image():
    u, v = image_position(np.array([10.0, 0.0, 0.0]), (0.0, 0.0, 0.0), mount_pitch_rad=math.radians(15))
    assert u == pytest.approx(0.5) and v == pytest.approx(0.5 + 0.5 * math.tan(math.radians(15)) / 0.75)
    above = np.array([10.0, 0.0, -10.0 * math.tan(math.radians(15))])  # 15 deg up: the tilted centre
    assert image_position(above, (0.0, 0.0, 0.0), mount_pitch_rad=math.radians(15)) == pytest.approx((0.5, 0.5))
    low = np.array([10.0, 0.0, 7.4])  # 36.5 deg down: in a level camera's view, not in one tilted 15 deg up
    assert in_camera_view(low, (0.0, 0.0, 0.0), radius_m=0.0)
    assert not in_camera_view(low, (0.0, 0.0, 0.0), radius_m=0.0, mount_pitch_rad=math.radians(15))


def test_newest_earlier_box_is_where_a_box_gone_now_was_last_seen() -> None:
    def stack(boxes):
        return np.stack([encode_step(b, (0.0, 0.0, 0.0), 0.0, SCALE) for b in boxes])

    a, b = (0.1, 0.1, 0.2, 0.2), (0.7, 0.4, 0.8, 0.5)
    assert newest_earlier_box(stack([a, b, None, None, None])) == pytest.approx(b)
    assert newest_earlier_box(stack([a, None, None, None, b])) == pytest.approx(a)  # the newest step is not looked at
    assert newest_earlier_box(stack([None] * 4 + [a])) is None
