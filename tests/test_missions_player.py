"""The mission player: start poses, reference geometry per leg type, limits, evasion, determinism."""

import math

import numpy as np
import pytest

from flightsim.state import VehicleState
from missions.library import LIBRARY_DIR, list_missions, load, resolve
from missions.loader import parse_mission
from missions.path import Arc, Hold, Line
from missions.player import MissionPlayer

DT = 0.05


def _mission(legs: str, extra: str = "", duration: float = 120) -> object:
    text = f"name: t\nduration_s: {duration}\nintruder_speed_mps: 4\n{extra}legs:\n{legs}"
    return parse_mission(text, "t.yaml")


def _state(pos, on_ground=False) -> VehicleState:
    return VehicleState(position_ned=np.array(pos, dtype=float), on_ground=on_ground)


def _samples(player: MissionPlayer, t_end: float | None = None, dt: float = DT):
    t_end = player.trajectory.duration if t_end is None else t_end
    ts = np.arange(0.0, t_end, dt)
    refs = [player.trajectory.sample(t) for t in ts]
    return ts, np.array([r.position for r in refs]), np.array([r.velocity for r in refs]), \
        np.array([r.accel for r in refs])


def _pieces(player, kind):
    return [tp for tp in player.trajectory.timed if isinstance(tp.piece, kind)]


# --- library ------------------------------------------------------------------------------------


def test_library_has_the_issue_missions():
    names = set(list_missions())
    assert {"straight_line", "zigzag", "circle", "figure_eight", "climb_dive", "stop_and_go", "evasive_sprint",
            "seeded_random", "paper", "waypoint_route"} <= names
    assert resolve("zigzag") == LIBRARY_DIR / "zigzag.yaml"
    assert resolve("missions/zigzag.yaml").resolve() == (LIBRARY_DIR / "zigzag.yaml").resolve()
    with pytest.raises(ValueError, match="library: "):
        resolve("no_such_mission")


@pytest.mark.parametrize("name", list_missions())
def test_library_mission_plays_within_limits_and_bounds(name):
    mission = load(name)
    assert mission.name == name and mission.description
    player = MissionPlayer(mission)
    d = mission.dynamics
    ts, pos, vel, acc = _samples(player, min(player.trajectory.duration, mission.duration_s * 1.5))
    # continuous position and velocity (a multirotor can follow it), accelerations within the planner's limits
    assert np.max(np.linalg.norm(np.diff(pos, axis=0), axis=1)) <= d.max_speed_mps * DT + 1e-6
    assert np.max(np.linalg.norm(np.diff(vel, axis=0), axis=1)) <= 2.5 * DT * 1.01
    assert np.max(np.linalg.norm(acc, axis=1)) <= math.hypot(d.accel_mps2, d.lateral_accel_mps2) + 1e-6
    assert np.max(-vel[:, 2]) <= d.max_climb_mps + 1e-6 and np.max(vel[:, 2]) <= d.max_descent_mps + 1e-6
    # a feasible chase: heights 5-30 m (or landed at the end of a route), within ~300 m of home, 1-6 m/s
    alt = -pos[:, 2]
    assert alt.max() <= 30.0 and (alt.min() >= 5.0 or name == "waypoint_route")
    assert np.hypot(pos[:, 0], pos[:, 1]).max() <= 300.0
    assert 1.0 <= player.episode_speed <= 6.0


def test_paper_starts_in_view_in_the_papers_ranges():
    mission = load("paper")
    speeds = []
    for seed in range(40):
        player = MissionPlayer(mission, seed)
        chaser, intruder = player.start_poses()
        c, i = np.array(chaser.position_ned), np.array(intruder.position_ned)
        for p in (c, i):
            assert -5 <= p[0] <= 5 and -5 <= p[1] <= 5 and 5 <= -p[2] <= 15
        rel = i - c
        assert np.linalg.norm(rel) >= 3.0
        assert abs(math.degrees(math.atan2(-rel[2], math.hypot(rel[0], rel[1])))) <= 25.0 + 1e-9
        assert math.isclose(chaser.euler[2], math.atan2(rel[1], rel[0]), abs_tol=1e-9)  # facing it
        speeds.append(player.episode_speed)
    assert 1.0 <= min(speeds) < 2.0 and 4.0 < max(speeds) <= 5.0
    assert any(r.action == "sprint" for r in mission.evasion)


