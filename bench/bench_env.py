"""Environment steps/s in lockstep: tracker mode and full vision mode (render + MAVLink + detect + act).

Starts ``chase sitl --lockstep`` on a high instance number (or ``--connect URL``), runs ChaseEnv
with a fixed policy (PID by default, which needs no weights) and prints the figures. Targets
(issue 5): >= 1000 steps/s tracker mode, >= 50 steps/s vision mode. Figures are printed, never
asserted.

    python bench/bench_env.py --source tracker --steps 2000
    python bench/bench_env.py --source vision --steps 300                       # 640x480, the default
    python bench/bench_env.py --source vision --steps 300 --camera-size 320x240  # the camera's own default
    python bench/bench_env.py --fake   # the agent side alone, against the kinematic test peer
    python bench/bench_env.py --source tracker --sitl-arg=--tracker-occlusion   # the tracker behind trees
"""

from __future__ import annotations

import argparse
import logging
import random
import socket
import sys
import time
from pathlib import Path


sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from agent.env import ChaseEnv, EnvConfig  # noqa: E402
from agent.pid import PidPolicy  # noqa: E402
from agent.reward import RewardConfig  # noqa: E402
from agent.sitl_process import PAPER_MISSION, SitlOptions, SitlProcess  # noqa: E402
from agent.vision_args import VISION_CAMERA_SIZE, detector_input_arg  # noqa: E402

log = logging.getLogger("bench_env")


class NullDetector:
    """Finds nothing: isolates the cost of everything around the detector."""

    def detect(self, image):
        return []


def measure(env: ChaseEnv, steps: int, policy) -> dict[str, float]:
    obs, _ = env.reset(seed=1)
    policy.reset()
    done = 0
    resets = 0
    t_act = 0.0
    t0 = time.perf_counter()
    c0 = time.process_time()
    while done < steps:
        a0 = time.perf_counter()
        action = policy.act(obs)
        t_act += time.perf_counter() - a0
        obs, _, term, trunc, _ = env.step(action)
        done += 1
        if term or trunc:
            obs, _ = env.reset(seed=1 + resets)
            policy.reset()
            resets += 1
    wall = time.perf_counter() - t0
    cpu = time.process_time() - c0
    return {"steps": done, "wall_s": wall, "agent_cpu_ms": 1000 * cpu / done, "steps_per_s": done / wall, "resets": resets,
            "act_ms": 1000 * t_act / done, "sim_x_realtime": done * env.config.control_period_s / wall}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--source", choices=("tracker", "vision"), default="tracker")
    p.add_argument("--steps", type=int, default=1000)
    p.add_argument("--connect", default=None)
    p.add_argument("--instance", type=int, default=None, help="SITL instance (default random 30..90)")
    p.add_argument("--fake", action="store_true", help="kinematic peer instead of the SITL (agent overhead)")
    p.add_argument("--control-period", type=float, default=0.1)
    p.add_argument("--detector", default=None,
                   help="vision: weights (default: the shipped detector); 'none' = no detector pass "
                        "(render + JPEG + MAVLink + decode + filter only)")
    p.add_argument("--camera-size", type=detector_input_arg, default=VISION_CAMERA_SIZE, metavar="WxH",
                   help="vision: the SITL camera's resolution, and the detector's input (default 640x480, "
                        "as chase eval --source vision)")
    p.add_argument("--sitl-arg", action="append", default=[], metavar="ARG",
                   help="extra argument for the SITL it starts (repeatable, e.g. --sitl-arg=--tracker-occlusion)")
    p.add_argument("--camera-fps", type=float, default=None,
                   help="vision: the SITL camera's frames per simulated second (default: the SITL's 15)")
    args = p.parse_args()
    logging.basicConfig(level=logging.WARNING)
    cfg = EnvConfig(source=args.source, control_period_s=args.control_period, reward=RewardConfig(max_steps=750),
                    detector_input=args.camera_size if args.source == "vision" and not args.connect else None)
    sitl = sim = None
    if args.fake:  # in its own process: a thread would fight the agent for the GIL
        import subprocess

        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.bind(("127.0.0.1", 0))
            port = s.getsockname()[1]
        cfg.url = f"udpin:127.0.0.1:{port}"
        root = Path(__file__).resolve().parents[1]
        sim = subprocess.Popen([sys.executable, str(root / "tests" / "fake_lockstep_sim.py"), str(port)],
                               env={"PYTHONPATH": str(root), "PATH": "/usr/bin:/bin"})
    elif args.connect:
        cfg.url = args.connect
    else:
        inst = args.instance if args.instance is not None else random.randint(30, 90)
        sitl = SitlProcess(SitlOptions(instance=inst, camera="frames" if args.source == "vision" else "tracker",
                                       camera_size=args.camera_size if args.source == "vision" else None,
                                       camera_fps=args.camera_fps if args.source == "vision" else None,
                                       mission=str(PAPER_MISSION), state_dir=Path(f"/tmp/bench-env-I{inst}"),
                                       log_path=Path(f"/tmp/bench-env-I{inst}/sitl.log"), extra=list(args.sitl_arg)))
        cfg.url = sitl.url
    detector = NullDetector() if args.detector == "none" else None
    cfg.detector_weights = None if args.detector in (None, "none") else args.detector
    env = ChaseEnv(cfg, detector=detector)
    try:
        if sitl is not None:
            sitl.start()
        env.connect()
        r = measure(env, args.steps, PidPolicy())
    finally:
        env.close()
        if sitl is not None:
            sitl.stop()
        if sim is not None:
            sim.terminate()
            sim.wait(5)
    peer = "fake kinematic peer" if args.fake else " ".join(["chase sitl --lockstep", *args.sitl_arg])
    if args.source == "vision":
        st = env.source.receiver.stats
        size = "x".join(map(str, args.camera_size)) if not args.connect else "the camera's"
        fps = f" at {args.camera_fps:g} fps" if args.camera_fps else ""
        peer += f", {size} frames{fps}, detector {args.detector or 'shipped'}, {st.completed} frames ({st.lost} lost)"
    print(f"{args.source:8s} via {peer}: {r['steps']} steps in {r['wall_s']:.2f} s = {r['steps_per_s']:.0f} steps/s "
          f"({r['sim_x_realtime']:.0f}x real time at {args.control_period * 1000:.0f} ms/step, "
          f"agent process CPU {r['agent_cpu_ms']:.2f} ms/step of which policy {r['act_ms']:.2f}, "
          f"{r['resets']} resets)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
