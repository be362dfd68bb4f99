"""DDPG core: the update, targets, noise, replay, checkpoints, the value-error metric (agent.ddpg)."""

import copy
import dataclasses

import numpy as np
import pytest
import torch

from agent.ddpg import DDPG, DDPGConfig, absolute_value_error, discounted_returns, replay_path, soft_update
from agent.networks import Actor, Critic
from agent.noise import OUConfig, OUNoise
from agent.policy import DDPGPolicy, PolicyNotFound, load_policy
from agent.replay import Batch, ReplayBuffer


def make_batch(n: int = 128, seed: int = 0, terminated: float = 0.0) -> Batch:
    rng = np.random.default_rng(seed)
    return Batch(
        obs=rng.uniform(-1, 1, (n, 5, 8)).astype(np.float32),
        actions=rng.uniform(-1, 1, (n, 4)).astype(np.float32),
        rewards=rng.uniform(-5, 5, n).astype(np.float32),
        next_obs=rng.uniform(-1, 1, (n, 5, 8)).astype(np.float32),
        terminated=np.full(n, terminated, dtype=np.float32),
    )


def test_network_shapes_match_the_paper():
    actor, critic = Actor(40, 4), Critic(40, 4)
    linears = [m for m in actor.modules() if isinstance(m, torch.nn.Linear)]
    assert [(m.in_features, m.out_features) for m in linears] == [(40, 256), (256, 256), (256, 256), (256, 4)]
    assert sum(isinstance(m, torch.nn.BatchNorm1d) for m in actor.modules()) == 3
    heads = [(m.in_features, m.out_features) for m in critic.modules() if isinstance(m, torch.nn.Linear)]
    assert heads == [(40, 192), (4, 64), (256, 256), (256, 256), (256, 1)]
    assert sum(isinstance(m, torch.nn.BatchNorm1d) for m in critic.modules()) == 4
    out = actor.eval()(torch.zeros(3, 5, 8))
    assert out.shape == (3, 4) and torch.all(out.abs() < 1)
    assert critic.eval()(torch.zeros(3, 5, 8), out).shape == (3,)


def test_update_lowers_critic_loss_on_a_fixed_batch():
    agent = DDPG(DDPGConfig(seed=1))
    batch = make_batch(terminated=1.0)  # no bootstrap: the target is the reward, fixed
    losses = [agent.update(batch)["critic_loss"] for _ in range(25)]
    assert losses[-1] < 0.2 * losses[0]
    assert agent.updates == 25


@pytest.mark.parametrize("terminated", [0.0, 1.0])
def test_critic_target_bootstraps_unless_terminated(terminated):
    agent = DDPG(DDPGConfig(actor_lr=0.0, critic_lr=0.0, gamma=0.9, reward_scale=0.5))
    batch = make_batch(32, seed=3, terminated=terminated)
    critic, t_actor, t_critic = (copy.deepcopy(m) for m in (agent.critic, agent.target_actor, agent.target_critic))
    with torch.no_grad():
        nxt = torch.as_tensor(batch.next_obs)
        bootstrap = t_critic.eval()(nxt, t_actor.eval()(nxt))
        target = 0.5 * torch.as_tensor(batch.rewards) + 0.9 * (1 - terminated) * bootstrap
        q = critic.train()(torch.as_tensor(batch.obs), torch.as_tensor(batch.actions))
        expected = torch.mean((q - target) ** 2).item()
    assert agent.update(batch)["critic_loss"] == pytest.approx(expected, rel=1e-5)
    assert abs(bootstrap).sum() > 0  # the check above does distinguish the two cases


def test_soft_update_math_and_bn_statistics_copied():
    src, dst = Actor(40, 4), Actor(40, 4)
    src.train()(torch.randn(16, 5, 8))  # move src's running statistics
    before = [p.clone() for p in dst.parameters()]
    soft_update(dst, src, 0.1)
    for b, s, d in zip(before, src.parameters(), dst.parameters()):
        torch.testing.assert_close(d, 0.9 * b + 0.1 * s)
    for s, d in zip(src.buffers(), dst.buffers()):
        torch.testing.assert_close(d, s)


