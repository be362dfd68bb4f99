"""PID visual-servo baseline: signs, limits and search behaviour (agent.pid)."""

import numpy as np
import pytest

from agent.action import ActionScale
from agent.observation import ObservationStacker, encode_step
from agent.pid import PidGains, PidPolicy
from agent.policy import Policy

SCALE = ActionScale()
TARGET_SIDE = 0.0625  # square box with the default target perimeter 0.25
GRADED = PidGains(search_edge=0.6, search_ramp=0.15, search_min_yaw=0.5)  # the graded search (off by default)


def obs(box):
    return ObservationStacker().reset(encode_step(box, (0.0, 0.0, 0.0), 0.0, SCALE))


def square(cx, cy, side=TARGET_SIDE):
    return (cx - side / 2, cy - side / 2, cx + side / 2, cy + side / 2)


def test_is_a_policy():
    assert isinstance(PidPolicy(), Policy)


def test_centred_at_target_size_is_still():
    a = PidPolicy().act(obs(square(0.5, 0.5)))
    np.testing.assert_allclose(a, 0.0, atol=1e-6)


def test_box_right_of_centre_turns_right_and_left_turns_left():
    assert PidPolicy().act(obs(square(0.8, 0.5)))[3] > 0
    assert PidPolicy().act(obs(square(0.2, 0.5)))[3] < 0


def test_box_below_centre_descends_above_climbs():
    assert PidPolicy().act(obs(square(0.5, 0.8)))[2] > 0  # + is down
    assert PidPolicy().act(obs(square(0.5, 0.2)))[2] < 0


def test_small_box_goes_forward_big_box_backs_off():
    assert PidPolicy().act(obs(square(0.5, 0.5, side=0.02)))[0] > 0
    assert PidPolicy().act(obs(square(0.5, 0.5, side=0.2)))[0] < 0


def test_forward_gated_by_alignment():
    centred = PidPolicy().act(obs(square(0.5, 0.5, side=0.02)))[0]
    off = PidPolicy().act(obs(square(0.9, 0.5, side=0.02)))[0]
    assert 0 < off < centred


def test_lateral_zero_by_default_and_follows_gain():
    assert PidPolicy().act(obs(square(0.8, 0.5)))[1] == 0.0
    assert PidPolicy(PidGains(lateral_kp=0.5)).act(obs(square(0.8, 0.5)))[1] > 0


def test_outputs_are_clipped():
    a = PidPolicy(PidGains(yaw_kp=100, vertical_kp=100, forward_kp=100)).act(obs(square(0.99, 0.99, side=0.001)))
    assert np.all(np.abs(a) <= 1.0) and a.dtype == np.float32


def test_lost_box_searches_towards_last_seen_side():
    pid = PidPolicy(PidGains(search_yaw=0.5, lost_forward=0.0))
    lost = obs(None)
    np.testing.assert_allclose(pid.act(lost), [0, 0, 0, 0.5])  # never seen: clockwise
    pid.act(obs(square(0.1, 0.5)))  # last seen on the left
    np.testing.assert_allclose(pid.act(lost), [0, 0, 0, -0.5])
    pid.reset()
    np.testing.assert_allclose(pid.act(lost), [0, 0, 0, 0.5])


def test_lost_box_coasts_on_at_a_fraction_of_the_last_forward_command():
    pid = PidPolicy(PidGains(lost_forward=0.5))
    forward = pid.act(obs(square(0.5, 0.5, side=0.02)))[0]  # small centred box: forward
    assert forward > 0
    a = pid.act(obs(None))
    assert a[0] == pytest.approx(0.5 * forward) and a[1] == a[2] == 0 and a[3] == pytest.approx(pid.gains.search_yaw)
    pid.reset()
    assert pid.act(obs(None))[0] == 0.0