# --- determinism --------------------------------------------------------------------------------


def _run(player: MissionPlayer, chaser_path, steps: int = 600):
    out = []
    for k in range(steps):
        t = k * DT
        ref = player.reference(t)
        sp = player.update(t, _state(ref.position_ned), _state(chaser_path(t, ref.position_ned)))
        out.append(np.concatenate([sp.position_ned, sp.velocity_ned, sp.accel_ned, [sp.evading, sp.leg_index]]))
    return np.array(out)


@pytest.mark.parametrize("name", ["paper", "seeded_random", "evasive_sprint"])
def test_player_is_deterministic_for_a_seed(name):
    mission = load(name)

    def chaser(t, intruder):  # closes in over time so evasions fire
        return np.asarray(intruder) + np.array([max(12.0 - t, 2.0), 0.0, 0.0])

    a = _run(MissionPlayer(mission, 11), chaser)
    b = _run(MissionPlayer(mission, 11), chaser)
    assert np.array_equal(a, b)
    assert MissionPlayer(mission, 11).start_poses() == MissionPlayer(mission, 11).start_poses()
    if name == "paper":
        assert MissionPlayer(mission, 11).start_poses() != MissionPlayer(mission, 12).start_poses()
        assert not np.array_equal(a, _run(MissionPlayer(mission, 12), chaser))


def test_mission_seed_is_the_default_and_leg_seed_fixes_a_walk():
    mission = load("seeded_random")
    assert MissionPlayer(mission).seed == mission.seed
    a, b = MissionPlayer(mission, 1), MissionPlayer(mission, 2)
    assert [p.length for p in a.trajectory.pieces] == [p.length for p in b.trajectory.pieces]
    walk = _mission("  - {type: random_walk, duration_s: 60}\n")
    c, d = MissionPlayer(walk, 1), MissionPlayer(walk, 2)
    assert [p.length for p in c.trajectory.pieces] != [p.length for p in d.trajectory.pieces]


# --- geometry per leg type ----------------------------------------------------------------------


@pytest.mark.parametrize("direction", ["cw", "ccw"])
def test_circle_radius_direction_and_speed(direction):
    player = MissionPlayer(_mission(f"  - {{type: circle, radius_m: 18, speed_mps: 4, direction: {direction}, "
                                    f"turns: 2}}\n", "start:\n  chaser: {north: -20, east: 0, alt: 10}\n  intruder: {north: 0, east: 0, alt: 10, "
                                    "yaw_deg: 0}\n"))
    (arc,) = _pieces(player, Arc)
    assert arc.piece.radius == 18 and math.isclose(arc.piece.angle, 4 * math.pi)
    # entered tangentially: the centre is abeam the start, right for cw
    assert np.allclose(arc.piece.center, [0, 18 if direction == "cw" else -18, -10])
    ts = np.arange(arc.t0, arc.t0 + arc.duration, 0.1)
    pts = np.array([player.trajectory.sample(t).position for t in ts])
    vel = np.array([player.trajectory.sample(t).velocity for t in ts])
    assert np.allclose(np.linalg.norm(pts[:, :2] - arc.piece.center[:2], axis=1), 18.0, atol=1e-9)
    rel = pts[:, :2] - arc.piece.center[:2]
    cross = rel[:, 0] * vel[:, 1] - rel[:, 1] * vel[:, 0]  # > 0: clockwise seen from above (NED)
    assert np.all(cross[5:-5] > 0) if direction == "cw" else np.all(cross[5:-5] < 0)
    assert np.max(np.linalg.norm(vel, axis=1)) == pytest.approx(4.0)


