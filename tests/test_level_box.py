"""`--level-box`: the box a level camera would see, checked against the camera geometry of agent.kinematics."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agent.env import EnvConfig
from agent.kinematics import image_position
from agent.level_box import level_box, level_point


@pytest.mark.parametrize("mount_deg", [0.0, 15.0])
def test_the_level_point_is_where_a_level_camera_sees_the_same_intruder(mount_deg) -> None:
    rng = np.random.default_rng(3)
    mount = math.radians(mount_deg)
    checked = 0
    for _ in range(300):
        rel = np.array([rng.uniform(3, 20), rng.uniform(-6, 6), rng.uniform(-4, 4)])
        roll, pitch, yaw = rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), rng.uniform(-math.pi, math.pi)
        rel_ned = np.array([[math.cos(yaw), -math.sin(yaw), 0], [math.sin(yaw), math.cos(yaw), 0], [0, 0, 1]]) @ rel
        tilted = image_position(rel_ned, (roll, pitch, yaw), mount_pitch_rad=mount)
        level = image_position(rel_ned, (0.0, 0.0, yaw), mount_pitch_rad=mount)
        if tilted is None or level is None or not all(0 <= c <= 1 for c in (*tilted, *level)):
            continue  # out of one of the two images: clamped, checked below
        got = level_point(*tilted, roll, pitch, mount_pitch_rad=mount)
        assert got == pytest.approx(level, abs=1e-9)
        checked += 1
    assert checked > 100


def test_a_nose_down_chaser_level_with_the_intruder_sees_it_centred() -> None:
    # pitched 15 deg nose down, the intruder dead ahead at the chaser's height: high in the camera's image
    centre_v = 0.5 - 0.5 * math.tan(math.radians(15)) / 0.75
    box = (0.45, centre_v - 0.05, 0.55, centre_v + 0.05)
    x0, y0, x1, y1 = level_box(box, (0.0, math.radians(-15.0), 1.0))
    assert (0.5 * (x0 + x1), 0.5 * (y0 + y1)) == pytest.approx((0.5, 0.5))
    assert (x1 - x0, y1 - y0) == pytest.approx((0.1, 0.1))  # the size, the range's cue, is kept


def test_what_the_level_camera_would_not_see_keeps_its_side_and_nothing_breaks() -> None:
    # pitched 40 deg nose up, a box at the top of the image: 77 deg above the horizon, off the level image
    u, v = level_point(0.5, 0.05, 0.0, math.radians(40.0))
    assert (u, v) == pytest.approx((0.5, 0.0))
    assert level_point(0.5, 0.5, 0.0, math.radians(100.0))[1] == 0.0  # behind the level camera, upwards
    assert level_box(None, (0.1, 0.2, 0.0)) is None
    box = (0.4, 0.4, 0.6, 0.6)
    assert level_box(box, None) == box and level_box(box, (math.nan, 0.0, 0.0)) == box
    with pytest.raises(ValueError, match="box_frame"):
        EnvConfig(box_frame="gimbal")


def test_a_camera_held_at_the_bodys_own_pitch_sees_what_the_body_fixed_one_sees() -> None:
    box = (0.3, 0.2, 0.4, 0.28)
    held = level_box(box, (0.0, math.radians(-6.0), 0.3), hold_down_deg=6.0)
    assert held == pytest.approx(box, abs=1e-12)
    # braking, the nose 4 deg up: held 6 deg down, the box moves up the image (where it was at cruise)
    up = level_box(box, (0.0, math.radians(4.0), 0.3), hold_down_deg=6.0)
    assert up[1] < box[1] and up[3] - up[1] == pytest.approx(box[3] - box[1])


def test_the_command_line_option() -> None:
    import argparse

    from agent.config import add_level_box_argument, box_frame_from_args, level_hold_from_args

    parser = argparse.ArgumentParser()
    add_level_box_argument(parser)
    off, flag, held = (parser.parse_args(a) for a in ([], ["--level-box"], ["--level-box", "6"]))
    assert [box_frame_from_args(a) for a in (off, flag, held)] == ["camera", "level", "level"]
    assert [level_hold_from_args(a) for a in (off, flag, held)] == [0.0, 0.0, 6.0]
    with pytest.raises(SystemExit):
        parser.parse_args(["--level-box", "nan"])


class _Trained:
    def __init__(self, **meta) -> None:
        self.metadata = {"action_scale": {}, **meta}


def test_a_policy_flown_in_another_box_frame_or_hold_pitch_is_warned_about(caplog) -> None:
    import logging

    from agent.config import warn_on_box_frame

    with caplog.at_level(logging.WARNING, logger="agent.config"):
        warn_on_box_frame(_Trained(), "camera")  # a checkpoint from before box_frame: the camera's
        warn_on_box_frame(_Trained(box_frame="level", level_hold_down_deg=6.0), "level", 6.0)
        warn_on_box_frame(object(), "level", 3.0)  # the PID: nothing trained to match
        assert caplog.records == []
        warn_on_box_frame(_Trained(), "level")
        warn_on_box_frame(_Trained(box_frame="level", level_hold_down_deg=6.0), "level", 0.0)
    messages = [r.getMessage() for r in caplog.records]
    assert len(messages) == 2 and "camera frame" in messages[0] and "--level-box 6" in messages[1]
