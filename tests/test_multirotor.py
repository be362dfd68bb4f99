"""Real JSBSim: the Iris model flies, its conventions hold, and bad input never reaches JSBSim."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flightsim.geodesy import ned_to_geodetic
from flightsim.multirotor import GRAVITY, Multirotor, MultirotorConfig

DT = 1.0 / 400.0


@pytest.fixture(scope="module")
def quad() -> Multirotor:
    return Multirotor(MultirotorConfig(), dt=DT)


def run(quad: Multirotor, commands, seconds: float, wind=None):
    cmd = np.asarray(commands, dtype=float)
    state = quad.state
    for _ in range(int(round(seconds / DT))):
        state = quad.step(cmd, wind)
    return state


def test_hover_throttle_matches_thrust_curve() -> None:
    cfg = MultirotorConfig()
    assert cfg.thrust_to_weight == pytest.approx(1.9)
    assert 4 * cfg.max_thrust_n * cfg.thrust_fraction(cfg.hover_throttle) == pytest.approx(cfg.weight_n)
    assert 0.3 < cfg.hover_throttle < 0.8


def test_hover_holds_altitude(quad: Multirotor) -> None:
    quad.reset((3.0, -2.0, -10.0), 0.7, airborne=True)
    start = quad.state
    assert not start.on_ground
    assert start.accel_body[2] == pytest.approx(-quad.local_gravity_mps2, abs=1e-3)
    state = run(quad, [quad.config.hover_throttle] * 4, 3.0)
    assert np.allclose(state.position_ned, (3.0, -2.0, -10.0), atol=0.01)
    assert np.allclose(state.velocity_ned, 0.0, atol=0.005)
    assert state.yaw == pytest.approx(0.7, abs=1e-4)
    assert state.time_s - start.time_s == pytest.approx(3.0)


def test_free_fall_accelerates_at_g(quad: Multirotor) -> None:
    quad.reset((0.0, 0.0, -50.0), 0.0, airborne=True)
    # The motors spin down through their lag and drag grows with speed: look at a short fall.
    state = run(quad, [0.0] * 4, 0.4)
    assert 0.85 * GRAVITY * 0.4 < state.velocity_ned[2] < GRAVITY * 0.4
    state = run(quad, [0.0] * 4, 0.1)
    # Specific force is drag only: small and pointing up (negative body z).
    assert -0.8 * 5.0 / quad.config.mass_kg < state.accel_body[2] < 0.0


def test_on_ground_at_rest(quad: Multirotor) -> None:
    quad.reset((5.0, 6.0, 0.0), -2.0, airborne=False)
    state = run(quad, [0.0] * 4, 0.5)
    assert state.on_ground
    assert np.allclose(state.accel_body, (0.0, 0.0, -quad.local_gravity_mps2), atol=0.02)
    assert np.allclose(state.position_ned[:2], (5.0, 6.0), atol=1e-3)
    assert state.position_ned[2] == pytest.approx(-quad.config.rest_height_m, abs=0.001)
    assert np.allclose(state.velocity_ned, 0.0, atol=1e-3)
    assert state.yaw == pytest.approx(-2.0, abs=1e-4)


@pytest.mark.parametrize(
    ("delta", "axis", "sign"),
    [
        ((-1, 1, 1, -1), 0, +1),  # left motors (2 rear-left, 3 front-left) up: roll right
        ((1, -1, 1, -1), 1, +1),  # front motors (1, 3) up: pitch nose up
        ((1, 1, -1, -1), 2, +1),  # CCW motors (1, 2) up: yaw clockwise seen from above
    ],
)
def test_differential_thrust_signs(quad: Multirotor, delta, axis: int, sign: int) -> None:
    quad.reset((0.0, 0.0, -20.0), 0.0, airborne=True)
    cmd = quad.config.hover_throttle + 0.03 * np.asarray(delta, dtype=float)
    state = run(quad, cmd, 0.1)
    rates = state.body_rates
    assert sign * rates[axis] > 0.01
    others = [i for i in range(3) if i != axis]
    assert np.all(np.abs(rates[others]) < 1e-3 * max(1.0, abs(rates[axis]) * 100))
    assert abs(state.position_ned[2] + 20.0) < 0.05  # total thrust unchanged


@pytest.mark.parametrize(
    "bad",
    [
        [math.nan, 0.5, 0.5, 0.5],
        [0.5, math.inf, 0.5, 0.5],
        [0.5, 0.5, 1.01, 0.5],
        [0.5, 0.5, 0.5, -0.01],
        [0.5, 0.5, 0.5],
    ],
)
def test_bad_motor_commands_raise_and_leave_state_finite(quad: Multirotor, bad) -> None:
    quad.reset((0.0, 0.0, -10.0), 0.0, airborne=True)
    with pytest.raises(ValueError):
        quad.step(np.asarray(bad, dtype=float))
    state = run(quad, [quad.config.hover_throttle] * 4, 0.05)
    assert np.all(np.isfinite(state.position_ned)) and np.all(np.isfinite(state.euler))
    assert abs(state.position_ned[2] + 10.0) < 0.01


def test_bad_wind_and_reset_raise(quad: Multirotor) -> None:
    quad.reset((0.0, 0.0, -10.0), 0.0, airborne=True)
    with pytest.raises(ValueError):
        quad.step(np.full(4, 0.5), np.array([math.nan, 0.0, 0.0]))
    with pytest.raises(ValueError):
        quad.reset((math.nan, 0.0, -10.0), 0.0, airborne=True)
    with pytest.raises(ValueError):
        quad.reset((0.0, 0.0, -10.0), math.inf, airborne=True)
    with pytest.raises(ValueError):
        quad.reset((0.0, 0.0, 5.0), 0.0, airborne=True)  # underground
    state = run(quad, [quad.config.hover_throttle] * 4, 0.05)
    assert np.all(np.isfinite(state.position_ned))


def test_quaternion_matches_euler(quad: Multirotor) -> None:
    quad.reset((0.0, 0.0, -20.0), 2.5, airborne=True)
    state = run(quad, quad.config.hover_throttle + 0.02 * np.array([-1, 1, 0, 0]), 0.2)
    w, x, y, z = state.quaternion
    assert w * w + x * x + y * y + z * z == pytest.approx(1.0)
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(2 * (w * y - z * x))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    assert np.allclose((roll, pitch, yaw), state.euler, atol=1e-9)
    assert -math.pi <= state.yaw < math.pi


def test_position_round_trips_through_geodesy(quad: Multirotor) -> None:
    quad.reset((120.0, -80.0, -30.0), 0.0, airborne=True)
    state = quad.state
    lat, lon, alt = ned_to_geodetic(quad.home, *state.position_ned)
    assert lat == pytest.approx(quad.fdm["position/lat-geod-deg"], abs=1e-10)
    assert lon == pytest.approx(quad.fdm["position/long-gc-deg"], abs=1e-10)
    assert alt == pytest.approx(quad.fdm["position/geod-alt-ft"] * 0.3048, abs=1e-6)
    assert -state.position_ned[2] == pytest.approx(quad.fdm["position/h-agl-ft"] * 0.3048, abs=1e-6)
    assert np.allclose(state.position_ned, (120.0, -80.0, -30.0), atol=1e-6)


def test_thrust_curve_is_ardupilots() -> None:
    cfg = MultirotorConfig()
    assert cfg.thrust_fraction(cfg.spin_min) == 0.0
    assert cfg.thrust_fraction(0.05) == 0.0  # idle below MOT_SPIN_MIN
    assert cfg.thrust_fraction(cfg.spin_max) == pytest.approx(1.0)
    assert cfg.thrust_fraction(1.0) == pytest.approx(1.0)
    for f in (0.0, 0.1, 0.5, 0.9, 1.0):
        assert cfg.thrust_fraction(cfg.command_for_thrust_fraction(f)) == pytest.approx(f)


def test_motor_lag_is_first_order_and_asymmetric(quad: Multirotor) -> None:
    cfg = quad.config
    quad.reset((0.0, 0.0, -20.0), 0.0, airborne=True)
    hover_thrust = quad.motor_thrusts_n[0]
    run(quad, [cfg.spin_max] * 4, cfg.motor_tau_up_s)
    up = (quad.motor_thrusts_n[0] - hover_thrust)
    assert 0.4 < up / (cfg.max_thrust_n - hover_thrust) < 0.75  # ~63 % of the command step, through the curve
    quad.reset((0.0, 0.0, -20.0), 0.0, airborne=True)
    run(quad, [cfg.spin_min] * 4, cfg.motor_tau_up_s)
    down = hover_thrust - quad.motor_thrusts_n[0]
    assert 0.2 < down / hover_thrust < 0.55  # slower down: well under 63 % after tau_up


def test_tipping_over_on_the_ground_stays_finite(quad: Multirotor) -> None:
    # Skim the ground sideways at 3.6 m/s: the feet catch, it flips and must rest on its rotor hubs.
    quad.reset((0.0, 0.0, -0.2), 0.0, airborne=True, velocity_ned=(-3.6, -1.2, 0.1))
    state = run(quad, [quad.config.hover_throttle * 0.995] * 4, 4.0, np.array([-3.0, 0.0, 0.0]))
    assert np.all(np.isfinite(state.position_ned))
    assert state.on_ground
    assert -0.3 < state.position_ned[2] < 0.05  # on the ground, not through it


def test_divergence_is_detected_and_reset_recovers() -> None:
    from flightsim.multirotor import SimulationDiverged

    quad = Multirotor(MultirotorConfig(), dt=DT)  # its own: this test poisons JSBSim on purpose
    quad.reset((0.0, 0.0, -10.0), 0.0, airborne=True)
    quad.fdm["aero/linear/kx-lbs_fps"] = math.nan  # behind the wrapper's back
    with pytest.raises(SimulationDiverged):
        run(quad, [quad.config.hover_throttle] * 4, 0.01)
    with pytest.raises(SimulationDiverged):
        quad.step(np.full(4, 0.5))
    quad.fdm["aero/linear/kx-lbs_fps"] = -0.01
    quad.reset((0.0, 0.0, -10.0), 0.0, airborne=True)
    state = run(quad, [quad.config.hover_throttle] * 4, 0.5)
    assert np.allclose(state.position_ned, (0.0, 0.0, -10.0), atol=0.01)


def test_moments_follow_the_configured_geometry() -> None:
    cfg = MultirotorConfig(arm_length_m=0.3, yaw_torque_coeff_m=0.02)
    quad = Multirotor(cfg, dt=DT)
    ixx, izz = 0.029125, 0.055225  # iris.xml
    for delta, axis, lever, inertia in (
        ((-1, 1, 1, -1), "pdot", cfg.arm_length_m / math.sqrt(2.0), ixx),  # 2 and 3 on the left
        ((1, 1, -1, -1), "rdot", cfg.yaw_torque_coeff_m, izz),
    ):
        quad.reset((0.0, 0.0, -20.0), 0.0, airborne=True)
        run(quad, cfg.hover_throttle + 0.04 * np.asarray(delta, dtype=float), 0.2)  # motors settle
        t = quad.motor_thrusts_n
        moment = lever * float(np.dot(np.asarray(delta) > 0, t) - np.dot(np.asarray(delta) < 0, t))
        measured = quad.fdm[f"accelerations/{axis}-rad_sec2"]
        assert measured == pytest.approx(moment / inertia, rel=0.03)


def test_ground_height_hook_sets_the_terrain() -> None:
    def hill(north: float, east: float) -> float:
        return 2.0 + 0.01 * north  # gentle slope, 2 m above home at the origin

    quad = Multirotor(MultirotorConfig(), dt=DT, ground_height=hill)
    quad.reset((10.0, 0.0, 0.0), 0.0, airborne=False)
    state = run(quad, [0.0] * 4, 0.3)
    assert state.on_ground
    assert state.position_ned[2] == pytest.approx(-2.1 - quad.config.rest_height_m, abs=0.01)
    with pytest.raises(ValueError):
        quad.reset((0.0, 0.0, -1.0), 0.0, airborne=True)  # below the hill top


def test_airborne_reset_with_velocity_and_wrapped_yaw(quad: Multirotor) -> None:
    state = quad.reset((1.0, 2.0, -30.0), 3.5, airborne=True, velocity_ned=(2.0, -1.0, 0.5))
    assert np.allclose(state.velocity_ned, (2.0, -1.0, 0.5), atol=1e-9)
    assert state.yaw == pytest.approx(3.5 - 2 * math.pi)
    assert np.array_equal(state.motor_outputs, np.full(4, quad.config.hover_throttle))


def test_takes_off_level_and_lands_softly(quad: Multirotor) -> None:
    cfg = quad.config
    quad.reset((0.0, 0.0, 0.0), 0.3, airborne=False)
    state = run(quad, [cfg.command_for_thrust_fraction(0.7)] * 4, 1.0)
    assert not state.on_ground
    assert state.altitude_m > 1.0
    assert np.all(np.abs(state.euler[:2]) < 1e-3)
    # Sink onto the ground from 1 m below hover thrust (~0.9 m/s), then cut the motors.
    quad.reset((0.0, 0.0, -1.0), 0.3, airborne=True)
    state = run(quad, [cfg.command_for_thrust_fraction(0.95 * cfg.hover_thrust_fraction)] * 4, 3.5)
    assert state.on_ground
    state = run(quad, [0.0] * 4, 0.5)
    assert state.on_ground
    assert np.all(np.abs(state.euler[:2]) < 0.01)
    assert np.allclose(state.velocity_ned, 0.0, atol=0.01)
    assert state.position_ned[2] == pytest.approx(-cfg.rest_height_m, abs=0.001)