def test_figure_eight_is_two_tangent_lobes():
    player = MissionPlayer(_mission("  - {type: figure_eight, radius_m: 12, speed_mps: 3, loops: 2}\n",
                                    "start:\n  chaser: {north: -20, east: 0, alt: 10}\n  intruder: {north: 0, east: 0, alt: 10, yaw_deg: 90}\n"))
    arcs = _pieces(player, Arc)
    assert len(arcs) == 4
    centres = [a.piece.center[:2] for a in arcs]
    assert np.allclose(centres[0], [-12, 0]) and np.allclose(centres[1], [12, 0])  # heading east: right = south
    assert np.allclose(centres[0], centres[2]) and np.allclose(centres[1], centres[3])
    for a in arcs:  # every lobe starts and ends at the crossover point
        assert np.allclose(a.piece.p0, [0, 0, -10]) and np.allclose(a.piece.p1, [0, 0, -10], atol=1e-9)
    assert not _pieces(player, Hold) or all(h.duration == 0 for h in _pieces(player, Hold))
    # no stop at the lobe changes: only the path's own start and end are at rest
    assert all(a.v0 == pytest.approx(3.0) for a in arcs[1:])


def test_zigzag_angle_length_and_centred_track():
    player = MissionPlayer(_mission("  - {type: zigzag, heading_deg: 90, leg_length_m: 30, angle_deg: 30, "
                                    "speed_mps: 4, count: 6}\n",
                                    "start:\n  chaser: {north: -20, east: 0, alt: 10}\n  intruder: {north: 0, east: 0, alt: 10}\n"))
    lines = [tp.piece for tp in _pieces(player, Line)]
    assert len(lines) == 6
    headings = [math.degrees(math.atan2(p.direction[1], p.direction[0])) for p in lines]
    assert headings == pytest.approx([120, 60, 120, 60, 120, 60])
    arcs = [tp.piece for tp in _pieces(player, Arc)]
    assert len(arcs) == 5 and all(math.isclose(a.angle, math.radians(60)) for a in arcs)
    # corners rounded at speed: radius v^2 / a_lat
    assert all(a.radius == pytest.approx(16 / 1.5) for a in arcs)
    ts, pos, vel, _ = _samples(player)
    # the track is centred on the mean heading (east): north offsets symmetric about 0
    assert pos[:, 0].max() == pytest.approx(-pos[:, 0].min(), abs=0.5)
    assert pos[-1, 1] == pytest.approx(5 * 30 * math.cos(math.radians(30)), abs=0.5)
    cruise = np.linalg.norm(vel, axis=1) > 3.99
    angles = np.degrees(np.arctan2(vel[cruise, 1], vel[cruise, 0]))
    on_legs = np.isclose(angles, 120, atol=0.5) | np.isclose(angles, 60, atol=0.5)
    assert on_legs.mean() > 0.5  # most of the time on the straight legs at +-30 deg


def test_climb_dive_heights_and_rates():
    player = MissionPlayer(_mission(
        "  - {type: climb, altitude_change_m: 10, climb_speed_mps: 1.5}\n"
        "  - {type: hover, duration_s: 2}\n"
        "  - {type: climb, to_alt_m: 4, climb_speed_mps: 3, speed_mps: 2, heading_deg: 0}\n",
        "start:\n  chaser: {north: -20, east: 0, alt: 10}\n  intruder: {north: 0, east: 0, alt: 10}\n"))
    lines = [tp.piece for tp in _pieces(player, Line)]
    assert np.allclose(lines[0].p1, [0, 0, -20])  # straight up
    assert lines[1].p1[2] == pytest.approx(-4) and lines[1].p1[0] == pytest.approx(2 * 16 / 3)
    _, pos, vel, _ = _samples(player)
    assert np.max(-vel[:, 2]) == pytest.approx(1.5)
    assert np.max(vel[:, 2]) == pytest.approx(1.2)  # the dive's 3 m/s capped by dynamics.max_descent_mps
    assert np.max(-pos[:, 2]) == pytest.approx(20.0, abs=1e-3) and np.min(-pos[:, 2]) == pytest.approx(4.0, abs=1e-3)


