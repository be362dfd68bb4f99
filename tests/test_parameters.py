import math

import pytest

from autopilot_bridge.parameters import INT8, ParameterError, ParameterStore


def test_defaults_match_arducopter() -> None:
    p = ParameterStore()
    assert p["WPNAV_SPEED"] == 1000
    assert p["GUID_TIMEOUT"] == 3.0
    assert p["DISARM_DELAY"] == 10
    assert p["SR0_POSITION"] == 0  # Copter streams nothing until asked
    assert p.definition("FRAME_CLASS").ptype == INT8


def test_set_clamps_rounds_and_refuses_bad_values() -> None:
    p = ParameterStore()
    assert p.set("GUID_TIMEOUT", 99, persist=False) == 5.0
    assert p.set("DISARM_DELAY", 4.6, persist=False) == 5
    with pytest.raises(ParameterError):
        p.set("NOT_A_PARAM", 1)
    with pytest.raises(ParameterError):
        p.set("WPNAV_SPEED", math.nan)
    with pytest.raises(ParameterError):
        p.set("FORMAT_VERSION", 1)


def test_values_persist_per_file(tmp_path) -> None:
    path = tmp_path / "I0" / "params.parm"
    p = ParameterStore(save_path=path)
    p.set("WPNAV_SPEED", 750)
    again = ParameterStore(save_path=path)
    assert again["WPNAV_SPEED"] == 750
    assert path.read_text().strip() == "WPNAV_SPEED 750.0"


def test_parm_file_errors_name_the_line(tmp_path) -> None:
    f = tmp_path / "bad.parm"
    f.write_text("WPNAV_SPEED 500\nANGLE_MAX abc\n")
    with pytest.raises(ParameterError, match="bad.parm:2"):
        ParameterStore().load_file(f, persist=False)
