"""Mission files: good ones validate, bad ones fail with the file, the line and the field."""

from pathlib import Path
from textwrap import dedent

import pytest

from missions.errors import MissionError
from missions.loader import load_mission, parse_mission
from missions.schema import GotoLeg, IntruderStartRelative, RepeatLeg, Spread

GOOD = """\
name: ok
duration_s: 60
legs:
  - {type: hover, duration_s: 5}
"""


def _write(tmp_path: Path, text: str, name: str = "m.yaml") -> Path:
    path = tmp_path / name
    path.write_text(dedent(text))
    return path


def _error(path: Path, **kw) -> MissionError:
    with pytest.raises(MissionError) as info:
        load_mission(path, **kw)
    return info.value


def test_minimal_mission_gets_defaults(tmp_path):
    m = load_mission(_write(tmp_path, GOOD))
    assert m.name == "ok" and m.duration_s == 60
    assert m.intruder_speed_mps == Spread((3.0, 3.0))
    assert isinstance(m.start.intruder, IntruderStartRelative)  # in front of the camera by default
    assert m.start.chaser.yaw_deg == "face_intruder"
    assert m.trigger.when == "immediate" and m.source == tmp_path / "m.yaml"


def test_spreads_and_shorthands(tmp_path):
    m = load_mission(_write(tmp_path, """\
        name: s
        duration_s: 10
        intruder_speed_mps: [1, 5]
        trigger: chaser_airborne
        start:
          intruder: {north: [-5, 5], east: 2, alt: [5, 15], yaw_deg: away_from_chaser}
        legs:
          - {type: goto, north: 3, east: 4, down: -10}
          - type: repeat
            count: forever
            legs: [{type: circle, radius_m: 10}]
        """))
    assert m.intruder_speed_mps == (1.0, 5.0) and not m.intruder_speed_mps.fixed
    assert m.trigger.when == "chaser_airborne"
    assert m.start.intruder.north == (-5.0, 5.0) and m.start.intruder.east.fixed
    assert isinstance(m.legs[0], GotoLeg) and m.legs[0].altitude_m == 10.0
    assert isinstance(m.legs[1], RepeatLeg) and m.legs[1].count == "forever"


@pytest.mark.parametrize(
    "text, line, field, words",
    [
        # unknown key, with a suggestion
        ("""\
         name: x
         duration_s: 60
         legs:
           - type: goto
             north: 10
             east: 0
             alt: 10
             sped_mps: 3
         """, 8, "legs[0].sped_mps", ["unknown key", "did you mean 'speed_mps'"]),
        # unknown top-level key
        ("""\
         name: x
         duration_s: 60
         legz: []
         legs: [{type: hover, duration_s: 1}]
         """, 3, "legz", ["unknown key"]),
        # wrong type (strict: no strings for numbers)
        ("""\
         name: x
         duration_s: "60"
         legs: [{type: hover, duration_s: 1}]
         """, 2, "duration_s", ["valid number", "'60'"]),
        # negative speed
        ("""\
         name: x
         duration_s: 60
         legs:
           - {type: hover, duration_s: 1}
           - {type: circle, radius_m: 10, speed_mps: -2}
         """, 5, "legs[1].speed_mps", ["must be > 0"]),
        # absurd speed
        ("""\
         name: x
         duration_s: 60
         intruder_speed_mps: [1, 35]
         legs: [{type: hover, duration_s: 1}]
         """, 3, "intruder_speed_mps", ["absurd", "35"]),
        # waypoint below ground, as alt and as NED down
        ("""\
         name: x
         duration_s: 60
         legs:
           - type: goto
             north: 10
             east: 0
             alt: -2
         """, 7, "legs[0].alt", ["below ground"]),
        ("""\
         name: x
         duration_s: 60
         legs:
           - {type: goto, north: 10, east: 0, down: 3}
         """, 4, "legs[0].down", ["below ground"]),
        # a relative leg that ends below ground
        ("""\
         name: x
         duration_s: 60
         start:
           intruder: {north: 0, east: 0, alt: 10}
         legs:
           - {type: hover, duration_s: 1}
           - {type: climb, altitude_change_m: -12}
         """, 7, "legs[1]", ["below ground", "-2.0"]),
        # non-finite numbers
        ("""\
         name: x
         duration_s: .inf
         legs: [{type: hover, duration_s: 1}]
         """, 2, "duration_s", ["finite"]),
        ("""\
         name: x
         duration_s: 60
         wind: {speed_mps: [0, .nan]}
         legs: [{type: hover, duration_s: 1}]
         """, 3, "wind.speed_mps", ["finite"]),
        # missing required key (reported at the mapping that lacks it)
        ("""\
         name: x
         legs: [{type: hover, duration_s: 1}]
         """, 1, "duration_s", ["required"]),
        # unknown leg type
        ("""\
         name: x
         duration_s: 60
         legs:
           - {type: hover, duration_s: 1}
           - {type: spiral, radius_m: 3}
         """, 5, "legs[1].type", ["spiral", "expected tags"]),
        # key valid for another evasion action
        ("""\
         name: x
         duration_s: 60
         legs: [{type: hover, duration_s: 1}]
         evasion:
           - action: jink
             within_m: 5
             speed_factor: 2
         """, 7, "evasion[0].speed_factor", ["unknown key", "offset_m"]),
        # nested in a repeat
        ("""\
         name: x
         duration_s: 60
         legs:
           - type: repeat
             count: 3
             legs:
               - {type: zigzag, leg_length_m: 20, angle_deg: 95}
         """, 7, "legs[0].legs[0].angle_deg", ["less than 85"]),
        ("""\
         name: x
         duration_s: 60
         legs:
           - type: repeat
             count: forever
             legs:
               - {type: climb, altitude_change_m: 2}
         """, 5, "legs[0].count", ["forever", "net height change"]),
        # duplicate key
        ("""\
         name: x
         duration_s: 60
         duration_s: 70
         legs: [{type: hover, duration_s: 1}]
         """, 3, "duration_s", ["duplicate", "line 2"]),
        # intruder relative to the chaser, ending below ground
        ("""\
         name: x
         duration_s: 60
         start:
           chaser: {alt: 3}
           intruder: {relative_to: chaser, forward: 5, up: -4}
         legs: [{type: hover, duration_s: 1}]
         """, 5, "start.intruder.up", ["below ground"]),
    ],
)
def test_bad_input_names_file_line_field(tmp_path, text, line, field, words):
    path = _write(tmp_path, text)
    err = _error(path)
    match = [i for i in err.issues if i.field == field]
    assert match, f"no issue for {field}: {err}"
    issue = match[0]
    assert issue.path == str(path) and issue.line == line, str(err)
    for word in words:
        assert word in issue.message, str(err)
    assert f"{path}:{line}: {field}:" in str(err)


