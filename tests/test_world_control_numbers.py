"""The agent keeps its own copy of the world-control numbers; they must equal the simulator's."""

from autopilot_bridge import world_control

from agent import mavlink_numbers


def test_world_control_numbers_match() -> None:
    for name in ("WORLD_CONTROL_COMPID", "CMD_ADVANCE", "CMD_RESET", "CMD_SET_POSE", "MAX_ADVANCE_MS"):
        assert getattr(mavlink_numbers, name) == getattr(world_control, name), name


def test_numbers_are_the_documented_ones() -> None:
    assert (mavlink_numbers.WORLD_CONTROL_COMPID, mavlink_numbers.CMD_ADVANCE) == (250, 31010)
    assert (mavlink_numbers.CMD_RESET, mavlink_numbers.CMD_SET_POSE) == (31011, 31012)


def test_seed_limit_is_exact_in_float32() -> None:
    import numpy as np

    assert int(np.float32(mavlink_numbers.MAX_SEED)) == mavlink_numbers.MAX_SEED
