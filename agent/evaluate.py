"""``chase eval``: fly a policy for N episodes (or one endurance episode) and report the paper's metrics.

Per episode: tracked (all ``--max-steps`` steps without the 50-step loss of sight, and no failsafe),
the fraction of steps with the intruder in view, the mean centring error of the box (0 = centre,
1 = corner; ``agent.reward.align_error``) over in-view steps, the mean true distance (ground truth
from the intruder's telemetry), and collision steps (true distance <= 0.5 m). Ground truth beside the
policy's own view: ``true_in_view_fraction`` (some part of the intruder inside the camera's field of
view and within 40 m, ``ChaseEnv.truly_in_view``) and ``tracked_truth`` (tracked, and never truly
out of view for 50 steps in a row). In tracker mode they are close to the box figures (its misses and edge
clipping aside); in vision mode they expose the episodes that a false alarm kept "tracked" while
the intruder was gone.

The summary (printed, and ``--json FILE``) has the keys ``episodes``, ``tracked``,
``tracked_fraction``, ``tracked_truth``, ``mean_true_in_view_fraction``, ``mean_in_view_fraction``,
``mean_centring_error``, ``mean_distance_m``,
``collisions`` (episodes with at least one collision step), ``collision_steps``, ``lost``,
``failures``, ``mean_total_reward``, ``mean_steps``, plus the settings. Episode i of ``--seed S`` uses
simulator seed ``eval_seed(S, i)``, the same for every policy, so policies are compared on the same
starts and intruder speeds.

``--endurance N``: one episode of up to N steps (it still ends if the intruder is lost for 50 steps),
writing ``endurance_steps.csv`` per step (align/track rewards, positions) for the paper's figure.
``--out RUN`` writes ``eval.csv`` and ``eval_steps.csv`` (``agent.logging_utils``).

``--workers N`` flies the episodes on N simulators at once (one process and one SITL each, instances
``-I`` to ``-I`` + N - 1): lockstep makes each episode depend only on its seed, so the summary is the
serial one, about N times sooner where N cores are free. Rows of ``eval.csv`` are in completion order.
``--only 9,26,78`` re-flies just those episodes of the seed (numbered as in ``eval.csv``), bit for bit.
"""

from __future__ import annotations

import argparse
import csv
import json
import logging
import math
import signal
import sys
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Callable

import numpy as np

from agent import mavlink_numbers as wc
from agent.action import ActionScale
from agent.config import (add_aim_offset_argument, add_approach_brake_argument, add_env_arguments, add_search_argument,
                          aim_offset_from_args, box_frame_from_args, approach_brake_from_args, detector_problem, env_config_from_args,
                          level_hold_from_args, open_env, pid_gains_from_args, search_gains_from_args,
                          warn_on_box_frame, warn_on_camera_pitch)
from agent.env import EnvConfig
from agent.logging_utils import (ACTION_COLUMNS, ENDURANCE_STEPS_CSV, EVAL_COLUMNS, EVAL_CSV, EVAL_STEPS_CSV,
                                 STEP_COLUMNS, CsvLogger)

log = logging.getLogger(__name__)


def eval_seed(seed: int, episode: int) -> int:
    """Simulator seed of evaluation episode ``episode`` (disjoint stride from ``agent.train.train_seed``)."""
    return (seed * 7_919 + 8_000_000 + episode) % (wc.MAX_SEED + 1)