def test_missing_file(tmp_path):
    err = _error(tmp_path / "nope.yaml")
    assert err.path == str(tmp_path / "nope.yaml") and "no such mission file" in str(err)


def test_yaml_syntax_error_has_line(tmp_path):
    err = _error(_write(tmp_path, "name: x\nduration_s: 60\nlegs: [\n  - {type: hover\n"))
    assert err.line is not None and err.line >= 3 and "YAML syntax" in str(err)


def test_every_problem_reported_at_once(tmp_path):
    err = _error(_write(tmp_path, """\
        name: x
        duration_s: -1
        legs:
          - {type: goto, north: 0, east: 0, alt: 5, speed_mps: 99}
        """))
    assert {i.field for i in err.issues} == {"duration_s", "legs[0].speed_mps"}
    assert [i.line for i in err.issues] == [2, 4]


def test_terrain_function_rejects_waypoints_under_hills(tmp_path):
    path = _write(tmp_path, """\
        name: x
        duration_s: 60
        legs:
          - {type: goto, north: 0, east: 50, alt: 12}
          - {type: goto, north: 100, east: 0, alt: 12}
        """)
    load_mission(path)  # flat ground: fine

    def hill(north: float, east: float) -> float:
        return 20.0 if north > 50 else 0.0

    err = _error(path, terrain=hill)
    assert err.line == 5 and err.field == "legs[1].alt" and "below terrain" in str(err)


def test_route_file_missing_names_the_mission_line(tmp_path):
    err = _error(_write(tmp_path, """\
        name: x
        duration_s: 60
        legs:
          - {type: hover, duration_s: 1}
          - {type: route, file: nowhere.waypoints}
        """))
    assert err.line == 5 and err.field == "legs[1].file" and "no such .waypoints" in str(err)


def test_parse_mission_from_text():
    m = parse_mission(GOOD, "inline.yaml")
    assert m.legs[0].duration_s == 5
    with pytest.raises(MissionError, match=r"inline.yaml:1: a mission file is a mapping"):
        parse_mission("- 1\n- 2\n", "inline.yaml")


def test_start_that_cannot_be_drawn_is_a_load_error(tmp_path):
    err = _error(_write(tmp_path, """\
        name: x
        duration_s: 60
        start:
          intruder: {north: 0, east: 0, alt: 10}
        legs: [{type: hover, duration_s: 1}]
        """))
    assert err.line == 4 and err.field == "start" and "same point" in str(err)
