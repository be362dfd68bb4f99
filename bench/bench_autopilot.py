"""Steps per second of the two-vehicle world with both autopilots flying, against bare physics.

Run: ``python bench/bench_autopilot.py [--seconds 20] [--outer-hz 50]``. Both vehicles hover-start in
GUIDED and fly a circling velocity pattern (auto-yaw on), a new setpoint at 4 Hz as a client would
send. The bare loop steps the same World with constant hover commands. Printed, never asserted.
"""

from __future__ import annotations

import argparse
import logging
import math
import time

import numpy as np

from autopilot_bridge.autopilot import OUTER_HZ, Autopilot
from autopilot_bridge.modes.yaw import YawRequest
from autopilot_bridge.parameters import ParameterStore
from flightsim.world import World

log = logging.getLogger("bench_autopilot")


def _place(aps: dict[str, Autopilot]) -> None:
    for i, ap in enumerate(aps.values()):
        ap.place((10.0 * i, 0.0, -10.0), 0.0, airborne=True)


def run_flight(world: World, aps: dict[str, Autopilot], steps: int) -> float:
    """CPU seconds for ``steps`` world steps with the autopilots in the loop."""
    per_setpoint = int(round(world.config.physics_hz / 4.0))
    yaw = YawRequest()
    t0 = time.process_time()
    for k in range(steps):
        now = world.time_s
        if k % per_setpoint == 0:
            vel = np.array((2.0 * math.cos(now / 4.0), 2.0 * math.sin(now / 4.0), 0.0))
            for ap in aps.values():
                ap.guided.set_velaccel(vel, None, yaw)
        world.step({name: ap.update(now) for name, ap in aps.items()})
    return time.process_time() - t0


def run_bare(world: World, steps: int) -> float:
    commands = {name: np.full(4, v.config.hover_throttle) for name, v in world.vehicles.items()}
    t0 = time.process_time()
    for _ in range(steps):
        world.step(commands)
    return time.process_time() - t0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=20.0, help="simulated seconds per repetition")
    parser.add_argument("--repeats", type=int, default=3, help="repetitions (the best one is reported)")
    parser.add_argument("--outer-hz", type=float, default=OUTER_HZ, help="autopilot outer-loop rate")
    args = parser.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    world = World()
    aps = {name: Autopilot(v, ParameterStore(), world.config.home, name, outer_hz=args.outer_hz)
           for name, v in world.vehicles.items()}
    steps = int(round(args.seconds * world.config.physics_hz))
    best_flight = best_bare = math.inf
    for _ in range(args.repeats):
        world.reset()
        _place(aps)
        best_flight = min(best_flight, run_flight(world, aps, steps))
        world.reset()
        best_bare = min(best_bare, run_bare(world, steps))
    hz = world.config.physics_hz
    fl, ba = steps / best_flight, steps / best_bare
    log.info("2 vehicles at %.0f Hz physics, outer loop %.0f Hz, %d steps, best of %d (CPU time):",
             hz, args.outer_hz, steps, args.repeats)
    log.info("  with autopilots: %8.0f steps/s = %6.1fx real time", fl, fl / hz)
    log.info("  bare physics:    %8.0f steps/s = %6.1fx real time", ba, ba / hz)
    log.info("  cost ratio (autopilots+physics / physics): %.2f", best_flight / best_bare)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