@dataclass
class EpisodeResult:
    seed: int
    steps: int = 0
    total_reward: float = 0.0
    align: float = 0.0
    track: float = 0.0
    penalty: float = 0.0
    in_view_steps: int = 0
    centring: list[float] = field(default_factory=list)
    distances: list[float] = field(default_factory=list)
    collision_steps: int = 0
    lost: bool = False
    failure: str | None = None
    truncated: bool = False
    abs_value_error: float = math.nan
    lost_steps: int = 50  # the env's loss-of-sight limit, applied to the ground truth too
    true_known_steps: int = 0
    true_in_view_steps: int = 0
    true_out_run: int = 0
    true_longest_out: int = 0

    @property
    def tracked(self) -> bool:
        return self.truncated and not self.lost and self.failure is None

    @property
    def tracked_truth(self) -> bool | None:
        """Tracked, and the intruder was never truly out of the camera's view for ``lost_steps`` in a
        row (ground truth): in vision mode a false alarm can keep the policy's own box alive."""
        if not self.true_known_steps:
            return None
        return self.tracked and self.true_longest_out < self.lost_steps

    @property
    def true_in_view_fraction(self) -> float:
        return self.true_in_view_steps / self.true_known_steps if self.true_known_steps else math.nan

    def count_truth(self, truly_in_view: bool | None) -> None:
        if truly_in_view is None:
            return
        self.true_known_steps += 1
        self.true_in_view_steps += int(truly_in_view)
        self.true_out_run = 0 if truly_in_view else self.true_out_run + 1
        self.true_longest_out = max(self.true_longest_out, self.true_out_run)

    @property
    def in_view_fraction(self) -> float:
        return self.in_view_steps / self.steps if self.steps else 0.0

    @property
    def mean_centring_error(self) -> float:
        return float(np.mean(self.centring)) if self.centring else math.nan

    @property
    def mean_distance_m(self) -> float:
        return float(np.mean(self.distances)) if self.distances else math.nan

    def row(self, episode: int, wall_s: float) -> dict[str, Any]:
        return {"episode": episode, "steps": self.steps, "total_reward": self.total_reward, "align": self.align,
                "track": self.track, "penalty": self.penalty, "abs_value_error": self.abs_value_error,
                "tracked": self.tracked, "mean_distance_m": self.mean_distance_m,
                "in_view_fraction": self.in_view_fraction, "collisions": self.collision_steps, "wall_s": wall_s,
                "true_in_view_fraction": self.true_in_view_fraction, "tracked_truth": self.tracked_truth}


def _box_columns(box: Any, true_centre: tuple[float, float] | None) -> dict[str, float | None]:
    """The step log's box_cx, box_cy, box_w (the policy's box) and true_cx, true_cy (the truth)."""
    out: dict[str, float | None] = dict.fromkeys(("box_cx", "box_cy", "box_w", "true_cx", "true_cy"))
    if box is not None:
        x0, y0, x1, y1 = box
        out.update(box_cx=(x0 + x1) / 2, box_cy=(y0 + y1) / 2, box_w=x1 - x0)
    if true_centre is not None:
        out.update(true_cx=true_centre[0], true_cy=true_centre[1])
    return out


def _attitude_columns(attitude: Any) -> dict[str, float | None]:
    """The step log's chaser_pitch_deg and chaser_yaw_deg (empty without an ATTITUDE yet)."""
    if attitude is None:
        return {"chaser_pitch_deg": None, "chaser_yaw_deg": None}
    return {"chaser_pitch_deg": math.degrees(float(attitude[1])), "chaser_yaw_deg": math.degrees(float(attitude[2]))}


def run_episode(env: Any, policy: Any, sim_seed: int, *, episode: int = 0, step_log: CsvLogger | None = None,
                value_fn: Any = None, on_step: Any = None) -> EpisodeResult:
    """Fly ``policy`` greedily for one episode; ``value_fn(obs, act, rewards, bootstrap)`` for the value error.

    ``on_step(info, reward)``, when given, is called after every step (``chase replay`` records from it).
    """
    config = getattr(env, "config", None)  # a ChaseEnv (or a wrapper of one)
    res = EpisodeResult(sim_seed, lost_steps=config.reward.lost_steps if config is not None else 50)
    obs, info = env.reset(options={"sim_seed": sim_seed})
    policy.reset()
    observations, actions, rewards = [], [], []
    terminated = truncated = False
    while not (terminated or truncated):
        action = policy.act(obs)
        if value_fn is not None:
            observations.append(obs)
            actions.append(action)
        obs, reward, terminated, truncated, info = env.step(action)
        rewards.append(reward)
        res.steps += 1
        res.total_reward += reward
        res.align += info["align"]
        res.track += info["track"]
        res.penalty += info["penalty"]
        if info["in_view"]:
            res.in_view_steps += 1
            res.centring.append(info["centring_error"])
        if info["distance_m"] is not None:
            res.distances.append(info["distance_m"])
        res.collision_steps += int(info["collision"])
        res.count_truth(info.get("truly_in_view"))
        if on_step is not None:
            on_step(info, reward)
        if step_log is not None:
            c = info["chaser_position_ned"]
            i = info["intruder_position_ned"]
            step_log.write({
                "episode": episode, "step": info["step"], "time_s": info["sim_time_s"],
                "chaser_n": None if c is None else c[0], "chaser_e": None if c is None else c[1],
                "chaser_d": None if c is None else c[2], "intruder_n": None if i is None else i[0],
                "intruder_e": None if i is None else i[1], "intruder_d": None if i is None else i[2],
                "in_view": info["in_view"], "align": info["align"], "track": info["track"],
                "penalty": info["penalty"], "reward": reward, "distance_m": info["distance_m"],
                "true_in_view": None if info.get("truly_in_view") is None else int(info["truly_in_view"]),
                **_box_columns(info.get("box"), info.get("true_centre")),
                **dict(zip(ACTION_COLUMNS, np.asarray(action, dtype=float).tolist())),
                **_attitude_columns(info.get("chaser_attitude")),
            })
    res.lost = bool(info.get("lost"))
    res.failure = info.get("failure")
    res.truncated = bool(truncated)
    if value_fn is not None and rewards:
        res.abs_value_error = value_fn(np.array(observations), np.array(actions), np.array(rewards))
    return res


