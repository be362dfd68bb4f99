"""Reward terms against hand-computed cases (agent.reward)."""

import math

import pytest

from agent.reward import (
    EpisodeRewards,
    RewardConfig,
    align_error,
    align_reward,
    penalty,
    perimeter_at_distance,
    reward_terms,
    track_error,
    track_reward,
)

CFG = RewardConfig()


def centred(w: float, h: float, cx: float = 0.5, cy: float = 0.5) -> tuple[float, float, float, float]:
    return (cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2)


def test_align_centre_is_near_max_but_below_5():
    r = align_reward(centred(0.1, 0.1), CFG)
    assert r < 5.0
    assert r == pytest.approx(5.0 - 105.0 * 1e-6)  # the error floor 1e-3, squared


def test_align_corner_is_min():
    corner = (0.0, 0.0, 0.0001, 0.0001)  # centre ~ (0, 0)
    assert align_reward(corner, CFG) == pytest.approx(-100.0, abs=0.05)
    assert align_reward((0.9999, 0.9999, 1.0, 1.0), CFG) == pytest.approx(-100.0, abs=0.05)


def test_align_hand_computed_midway():
    # centre at (0.75, 0.5): distance 0.25, x = 0.25 / sqrt(0.5) = 0.35355, R = 5 - 105 * 0.125 = -8.125
    box = centred(0.1, 0.1, cx=0.75)
    assert align_error(box) == pytest.approx(0.25 / math.sqrt(0.5))
    assert align_reward(box, CFG) == pytest.approx(-8.125)


def test_align_linear_power_option():
    cfg = RewardConfig(align_power=1.0)
    box = centred(0.1, 0.1, cx=0.75)
    assert align_reward(box, cfg) == pytest.approx(5 - 105 * 0.25 / math.sqrt(0.5))


def test_track_at_target_is_near_max_and_below_5():
    # 0.0625 + 0.0625 doubled = 0.25 = target perimeter
    box = centred(0.0625, 0.0625)
    assert track_error(box, CFG) == pytest.approx(0.0, abs=1e-12)
    assert track_reward(box, CFG) < 5.0
    assert track_reward(box, CFG) == pytest.approx(5.0, abs=1e-3)


def test_track_far_and_near_limits():
    far = centred(0.25 / 8 / 4, 0.25 / 8 / 4)  # perimeter target / 8: -100
    near = centred(0.25 * 4 / 4, 0.25 * 4 / 4)  # perimeter target * 4: -100
    assert track_reward(far, CFG) == pytest.approx(-100.0)
    assert track_reward(near, CFG) == pytest.approx(-100.0)
    tiny = centred(0.001, 0.001)
    huge = (0.0, 0.0, 1.0, 1.0)
    assert track_reward(tiny, CFG) == pytest.approx(-100.0)  # clipped at the limit
    assert track_reward(huge, CFG) == pytest.approx(-100.0)


def test_track_hand_computed_twice_too_far():
    # perimeter half the target: x = ln 2 / ln 8 = 1/3, R = 5 - 105/9
    box = centred(0.03125, 0.03125)
    assert track_reward(box, CFG) == pytest.approx(5 - 105 / 9)


def test_track_grows_with_box_up_to_target_then_falls():
    sizes = [0.005, 0.01, 0.02, 0.04, 0.0625, 0.1, 0.2, 0.4]
    rewards = [track_reward(centred(s, s), CFG) for s in sizes]
    peak = sizes.index(0.0625)
    assert all(a < b for a, b in zip(rewards[:peak], rewards[1 : peak + 1]))
    assert all(a > b for a, b in zip(rewards[peak:], rewards[peak + 1 :]))


def test_ranges_never_reach_5_and_never_below_minus_100():
    steps = [i / 40 for i in range(41)]
    for cx in steps:
        for cy in steps:
            for s in (0.001, 0.0625, 0.3, 1.0):
                box = (max(cx - s, 0), max(cy - s, 0), min(cx + s, 1), min(cy + s, 1))
                if box[2] <= box[0] or box[3] <= box[1]:
                    continue
                for r in (align_reward(box, CFG), track_reward(box, CFG)):
                    assert -100.0 <= r < 5.0


def test_not_in_view_gives_zero_shaped_terms():
    assert align_reward(None, CFG) == 0.0
    assert track_reward(None, CFG) == 0.0


def test_penalties():
    assert penalty(0.5, 0, CFG) == -100.0  # <= 0.5 m
    assert penalty(0.51, 0, CFG) == 0.0
    assert penalty(None, 0, CFG) == 0.0
    assert penalty(5.0, 49, CFG) == 0.0
    assert penalty(5.0, 50, CFG) == -200.0
    assert penalty(0.3, 50, CFG) == -300.0  # both hold: they add
    assert penalty(5.0, 3, RewardConfig(out_of_view_penalty=-10.0)) == -10.0


def test_reward_terms_total():
    box = centred(0.0625, 0.0625, cx=0.75)
    t = reward_terms(box, 0.4, 0, CFG)
    assert t.collision and not t.lost
    assert t.total == pytest.approx(t.align + t.track - 100.0)


def test_episode_lost_after_50_consecutive_steps():
    ep = EpisodeRewards()
    box = centred(0.0625, 0.0625)
    for _ in range(49):
        out = ep.step(None, 3.0)
        assert not out.terminated and out.terms.total == 0.0
    out = ep.step(box, 3.0)  # seen again: the count restarts
    assert out.steps_out_of_view == 0
    for i in range(50):
        out = ep.step(None, 3.0)
    assert out.terminated and not out.truncated
    assert out.terms.penalty == -200.0 and out.steps_out_of_view == 50


def test_episode_truncates_at_750():
    ep = EpisodeRewards()
    box = centred(0.0625, 0.0625)
    for i in range(749):
        assert not ep.step(box, 3.0).truncated
    out = ep.step(box, 3.0)
    assert out.truncated and not out.terminated and out.step == 750


def test_terminated_wins_over_truncated_on_the_same_step():
    ep = EpisodeRewards(RewardConfig(max_steps=50))
    for _ in range(50):
        out = ep.step(None, 3.0)
    assert out.terminated and not out.truncated


def test_perimeter_at_distance_matches_default_target():
    assert perimeter_at_distance(3.0) == pytest.approx(0.2556, abs=1e-3)
    assert perimeter_at_distance(6.0) == pytest.approx(perimeter_at_distance(3.0) / 2)


def test_config_validation():
    with pytest.raises(ValueError):
        RewardConfig(far_ratio=1.0)
    with pytest.raises(ValueError):
        RewardConfig(reward_min=10.0)
