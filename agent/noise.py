"""Ornstein-Uhlenbeck exploration noise (Uhlenbeck & Ornstein 1930), as DDPG uses it.

    x <- x + theta * (mu - x) * dt + sigma * sqrt(dt) * N(0, 1)

Stationary standard deviation ~ sigma / sqrt(2 theta) (0.37 for the defaults, in normalised action
units); correlation time ~ 1 / (theta * dt) steps. ``dt`` defaults to 0.1, so the noise wanders over
~67 steps (a few seconds of flight at 10-15 Hz), long enough to move a multirotor, short against a
750-step episode. ``reset()`` starts each episode at mu; ``decay()`` (once per episode) shrinks sigma
geometrically down to ``sigma_min`` (decay 1.0 = constant, the paper's setting).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class OUConfig:
    theta: float = 0.15
    sigma: float = 0.2
    dt: float = 0.1
    mu: float = 0.0
    sigma_decay: float = 1.0  # multiplier per episode
    sigma_min: float = 0.0


class OUNoise:
    def __init__(self, size: int, cfg: OUConfig | None = None, seed: int | None = None) -> None:
        self.cfg = cfg or OUConfig()
        self.size = size
        self.rng = np.random.default_rng(seed)
        self.sigma = self.cfg.sigma
        self.state = np.full(size, self.cfg.mu)

    def reset(self) -> None:
        self.state = np.full(self.size, self.cfg.mu)

    def sample(self) -> np.ndarray:
        c = self.cfg
        self.state = (
            self.state
            + c.theta * (c.mu - self.state) * c.dt
            + self.sigma * math.sqrt(c.dt) * self.rng.standard_normal(self.size)
        )
        return self.state.astype(np.float32)

    def decay(self) -> None:
        self.sigma = max(self.cfg.sigma_min, self.sigma * self.cfg.sigma_decay)

    def state_dict(self) -> dict[str, Any]:
        return {"state": self.state.tolist(), "sigma": self.sigma, "rng": self.rng.bit_generator.state}

    def load_state_dict(self, d: dict[str, Any]) -> None:
        self.state = np.asarray(d["state"], dtype=np.float64)
        self.sigma = float(d["sigma"])
        self.rng.bit_generator.state = d["rng"]
