"""DDPG learns a trivial task (bench/ddpg_toy.py): slow (~30-60 s on a shared core)."""

import importlib.util
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[1] / "bench" / "ddpg_toy.py"


@pytest.mark.slow
def test_ddpg_learns_the_point_mass_toy():
    spec = importlib.util.spec_from_file_location("ddpg_toy", BENCH)
    toy = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(toy)
    result = toy.run_toy(steps=2500, seed=0)
    assert result["before"] > 0.3
    assert result["after"] < 0.1