def summarise(results: list[EpisodeResult]) -> dict[str, Any]:
    def mean(values: list[float]) -> float | None:
        vals = [v for v in values if v is not None and math.isfinite(v)]
        return float(np.mean(vals)) if vals else None

    n = len(results)
    return {
        "episodes": n,
        "tracked": sum(r.tracked for r in results),
        "tracked_fraction": (sum(r.tracked for r in results) / n) if n else None,
        "tracked_truth": sum(bool(r.tracked_truth) for r in results),
        "mean_true_in_view_fraction": mean([r.true_in_view_fraction for r in results]),
        "mean_in_view_fraction": mean([r.in_view_fraction for r in results]),
        "mean_centring_error": mean([r.mean_centring_error for r in results]),
        "mean_distance_m": mean([r.mean_distance_m for r in results]),
        "collisions": sum(r.collision_steps > 0 for r in results),
        "collision_steps": sum(r.collision_steps for r in results),
        "lost": sum(r.lost for r in results),
        "failures": sum(r.failure is not None for r in results),
        "mean_total_reward": mean([r.total_reward for r in results]),
        "mean_steps": mean([float(r.steps) for r in results]),
        "mean_abs_value_error": mean([r.abs_value_error for r in results]),
    }


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--policy", default="shipped", help="shipped | pid | PATH to a DDPG checkpoint")
    parser.add_argument("--episodes", type=int, default=500)
    parser.add_argument("--seed", type=int, default=0, help="evaluation seed (same seeds for every policy)")
    parser.add_argument("--json", type=Path, default=None, metavar="FILE", help="write the summary as JSON")
    parser.add_argument("--out", type=Path, default=None, help="run folder for eval.csv / eval_steps.csv")
    parser.add_argument("--endurance", type=int, default=None, metavar="STEPS",
                        help="one endurance episode of up to STEPS steps instead (writes endurance_steps.csv)")
    parser.add_argument("--workers", type=int, default=1,
                        help="fly the episodes on N simulators at once, each in its own process with its own "
                             "SITL on instance -I + k (same results as one; use up to the number of cores)")
    parser.add_argument("--only", type=_episode_list, default=None, metavar="LIST",
                        help="fly only these episodes of --seed (1-based, as numbered in eval.csv: e.g. "
                             "'9,26,78' or '1-10'), to look again at the ones that were lost")
    parser.add_argument("--no-progress", action="store_true")
    add_env_arguments(parser)
    add_approach_brake_argument(parser)
    add_aim_offset_argument(parser)
    add_search_argument(parser)


def _episode_list(text: str) -> list[int]:
    """'9,26,40-42' -> [8, 25, 39, 40, 41]: 1-based episode numbers to 0-based indices, sorted, unique."""
    chosen: set[int] = set()
    for part in text.split(","):
        first, _, last = part.strip().partition("-")
        try:
            lo, hi = int(first), int(last or first)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{part!r} is not an episode number or range like 3-7") from None
        if lo < 1 or hi < lo:
            raise argparse.ArgumentTypeError(f"{part!r}: episodes are numbered from 1, ranges go up")
        chosen.update(range(lo - 1, hi))
    return sorted(chosen)


def episode_indices(args: argparse.Namespace) -> list[int]:
    """The 0-based episodes this run flies: ``--only``'s, else the first ``--episodes``."""
    return list(args.only) if getattr(args, "only", None) else list(range(args.episodes))


