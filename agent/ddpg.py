"""DDPG (Lillicrap et al. 2015) as the paper trains its chaser, readable top to bottom.

    critic:  minimise ( r + gamma * (1 - terminated) * Q'(s', mu'(s')) - Q(s, a) )^2
    actor:   maximise  Q(s, mu(s))
    targets: theta' <- tau * theta + (1 - tau) * theta'
    explore: a = clip(mu(s) + OU noise, -1, 1)

Paper hyper-parameters are the ``DDPGConfig`` defaults: gamma 0.99, batch 128, both learning rates
1e-3 (Adam), replay 100 000, tau 0.001, OU noise (theta 0.15, sigma 0.2).

Batch normalisation, mode by mode (the paper puts BN after every hidden layer):
- acting: the actor in eval mode (running statistics): a batch of one has no batch statistics, and
  the action must not depend on what else is in a batch.
- critic fit: the critic in train mode on the replay batch (batch statistics; running statistics
  updated there).
- actor fit: the critic in eval mode. In train mode its action-head BN would subtract the batch mean
  of mu(s), so dQ/da could not move all actions the same way (e.g. "fly faster" everywhere).
- targets: eval mode; their BN running statistics are copied from the online networks at every
  soft update (weights are Polyak-averaged), as Stable-Baselines3 does.

Terminal vs truncated: only ``terminated`` (the intruder lost for 50 steps) stops bootstrapping; a
750-step time limit is a truncation and the target still uses Q'(s', mu'(s')).

Determinism: the networks are initialised from ``seed`` inside ``torch.random.fork_rng`` (the global
torch RNG is left alone); noise and replay sampling use their own numpy generators. Same seed, same
data -> same actions and updates (CPU).
"""

from __future__ import annotations

import copy
import logging
import math
import os
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from agent.networks import Actor, Critic
from agent.noise import OUConfig, OUNoise
from agent.replay import Batch, ReplayBuffer

log = logging.getLogger(__name__)

CHECKPOINT_FORMAT = "chase-ddpg/1"


@dataclass(frozen=True)
class DDPGConfig:
    obs_shape: tuple[int, ...] = (5, 8)
    action_dim: int = 4
    actor_hidden: tuple[int, ...] = (256, 256, 256)
    critic_state_hidden: int = 192
    critic_action_hidden: int = 64
    critic_hidden: tuple[int, ...] = (256, 256)
    batch_norm: bool = True
    gamma: float = 0.99
    tau: float = 0.001
    actor_lr: float = 1e-3
    critic_lr: float = 1e-3
    batch_size: int = 128
    buffer_size: int = 100_000
    learning_starts: int = 1_000  # transitions stored before the first update (not in the paper)
    updates_per_step: int = 1  # the paper updates once per environment step
    update_every: int = 1  # ... every this many steps (an update costs ~10 ms on one core: trade for speed)
    reward_scale: float = 1.0  # rewards are multiplied by this inside the critic; Q is reported unscaled
    grad_clip_norm: float | None = None
    critic_weight_decay: float = 0.0
    ou_theta: float = 0.15
    ou_sigma: float = 0.2
    ou_dt: float = 0.1
    ou_sigma_decay: float = 1.0
    ou_sigma_min: float = 0.0
    # Learning from demonstrations (not in the paper; all off by default = the paper's DDPG): the
    # actor loss becomes -Q(s, mu(s)) / mean|Q| + w * BC, with BC = mean over a demo batch of
    # |mu(s_d) - a_d|^2 where the critic rates a_d above mu(s_d) (the Q-filter of Nair et al. 2018),
    # w = bc_weight decaying linearly to 0 over bc_decay_updates updates (0: constant).
    bc_weight: float = 0.0
    bc_decay_updates: int = 0
    bc_q_filter: bool = True
    seed: int = 0
    torch_threads: int = 1  # 0 leaves torch's own setting alone

    def __post_init__(self) -> None:
        if not (0.0 <= self.gamma <= 1.0 and 0.0 < self.tau <= 1.0):
            raise ValueError("gamma must be in [0, 1] and tau in (0, 1]")
        if min(self.batch_size, self.buffer_size, self.updates_per_step, self.update_every) < 1:
            raise ValueError("batch_size, buffer_size, updates_per_step and update_every must be >= 1")
        if self.reward_scale <= 0:
            raise ValueError("reward_scale must be > 0")

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "DDPGConfig":
        known = {f.name for f in fields(cls)}
        unknown = set(d) - known
        if unknown:
            raise ValueError(f"unknown DDPGConfig keys: {sorted(unknown)}")
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in d.items()})