def test_acting_uses_eval_mode_and_leaves_statistics_alone():
    agent = DDPG()
    stats = [b.clone() for b in agent.actor.buffers()]
    obs = np.random.default_rng(0).uniform(-1, 1, (5, 8)).astype(np.float32)
    a = agent.act(obs, explore=False)
    assert a.shape == (4,) and a.dtype == np.float32 and np.all(np.abs(a) <= 1)
    for s, b in zip(stats, agent.actor.buffers()):
        torch.testing.assert_close(s, b)
    assert np.array_equal(agent.act(obs, explore=False), a)  # deterministic without noise
    assert not np.array_equal(agent.act(obs, explore=True), a)


def test_same_seed_same_run_different_seed_differs():
    obs = make_batch(1).obs[0]

    def run(seed: int) -> tuple[np.ndarray, float]:
        agent = DDPG(DDPGConfig(seed=seed))
        agent.start_episode()
        acts = [agent.act(obs, explore=True) for _ in range(3)]
        loss = agent.update(make_batch())["critic_loss"]
        return np.concatenate(acts + [agent.act(obs, explore=False)]), loss

    a1, l1 = run(7)
    a2, l2 = run(7)
    a3, _ = run(8)
    assert np.array_equal(a1, a2) and l1 == l2
    assert not np.array_equal(a1, a3)


def test_save_load_round_trip(tmp_path):
    agent = DDPG(DDPGConfig(seed=3, learning_starts=64, batch_size=64, buffer_size=500), metadata={"action_scale": "default"})
    obs = make_batch(1).obs[0]
    agent.start_episode()
    for i in range(80):
        agent.observe(obs, agent.act(obs, explore=True), float(i), obs * 0.5, i % 10 == 0)
    assert agent.train_step() is not None
    agent.end_episode()
    path = tmp_path / "ckpt" / "ddpg.pt"
    agent.save(path, replay=True)
    assert path.is_file() and replay_path(path).is_file()
    assert not list(path.parent.glob("*.tmp"))

    loaded = DDPG.load(path, replay=True)
    assert loaded.config == agent.config and loaded.metadata == {"action_scale": "default"}
    assert (loaded.total_steps, loaded.updates, loaded.episodes) == (80, 1, 1)
    assert np.array_equal(loaded.act(obs, False), agent.act(obs, False))
    assert np.array_equal(loaded.act(obs, True), agent.act(obs, True))  # noise state and RNG restored
    # optimiser and replay state restored: the next update is the same too
    assert loaded.train_step() == agent.train_step()
    assert np.array_equal(loaded.act(obs, False), agent.act(obs, False))

    policy = load_policy(str(path))
    assert isinstance(policy, DDPGPolicy) and policy.metadata["action_scale"] == "default"
    policy.reset()
    assert np.array_equal(policy.act(obs), DDPG.load(path).act(obs, False))


def test_load_policy_errors(tmp_path, monkeypatch):
    import agent.policy as policy_module

    monkeypatch.setattr(policy_module, "SHIPPED_WEIGHTS", tmp_path / "missing.pt")
    with pytest.raises(PolicyNotFound, match="chase train"):
        load_policy("shipped")
    with pytest.raises(PolicyNotFound):
        load_policy(str(tmp_path / "nope.pt"))
    bad = tmp_path / "bad.pt"
    torch.save({"hello": 1}, bad)
    with pytest.raises(ValueError):
        load_policy(str(bad))
    assert load_policy("pid").act(np.full((5, 8), -1.0, dtype=np.float32)).shape == (4,)


