"""QGC WPL 110 import: the shipped sample converts to the right NED, bad lines are named."""

import numpy as np
import pytest

from flightsim.geodesy import CMAC, GeoPoint, ned_to_geodetic
from missions.errors import MissionError
from missions.library import LIBRARY_DIR
from missions.loader import load_mission
from missions.player import MissionPlayer
from missions.waypoints import load_waypoints, parse_waypoints

SAMPLE = LIBRARY_DIR / "sample_route.waypoints"


def _line(seq, frame, cmd, lat, lon, alt, p1=0.0, p2=0.0):
    return "\t".join(map(str, [seq, 0, frame, cmd, p1, p2, 0, 0, lat, lon, alt, 1]))


def _file(*items: str, home: GeoPoint = CMAC) -> str:
    head = "\t".join(map(str, [0, 1, 0, 16, 0, 0, 0, 0, home.lat_deg, home.lon_deg, home.alt_m, 1]))
    return "\n".join(["QGC WPL 110", head, *items]) + "\n"


def _latlon(north, east, home=CMAC):
    lat, lon, _ = ned_to_geodetic(home, north, east, 0.0)
    return lat, lon


def test_sample_imports_with_correct_ned():
    route = load_waypoints(SAMPLE)
    assert route.home == GeoPoint(CMAC.lat_deg, CMAC.lon_deg, CMAC.alt_m)
    steps = route.steps()
    kinds = [s.kind for s in steps]
    assert kinds == ["takeoff", "goto", "speed", "goto", "goto", "hover", "goto", "goto", "rtl"]
    takeoff, wp2, speed, wp4, wp5, loiter, wp6, wp7, rtl = steps
    assert takeoff.alt_m == pytest.approx(12.0)
    assert (wp2.north, wp2.east, wp2.alt_m) == pytest.approx((40.0, 0.0, 12.0), abs=0.01)
    assert speed.speed_mps == 4.0
    assert (wp4.north, wp4.east, wp4.alt_m) == pytest.approx((70.0, 40.0, 15.0), abs=0.01)
    assert (wp5.north, wp5.east) == pytest.approx((40.0, 75.0), abs=0.01) and loiter.hold_s == 5.0
    assert wp6.alt_m == pytest.approx(12.0)  # frame 0: 596 m AMSL over a 584 m home
    assert wp7.alt_m == pytest.approx(10.0)  # frame 10 on flat ground
    assert [s.line for s in steps][:2] == [3, 4]


def test_terrain_frame_follows_the_terrain():
    route = load_waypoints(SAMPLE)
    steps = route.steps(terrain=lambda n, e: 3.0)
    wp7 = [s for s in steps if s.kind == "goto"][-1]
    assert wp7.alt_m == pytest.approx(13.0)  # 10 m above 3 m terrain


def test_sim_home_origin_converts_about_the_simulator_home():
    route = load_waypoints(SAMPLE)
    other = GeoPoint(CMAC.lat_deg - 0.0001, CMAC.lon_deg, CMAC.alt_m + 5.0)  # 11 m south, 5 m higher
    wp2 = route.steps(origin=other)[1]
    assert wp2.north == pytest.approx(40.0 + 11.06, abs=0.05)
    assert wp2.alt_m == pytest.approx(12.0)  # relative frame: above whichever home
    wp6 = route.steps(origin=other)[6]
    assert wp6.alt_m == pytest.approx(7.0)  # AMSL frame: 596 - 589


def test_route_mission_flies_the_waypoints():
    mission = load_mission(LIBRARY_DIR / "waypoint_route.yaml")
    player = MissionPlayer(mission, seed=0)
    pts = np.array([player.trajectory.sample(t).position for t in np.arange(0, player.trajectory.duration, 0.2)])
    assert np.min(np.linalg.norm(pts - [0, 0, -12.0], axis=1)) < 1.0  # takeoff to 12 m over the start
    # passes near each waypoint (corners are rounded, so within a few metres) and lands at home
    for n, e, alt in [(40, 0, 12), (70, 40, 15), (40, 75, 15), (-10, 60, 12), (-25, 15, 10)]:
        assert np.min(np.linalg.norm(pts - [n, e, -alt], axis=1)) < 4.0
    assert np.allclose(player.trajectory.sample(1e6).position, [0, 0, 0], atol=1e-6)
    assert player.trajectory.complete