def set_torch_threads(n: int) -> None:
    """Intra-op threads for this process (the machines are shared: 1-2 is polite and fast at batch 128)."""
    if n > 0 and torch.get_num_threads() != n:
        torch.set_num_threads(n)


@torch.no_grad()
def soft_update(target: nn.Module, source: nn.Module, tau: float) -> None:
    """theta' <- tau * theta + (1 - tau) * theta' for parameters; BN statistics are copied."""
    for t, s in zip(target.parameters(), source.parameters(), strict=True):
        t.lerp_(s, tau)
    for t, s in zip(target.buffers(), source.buffers(), strict=True):
        t.copy_(s)


def discounted_returns(rewards: np.ndarray | list[float], gamma: float, bootstrap: float = 0.0) -> np.ndarray:
    """G_t = r_t + gamma * G_{t+1}, with G_T = ``bootstrap`` (0: the actual return of the episode)."""
    r = np.asarray(rewards, dtype=np.float64)
    out = np.empty_like(r)
    g = float(bootstrap)
    for t in range(len(r) - 1, -1, -1):
        g = r[t] + gamma * g
        out[t] = g
    return out


def absolute_value_error(
    rewards: np.ndarray | list[float], q_predictions: np.ndarray | list[float], gamma: float, bootstrap: float = 0.0
) -> float:
    """The paper's per-episode "absolute value error": mean over visited (s_t, a_t) of |G_t - Q(s_t, a_t)|.

    With ``bootstrap`` 0 it compares Q with the return actually received; the last ~1/(1-gamma) steps
    of a truncated episode then read high (Q sees the future beyond the cut). Pass Q'(s_T, mu(s_T))
    as ``bootstrap`` to remove that bias.
    """
    q = np.asarray(q_predictions, dtype=np.float64).reshape(-1)
    g = discounted_returns(rewards, gamma, bootstrap)
    if len(q) != len(g):
        raise ValueError(f"{len(g)} rewards but {len(q)} Q predictions")
    return float(np.mean(np.abs(g - q))) if len(g) else float("nan")


