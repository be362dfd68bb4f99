"""Every library mission flown physically: JSBSim intruder under the real Autopilot in GUIDED, fed the
player's position + velocity + acceleration targets each physics step, stays on its reference path.

Tolerance: after the first SETTLE_S seconds the intruder is within CROSS_TRACK_M of the reference
curve (the nearest point of the reference within +-WINDOW_S) and within ALONG_M of the reference
point at the same time. The chaser the player sees is parked far away (evasion is tested on the
reference in test_missions_player.py), except in the evasion flight test.
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("jsbsim")
autopilot_module = pytest.importorskip("autopilot_bridge.autopilot")

from autopilot_bridge.modes import YawRequest  # noqa: E402
from autopilot_bridge.parameters import ParameterStore  # noqa: E402
from flightsim.geodesy import CMAC  # noqa: E402
from flightsim.state import VehicleState  # noqa: E402
from flightsim.world import World, WorldConfig  # noqa: E402
from missions.library import list_missions, load  # noqa: E402
from missions.player import MissionPlayer  # noqa: E402

PHYSICS_HZ = 400.0
SAMPLE_EVERY = 20  # record at 20 Hz
SETTLE_S = 3.0
CROSS_TRACK_M = 1.0  # measured worst: 0.68 m (waypoint_route's takeoff), most missions < 0.3 m
ALONG_M = 1.5  # measured worst: 0.74 m (evasive_sprint while jinking)
WINDOW_S = 5.0


def _far_chaser() -> VehicleState:
    return VehicleState(position_ned=np.array([5000.0, 5000.0, -10.0]), on_ground=False)


def fly(name: str, seconds: float, seed: int = 0, chaser_offset: np.ndarray | None = None):
    """Fly ``seconds`` of mission ``name``; returns (player, times, actual positions)."""
    mission = load(name)
    player = MissionPlayer(mission, seed, home=CMAC)
    world = World(WorldConfig(home=CMAC, physics_hz=PHYSICS_HZ, seed=seed, wind=player.wind_config()))
    vehicle = world.vehicles["intruder"]
    ap = autopilot_module.Autopilot(vehicle, ParameterStore(save_path=None), CMAC, "intruder")
    _, start = player.start_poses()
    pos, yaw = np.array(start.position_ned), start.euler[2]
    vehicle.reset(pos, yaw, airborne=True, time_s=world.time_s)
    ap.place(pos, yaw, airborne=True)
    yaw_none = YawRequest()  # face travel, as the SITL's MissionDriver sends it
    idle = np.zeros(4)
    times, actual = [], []
    steps = int(seconds * PHYSICS_HZ)
    for k in range(steps):
        t = world.time_s
        state = vehicle.state
        chaser = _far_chaser() if chaser_offset is None else VehicleState(
            position_ned=state.position_ned + chaser_offset, on_ground=False)
        sp = player.update(t, state, chaser)
        ap.guided.set_destination_posvelaccel(sp.position_ned, sp.velocity_ned, sp.accel_ned, yaw_none)
        world.step({"intruder": ap.update(t), "chaser": idle})
        if k % SAMPLE_EVERY == 0:
            times.append(t)
            actual.append(state.position_ned.copy())
    return player, np.array(times), np.array(actual)


def tracking_errors(player: MissionPlayer, times: np.ndarray, actual: np.ndarray):
    """(cross-track, along) errors per sample after SETTLE_S."""
    fine = np.arange(0.0, times[-1] + WINDOW_S, 0.02)
    ref = np.array([player.reference(t).position_ned for t in fine])
    cross, along = [], []
    for t, p in zip(times, actual):
        if t < SETTLE_S:
            continue
        window = (fine >= t - WINDOW_S) & (fine <= t + WINDOW_S)
        cross.append(float(np.min(np.linalg.norm(ref[window] - p, axis=1))))
        along.append(float(np.linalg.norm(player.reference(t).position_ned - p)))
    return np.array(cross), np.array(along)


def test_intruder_flies_the_zigzag_on_its_path():
    player, times, actual = fly("zigzag", 12.0)
    cross, along = tracking_errors(player, times, actual)
    assert cross.max() < CROSS_TRACK_M, f"cross-track max {cross.max():.2f} m"
    assert along.max() < ALONG_M, f"along-track max {along.max():.2f} m"
    assert np.linalg.norm(actual[-1] - actual[0]) > 25.0  # it really went somewhere


@pytest.mark.slow
@pytest.mark.parametrize("name", list_missions())
def test_every_library_mission_flies_on_its_path(name):
    player, times, actual = fly(name, 45.0)
    cross, along = tracking_errors(player, times, actual)
    assert cross.max() < CROSS_TRACK_M, f"{name}: cross-track max {cross.max():.2f} m (mean {cross.mean():.2f})"
    assert along.max() < ALONG_M, f"{name}: along-track max {along.max():.2f} m (mean {along.mean():.2f})"


@pytest.mark.slow
def test_evasion_flies_physically():
    # a chaser 3 m behind the intruder the whole time: the jink and sprint rules fire in flight
    player, times, actual = fly("evasive_sprint", 30.0, chaser_offset=np.array([-3.0, 0.0, 0.0]))
    assert {k for _, k in player.evasion.events} == {"jink", "sprint"}
    cross, along = tracking_errors(player, times, actual)
    assert cross.max() < CROSS_TRACK_M, f"cross-track max {cross.max():.2f} m while evading"
    assert along.max() < ALONG_M, f"along-track max {along.max():.2f} m while evading"