def test_replay_ring_buffer_wraps(tmp_path):
    buf = ReplayBuffer(5, (5, 8), 4, seed=0)
    for i in range(7):
        buf.add(np.full((5, 8), i), np.full(4, i), float(i), np.full((5, 8), i + 1), i == 6)
    assert len(buf) == 5 and buf.pos == 2
    assert sorted(buf.rewards.tolist()) == [2, 3, 4, 5, 6]
    assert buf.rewards[0] == 5 and buf.rewards[1] == 6  # the oldest two were overwritten
    batch = buf.sample(100)
    assert set(batch.rewards.tolist()) <= {2, 3, 4, 5, 6}
    assert np.all(batch.next_obs[:, 0, 0] == batch.rewards + 1)
    assert np.all(batch.terminated == (batch.rewards == 6))
    buf.save(tmp_path / "r.npz")
    back = ReplayBuffer.load(tmp_path / "r.npz")
    assert (back.pos, back.size, back.capacity) == (2, 5, 5)
    assert np.array_equal(back.sample(10).rewards, buf.sample(10).rewards)
    with pytest.raises(ValueError):
        ReplayBuffer(3, (1,), 1).sample(1)


def test_ou_noise_statistics():
    cfg = OUConfig(theta=0.15, sigma=0.2, dt=0.1)
    noise = OUNoise(4, cfg, seed=0)
    xs = np.array([noise.sample() for _ in range(40_000)])[2000:]
    expected_std = 0.2 / np.sqrt(2 * 0.15 - 0.15**2 * 0.1)
    assert np.abs(xs.mean(axis=0)).max() < 0.1
    np.testing.assert_allclose(xs.std(axis=0), expected_std, rtol=0.15)
    lag1 = np.mean([np.corrcoef(xs[:-1, k], xs[1:, k])[0, 1] for k in range(4)])
    assert lag1 == pytest.approx(1 - 0.15 * 0.1, abs=0.01)
    noise.reset()
    assert np.all(noise.state == 0.0)
    decaying = OUNoise(1, dataclasses.replace(cfg, sigma_decay=0.5, sigma_min=0.06))
    decaying.decay()
    decaying.decay()
    assert decaying.sigma == pytest.approx(0.06)


def test_absolute_value_error_hand_computed():
    np.testing.assert_allclose(discounted_returns([1.0, 1.0, 1.0], 0.5), [1.75, 1.5, 1.0])
    np.testing.assert_allclose(discounted_returns([1.0], 0.5, bootstrap=2.0), [2.0])
    assert absolute_value_error([1.0, 1.0, 1.0], [2.0, 1.0, 0.0], 0.5) == pytest.approx((0.25 + 0.5 + 1.0) / 3)
    with pytest.raises(ValueError):
        absolute_value_error([1.0], [1.0, 2.0], 0.9)
    agent = DDPG()
    b = make_batch(10)
    err = agent.episode_value_error(b.obs, b.actions, b.rewards)
    q = agent.q_values(b.obs, b.actions)
    assert err == pytest.approx(np.mean(np.abs(discounted_returns(b.rewards, 0.99) - q)))


def test_train_step_waits_for_warm_up_and_honours_update_every():
    agent = DDPG(DDPGConfig(batch_size=8, learning_starts=20, update_every=3, buffer_size=100))
    obs = np.zeros((5, 8), dtype=np.float32)
    done = []
    for _ in range(30):
        agent.observe(obs, np.zeros(4, dtype=np.float32), 1.0, obs, False)
        done.append(agent.train_step() is not None)
    assert [i + 1 for i, d in enumerate(done) if d] == [21, 24, 27, 30]
    assert agent.updates == 4


def test_config_round_trip_and_unknown_keys():
    cfg = DDPGConfig(actor_hidden=(64, 64))
    assert DDPGConfig.from_dict({**dataclasses.asdict(cfg), "actor_hidden": [64, 64]}) == cfg
    with pytest.raises(ValueError):
        DDPGConfig.from_dict({"gamma": 0.9, "lr": 1})
    with pytest.raises(ValueError):
        DDPGConfig(update_every=0)
