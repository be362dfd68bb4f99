"""Trees as obstacles: the cylinder geometry, and random walks that steer round them or climb over."""

from __future__ import annotations

import numpy as np
import pytest

from flightsim.render.line_of_sight import CrownOcclusion
from flightsim.render.obstacles import TreeObstacles
from flightsim.render.scene import SceneConfig, Trees, build_scene
from missions.library import load
from missions.loader import parse_mission
from missions.path import Hold
from missions.player import MissionPlayer


def _trees(ne, height, radius_m) -> TreeObstacles:
    return TreeObstacles(np.asarray(ne, dtype=float).reshape(-1, 2), np.asarray(radius_m, dtype=float),
                         np.asarray(height, dtype=float))


def _path(player: MissionPlayer, dt: float = 0.1) -> np.ndarray:
    ts = np.arange(0.0, player.trajectory.duration, dt)
    return np.array([player.trajectory.sample(t).position for t in ts])


@pytest.fixture(scope="module")
def scene_trees() -> Trees:
    return build_scene(SceneConfig(seed=0)).trees


def test_a_segment_is_blocked_through_beside_and_not_over_a_tree() -> None:
    tree = _trees([[20.0, 0.0]], [12.0], [3.0])  # 12 m tall, 3 m wide crown at 20 m north
    through = tree.blocked(np.array([0.0, 0.0, -8.0]), np.array([40.0, 0.0, -8.0]))
    beside = tree.blocked(np.array([0.0, 4.0, -8.0]), np.array([40.0, 4.0, -8.0]))
    beside_with_margin = tree.blocked(np.array([0.0, 4.0, -8.0]), np.array([40.0, 4.0, -8.0]), clearance_m=2.0)
    over = tree.blocked(np.array([0.0, 0.0, -13.0]), np.array([40.0, 0.0, -13.0]))
    over_too_low_for_margin = tree.blocked(np.array([0.0, 0.0, -13.0]), np.array([40.0, 0.0, -13.0]), 2.0)
    short = tree.blocked(np.array([0.0, 0.0, -8.0]), np.array([15.0, 0.0, -8.0]))  # stops before the crown
    assert through and not beside and beside_with_margin and not over and over_too_low_for_margin and not short
    # A climb that is above the top by the time it reaches the crown clears it; a later one does not.
    assert not tree.blocked(np.array([0.0, 0.0, -8.0]), np.array([16.0, 0.0, -13.0]))
    assert tree.blocked(np.array([0.0, 0.0, -8.0]), np.array([30.0, 0.0, -13.0]))
    assert tree.ceiling_up(np.array([0.0, 0.0, -8.0]), np.array([40.0, 0.0, -8.0]), 2.0) == pytest.approx(14.0)
    assert tree.ceiling_up(np.array([0.0, 9.0, -8.0]), np.array([40.0, 9.0, -8.0]), 2.0) == -np.inf
    inside = tree.inside(np.array([[20.0, 2.9, -11.9], [20.0, 3.1, -11.0], [20.0, 0.0, -12.1]]))
    assert inside.tolist() == [True, False, False]


def test_the_cylinders_hold_every_crown_the_sight_lines_see(scene_trees: Trees) -> None:
    obstacles, crowns = TreeObstacles.from_trees(scene_trees), CrownOcclusion(scene_trees)
    rng = np.random.default_rng(0)
    pick = rng.choice(len(obstacles), 40, replace=False)
    # points filling each crown's bounding box: those inside the crown must be inside its cylinder
    offsets = rng.uniform(-1.0, 1.0, (40, 200, 3))
    pts = np.concatenate([np.column_stack([
        crowns.ne[k, 0] + offsets[i, :, 0] * crowns.reach[k], crowns.ne[k, 1] + offsets[i, :, 1] * crowns.reach[k],
        -(crowns.crown_bottom_up[k] + (offsets[i, :, 2] + 1) / 2 * (crowns.top_up[k] - crowns.crown_bottom_up[k]))])
        for i, k in enumerate(pick)])
    in_crown = crowns._inside(pts, np.arange(len(crowns.height))).any(axis=1)
    assert in_crown.sum() > 1000
    assert obstacles.inside(pts[in_crown]).all()


