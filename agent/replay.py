"""A fixed-size numpy ring buffer of transitions (s, a, r, s', terminated), sampled uniformly.

Store ``terminated`` only (the episode truly ended, e.g. the intruder was lost), never
``terminated or truncated``: after a time-limit truncation the learner must still bootstrap from s'.
``save``/``load`` write one .npz (atomically) so a killed training run can resume with its memory.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np


@dataclass
class Batch:
    obs: np.ndarray  # (B, *obs_shape) float32
    actions: np.ndarray  # (B, action_dim) float32
    rewards: np.ndarray  # (B,) float32
    next_obs: np.ndarray  # (B, *obs_shape) float32
    terminated: np.ndarray  # (B,) float32, 1.0 = no bootstrap

    def __len__(self) -> int:
        return len(self.rewards)


class ReplayBuffer:
    def __init__(self, capacity: int, obs_shape: tuple[int, ...], action_dim: int, seed: int | None = None) -> None:
        if capacity < 1:
            raise ValueError("capacity must be >= 1")
        self.capacity = capacity
        self.obs_shape = tuple(obs_shape)
        self.action_dim = action_dim
        self.obs = np.zeros((capacity, *self.obs_shape), dtype=np.float32)
        self.next_obs = np.zeros((capacity, *self.obs_shape), dtype=np.float32)
        self.actions = np.zeros((capacity, action_dim), dtype=np.float32)
        self.rewards = np.zeros(capacity, dtype=np.float32)
        self.terminated = np.zeros(capacity, dtype=np.float32)
        self.pos = 0  # next slot to write
        self.size = 0
        self.rng = np.random.default_rng(seed)

    def __len__(self) -> int:
        return self.size

    def add(self, obs: np.ndarray, action: np.ndarray, reward: float, next_obs: np.ndarray, terminated: bool) -> None:
        i = self.pos
        self.obs[i] = obs
        self.actions[i] = action
        self.rewards[i] = reward
        self.next_obs[i] = next_obs
        self.terminated[i] = float(terminated)
        self.pos = (i + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def sample(self, batch_size: int) -> Batch:
        if self.size == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        idx = self.rng.integers(0, self.size, size=batch_size)
        return Batch(self.obs[idx], self.actions[idx], self.rewards[idx], self.next_obs[idx], self.terminated[idx])

    def save(self, path: str | os.PathLike) -> None:
        path = Path(path)
        tmp = path.with_name(path.name + ".tmp")
        n = self.size
        meta = {"capacity": self.capacity, "pos": self.pos, "size": n, "rng": self.rng.bit_generator.state}
        with open(tmp, "wb") as f:  # a file object, so numpy does not append ".npz" to the name
            np.savez(
                f,
                obs=self.obs[:n], next_obs=self.next_obs[:n], actions=self.actions[:n],
                rewards=self.rewards[:n], terminated=self.terminated[:n], meta=np.array(json.dumps(meta)),
            )
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)

    @classmethod
    def load(cls, path: str | os.PathLike) -> "ReplayBuffer":
        with np.load(path) as data:
            meta = json.loads(str(data["meta"]))
            buf = cls(meta["capacity"], data["obs"].shape[1:], data["actions"].shape[1])
            n = meta["size"]
            for name in ("obs", "next_obs", "actions", "rewards", "terminated"):
                getattr(buf, name)[:n] = data[name]
        buf.pos, buf.size = meta["pos"], n
        buf.rng.bit_generator.state = meta["rng"]
        return buf
