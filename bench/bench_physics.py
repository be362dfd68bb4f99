"""Physics speed: bare JSBSim run() on the Iris model vs. steps through the Multirotor wrapper.

Prints figures only (never asserts timings). Usage: python bench/bench_physics.py [--steps N]
"""

from __future__ import annotations

import argparse
import logging
import time

import numpy as np

from flightsim.multirotor import Multirotor, MultirotorConfig
from flightsim.wind import WindConfig
from flightsim.world import World, WorldConfig

log = logging.getLogger("bench_physics")


def _rate(fn, steps: int, repeats: int = 3) -> float:
    """Best of ``repeats`` runs, in steps per second (best = least disturbed by other load)."""
    best = 0.0
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn(steps)
        best = max(best, steps / (time.perf_counter() - t0))
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--steps", type=int, default=20000)
    args = parser.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(message)s")

    quad = Multirotor(MultirotorConfig())
    hz = 1.0 / quad.dt
    quad.reset((0.0, 0.0, -20.0), 0.0, airborne=True)
    run = quad.fdm.run

    def bare(n: int) -> None:
        for _ in range(n):
            run()

    hover = np.full(4, quad.config.hover_throttle)

    def wrapped(n: int) -> None:
        step = quad.step
        for _ in range(n):
            step(hover)

    wind = np.array([2.0, -1.0, 0.0])

    def wrapped_wind(n: int) -> None:
        step = quad.step
        for i in range(n):
            wind[0] = 2.0 + 1e-4 * (i & 7)  # a changing wind: the three writes every step
            step(hover, wind)

    world = World(WorldConfig(wind=WindConfig(speed_mps=3.0, gust_amplitude_mps=1.0)))
    for v in world.vehicles.values():
        v.reset((0.0, 0.0, -20.0), 0.0, airborne=True)
    commands = {name: np.full(4, v.config.hover_throttle) for name, v in world.vehicles.items()}

    def world_steps(n: int) -> None:
        step = world.step
        for _ in range(n):
            step(commands)

    r_bare = _rate(bare, args.steps)
    quad.reset((0.0, 0.0, -20.0), 0.0, airborne=True)
    r_wrap = _rate(wrapped, args.steps)
    quad.reset((0.0, 0.0, -20.0), 0.0, airborne=True)
    r_wind = _rate(wrapped_wind, args.steps)
    r_world = _rate(world_steps, args.steps // 2)
    log.info("physics at %.0f Hz, %d steps, best of 3", hz, args.steps)
    log.info("bare JSBSim run():              %9.0f steps/s  (%6.1fx real time)", r_bare, r_bare / hz)
    log.info("Multirotor.step (calm):         %9.0f steps/s  (%6.1fx real time)", r_wrap, r_wrap / hz)
    log.info("Multirotor.step (varying wind): %9.0f steps/s  (%6.1fx real time)", r_wind, r_wind / hz)
    log.info("World.step (2 quads, gusts):    %9.0f steps/s  (%6.1fx real time)", r_world, r_world / hz)
    log.info("wrapper / bare ratio:           %9.2f", r_wrap / r_bare)


if __name__ == "__main__":
    main()