def test_a_random_walk_goes_round_a_wall_of_trees_or_over_it() -> None:
    text = ("name: t\nduration_s: 120\nintruder_speed_mps: 4\n"
            "start:\n  chaser: {north: -20, east: 0, alt: 10}\n  intruder: {north: 0, east: 0, alt: 10}\n"
            "legs:\n  - {type: random_walk, duration_s: 120, step_m: [10, 20], max_turn_deg: 30, alt_m: [8, 12], "
            "radius_m: 60, seed: 5}\n")
    mission = parse_mission(text, "t.yaml")
    free = _path(MissionPlayer(mission, 1))
    # A grove of 14 m trees across the walk's first steps (it heads north from the start).
    grid = np.array([[n, e] for n in np.arange(15.0, 60.0, 9.0) for e in np.arange(-60.0, 61.0, 9.0)])
    grove = _trees(grid, np.full(len(grid), 14.0), np.full(len(grid), 2.5))
    assert grove.inside(free).any(), "the test's grove must stand in the free walk's way"
    steered_player = MissionPlayer(mission, 1, obstacles=grove)
    steered = _path(steered_player)
    assert not grove.inside(steered).any()
    assert not any(isinstance(tp.piece, Hold) and 0 < tp.t0 < steered_player.trajectory.duration - 1
                   for tp in steered_player.trajectory.timed), "a grove with gaps is flown round, without stops"
    assert np.abs(steered[:, :2]).max() < 60 + 20 + 1  # still within one step of the walk's radius
    # No obstacles near the path: the walk is the same, bit for bit (the detours draw nothing).
    far = _trees([[500.0, 500.0]], [14.0], [2.5])
    assert np.array_equal(_path(MissionPlayer(mission, 1, obstacles=far)), free)
    # A closed forest round the start: no step of 3 m or more clears sideways, so the walk climbs over.
    dense = np.array([[n, e] for n in np.arange(-80.0, 81.0, 5.0) for e in np.arange(-80.0, 81.0, 5.0)
                      if max(abs(n), abs(e)) > 2])
    forest = _trees(dense, np.full(len(dense), 14.0), np.full(len(dense), 2.5))
    over = _path(MissionPlayer(mission, 1, obstacles=forest))
    assert not forest.inside(over).any() and (-over[:, 2]).max() > 14.0 + 2.0 - 0.1


def test_null_clearance_flies_through_and_the_field_is_checked() -> None:
    base = ("name: t\nduration_s: 60\nintruder_speed_mps: 4\nlegs:\n"
            "  - {type: random_walk, duration_s: 60, step_m: [10, 20], radius_m: 60, seed: 5%s}\n")
    grid = np.array([[n, e] for n in np.arange(-60.0, 61.0, 8.0) for e in np.arange(-60.0, 61.0, 8.0)
                     if max(abs(n), abs(e)) > 8])
    grove = _trees(grid, np.full(len(grid), 25.0), np.full(len(grid), 2.5))
    through = parse_mission(base % ", tree_clearance_m: null", "t.yaml")
    assert np.array_equal(_path(MissionPlayer(through, 1, obstacles=grove)), _path(MissionPlayer(through, 1)))
    with pytest.raises(Exception, match="tree_clearance_m"):
        parse_mission(base % ", tree_clearance_m: -1", "t.yaml")


@pytest.mark.parametrize("name", ["paper", "paper_endurance", "seeded_random"])
def test_library_walks_keep_clear_of_the_drawn_forest(name: str, scene_trees: Trees) -> None:
    obstacles = TreeObstacles.from_trees(scene_trees)
    crowns = CrownOcclusion(scene_trees)
    mission = load(name)
    for seed in range(8):
        path = _path(MissionPlayer(mission, 1000 + seed, obstacles=obstacles), dt=0.2)
        assert not obstacles.inside(path).any(), f"{name} seed {1000 + seed}"
        assert not crowns._inside(path, np.arange(len(crowns.height))).any()


def test_the_sitl_plans_the_intruder_round_the_cameras_trees(sitl_factory) -> None:
    from autopilot_bridge.mavlink.camera import install

    h = sitl_factory(camera="tracker", mission="paper", seed=7, plugins=[lambda s: install(s, "tracker")])
    sitl = h.sitl
    assert sitl.obstacles_for is not None
    obstacles = sitl.obstacles_for(7)
    assert len(obstacles) > 100
    assert not obstacles.inside(_path(sitl.player, dt=0.2)).any()
