"""The leash (agent.leash): a chaser's setpoints never take it past a range from the chase's start
or above a ceiling; worked cases by hand, then the shield in closed loop on a point mass."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agent.action import VelocityCommand
from agent.leash import Leash


def _ne(cmd: VelocityCommand, yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([cmd.forward_mps * c - cmd.right_mps * s, cmd.forward_mps * s + cmd.right_mps * c])


def test_inside_and_off_it_changes_nothing() -> None:
    cmd = VelocityCommand(6.0, 1.0, -2.0, 0.3)
    assert Leash().limit(cmd, 0.2, np.array([500.0, 0.0]), 90.0) is cmd  # off
    leash = Leash(max_range_m=50.0, max_altitude_m=40.0)
    assert leash.limit(cmd, 0.2, np.array([3.0, -4.0]), 10.0) is cmd  # 5 m out of 50, 30 m below the ceiling
    assert leash.limit(cmd, None, None, None) is cmd  # nothing known: nothing shaped


def test_near_the_range_only_the_outward_speed_is_capped() -> None:
    leash = Leash(max_range_m=20.0, decel_mps2=0.5)
    # 19 m north, heading east (yaw 90 deg), flying 5 m/s left (= north, outwards) and 4 m/s forward (east)
    cmd = VelocityCommand(4.0, -5.0, 0.0, 0.1)
    out = leash.limit(cmd, math.pi / 2, np.array([19.0, 0.0]), None)
    ne = _ne(out, math.pi / 2)
    assert ne[0] == pytest.approx(math.sqrt(2 * 0.5 * 1.0))  # 1 m left: sqrt(2 a d) = 1 m/s outwards
    assert ne[1] == pytest.approx(4.0)  # along the circle: untouched, so it can slide round
    assert out.yaw_rate_rads == 0.1 and out.down_mps == 0.0


def test_past_the_range_it_comes_back_and_inwards_is_never_capped() -> None:
    leash = Leash(max_range_m=20.0, recover_mps=1.0)
    out = leash.limit(VelocityCommand(3.0, 0.0, 0.0, 0.0), 0.0, np.array([0.0, -25.0]), None)  # 25 m west, heading north
    assert _ne(out, 0.0) @ np.array([0.0, -1.0]) == pytest.approx(-1.0)  # 1 m/s back east
    assert _ne(out, 0.0)[0] == pytest.approx(3.0)
    inwards = VelocityCommand(0.0, 3.0, 0.0, 0.0)  # heading north, flying right = east = inwards
    assert leash.limit(inwards, 0.0, np.array([0.0, -25.0]), None) is inwards


def test_the_ceiling_caps_the_climb_and_brings_it_down() -> None:
    leash = Leash(max_altitude_m=30.0, decel_mps2=0.5, recover_mps=1.0)
    assert leash.limit(VelocityCommand(0, 0, -3.0, 0), None, None, 26.0).down_mps == pytest.approx(-2.0)  # 4 m left
    assert leash.limit(VelocityCommand(0, 0, -3.0, 0), None, None, 31.0).down_mps == pytest.approx(1.0)  # above
    descent = VelocityCommand(0, 0, 2.0, 0)
    assert leash.limit(descent, None, None, 31.0) is descent


def test_bad_settings_are_refused() -> None:
    for bad in ({"max_range_m": -1.0}, {"max_altitude_m": math.nan}, {"decel_mps2": math.inf}):
        with pytest.raises(ValueError, match="Leash"):
            Leash(**bad)


def test_a_point_mass_chasing_outwards_stays_inside() -> None:
    """A vehicle that reaches each setpoint with a bounded acceleration (1 m/s^2, twice the leash's
    assumption) told to fly 8 m/s away for 30 s ends near the range and never much past it."""
    leash = Leash(max_range_m=30.0)
    pos, vel, dt, worst = np.zeros(2), np.zeros(2), 0.1, 0.0
    yaw = 0.7
    for _ in range(300):
        cmd = leash.limit(VelocityCommand(8.0, 2.0, 0.0, 0.0), yaw, pos, None)
        target = _ne(cmd, yaw)
        dv = target - vel
        vel = vel + dv * min(1.0, 1.0 * dt / max(np.linalg.norm(dv), 1e-9))
        pos = pos + vel * dt
        worst = max(worst, float(np.linalg.norm(pos)))
    assert 28.0 < float(np.linalg.norm(pos)) <= 30.5 and worst <= 31.0