def test_ground_below_is_an_error(tmp_path):
    lat, lon = _latlon(30, 0)
    path = tmp_path / "low.waypoints"
    path.write_text(_file(_line(1, 3, 16, lat, lon, 10), _line(2, 3, 16, lat, lon, -4)))
    with pytest.raises(MissionError) as info:
        load_waypoints(path).steps()
    assert info.value.line == 4 and info.value.field == "alt" and "below ground" in str(info.value)


@pytest.mark.parametrize(
    "bad, field, words",
    [
        ("1\t0\t3\t16\t0\t0\t0\t0\t-35.36\t149.16\t10", "", ["12 tab-separated"]),
        ("1\t0\t3\t16\t0\t0\t0\t0\tnorth\t149.16\t10\t1", "lat", ["number", "'north'"]),
        ("1\t0\t3\t16\t0\t0\t0\t0\t-35.36\t149.16\tnan\t1", "alt", ["finite"]),
        ("1\t0\t3\t16.5\t0\t0\t0\t0\t-35.36\t149.16\t10\t1", "command", ["whole number"]),
        ("5\t0\t3\t16\t0\t0\t0\t0\t-35.36\t149.16\t10\t1", "seq", ["out of order", "expected 1"]),
        ("1\t0\t3\t16\t0\t0\t0\t0\t-135.36\t149.16\t10\t1", "lat", ["out of range"]),
        ("1\t0\t3\t17\t0\t0\t0\t0\t-35.36\t149.16\t10\t1", "command", ["not supported"]),
        ("1\t0\t2\t16\t0\t0\t0\t0\t-35.36\t149.16\t10\t1", "frame", ["frame 2"]),
    ],
)
def test_malformed_line_names_file_line_field(tmp_path, bad, field, words):
    path = tmp_path / "bad.waypoints"
    path.write_text(_file(bad))
    with pytest.raises(MissionError) as info:
        load_waypoints(path)
    err = info.value
    assert err.path == str(path) and err.line == 3 and err.field == field, str(err)
    for w in words:
        assert w in str(err)


def test_header_missing_file_and_do_commands(tmp_path):
    with pytest.raises(MissionError, match="first line must be 'QGC WPL 110'"):
        parse_waypoints("QGC WPL 100\n", "x.waypoints")
    with pytest.raises(MissionError, match="no such .waypoints file"):
        load_waypoints(tmp_path / "none.waypoints")
    lat, lon = _latlon(20, 0)
    route = parse_waypoints(_file(_line(1, 0, 183, 0, 0, 0), _line(2, 3, 16, lat, lon, 10)))  # DO_SET_SERVO
    assert [s.kind for s in route.steps()] == ["goto"]


def test_mission_names_its_bad_route(tmp_path):
    (tmp_path / "r.waypoints").write_text(_file("1\t0\t3\t16\t0\t0"))
    (tmp_path / "m.yaml").write_text("name: r\nduration_s: 30\nlegs:\n  - {type: route, file: r.waypoints}\n")
    with pytest.raises(MissionError) as info:
        load_mission(tmp_path / "m.yaml")
    text = str(info.value)
    assert f"{tmp_path / 'r.waypoints'}:3:" in text and f"{tmp_path / 'm.yaml'}:4: legs[0].file" in text


def test_land_and_here_positions(tmp_path):
    lat, lon = _latlon(30, 10)
    route = parse_waypoints(_file(_line(1, 3, 22, 0, 0, 8), _line(2, 3, 16, lat, lon, 8, p1=2),
                                  _line(3, 3, 21, 0, 0, 0)))
    steps = route.steps()
    assert [s.kind for s in steps] == ["takeoff", "goto", "hover", "goto", "land"]
    assert steps[3].north is None and steps[3].alt_m is None  # land where it is
    assert steps[2].hold_s == 2.0