class DDPG:
    def __init__(self, config: DDPGConfig | None = None, *, metadata: dict[str, Any] | None = None) -> None:
        self.config = c = config or DDPGConfig()
        self.metadata: dict[str, Any] = dict(metadata or {})  # saved with checkpoints: plain values only
        set_torch_threads(c.torch_threads)
        obs_dim = math.prod(c.obs_shape)

        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(c.seed)
            self.actor = Actor(obs_dim, c.action_dim, c.actor_hidden, c.batch_norm)
            self.critic = Critic(obs_dim, c.action_dim, c.critic_state_hidden, c.critic_action_hidden, c.critic_hidden, c.batch_norm)
        self.target_actor = copy.deepcopy(self.actor).eval().requires_grad_(False)
        self.target_critic = copy.deepcopy(self.critic).eval().requires_grad_(False)

        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=c.actor_lr)
        self.critic_opt = torch.optim.Adam(self.critic.parameters(), lr=c.critic_lr, weight_decay=c.critic_weight_decay)

        ou = OUConfig(c.ou_theta, c.ou_sigma, c.ou_dt, 0.0, c.ou_sigma_decay, c.ou_sigma_min)
        self.noise = OUNoise(c.action_dim, ou, seed=c.seed + 1)
        self.replay = ReplayBuffer(c.buffer_size, c.obs_shape, c.action_dim, seed=c.seed + 2)

        self.demo_obs = np.zeros((0, *c.obs_shape), dtype=np.float32)  # demonstrations for the BC term
        self.demo_actions = np.zeros((0, c.action_dim), dtype=np.float32)
        self._demo_rng = np.random.default_rng(c.seed + 3)
        self.total_steps = 0  # transitions observed
        self.updates = 0
        self.episodes = 0  # episodes ended

    # --- acting -------------------------------------------------------------------------------

    def act(self, obs: np.ndarray, explore: bool) -> np.ndarray:
        """mu(s), plus OU noise when exploring; float32 (action_dim,) in [-1, 1]."""
        self.actor.eval()
        with torch.no_grad():
            x = torch.as_tensor(np.asarray(obs, dtype=np.float32)).reshape(1, *self.config.obs_shape)
            a = self.actor(x)[0].numpy()
        if explore:
            a = a + self.noise.sample()
        return np.clip(a, -1.0, 1.0).astype(np.float32)

    def start_episode(self) -> None:
        self.noise.reset()

    def end_episode(self) -> None:
        self.episodes += 1
        self.noise.decay()

    # --- learning -----------------------------------------------------------------------------

    def observe(self, obs: np.ndarray, action: np.ndarray, reward: float, next_obs: np.ndarray, terminated: bool) -> None:
        """Store one transition. Pass ``terminated`` only, not ``terminated or truncated``."""
        self.replay.add(obs, action, reward, next_obs, terminated)
        self.total_steps += 1

    @property
    def ready(self) -> bool:
        return len(self.replay) >= max(self.config.batch_size, self.config.learning_starts)

    def train_step(self) -> dict[str, float] | None:
        """Call once per environment step (after ``observe``): ``updates_per_step`` updates every
        ``update_every`` steps once enough is stored. The last update's metrics, or None."""
        if not self.ready or self.total_steps % self.config.update_every:
            return None
        metrics: dict[str, float] = {}
        for _ in range(self.config.updates_per_step):
            metrics = self.update(self.replay.sample(self.config.batch_size))
        return metrics

    def add_demonstrations(self, obs: np.ndarray, actions: np.ndarray) -> None:
        """Keep (s, a) pairs of a demonstrator for the BC term (their transitions go to the replay too)."""
        self.demo_obs = np.concatenate([self.demo_obs, np.asarray(obs, np.float32).reshape(-1, *self.config.obs_shape)])
        self.demo_actions = np.concatenate([self.demo_actions, np.asarray(actions, np.float32).reshape(-1, self.config.action_dim)])
        if len(self.demo_actions) > self.config.buffer_size:  # keep the newest, like the replay buffer
            self.demo_obs = self.demo_obs[-self.config.buffer_size:]
            self.demo_actions = self.demo_actions[-self.config.buffer_size:]

    def bc_weight_now(self) -> float:
        c = self.config
        if c.bc_weight <= 0 or len(self.demo_actions) == 0:
            return 0.0
        if c.bc_decay_updates <= 0:
            return c.bc_weight
        return c.bc_weight * max(0.0, 1.0 - self.updates / c.bc_decay_updates)

    def _demo_batch(self) -> tuple[torch.Tensor, torch.Tensor]:
        idx = self._demo_rng.integers(0, len(self.demo_actions), size=self.config.batch_size)
        return torch.as_tensor(self.demo_obs[idx]), torch.as_tensor(self.demo_actions[idx])

    def pretrain_actor(self, steps: int) -> float:
        """Behaviour cloning only (``steps`` Adam steps on demo batches), then the target actor is set to
        the result: the learner starts from the demonstrator instead of a random policy. Last BC loss."""
        loss = torch.zeros(())
        self.actor.train()
        for _ in range(steps):
            obs, act = self._demo_batch()
            loss = ((self.actor(obs) - act) ** 2).sum(-1).mean()
            self.actor_opt.zero_grad(set_to_none=True)
            loss.backward()
            self.actor_opt.step()
        self.target_actor.load_state_dict(self.actor.state_dict())
        return float(loss.item())

    def update(self, batch: Batch, *, update_actor: bool = True) -> dict[str, float]:
        """One critic step, one actor step and one soft target update on ``batch``.
        ``update_actor`` False: critic only (a warm-up of Q for a pretrained actor)."""
        c = self.config
        obs = torch.as_tensor(batch.obs, dtype=torch.float32)
        actions = torch.as_tensor(batch.actions, dtype=torch.float32)
        rewards = torch.as_tensor(batch.rewards, dtype=torch.float32) * c.reward_scale
        next_obs = torch.as_tensor(batch.next_obs, dtype=torch.float32)
        not_done = 1.0 - torch.as_tensor(batch.terminated, dtype=torch.float32)

        # Critic: regress Q(s, a) on the one-step target from the (eval-mode) target networks.
        with torch.no_grad():
            next_q = self.target_critic(next_obs, self.target_actor(next_obs))
            target = rewards + c.gamma * not_done * next_q
        self.critic.train()
        q = self.critic(obs, actions)
        critic_loss = F.mse_loss(q, target)
        self.critic_opt.zero_grad(set_to_none=True)
        critic_loss.backward()
        if c.grad_clip_norm:
            nn.utils.clip_grad_norm_(self.critic.parameters(), c.grad_clip_norm)
        self.critic_opt.step()
        if not update_actor:
            soft_update(self.target_critic, self.critic, c.tau)
            return {"critic_loss": critic_loss.item(), "actor_loss": math.nan, "q_mean": q.detach().mean().item() / c.reward_scale}

        # Actor: ascend Q(s, mu(s)) through a frozen, eval-mode critic (+ the optional BC term).
        self.actor.train()
        self.critic.eval().requires_grad_(False)
        q_pi = self.critic(obs, self.actor(obs))
        actor_loss = -q_pi.mean()
        bc_w = self.bc_weight_now()
        if bc_w > 0:
            demo_obs, demo_act = self._demo_batch()
            mu_d = self.actor(demo_obs)
            keep = torch.ones(len(demo_act))
            if c.bc_q_filter:
                with torch.no_grad():
                    keep = (self.critic(demo_obs, demo_act) > self.critic(demo_obs, mu_d)).float().reshape(-1)
            bc = (((mu_d - demo_act) ** 2).sum(-1) * keep).mean()
            actor_loss = actor_loss / q_pi.abs().mean().detach().clamp(min=1e-6) + bc_w * bc
        self.actor_opt.zero_grad(set_to_none=True)
        actor_loss.backward()
        if c.grad_clip_norm:
            nn.utils.clip_grad_norm_(self.actor.parameters(), c.grad_clip_norm)
        self.actor_opt.step()
        self.critic.requires_grad_(True)

        soft_update(self.target_critic, self.critic, c.tau)
        soft_update(self.target_actor, self.actor, c.tau)
        self.updates += 1
        return {
            "critic_loss": critic_loss.item(),
            "actor_loss": actor_loss.item(),
            "q_mean": q.detach().mean().item() / c.reward_scale,
        }

    # --- metrics ------------------------------------------------------------------------------

    def q_values(self, obs: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """Q(s, a) in reward units (eval mode), for (N, *obs_shape) observations and (N, action_dim) actions."""
        self.critic.eval()
        with torch.no_grad():
            o = torch.as_tensor(np.asarray(obs, dtype=np.float32)).reshape(-1, *self.config.obs_shape)
            a = torch.as_tensor(np.asarray(actions, dtype=np.float32)).reshape(-1, self.config.action_dim)
            return (self.critic(o, a) / self.config.reward_scale).numpy().astype(np.float64)

    def episode_value_error(self, obs: np.ndarray, actions: np.ndarray, rewards: np.ndarray, bootstrap: float = 0.0) -> float:
        """``absolute_value_error`` of one episode's visited states, actions and rewards."""
        if len(rewards) == 0:
            return float("nan")
        return absolute_value_error(rewards, self.q_values(obs, actions), self.config.gamma, bootstrap)

    # --- checkpoints --------------------------------------------------------------------------

    def state_dict(self) -> dict[str, Any]:
        return {
            "format": CHECKPOINT_FORMAT,
            "config": asdict(self.config),
            "metadata": self.metadata,
            "actor": self.actor.state_dict(),
            "critic": self.critic.state_dict(),
            "target_actor": self.target_actor.state_dict(),
            "target_critic": self.target_critic.state_dict(),
            "actor_opt": self.actor_opt.state_dict(),
            "critic_opt": self.critic_opt.state_dict(),
            "noise": self.noise.state_dict(),
            "counters": {"total_steps": self.total_steps, "updates": self.updates, "episodes": self.episodes},
        }

    def load_state_dict(self, d: dict[str, Any]) -> None:
        if d.get("format") != CHECKPOINT_FORMAT:
            raise ValueError(f"not a {CHECKPOINT_FORMAT} checkpoint (format {d.get('format')!r})")
        self.actor.load_state_dict(d["actor"])
        self.critic.load_state_dict(d["critic"])
        self.target_actor.load_state_dict(d["target_actor"])
        self.target_critic.load_state_dict(d["target_critic"])
        self.actor_opt.load_state_dict(d["actor_opt"])
        self.critic_opt.load_state_dict(d["critic_opt"])
        self.noise.load_state_dict(d["noise"])
        self.metadata = dict(d.get("metadata") or {})
        counters = d["counters"]
        self.total_steps, self.updates, self.episodes = counters["total_steps"], counters["updates"], counters["episodes"]

    def save(self, path: str | os.PathLike, *, replay: bool = False) -> None:
        """Atomic checkpoint (temp file + os.replace). ``replay`` also writes ``<path>.replay.npz``."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        if replay:
            self.replay.save(replay_path(path))
            if len(self.demo_actions):
                tmp = path.with_name(path.name + ".demos.tmp")
                with open(tmp, "wb") as f:
                    np.savez(f, obs=self.demo_obs, actions=self.demo_actions)
                os.replace(tmp, demos_path(path))
        tmp = path.with_name(path.name + ".tmp")
        with open(tmp, "wb") as f:
            torch.save(self.state_dict(), f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
        log.debug("saved checkpoint %s (updates %d)", path, self.updates)

    @classmethod
    def load(cls, path: str | os.PathLike, *, replay: bool = False, torch_threads: int | None = None) -> "DDPG":
        """A DDPG rebuilt from a checkpoint (its own config). ``replay`` restores the buffer if saved."""
        path = Path(path)
        d = torch.load(path, map_location="cpu", weights_only=True)
        if not isinstance(d, dict) or "config" not in d:
            raise ValueError(f"{path} is not a DDPG checkpoint")
        config = DDPGConfig.from_dict(d["config"])
        if torch_threads is not None:
            config = DDPGConfig.from_dict({**asdict(config), "torch_threads": torch_threads})
        agent = cls(config)
        agent.load_state_dict(d)
        rp = replay_path(path)
        if replay and rp.exists():
            agent.replay = ReplayBuffer.load(rp)
        elif replay:
            log.warning("no replay buffer next to %s: resuming with an empty one", path)
        if replay and demos_path(path).exists():
            with np.load(demos_path(path)) as demos:
                agent.add_demonstrations(demos["obs"], demos["actions"])
        return agent


def replay_path(checkpoint: str | os.PathLike) -> Path:
    p = Path(checkpoint)
    return p.with_name(p.name + ".replay.npz")


def demos_path(checkpoint: str | os.PathLike) -> Path:
    p = Path(checkpoint)
    return p.with_name(p.name + ".demos.npz")