def test_goto_stop_hover_and_velocity_legs():
    player = MissionPlayer(_mission(
        "  - {type: goto, north: 30, east: 0, alt: 10, speed_mps: 5, stop: true}\n"
        "  - {type: hover, duration_s: 4}\n"
        "  - {type: velocity, velocity_ned: [0, 3, 0], duration_s: 10}\n",
        "start:\n  chaser: {north: -20, east: 0, alt: 10}\n  intruder: {north: 0, east: 0, alt: 10}\n"))
    timed = player.trajectory.timed
    hold = [tp for tp in timed if isinstance(tp.piece, Hold) and tp.duration == 4][0]
    for t in np.linspace(hold.t0, hold.t0 + hold.duration, 9):
        s = player.trajectory.sample(t)
        assert np.allclose(s.position, [30, 0, -10]) and np.allclose(s.velocity, 0)
    _, pos, vel, _ = _samples(player)
    assert np.max(vel[:, 0]) == pytest.approx(5.0)
    assert np.any(np.all(np.isclose(vel, [0, 3, 0]), axis=1))  # cruises at the commanded velocity
    assert np.allclose(pos[-1], [30, 30, -10], atol=0.1)


def test_random_walk_stays_in_its_box():
    player = MissionPlayer(_mission("  - {type: random_walk, duration_s: 300, speed_mps: 4, radius_m: 40, "
                                    "alt_m: [8, 14], step_m: [10, 20], seed: 3}\n",
                                    "start:\n  chaser: {north: -20, east: 0, alt: 10}\n  intruder: {north: 0, east: 0, alt: 10}\n", duration=300))
    _, pos, _, _ = _samples(player)
    assert np.hypot(pos[:, 0], pos[:, 1]).max() <= 40 + 20 + 1e-6  # at most one step beyond the radius
    assert 7.9 <= np.min(-pos[:, 2]) and np.max(-pos[:, 2]) <= 14.1
    assert player.trajectory.duration == pytest.approx(300, rel=0.1)


def test_repeat_count_and_forever():
    three = MissionPlayer(_mission("  - type: repeat\n    count: 3\n    legs: [{type: circle, radius_m: 10}]\n"))
    assert len(_pieces(three, Arc)) == 3 and three.trajectory.complete
    forever = MissionPlayer(_mission("  - type: repeat\n    count: forever\n    legs: [{type: circle, radius_m: 10}]\n",
                                     duration=60))
    assert not forever.trajectory.complete and forever.trajectory.duration >= 60
    ref = forever.reference(59.0)
    assert not ref.done and np.linalg.norm(ref.velocity_ned) > 3.0


# --- player API ---------------------------------------------------------------------------------


def test_update_reports_leg_done_and_finished():
    player = MissionPlayer(_mission("  - {type: hover, duration_s: 2}\n  - {type: velocity, velocity_ned: [2, 0, 0], "
                                    "duration_s: 3}\n", duration=20))
    c = _state([0, 0, -10])
    sp = player.update(0.0, _state([8, 0, -10]), c)
    assert sp.leg_index == 0 and not sp.evading and not sp.done and sp.yaw_rad is None
    assert player.update(3.0, _state([8, 0, -10]), c).leg_index == 1
    end = player.update(15.0, _state([8, 0, -10]), c)
    assert end.done and np.allclose(end.velocity_ned, 0) and np.allclose(end.position_ned, [14, 0, -10])
    assert not player.finished(19.9) and player.finished(20.0)


