"""Smoke check that agent.ddpg learns: a 1-D point mass steered to a target (not the chase).

    obs = [[x, target]] (shape (1, 2)), action a in [-1, 1], x <- clip(x + 0.1 a, -1.5, 1.5),
    reward = -|x - target|, 40 steps an episode, x and target drawn uniformly in [-1, 1].

The paper's networks (BN included) and optimiser; toy-sized gamma 0.9, tau 0.005, a short warm-up.
Prints the greedy policy's mean final distance to the target before and after training (a random
or untrained policy ends ~0.5-0.7 away; a learned one within ~0.1).

    python bench/ddpg_toy.py [--steps 4000] [--seed 0]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout without installing
from agent.ddpg import DDPG, DDPGConfig  # noqa: E402

EPISODE_STEPS = 40


class PointMass:
    def __init__(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)

    def reset(self) -> np.ndarray:
        self.x, self.target = self.rng.uniform(-1, 1, 2)
        self.t = 0
        return self.obs()

    def obs(self) -> np.ndarray:
        return np.array([[self.x, self.target]], dtype=np.float32)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool]:
        self.x = float(np.clip(self.x + 0.1 * float(action[0]), -1.5, 1.5))
        self.t += 1
        return self.obs(), -abs(self.x - self.target), self.t >= EPISODE_STEPS  # truncated, never terminal


def greedy_final_error(agent: DDPG, episodes: int = 20, seed: int = 123) -> float:
    env = PointMass(seed)
    errors = []
    for _ in range(episodes):
        obs, done = env.reset(), False
        while not done:
            obs, _, done = env.step(agent.act(obs, explore=False))
        errors.append(abs(env.x - env.target))
    return float(np.mean(errors))


def run_toy(steps: int = 4000, seed: int = 0) -> dict[str, float]:
    cfg = DDPGConfig(obs_shape=(1, 2), action_dim=1, gamma=0.9, tau=0.005, learning_starts=400, ou_dt=1.0, seed=seed)
    agent = DDPG(cfg)
    before = greedy_final_error(agent)
    env = PointMass(seed)
    start = time.perf_counter()
    obs = env.reset()
    agent.start_episode()
    for _ in range(steps):
        action = agent.act(obs, explore=True)
        next_obs, reward, truncated = env.step(action)
        agent.observe(obs, action, reward, next_obs, terminated=False)  # time limit: bootstrap
        agent.train_step()
        obs = next_obs
        if truncated:
            agent.end_episode()
            obs = env.reset()
            agent.start_episode()
    return {"before": before, "after": greedy_final_error(agent), "seconds": time.perf_counter() - start}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=4000)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    r = run_toy(args.steps, args.seed)
    print(f"greedy final |x - target|: {r['before']:.3f} untrained -> {r['after']:.3f} after {args.steps} steps "
          f"({r['seconds']:.1f} s, {args.steps / r['seconds']:.0f} steps/s with one update each)")


if __name__ == "__main__":
    main()
