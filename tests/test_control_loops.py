"""PID, rate loop and Quad-X mixer: ArduPilot's algorithms, signs and saturation rules."""

import math
import random

import pytest

from autopilot_bridge.control.motors import (
    DesiredSpool,
    MotorConfig,
    MotorLimits,
    Motors,
    SpoolState,
)
from autopilot_bridge.control.pid import PID, PIDGains
from autopilot_bridge.control.rate import RateControl
from flightsim.multirotor import MultirotorConfig


def test_pid_integrator_clamps_and_stops_while_limited() -> None:
    pid = PID(PIDGains(1.0, 10.0, 0.0, imax=0.5))
    for _ in range(100):
        pid.update(1.0, 0.0, 0.01)
    assert pid.integrator == pytest.approx(0.5)
    pid.reset_i()
    for _ in range(10):
        pid.update(1.0, 0.0, 0.01, limit=True)
    assert pid.integrator == 0.0
    pid.integrator = 0.3
    pid.update(-1.0, 0.0, 0.01, limit=True)  # shrinking is allowed while limited
    assert pid.integrator < 0.3


def test_rate_loop_is_the_same_algorithm_as_pid() -> None:
    rp = PIDGains(0.135, 0.135, 0.0036, imax=0.5, filt_t_hz=20.0, filt_d_hz=20.0)
    yw = PIDGains(1.0, 0.1, 0.0, imax=0.5, filt_t_hz=20.0, filt_e_hz=2.5)
    rate = RateControl(rp, rp, yw, dt=0.0025)
    ref = [PID(rp), PID(rp), PID(yw)]
    lim = MotorLimits()
    rng = random.Random(1)
    for _ in range(2000):
        target = tuple(rng.uniform(-2, 2) for _ in range(3))
        meas = [rng.uniform(-2, 2) for _ in range(3)]
        lim.roll = rng.random() < 0.2
        got = rate.update(target, *meas, lim)
        want = [ref[i].update(target[i], meas[i], 0.0025, (lim.roll, lim.pitch, lim.yaw)[i]) for i in range(3)]
        assert got == pytest.approx(want, abs=1e-9)


class _Mixer:
    """Motors at full authority; ``_mix`` returns the four thrust demands of one output step."""

    def __init__(self) -> None:
        self.m = Motors(MotorConfig())
        self.m.force_unlimited()
        self.m.throttle_hover = 0.5
        self.limit = self.m.limit

    def _mix(self, roll: float, pitch: float, yaw: float, throttle: float) -> tuple[float, ...]:
        self.m.output(roll, pitch, yaw, throttle, 0.0025)
        return tuple(self.m.thrust)


def _unlimited() -> _Mixer:
    return _Mixer()


def test_mixer_signs_follow_arducopter_quad_x() -> None:
    m = _unlimited()
    level = m._mix(0.0, 0.0, 0.0, 0.5)
    assert level == pytest.approx((0.5, 0.5, 0.5, 0.5))
    # motor order: 1 front-right CCW, 2 rear-left CCW, 3 front-left CW, 4 rear-right CW
    t = m._mix(0.2, 0.0, 0.0, 0.5)  # roll right: right motors (1, 4) slow down
    assert t[0] < 0.5 and t[3] < 0.5 and t[1] > 0.5 and t[2] > 0.5
    t = m._mix(0.0, 0.2, 0.0, 0.5)  # pitch up: front motors (1, 3) speed up
    assert t[0] > 0.5 and t[2] > 0.5 and t[1] < 0.5 and t[3] < 0.5
    t = m._mix(0.0, 0.0, 0.2, 0.5)  # yaw right: CCW motors (1, 2) speed up
    assert t[0] > 0.5 and t[1] > 0.5 and t[2] < 0.5 and t[3] < 0.5


def test_mixer_keeps_outputs_in_range_and_prioritises_attitude() -> None:
    m = _unlimited()
    rng = random.Random(2)
    for _ in range(2000):
        t = m._mix(rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(-0.5, 1.5))
        assert all(-1e-9 <= x <= 1.0 + 1e-9 for x in t)
    t = m._mix(0.6, 0.0, 0.0, 1.0)  # full throttle: throttle gives way to roll
    assert max(t) == pytest.approx(1.0) and min(t) < max(t)
    assert m.limit.throttle_upper


def test_thrust_curve_inverts_the_simulated_motor() -> None:
    m = Motors(MotorConfig())
    sim = MultirotorConfig()
    for thrust in (0.0, 0.1, 0.526, 0.9, 1.0):
        assert sim.thrust_fraction(m.thrust_to_actuator(thrust)) == pytest.approx(thrust, abs=1e-9)


def test_spool_states_take_the_spool_time() -> None:
    m = Motors(MotorConfig(spool_time_s=0.5))
    dt = 0.0025
    m.desired = DesiredSpool.GROUND_IDLE
    for _ in range(400):
        out = m.output(0.0, 0.0, 0.0, 0.0, dt)
    assert m.state == SpoolState.GROUND_IDLE and out[0] == pytest.approx(0.10)  # MOT_SPIN_ARM
    m.desired = DesiredSpool.THROTTLE_UNLIMITED
    steps = 0
    while m.state != SpoolState.THROTTLE_UNLIMITED:
        m.output(0.0, 0.0, 0.0, 0.5, dt)
        steps += 1
    assert 0.5 < steps * dt < 0.75  # idle -> spin_min, then the 0.5 s throttle ramp
    m.shut_down()
    assert m.output(0.0, 0.0, 0.0, 0.5, dt) == [0.0, 0.0, 0.0, 0.0]
    assert math.isclose(m.thrust_to_actuator(0.0), 0.15)