def test_trigger_when_chaser_airborne_holds_the_start():
    player = MissionPlayer(_mission("  - {type: velocity, velocity_ned: [2, 0, 0], duration_s: 10}\n",
                                    "trigger: {when: chaser_airborne, altitude_m: 3, delay_s: 1}\n"))
    _, intruder = player.start_poses()
    start = np.array(intruder.position_ned)
    for t in (0.0, 5.0):
        sp = player.update(t, _state(start), _state([0, 0, 0], on_ground=True))
        assert sp.leg_index == -1 and np.allclose(sp.position_ned, start) and np.allclose(sp.velocity_ned, 0)
    player.update(6.0, _state(start), _state([0, 0, -2]))  # airborne but below 3 m
    assert player.start_time is None
    player.update(7.0, _state(start), _state([0, 0, -3.5]))
    assert player.start_time == pytest.approx(8.0)  # plus the delay
    assert player.update(7.5, _state(start), _state([0, 0, -4])).leg_index == -1
    assert player.update(9.0, _state(start), _state([0, 0, -4])).leg_index == 0
    assert not player.finished(127.9) and player.finished(128.0)


def test_velocity_command_adds_a_clipped_correction():
    player = MissionPlayer(_mission("  - {type: velocity, velocity_ned: [2, 0, 0], duration_s: 10}\n"))
    sp = player.update(5.0, _state([0, 0, -10]), _state([-50, 0, -10]))
    ff = sp.velocity_ned
    on = sp.velocity_command(sp.position_ned)
    assert np.allclose(on, ff)
    off = sp.velocity_command(sp.position_ned + np.array([0, 10.0, 0]), max_correction_mps=3.0)
    assert np.allclose(off - ff, [0, -3.0, 0])


def test_wind_config_is_drawn_for_the_world():
    from flightsim.wind import WindConfig

    m = _mission("  - {type: hover, duration_s: 5}\n", "wind: {speed_mps: [2, 4], from_deg: 270, gust_mps: 0.5}\n")
    cfg = MissionPlayer(m, 4).wind_config()
    assert isinstance(cfg, WindConfig) and 2 <= cfg.speed_mps <= 4 and cfg.direction_deg == 270
    assert cfg.gust_amplitude_mps == 0.5 and cfg.steady_ned[1] > 0  # from the west: blows east
    assert MissionPlayer(m, 4).wind_config() == cfg
    assert not MissionPlayer(load("circle")).wind_config().enabled


# --- evasion ------------------------------------------------------------------------------------

SPRINT = ("start:\n  chaser: {north: -20, east: 0, alt: 10}\n  intruder: {north: 0, east: 0, alt: 10, yaw_deg: 0}\n"
          "evasion:\n  - {action: sprint, within_m: 6, speed_factor: 2, duration_s: 5, cooldown_s: 10}\n")


def _follow(player, chaser_offset, t_end, dt=DT):
    """Intruder exactly on its reference, chaser at a fixed offset from it; returns per-step setpoints."""
    out = []
    for t in np.arange(0.0, t_end, dt):
        ref = player.reference(t)
        out.append((t, player.update(t, _state(ref.position_ned), _state(ref.position_ned + chaser_offset(t)))))
    return out