def test_integral_and_derivative_terms():
    pid = PidPolicy(PidGains(yaw_kp=0.0, yaw_kd=0.0, yaw_ki=1.0, dt=0.1, integral_limit=0.25))
    outs = [pid.act(obs(square(0.75, 0.5)))[3] for _ in range(10)]  # e_x = 0.5
    assert outs[0] == pytest.approx(0.05) and outs[1] == pytest.approx(0.1)
    assert outs[-1] == pytest.approx(0.25)  # anti-windup clamp
    d = PidPolicy(PidGains(yaw_kp=0.0, yaw_kd=0.1, dt=0.1))
    assert d.act(obs(square(0.5, 0.5)))[3] == 0.0
    assert d.act(obs(square(0.6, 0.5)))[3] == pytest.approx(0.2)  # 0.1 * 0.2 / 0.1
    f = PidPolicy(PidGains(yaw_kp=0.0, yaw_kd=0.1, dt=0.1, derivative_alpha=0.25))
    f.act(obs(square(0.5, 0.5)))
    assert f.act(obs(square(0.6, 0.5)))[3] == pytest.approx(0.05)  # low-passed: 0.25 * 0.2


def _lost_after(box, vz_mps=0.0, lost_steps=1):
    """A stack whose newest ``lost_steps`` steps have no box, after ``box`` (None: no box at all)."""
    stacker = ObservationStacker()
    stack = stacker.reset(encode_step(box, (0.0, 0.0, vz_mps), 0.0, SCALE))
    for _ in range(lost_steps):
        stack = stacker.push(encode_step(None, (0.0, 0.0, vz_mps), 0.0, SCALE))
    return stack


def test_lost_through_the_bottom_descends_through_the_top_climbs_mid_height_holds():
    g = PidGains()
    assert PidPolicy().act(_lost_after(square(0.5, 0.9)))[2] == pytest.approx(g.search_vertical)  # + is down
    assert PidPolicy().act(_lost_after(square(0.5, 0.1)))[2] == pytest.approx(-g.search_vertical)
    assert PidPolicy().act(_lost_after(square(0.95, 0.5)))[2] == 0.0  # left by the side: turn only


def test_vertical_search_dies_away_once_the_box_is_out_of_the_stack():
    g = PidGains()
    descending = _lost_after(None, vz_mps=1.5, lost_steps=5)  # 1.5 m/s down = 0.5 of the 3 m/s limit
    assert PidPolicy().act(descending)[2] == pytest.approx(g.search_vertical_decay * 0.5)
    assert PidPolicy().act(_lost_after(None, vz_mps=0.0, lost_steps=5))[2] == 0.0


def test_left_by_the_top_or_bottom_climbs_or_descends_before_it_turns():
    """The bearing was right, the elevation wrong: turning would sweep the heading off the intruder."""
    g = PidGains()
    bottom = PidPolicy().act(_lost_after(square(0.5, 0.9)))
    assert bottom[2] == pytest.approx(g.search_vertical) and bottom[3] == 0.0
    top = PidPolicy().act(_lost_after(square(0.6, 0.05)))
    assert top[2] == pytest.approx(-g.search_vertical) and top[3] == 0.0
    corner = PidPolicy().act(_lost_after(square(0.97, 0.9)))  # nearer the side: turn as well
    assert corner[2] == pytest.approx(g.search_vertical) and corner[3] == pytest.approx(1.0)
    later = PidPolicy().act(_lost_after(square(0.5, 0.9), lost_steps=5))  # out of the stack: now turn
    assert abs(later[3]) == pytest.approx(1.0)
    legacy = PidPolicy(PidGains(hold_heading_on_vertical_exit=False)).act(_lost_after(square(0.5, 0.9)))
    assert abs(legacy[3]) == pytest.approx(1.0)


def _fly_a_loss(gains, exit_box, lost_steps):
    """The PID stepped through a chase (box at ``exit_box``) and then ``lost_steps`` steps without a
    box, as in a run: its actions on the lost steps."""
    pid, stacker = PidPolicy(gains), ObservationStacker()
    stack = stacker.reset(encode_step(exit_box, (0.0, 0.0, 0.0), 0.0, SCALE))
    pid.act(stack)
    actions = []
    for _ in range(lost_steps):
        stack = stacker.push(encode_step(None, (0.0, 0.0, 0.0), 0.0, SCALE))
        actions.append(pid.act(stack))
    return np.array(actions)


