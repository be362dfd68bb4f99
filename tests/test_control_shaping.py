"""Kinematic shaping (AP_Math control.cpp equivalents): limits hold, targets are reached."""

import math

import pytest

from autopilot_bridge.control.position import kinematic_limit
from autopilot_bridge.control.shaping import (
    inv_sqrt_controller,
    shape_pos_vel_accel,
    shape_pos_vel_accel_xy,
    shape_vel_accel,
    shape_vel_accel_xy,
    sqrt_controller,
    wrap_pi,
)

DT = 0.01


def test_sqrt_controller_is_linear_near_zero_and_sqrt_far_away() -> None:
    assert sqrt_controller(0.1, 2.0, 5.0, 0.0) == pytest.approx(0.2)
    far = sqrt_controller(10.0, 2.0, 5.0, 0.0)
    assert far == pytest.approx(math.sqrt(2 * 5.0 * (10.0 - 5.0 / 4.0 / 2.0)))
    assert sqrt_controller(-10.0, 2.0, 5.0, 0.0) == pytest.approx(-far)
    # never more than closes the error in one step
    assert sqrt_controller(0.01, 100.0, 0.0, 0.1) == pytest.approx(0.1)


def test_inv_sqrt_controller_inverts() -> None:
    for out in (0.1, 1.0, 5.0):
        err = inv_sqrt_controller(out, 1.0, 2.5)
        assert sqrt_controller(err, 1.0, 2.5, 0.0) == pytest.approx(out, rel=1e-6)


def test_velocity_shaping_respects_accel_and_jerk_and_settles() -> None:
    vel = acc = 0.0
    amax, jmax = 2.5, 5.0
    peak_acc = peak_jerk = 0.0
    for _ in range(int(4.0 / DT)):
        new = shape_vel_accel(2.0, 0.0, vel, acc, -amax, amax, jmax, DT, True)
        peak_jerk = max(peak_jerk, abs(new - acc) / DT)
        acc = new
        vel += acc * DT
        peak_acc = max(peak_acc, abs(acc))
    assert peak_acc <= amax + 1e-9
    assert peak_jerk <= jmax + 1e-6
    assert vel == pytest.approx(2.0, abs=0.01)


def test_xy_velocity_shaping_keeps_direction() -> None:
    vx = vy = ax = ay = 0.0
    for _ in range(int(4.0 / DT)):
        ax, ay = shape_vel_accel_xy(3.0, 4.0, 0.0, 0.0, vx, vy, ax, ay, 2.5, 5.0, DT, True)
        assert math.hypot(ax, ay) <= 2.5 + 1e-9
        vx += ax * DT
        vy += ay * DT
    assert (vx, vy) == pytest.approx((3.0, 4.0), abs=0.02)


def test_position_shaping_reaches_target_within_speed_limit() -> None:
    px = py = vx = vy = ax = ay = 0.0
    top = 0.0
    for _ in range(int(20.0 / DT)):
        ax, ay = shape_pos_vel_accel_xy(30.0, 0.0, 0.0, 0.0, 0.0, 0.0, px, py, vx, vy, ax, ay,
                                        5.0, 2.5, 5.0, DT, False)
        vx += ax * DT
        vy += ay * DT
        px += vx * DT
        py += vy * DT
        top = max(top, math.hypot(vx, vy))
    assert top <= 5.0 + 0.05
    assert px == pytest.approx(30.0, abs=0.05)


def test_vertical_position_shaping_does_not_overshoot() -> None:
    z = v = a = 0.0
    peak = 0.0
    for _ in range(int(15.0 / DT)):
        a = shape_pos_vel_accel(10.0, 0.0, 0.0, z, v, a, -1.5, 2.5, -1.0, 1.0, 5.0, DT, True)
        v += a * DT
        z += v * DT
        peak = max(peak, z)
        assert v <= 2.5 + 1e-6
    assert peak < 10.0 + 0.02
    assert z == pytest.approx(10.0, abs=0.01)


def test_kinematic_limit_splits_speed_along_the_direction() -> None:
    assert kinematic_limit(1.0, 0.0, 0.0, 10.0, 2.5, 1.5) == pytest.approx(10.0)
    assert kinematic_limit(0.0, 0.0, 1.0, 10.0, 2.5, 1.5) == pytest.approx(2.5)
    assert kinematic_limit(0.0, 0.0, -1.0, 10.0, 2.5, 1.5) == pytest.approx(1.5)
    d = 1.0 / math.sqrt(2.0)
    v = kinematic_limit(d, 0.0, d, 10.0, 2.5, 1.5)
    assert v * d == pytest.approx(2.5)  # the climb limit binds


def test_wrap_pi() -> None:
    assert wrap_pi(math.pi) == pytest.approx(-math.pi)
    assert wrap_pi(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    assert wrap_pi(-0.25) == -0.25
