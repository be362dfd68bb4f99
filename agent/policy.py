"""What ``chase eval`` / ``chase fly`` / ``chase replay`` fly: anything with ``reset()`` and ``act(obs)``.

``load_policy(spec)``:
- ``"pid"``: the classical baseline (``agent.pid.PidPolicy``), default gains or ``pid_gains``;
- ``"shipped"``: the trained DDPG policy in the package, ``agent/weights/ddpg_chaser.pt``;
- anything else: a path to a DDPG checkpoint written by ``DDPG.save``.
DDPG policies act deterministically (no exploration noise, actor in eval mode).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np

from agent.pid import PidGains, PidPolicy

SHIPPED_WEIGHTS = Path(__file__).resolve().parent / "weights" / "ddpg_chaser.pt"


@runtime_checkable
class Policy(Protocol):
    def reset(self) -> None:
        """Called at the start of every episode."""

    def act(self, obs_stack: np.ndarray) -> np.ndarray:
        """(5, 8) observation stack -> normalised action, float32 (4,) in [-1, 1]."""


class DDPGPolicy:
    """A DDPG actor flown greedily."""

    def __init__(self, agent: Any) -> None:  # agent.ddpg.DDPG (typed loosely: torch loads lazily)
        self.agent = agent

    @classmethod
    def from_checkpoint(cls, path: str | os.PathLike, torch_threads: int | None = None) -> "DDPGPolicy":
        from agent.ddpg import DDPG  # torch only when a learned policy is asked for

        return cls(DDPG.load(path, torch_threads=torch_threads))

    @property
    def metadata(self) -> dict[str, Any]:
        """What the trainer stored with the weights (e.g. action scale, reward config)."""
        return self.agent.metadata

    def reset(self) -> None:
        pass

    def act(self, obs_stack: np.ndarray) -> np.ndarray:
        return self.agent.act(obs_stack, explore=False)


class PolicyNotFound(FileNotFoundError):
    pass


def load_policy(spec: str, *, pid_gains: PidGains | None = None, torch_threads: int | None = None,
                approach_brake: Any = None, aim_offset: Any = None, search_gains: PidGains | None = None) -> Policy:
    """The policy ``spec`` names; with ``aim_offset`` (an ``AimOffsetConfig``) wrapped in
    ``agent.aim_offset.AimOffset``, then with ``approach_brake`` (an ``ApproachBrakeConfig``) in
    ``agent.approach_brake.ApproachBrake`` (which reads the boxes as they are), then, with
    ``search_gains``, in ``agent.pid_search.PidSearch`` (a PID at those gains searches once the box
    has left the view; ``--search pid``, ``agent.config.search_gains_from_args``)."""
    policy = _load_policy(spec, pid_gains=pid_gains, torch_threads=torch_threads)
    if aim_offset is not None:
        from agent.aim_offset import AimOffset

        policy = AimOffset(policy, aim_offset)
    if approach_brake is not None:
        from agent.approach_brake import ApproachBrake

        policy = ApproachBrake(policy, approach_brake)
    if search_gains is not None and spec != "pid":  # the PID searches as it is anyway
        from agent.pid_search import PidSearch

        policy = PidSearch(policy, search_gains)
    return policy


def _load_policy(spec: str, *, pid_gains: PidGains | None, torch_threads: int | None) -> Policy:
    if spec == "pid":
        return PidPolicy(pid_gains)
    if spec == "shipped":
        if not SHIPPED_WEIGHTS.is_file():
            raise PolicyNotFound(
                f"no shipped policy at {SHIPPED_WEIGHTS}: train one with `chase train` and copy its "
                "checkpoint there, or pass --policy pid or --policy PATH/TO/checkpoint.pt"
            )
        return DDPGPolicy.from_checkpoint(SHIPPED_WEIGHTS, torch_threads)
    path = Path(spec)
    if not path.is_file():
        raise PolicyNotFound(f"policy {spec!r}: not 'pid', not 'shipped', and no checkpoint file at {path}")
    return DDPGPolicy.from_checkpoint(path, torch_threads)