def _fly_a_chase_and_loss(gains, boxes, lost_steps):
    """As ``_fly_a_loss``, after a chase through ``boxes`` (one per step)."""
    pid, stacker = PidPolicy(gains), ObservationStacker()
    pid.act(stacker.reset(encode_step(boxes[0], (0.0, 0.0, 0.0), 0.0, SCALE)))
    for box in boxes[1:]:
        pid.act(stacker.push(encode_step(box, (0.0, 0.0, 0.0), 0.0, SCALE)))
    return np.array([pid.act(stacker.push(encode_step(None, (0.0, 0.0, 0.0), 0.0, SCALE)))
                     for _ in range(lost_steps)])


def test_a_vertical_exit_can_be_held_past_the_stack():
    """vertical_exit_hold_steps: after a loss by the top, keep the heading and climb for that many
    steps (the intruder passing above re-enters from the top); then turn; a side exit turns at once."""
    g = PidGains(vertical_exit_hold_steps=12)
    top = _fly_a_loss(g, square(0.5, 0.04), 15)
    assert np.all(top[:12, 3] == 0.0) and np.allclose(top[:12, 2], -g.search_vertical)
    assert np.allclose(np.abs(top[12:, 3]), 1.0)  # then the usual search
    plain = _fly_a_loss(PidGains(), square(0.5, 0.04), 15)  # default: while the box is in the 5-step stack
    assert np.all(plain[:4, 3] == 0.0) and np.allclose(np.abs(plain[4:, 3]), 1.0)
    bottom = _fly_a_loss(g, square(0.5, 0.96), 8)
    assert np.allclose(bottom[:, 2], g.search_vertical) and np.all(bottom[:, 3] == 0.0)
    side = _fly_a_loss(g, square(0.96, 0.5), 8)
    assert np.allclose(side[:, 3], 1.0)
    near = _fly_a_loss(g, square(0.5, 0.85, side=0.3), 8)  # a near intruder passing by: the usual search
    assert np.allclose(np.abs(near[4:, 3]), 1.0)
    closing = _fly_a_chase_and_loss(g, [square(0.5, 0.93, side=0.08 * 1.06 ** k) for k in range(5)], 8)
    assert np.allclose(np.abs(closing[4:, 3]), 1.0)  # growing 26 % over the stack: passing, not escaping
    receding = _fly_a_chase_and_loss(g, [square(0.5, 0.93, side=0.08 * 0.97 ** k) for k in range(5)], 8)
    assert np.all(receding[:, 3] == 0.0)
    off = _fly_a_loss(PidGains(vertical_exit_hold_steps=12, hold_heading_on_vertical_exit=False),
                      square(0.5, 0.04), 8)
    assert np.allclose(np.abs(off[:, 3]), 1.0)


def test_a_search_under_way_can_keep_its_direction_through_a_wobble_of_the_heading():
    """search_keep_direction: the heading's change over one step, read while the turn reverses, is
    small and of either sign; re-read every step it flipped the search back and forth."""
    def searches(gains):
        pid, stacker = PidPolicy(gains), ObservationStacker()
        pid.act(stacker.reset(encode_step(square(0.97, 0.5), (0.0, 0.0, 0.0), 0.0, SCALE)))  # left by the right
        yaw, yaws = 0.0, []
        for k in range(10):
            yaw += -0.004 if k % 2 else 0.003  # a wobble, not a turn (units of pi per step)
            yaws.append(pid.act(stacker.push(encode_step(None, (0.0, 0.0, 0.0), yaw, SCALE)))[3])
        return np.array(yaws)

    kept = searches(PidGains(search_keep_direction=True))
    assert np.allclose(kept, 1.0)  # right, where the box left, throughout
    reread = searches(PidGains())  # default: read from the stack each step once the box has left it
    assert np.allclose(reread[:4], 1.0) and np.any(reread[4:] < 0)


