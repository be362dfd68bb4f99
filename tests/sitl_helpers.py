"""Starting a real `chase sitl` for end-to-end agent tests, on a random high instance (-I 30..90)."""

from __future__ import annotations

import random
from pathlib import Path

import pytest

from agent.sitl_process import PAPER_MISSION, SitlOptions, SitlProcess, ports_in_use


def sitl_available() -> None:
    pytest.importorskip("autopilot_bridge.autopilot", reason="the SITL autopilot has not landed yet")


def free_instance() -> int:
    """A random instance in 30..90 whose ports are free (other engineers' tests run beside ours)."""
    for _ in range(50):
        n = random.randint(30, 90)
        if not ports_in_use(n):
            return n
    raise RuntimeError("no free SITL instance in 30..90")


def sitl(tmp_path: Path, *, lockstep: bool = True, camera: str = "tracker", instance: int | None = None,
         extra: list[str] | None = None) -> SitlProcess:
    n = free_instance() if instance is None else instance
    return SitlProcess(SitlOptions(instance=n, lockstep=lockstep, camera=camera, mission=str(PAPER_MISSION),
                                   extra=list(extra or []), log_path=tmp_path / "sitl.log",
                                   state_dir=tmp_path / "sitl-state"))
