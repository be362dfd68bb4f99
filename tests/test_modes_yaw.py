"""Auto-yaw (AC/autoyaw.cpp) as GUIDED uses it: relative, absolute, rate, travel direction."""

import math

import pytest

from autopilot_bridge.control.attitude import AttitudeConfig, AttitudeControl
from autopilot_bridge.control.position import PosConfig, PosControl
from autopilot_bridge.modes import MODE_NAMES, NOT_ARMABLE, ModeNumber
from autopilot_bridge.modes.yaw import AutoYaw, AutoYawMode, YawRequest

DT = 0.02


def _yaw() -> tuple[AutoYaw, AttitudeControl, PosControl]:
    att = AttitudeControl(AttitudeConfig())
    pos = PosControl(PosConfig(), 0.5)
    return AutoYaw(att, pos), att, pos


def test_relative_yaw_slews_at_the_slew_limit_and_adds_up() -> None:
    ay, att, _ = _yaw()
    ay.apply_request(YawRequest("angle", math.radians(30.0), relative=True), 2)
    assert ay.mode is AutoYawMode.FIXED
    rate_only, angle, _ = ay.heading(0.25)
    assert not rate_only and angle == pytest.approx(math.radians(15.0))  # 60 deg/s default slew
    ay.apply_request(YawRequest("angle", math.radians(30.0), relative=True), 2)  # re-targets from here
    for _ in range(100):
        _, angle, _ = ay.heading(DT)
    assert math.degrees(angle) == pytest.approx(45.0)


def test_absolute_angle_direction_and_angle_rate() -> None:
    ay, att, _ = _yaw()
    ay.set_fixed_yaw(350.0, 0.0, 1, False)  # clockwise the long way round
    assert ay._fixed_offset == pytest.approx(math.radians(350.0))
    ay.apply_request(YawRequest("angle_rate", math.radians(10.0), math.radians(5.0)), 2)
    _, angle, rate = ay.heading(1.0)
    assert math.degrees(angle) == pytest.approx(15.0) and math.degrees(rate) == pytest.approx(5.0)
    ay.timeout()  # GUID_TIMEOUT: the rate stops, the angle stays
    _, angle, rate = ay.heading(1.0)
    assert rate == 0.0 and math.degrees(angle) == pytest.approx(15.0)


def test_rate_request_and_timeout_hold() -> None:
    ay, att, _ = _yaw()
    ay.apply_request(YawRequest("rate", rate_rads=0.5), 2)
    assert ay.heading(DT) == (True, att.yaw_t, 0.5)
    ay.timeout()
    assert ay.mode is AutoYawMode.HOLD and ay.heading(DT)[2] == 0.0


def test_no_yaw_faces_the_travel_direction_above_5_percent_of_wpnav_speed() -> None:
    ay, att, pos = _yaw()
    att.yaw_t = 0.3
    ay.apply_request(YawRequest(), 2)
    assert ay.mode is AutoYawMode.LOOK_AT_NEXT_WP
    pos.vel_des_n, pos.vel_des_e = 0.0, 0.4  # below 0.5 m/s: keep the heading
    assert ay.heading(DT)[1] == pytest.approx(0.3)
    pos.vel_des_n, pos.vel_des_e = -1.0, 0.0
    assert ay.heading(DT)[1] == pytest.approx(math.pi)
    ay.apply_request(YawRequest(), 0)  # WP_YAW_BEHAVIOR 0: never turn
    assert ay.mode is AutoYawMode.HOLD


def test_mode_table_matches_arducopter() -> None:
    assert ModeNumber.GUIDED == 4 and ModeNumber.LAND == 9 and ModeNumber.BRAKE == 17
    assert 8 not in MODE_NAMES and 10 not in MODE_NAMES and 12 not in MODE_NAMES
    assert ModeNumber.LAND in NOT_ARMABLE and ModeNumber.GUIDED not in NOT_ARMABLE
    assert not YawRequest("rate", rate_rads=math.inf).is_valid()
