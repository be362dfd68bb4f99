"""World: two independent JSBSim quads stepped together, deterministic, wind pushes downwind."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flightsim.wind import WindConfig
from flightsim.world import World, WorldConfig


def hover(world: World) -> dict[str, np.ndarray]:
    return {name: np.full(4, v.config.hover_throttle) for name, v in world.vehicles.items()}


def test_world_has_both_vehicles_parked() -> None:
    world = World()
    assert set(world.vehicles) == {"chaser", "intruder"}
    assert world.dt == pytest.approx(1.0 / 400.0)
    assert world.time_s == 0.0
    for v in world.vehicles.values():
        assert v.state.on_ground
    assert world.vehicles["intruder"].state.position_ned[0] == pytest.approx(5.0, abs=1e-3)
    world.step({})
    assert world.time_s == pytest.approx(world.dt)
    assert world.vehicles["chaser"].state.time_s == pytest.approx(world.time_s)


def test_two_executives_are_independent_and_bit_identical() -> None:
    world = World()
    rng = np.random.default_rng(0)
    for v in world.vehicles.values():
        v.reset((10.0, -3.0, -15.0), 1.0, airborne=True)
    base = world.vehicles["chaser"].config.hover_throttle
    for _ in range(400):
        cmd = base + rng.uniform(-0.02, 0.02, 4)
        world.step({"chaser": cmd, "intruder": cmd.copy()})
    a, b = world.vehicles["chaser"].state, world.vehicles["intruder"].state
    for field in ("position_ned", "velocity_ned", "euler", "body_rates", "accel_body"):
        assert np.array_equal(getattr(a, field), getattr(b, field)), field
    # Different input to one of them leaves the other alone.
    for _ in range(20):
        world.step({"chaser": np.zeros(4), "intruder": np.full(4, base)})
    assert world.vehicles["chaser"].state.velocity_ned[2] > world.vehicles["intruder"].state.velocity_ned[2]


def test_bad_command_raises_before_anything_moves() -> None:
    world = World()
    before = world.vehicles["chaser"].state
    with pytest.raises(ValueError):
        world.step({"chaser": np.zeros(4), "intruder": np.array([0.0, math.nan, 0.0, 0.0])})
    with pytest.raises(ValueError):
        world.step({"ghost": np.zeros(4)})
    assert world.time_s == 0.0
    assert world.vehicles["chaser"].state is before


def test_same_seed_same_trajectory_in_gusty_wind() -> None:
    cfg = WorldConfig(wind=WindConfig(speed_mps=4.0, direction_deg=45.0, gust_amplitude_mps=1.0), seed=11)
    runs = []
    for _ in range(2):
        world = World(cfg)
        world.vehicles["chaser"].reset((0.0, 0.0, -10.0), 0.0, airborne=True)
        for _ in range(200):
            world.step(hover(world))
        runs.append(world.vehicles["chaser"].state.position_ned.copy())
    assert np.array_equal(runs[0], runs[1])
    world.reset(12)
    assert world.time_s == 0.0 and world.seed == 12


def test_wind_drifts_a_hovering_vehicle_downwind() -> None:
    world = World(WorldConfig(wind=WindConfig(speed_mps=5.0, direction_deg=0.0)))  # from the north
    for v in world.vehicles.values():
        v.reset((0.0, 0.0, -10.0), 0.0, airborne=True)
    for _ in range(800):
        world.step(hover(world))
    state = world.vehicles["chaser"].state
    assert state.velocity_ned[0] < -1.5  # blown south, towards the wind's 5 m/s
    assert state.position_ned[0] < -1.0
    assert abs(state.position_ned[1]) < 0.05
    assert abs(state.position_ned[2] + 10.0) < 0.1