def load_policy_and_settings(spec: str, args: argparse.Namespace) -> tuple[Any, ActionScale | None]:
    """The policy, and the action scale it was trained with (from checkpoint metadata), if known."""
    from agent.policy import load_policy

    policy = load_policy(spec, pid_gains=pid_gains_from_args(args), torch_threads=1,
                         approach_brake=approach_brake_from_args(args), aim_offset=aim_offset_from_args(args),
                         search_gains=search_gains_from_args(args))
    warn_on_camera_pitch(policy, getattr(args, "camera_pitch", 0.0))
    warn_on_box_frame(policy, box_frame_from_args(args), level_hold_from_args(args))
    meta = getattr(policy, "metadata", None) or {}
    scale = ActionScale(**meta["action_scale"]) if "action_scale" in meta else None
    return policy, scale


def _eval_config(args: argparse.Namespace, trained_scale: ActionScale | None, steps: int) -> EnvConfig:
    cfg = env_config_from_args(args, args.connect or "")
    cfg.reward = replace(cfg.reward, max_steps=steps)
    if trained_scale is not None and args.action_scale == "default" and trained_scale != cfg.action_scale:
        log.info("using the action scale the policy was trained with: %s", trained_scale)
        cfg.action_scale = trained_scale
    return cfg


def _value_fn(policy: Any) -> Any:
    if hasattr(policy, "agent"):
        return lambda o, a, r: policy.agent.episode_value_error(o, a, r)
    return None


def fly_episodes(args: argparse.Namespace, policy: Any, cfg: EnvConfig, episodes: list[int],
                 folder: Path | None, report: Callable[[int, EpisodeResult], None], *,
                 endurance: bool = False) -> None:
    """Fly the 0-based ``episodes`` on one simulator; ``report(i, result)`` after each."""
    step_log = None
    with open_env(args, folder, cfg) as env:
        try:
            if folder is not None or endurance:
                step_log = CsvLogger((folder or Path(".")) / (ENDURANCE_STEPS_CSV if endurance else EVAL_STEPS_CSV),
                                     STEP_COLUMNS)
            value_fn = _value_fn(policy)
            for i in episodes:
                report(i, run_episode(env, policy, eval_seed(args.seed, i), episode=i + 1, step_log=step_log,
                                      value_fn=value_fn))
        finally:
            if step_log is not None:
                step_log.close()


def _worker_main(args: argparse.Namespace, worker: int, episodes: list[int], queue: Any) -> None:
    """One ``--workers`` process: its own SITL (instance ``-I`` + worker), a share of the episodes."""
    logging.basicConfig(level=logging.WARNING, format=f"worker {worker}: %(levelname)s %(name)s: %(message)s")
    # Terminated by the parent: unwind, so that the context managers stop this worker's SITL.
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(1))
    try:
        args = argparse.Namespace(**{**vars(args), "instance": args.instance + worker})
        policy, trained_scale = load_policy_and_settings(args.policy, args)
        cfg = _eval_config(args, trained_scale, args.max_steps)
        folder = args.out / f"worker-{worker}" if args.out is not None else None
        fly_episodes(args, policy, cfg, episodes, folder, lambda i, res: queue.put(("result", i, res)))
        queue.put(("done", worker, None))
    except BaseException as exc:  # noqa: BLE001 - the parent must hear of any end
        queue.put(("error", worker, f"{type(exc).__name__}: {exc}"))


def _run_parallel(args: argparse.Namespace, report: Callable[[int, EpisodeResult], None]) -> str | None:
    """Spread the episodes over ``--workers`` processes (episode i -> worker i mod N); None or the error.

    Episode i's seed does not depend on who flies it, and a lockstep episode is deterministic for its
    seed, so the results equal a serial run's.
    """
    import multiprocessing as mp

    n = args.workers
    ctx = mp.get_context("spawn")  # torch, EGL and sockets do not survive a fork
    queue = ctx.Queue()
    indices = episode_indices(args)
    shares = [indices[w::n] for w in range(n)]
    procs = [ctx.Process(target=_worker_main, args=(args, w, shares[w], queue), daemon=True)
             for w in range(n) if shares[w]]
    for p in procs:
        p.start()
    previous = signal.signal(signal.SIGTERM, lambda *_: sys.exit(1))  # a killed eval still stops its workers
    running, error = len(procs), None
    try:
        while running:
            try:
                kind, who, payload = queue.get(timeout=5.0)
            except Exception:  # noqa: BLE001 - queue.Empty: check that nobody died silently
                dead = [p for p in procs if p.exitcode not in (None, 0)]
                if dead:
                    error = f"worker exited with code {dead[0].exitcode}"
                    break
                continue
            if kind == "result":
                report(who, payload)
            elif kind == "done":
                running -= 1
            else:
                error = f"worker {who}: {payload}"
                break
    finally:
        signal.signal(signal.SIGTERM, previous)
        for p in procs:
            p.join(timeout=30 if running == 0 else 0.1)  # all done: let them close; else stop them now
            if p.is_alive():
                p.terminate()
                p.join(15)
    if args.out is not None:
        _merge_step_logs(args.out, len(procs))
    return error


