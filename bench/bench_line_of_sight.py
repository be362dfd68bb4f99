"""What the tracker's tree-crown check costs (``chase sitl --tracker-occlusion``), per report.

    python bench/bench_line_of_sight.py [--lines 2000 --seed 3]

Lines of sight are drawn as in a chase over missions/paper.yaml: a chaser 5-20 m above the ground
within 120 m of home, the intruder 3-15 m from it at about its height. Prints the calls per second of
``CrownOcclusion.hidden_share`` on the intruder's nine outline points, the share of lines it finds
more than half hidden, and, as the baseline measured in the same run, the tracker's projection of the
intruder (``IntruderProjector.truth``, what every report already costs). Figures are printed, never
asserted.
"""

from __future__ import annotations

import argparse
import logging
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from flightsim.render.camera import CameraConfig  # noqa: E402
from flightsim.render.frames import body_to_world  # noqa: E402
from flightsim.render.line_of_sight import CrownOcclusion, outline_points  # noqa: E402
from flightsim.render.scene import SceneConfig, build_scene  # noqa: E402
from flightsim.render.truth import IntruderProjector  # noqa: E402
from flightsim.state import Pose  # noqa: E402

log = logging.getLogger("bench_line_of_sight")


def chase_lines(scene, n: int, rng: np.random.Generator) -> list[tuple[Pose, Pose]]:
    out = []
    while len(out) < n:
        r, a = 120.0 * math.sqrt(rng.uniform()), rng.uniform(0, 2 * math.pi)
        cn, ce = r * math.cos(a), r * math.sin(a)
        ground_up = -float(scene.terrain_height(cn, ce))
        c = (cn, ce, -(ground_up + rng.uniform(5, 20)))
        bearing, dist = rng.uniform(-math.pi, math.pi), rng.uniform(3, 15)
        i = (cn + dist * math.cos(bearing), ce + dist * math.sin(bearing), c[2] + rng.uniform(-2, 2))
        out.append((Pose(c, (0.0, 0.0, bearing)), Pose(i, (0.0, 0.0, rng.uniform(-math.pi, math.pi)))))
    return out


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--lines", type=int, default=2000)
    p.add_argument("--seed", type=int, default=3)
    args = p.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    scene = build_scene(SceneConfig(seed=0))
    crowns = CrownOcclusion(scene.trees)
    projector = IntruderProjector.iris()
    outline = outline_points(projector.points_body)
    camera = CameraConfig()
    lines = chase_lines(scene, args.lines, np.random.default_rng(args.seed))

    t0 = time.perf_counter()
    hidden = 0
    for chaser, intruder in lines:
        points = body_to_world(outline, intruder.position_ned, intruder.euler)
        hidden += crowns.hidden_share(chaser.position_ned, points) > 0.5
    t_los = time.perf_counter() - t0
    t0 = time.perf_counter()
    for chaser, intruder in lines:
        projector.truth(camera, chaser, intruder)
    t_truth = time.perf_counter() - t0
    n = len(lines)
    log.info("%d chase lines of sight, scene seed 0 (%d trees)", n, len(crowns.height))
    log.info("crown check (hidden_share, 9 points): %8.0f calls/s = %.3f ms each; %.1f %% of lines more than half hidden",
             n / t_los, 1000 * t_los / n, 100 * hidden / n)
    log.info("projection (IntruderProjector.truth): %8.0f calls/s = %.3f ms each (the baseline)", n / t_truth, 1000 * t_truth / n)
    log.info("crown check / projection cost:        %8.2f", t_los / t_truth)
    return 0


if __name__ == "__main__":
    sys.exit(main())