def test_search_turns_at_once_after_a_side_exit_and_holds_a_box_lost_mid_image():
    """Lost mid-image (behind a crown, or missed), a full-rate turn swept the camera off the intruder."""
    g = GRADED
    side = PidPolicy(g).act(_lost_after(square(0.9, 0.5)))[3]  # its right edge beyond search_edge
    assert side == pytest.approx(g.search_yaw)
    assert PidPolicy(g).act(_lost_after(square(0.1, 0.5)))[3] == pytest.approx(-g.search_yaw)
    mid = PidPolicy(g).act(_lost_after(square(0.56, 0.5)))[3]  # its right edge at 0.59: proportional
    assert mid == pytest.approx(g.search_yaw * 2 * (0.56 + TARGET_SIDE / 2 - 0.5) / g.search_edge, rel=1e-4)
    big = PidPolicy(g).act(_lost_after(square(0.65, 0.5, side=0.6)))[3]  # a near box that slid out right
    assert big == pytest.approx(g.search_yaw)
    assert PidPolicy().act(_lost_after(square(0.56, 0.5)))[3] == pytest.approx(1.0)  # the default: at once


def _lost_turning(rate_normalised, steps=5):
    """No box in the stack; the heading turning at ``rate_normalised`` of the 90 deg/s limit."""
    per_step = rate_normalised * 90.0 * 0.1 / 180.0  # heading change per 0.1 s step, units of pi
    stacker = ObservationStacker()
    stack = stacker.reset(encode_step(None, (0.0, 0.0, 0.0), 0.0, SCALE))
    for k in range(1, steps):
        stack = stacker.push(encode_step(None, (0.0, 0.0, 0.0), per_step * k * np.pi, SCALE))
    return stack


def test_search_out_of_the_stack_speeds_up_from_the_rate_flown():
    g = GRADED
    assert PidPolicy(g).act(_lost_turning(0.5))[3] == pytest.approx(0.5 + g.search_ramp, abs=1e-4)
    assert PidPolicy(g).act(_lost_turning(-0.5))[3] == pytest.approx(-(0.5 + g.search_ramp), abs=1e-4)
    assert PidPolicy(g).act(_lost_turning(1.0))[3] == pytest.approx(g.search_yaw)  # capped
    assert PidPolicy(g).act(_lost_turning(0.05))[3] == pytest.approx(g.search_min_yaw)  # at least


def test_the_default_search_turns_at_full_rate():
    assert PidPolicy().act(_lost_after(square(0.52, 0.5)))[3] == pytest.approx(1.0)
    assert PidPolicy().act(_lost_turning(0.2))[3] == pytest.approx(1.0)
    assert PidPolicy().act(_lost_turning(-0.2))[3] == pytest.approx(-1.0)


def test_pid_gain_settings_reach_the_pid_of_eval_train_and_fly() -> None:
    """``--pid-gain KEY=VALUE``: typed, checked by the parser, over the control period's gains."""
    import argparse

    from agent.config import add_env_arguments, pid_gains_from_args
    from agent.fly import add_arguments as add_fly_arguments
    from agent.policy import load_policy

    parser = argparse.ArgumentParser()
    add_env_arguments(parser)
    args = parser.parse_args(["--control-period", "0.05", "--pid-gain", "search-edge=0.6",
                              "--pid-gain", "hold_heading_on_vertical_exit=off", "--pid-gain", "search_edge=0.4"])
    gains = pid_gains_from_args(args)
    assert gains.dt == 0.05 and gains.search_edge == 0.4 and gains.hold_heading_on_vertical_exit is False
    assert gains.yaw_kp == PidGains().yaw_kp
    assert load_policy("pid", pid_gains=gains).gains == gains
    assert pid_gains_from_args(parser.parse_args([])) == PidGains(dt=0.1)
    for bad in ("no_such_gain=1", "yaw_kp", "yaw_kp=fast", "hold_heading_on_vertical_exit=maybe"):
        with pytest.raises(SystemExit):
            parser.parse_args(["--pid-gain", bad])
    fly = argparse.ArgumentParser()
    add_fly_arguments(fly)
    assert pid_gains_from_args(fly.parse_args(["--pid-gain", "lost_forward=1"])).lost_forward == 1.0