def _merge_step_logs(out: Path, workers: int) -> None:
    """The workers' ``eval_steps.csv`` files, one after the other, as the run's ``eval_steps.csv``."""
    with CsvLogger(out / EVAL_STEPS_CSV, STEP_COLUMNS) as merged:
        for w in range(workers):
            part = out / f"worker-{w}" / EVAL_STEPS_CSV
            if part.exists():
                with open(part, newline="") as f:
                    for row in csv.DictReader(f):
                        merged.write(row)


def run(args: argparse.Namespace) -> int:
    from agent.policy import PolicyNotFound

    endurance = args.endurance is not None
    if args.workers < 1:
        log.error("--workers must be at least 1")
        return 2
    indices = [0] if endurance else episode_indices(args)
    parallel = args.workers > 1 and not endurance and len(indices) > 1
    if parallel and args.connect:
        log.error("--workers > 1 starts one SITL per worker: it cannot be combined with --connect")
        return 2
    try:
        policy, trained_scale = load_policy_and_settings(args.policy, args)
    except (PolicyNotFound, ValueError) as exc:
        log.error("%s", exc)
        return 2
    problem = detector_problem(args)
    if problem:
        log.error("%s", problem)
        return 2
    steps = args.endurance if endurance else args.max_steps
    cfg = _eval_config(args, trained_scale, steps)
    # what the workers load, read now: a detector.json changed during a long run does not change it
    detector_record: dict = {}
    if args.source == "vision":
        from agent.vision.cnn_detector import describe

        detector_record = describe(cfg.detector_weights)
        if not cfg.detector_refiner:
            detector_record["refiner"] = None
    episodes = len(indices)
    from tqdm import tqdm

    out: Path | None = args.out
    started = time.monotonic()
    results: dict[int, EpisodeResult] = {}
    eval_log = CsvLogger(out / EVAL_CSV, EVAL_COLUMNS) if out is not None and not endurance else None
    bar = tqdm(total=episodes, unit="ep", disable=args.no_progress or endurance, dynamic_ncols=True)

    def report(i: int, res: EpisodeResult) -> None:
        results[i] = res
        if eval_log is not None:
            eval_log.write(res.row(i + 1, time.monotonic() - started))
        bar.update(1)
        bar.set_postfix(tracked=f"{sum(r.tracked for r in results.values())}/{len(results)}",
                        reward=f"{res.total_reward:.0f}")

    error = None
    try:
        if parallel:
            error = _run_parallel(args, report)
        else:
            fly_episodes(args, policy, cfg, indices, out, report, endurance=endurance)
    finally:
        bar.close()
        if eval_log is not None:
            eval_log.close()
    if error is not None:
        log.error("evaluation failed after %d of %d episodes: %s", len(results), episodes, error)
        return 1
    wall = time.monotonic() - started
    ordered = [results[i] for i in sorted(results)]
    summary = summarise(ordered)
    total_steps = sum(r.steps for r in ordered)
    summary.update(policy=args.policy, seed=args.seed, source=args.source, control_period_s=args.control_period,
                   max_steps=steps, action_scale=asdict(cfg.action_scale), wall_s=wall,
                   steps_per_s=total_steps / wall if wall > 0 else None, endurance=endurance,
                   workers=args.workers if parallel else 1, search=getattr(args, "search", "policy"))
    layers = {"approach_brake": getattr(args, "approach_brake", 0.0), "aim_offset": getattr(args, "aim_offset", 0.0)}
    summary.update({k: v for k, v in layers.items() if v})  # the run-time layers flown, when any
    summary.update(detector_record)
    if getattr(args, "only", None) and not endurance:
        summary["only"] = [i + 1 for i in indices]
    if endurance:
        summary["endurance_steps"] = ordered[0].steps
    text = json.dumps(summary, indent=2)
    sys.stdout.write(text + "\n")  # the command's result, for scripts and people
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(text + "\n")
    return 0