def test_sprint_triggers_within_distance_and_speeds_up():
    legs = "  - {type: velocity, velocity_ned: [3, 0, 0], duration_s: 100}\n"
    far = MissionPlayer(_mission(legs, SPRINT))
    assert not any(sp.evading for _, sp in _follow(far, lambda t: np.array([-7.0, 0, 0]), 30))
    near = MissionPlayer(_mission(legs, SPRINT))
    run = _follow(near, lambda t: np.array([-7.0 if t < 10 else -5.0, 0, 0]), 40)
    evading = np.array([sp.evading for _, sp in run])
    times = np.array([t for t, _ in run])
    first = times[evading][0]
    assert first == pytest.approx(10.0)
    assert near.evasion.events[0] == (pytest.approx(10.0), "sprint")
    speeds = {round(t, 2): float(np.linalg.norm(sp.velocity_ned)) for t, sp in run}
    assert speeds[9.0] == pytest.approx(3.0)
    assert speeds[14.0] == pytest.approx(6.0)  # doubled once the ramp is done
    # the ramp keeps the added acceleration within budget: 3 m/s more over >= 3 s
    assert max(np.linalg.norm(sp.accel_ned) for t, sp in run if 10 <= t <= 25) <= 1.0 + 1e-6
    # ends (after duration + ramp down) and does not fire again during the cooldown
    # 5 s at speed, a 3 s ramp each way (1 m/s^2 budget over 3 m/s), then the 10 s cooldown
    assert evading[(times > 10) & (times < 17.9)].all() and not evading[(times > 18.1) & (times < 27.9)].any()
    assert [t for t, _ in near.evasion.events] == [pytest.approx(10.0), pytest.approx(28.0)]
    assert speeds[27.0] == pytest.approx(3.0)
    # reference(t) for a past time replays the warp exactly
    assert np.allclose(near.reference(14.0).velocity_ned, run[int(14.0 / DT)][1].velocity_ned)


def test_jink_sidesteps_across_the_line_of_sight_and_returns():
    m = _mission("  - {type: velocity, velocity_ned: [2, 0, 0], duration_s: 100}\n",
                 "start:\n  chaser: {north: -20, east: 0, alt: 10}\n  intruder: {north: 0, east: 0, alt: 10}\n"
                 "evasion:\n  - {action: jink, within_m: 5, offset_m: 4, side: right, duration_s: 10, cooldown_s: 20}\n")
    player = MissionPlayer(m)
    run = _follow(player, lambda t: np.array([-10.0 if t < 5 else -4.0, 0, 0]), 20)
    assert player.evasion.events == [(pytest.approx(5.0), "jink")]
    jink = player.evasion.jinks[0]
    # chaser behind (south of) the intruder looking north: its right is east
    assert np.allclose(jink.vector, [0, 4, 0])
    times = np.array([t for t, _ in run])
    offsets = np.array([sp.position_ned - player.trajectory.sample(player.warp.tau(t)).position for t, sp in run])

    def at(t):
        return offsets[int(np.argmin(np.abs(times - t)))]

    assert np.allclose(at(4.0), 0) and np.allclose(at(5.0 + jink.rise_s + 0.1), [0, 4, 0])
    assert np.allclose(at(jink.end + 0.5), 0)
    lateral_acc = max(abs(sp.accel_ned[1]) for _, sp in run)
    assert lateral_acc <= 2.0 + 1e-6
    assert [sp.evading for t, sp in run if t == pytest.approx(7.0)] == [True]


def test_evasive_sprint_library_mission_evades_a_close_chaser():
    player = MissionPlayer(load("evasive_sprint"), 0)
    run = _follow(player, lambda t: np.array([3.0, 0.0, 0.0]), 20)
    kinds = [k for _, k in player.evasion.events]
    assert kinds and kinds[0] == "jink"
    assert any(sp.evading for _, sp in run)


def test_a_near_reversal_between_lines_of_different_slope_keeps_the_climb_and_descent_limits():
    # The rounded corner of such a turn lies in a steep plane: flown at the lines' speed, its
    # tangent dived at ~2 m/s (found in a 50-minute random walk) against a 1.2 m/s descent limit.
    from missions.path import Limits, plan

    limits = Limits()
    a, b, c = np.array([0.0, 0.0, -15.8]), np.array([-15.2, 8.3, -13.6]), np.array([1.0, 1.3, -9.8])
    traj = plan([Line(a, b, 4.0), Line(b, c, 4.0)], limits)
    arcs = [p for p in traj.pieces if isinstance(p, Arc)]
    assert arcs, "the corner should be rounded"
    vz = np.array([traj.sample(t).velocity[2] for t in np.arange(0.0, traj.duration, 0.01)])
    assert vz.max() <= limits.max_descent + 1e-6 and -vz.min() <= limits.max_climb + 1e-6
