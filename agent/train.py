"""``chase train``: DDPG against the SITL in lockstep, with logs, checkpoints and resume.

A run folder (``--out RUN``) gets:
- ``checkpoint.pt`` (atomic, every ``--checkpoint-every`` episodes and at the end) and, beside it,
  ``checkpoint.pt.replay.npz`` (the replay buffer, also atomic), so ``--resume`` after a kill loses
  at most the episodes since the last checkpoint: their CSV rows are dropped and they are re-run
  with the same seeds;
- ``final.pt`` at the end (no replay buffer): the policy to evaluate or ship;
- ``train.csv`` (columns ``agent.logging_utils.TRAIN_COLUMNS``), ``tb/`` (TensorBoard), ``sitl.log``
  and ``run.json`` (the command line and settings).

Episode k (0-based) of a run with ``--seed S`` resets the simulator with ``train_seed(S, k)``, so a
resumed run replays exactly the episodes it would have flown.

Learning from demonstrations (optional; the paper learns from scratch, which does not fit in the
2-hour budget at ~60 steps/s here), in this order before the first DDPG episode of a new run:

1. ``--demo-episodes N``: N episodes flown by the PID baseline (``agent.pid``), with OU noise of
   ``--demo-noise`` sigma on its actions for coverage; every transition goes into the replay buffer
   and every (s, PID action without the noise) into the demonstration set. Seeds ``demo_seed(S, k)``: disjoint from training
   and evaluation episodes.
   ``--bc-close-copies K`` adds K copies of those states with the intruder's box enlarged (as if
   seen nearer), labelled by the PID (``agent.demo_augment``): the PID seldom lets the intruder come
   close, and a clone without them does not back off from a big box. ``--bc-lost-copies K`` adds K
   copies with the box lost in the newest 1-5 steps and the heading turning (a search): the PID's
   demonstrations hold few, and a clone without them turned the wrong way once the box left the stack.
2. ``--bc-pretrain-steps K``: K behaviour-cloning steps of the actor on the demonstrations; the
   target actor is then set to it.
3. ``--critic-warmup U``: U critic-only updates on the buffer (Q of the cloned policy), so the first
   actor updates follow a meaningful gradient.
4. DDPG as usual, with ``--bc-weight W`` (``DDPGConfig.bc_weight``): a BC term on the actor that
   decays linearly to 0 over ``--bc-decay-updates`` updates, Q-filtered (kept only where the critic
   rates the demonstrated action above the actor's) unless ``--no-bc-q-filter``: the critic knows
   nothing of the ``--bc-close-copies`` states, and there the filter let the actor follow its guess. ``--expert-labels`` adds, after
   every episode, the PID's action on each state the learner visited to the demonstration set
   (DAgger: the clone is corrected on its own state distribution, not only the PID's).
"""

from __future__ import annotations

import argparse
import csv
import json
import logging
import math
import os
import shlex
import sys
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from agent import mavlink_numbers as wc
from agent.action import ActionScale
from agent.config import add_env_arguments, detector_problem, env_config_from_args, open_env, pid_gains_from_args
from agent.logging_utils import TRAIN_COLUMNS, TRAIN_CSV, CsvLogger
from agent.observation import NO_BOX

log = logging.getLogger(__name__)

CHECKPOINT = "checkpoint.pt"
FINAL = "final.pt"


def train_seed(seed: int, episode: int) -> int:
    """Simulator seed of training episode ``episode``; eval seeds use another stride (``agent.evaluate``)."""
    return (seed * 1_000_003 + episode) % (wc.MAX_SEED + 1)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, default=Path("runs/train"), help="run folder")
    parser.add_argument("--episodes", type=int, default=2000, help="episodes to train in total")
    parser.add_argument("--seed", type=int, default=0, help="seed for the networks, noise and episodes")
    parser.add_argument("--resume", action="store_true", help="continue the run in --out from its checkpoint")
    parser.add_argument("--checkpoint-every", type=int, default=10, metavar="K", help="episodes between checkpoints")
    parser.add_argument("--no-replay-save", action="store_true",
                        help="do not save the replay buffer with checkpoints (a resume then refills it)")
    parser.add_argument("--learning-starts", type=int, default=1000, help="transitions before the first update")
    parser.add_argument("--updates-per-step", type=int, default=1)
    parser.add_argument("--batch-size", type=int, default=128)
    parser.add_argument("--buffer-size", type=int, default=100_000)
    parser.add_argument("--ou-sigma", type=float, default=0.2)
    parser.add_argument("--update-every", type=int, default=1, metavar="N",
                        help="DDPG updates every N environment steps (DDPGConfig.update_every)")
    parser.add_argument("--demo-episodes", type=int, default=0, metavar="N",
                        help="seed the replay buffer with N PID-baseline episodes (DDPG from demonstrations)")
    parser.add_argument("--demo-noise", type=float, default=0.1, help="OU sigma on the demonstrator's actions")
    parser.add_argument("--bc-pretrain-steps", type=int, default=0, metavar="K",
                        help="behaviour-cloning steps of the actor on the demonstrations before flying")
    parser.add_argument("--bc-close-copies", type=int, default=0, metavar="K",
                        help="add K copies of the demonstrations seen nearer (boxes enlarged, PID-labelled; agent.demo_augment)")
    parser.add_argument("--bc-lost-copies", type=int, default=0, metavar="K",
                        help="add K copies of the demonstrations with the box lost and the heading turning "
                             "(a search; PID-labelled; agent.demo_augment)")
    parser.add_argument("--critic-warmup", type=int, default=0, metavar="U",
                        help="critic-only updates on the demonstration buffer before flying")
    parser.add_argument("--expert-labels", action="store_true",
                        help="label the states the learner visits with the PID's actions for the BC term (DAgger)")
    parser.add_argument("--bc-weight", type=float, default=0.0, help="weight of the BC term (0: off)")
    parser.add_argument("--bc-decay-updates", type=int, default=0,
                        help="updates over which --bc-weight decays linearly to 0 (0: constant)")
    parser.add_argument("--no-bc-q-filter", action="store_true",
                        help="apply the BC term on every demonstration, not only where the critic rates the "
                             "demonstrated action above the actor's (DDPGConfig.bc_q_filter)")
    parser.add_argument("--torch-threads", type=int, default=1)
    parser.add_argument("--no-tensorboard", action="store_true")
    parser.add_argument("--no-progress", action="store_true", help="no tqdm progress bar")
    add_env_arguments(parser)


def _truncate_csv(path: Path, keep_episodes: int) -> None:
    """Drop rows of episodes after the checkpoint (they will be flown again)."""
    if not path.exists():
        return
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    if not rows:
        return
    header, body = rows[0], rows[1:]
    idx = header.index("episode")
    kept = [r for r in body if r and int(float(r[idx])) <= keep_episodes]
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", newline="") as f:
        csv.writer(f).writerows([header] + kept)
    os.replace(tmp, path)
    if len(kept) != len(body):
        log.info("resume: dropped %d CSV rows newer than the checkpoint", len(body) - len(kept))


def _make_agent(args: argparse.Namespace, run_dir: Path) -> Any:
    from agent.ddpg import DDPG, DDPGConfig

    ckpt = run_dir / CHECKPOINT
    if args.resume:
        if not ckpt.exists():
            raise SystemExit(f"--resume: no {ckpt} to resume from")
        agent = DDPG.load(ckpt, replay=True, torch_threads=args.torch_threads)
        log.info("resumed from %s: %d episodes, %d steps, replay %d", ckpt, agent.episodes, agent.total_steps,
                 len(agent.replay))
        return agent
    if ckpt.exists():
        raise SystemExit(f"{run_dir} already holds a run: pass --resume to continue it or choose another --out")
    cfg = DDPGConfig(seed=args.seed, learning_starts=args.learning_starts, updates_per_step=args.updates_per_step,
                     batch_size=args.batch_size, buffer_size=args.buffer_size, ou_sigma=args.ou_sigma,
                     ou_dt=args.control_period, torch_threads=args.torch_threads, update_every=args.update_every,
                     bc_weight=args.bc_weight, bc_decay_updates=args.bc_decay_updates,
                     bc_q_filter=not args.no_bc_q_filter)
    return DDPG(cfg)


def demo_seed(seed: int, episode: int) -> int:
    """Simulator seed of demonstration episode ``episode`` (another stride than training and eval)."""
    return (seed * 1_000_003 + 5_000_000 + episode) % (wc.MAX_SEED + 1)


def demonstrator(args: argparse.Namespace) -> Any:
    """The PID that flies the demonstrations and labels every BC state (one teacher for all of them)."""
    from agent.pid import PidPolicy

    return PidPolicy(pid_gains_from_args(args))


def collect_demonstrations(env: Any, agent: Any, args: argparse.Namespace) -> list[dict[str, Any]]:
    """Fly ``--demo-episodes`` PID episodes (noisy actions), storing them in the replay and demo set."""
    from agent.noise import OUConfig, OUNoise
    pid = demonstrator(args)
    noise = OUNoise(4, OUConfig(sigma=args.demo_noise, dt=args.control_period), seed=args.seed + 10)
    rows = []
    for k in range(args.demo_episodes):
        obs, _ = env.reset(options={"sim_seed": demo_seed(args.seed, k)})
        pid.reset()
        noise.reset()
        demo_obs, demo_act, rewards = [], [], []
        terminated = truncated = False
        while not (terminated or truncated):
            label = pid.act(obs)  # the demonstration set keeps the PID's own action; the replay what was flown
            action = np.clip(label + (noise.sample() if args.demo_noise > 0 else 0.0), -1, 1).astype(np.float32)
            next_obs, reward, terminated, truncated, _ = env.step(action)
            agent.replay.add(obs, action, reward, next_obs, terminated)
            demo_obs.append(obs)
            demo_act.append(label)
            rewards.append(reward)
            obs = next_obs
        agent.add_demonstrations(np.array(demo_obs), np.array(demo_act))
        rows.append({"steps": len(rewards), "total_reward": float(np.sum(rewards)), "tracked": bool(truncated)})
        log.info("demo %d/%d: %d steps, reward %.0f, tracked %s", k + 1, args.demo_episodes, len(rewards),
                 rows[-1]["total_reward"], truncated)
    return rows


def add_close_views(agent: Any, args: argparse.Namespace) -> int:
    """``--bc-close-copies``: the demonstration states seen nearer, labelled by the PID; returns how many."""
    from agent.demo_augment import closer_views

    return _add_views(agent, args, closer_views, args.bc_close_copies, 20)


def add_lost_views(agent: Any, args: argparse.Namespace) -> int:
    """``--bc-lost-copies``: the demonstration states with the box lost (a search), PID-labelled."""
    from agent.demo_augment import lost_views

    scale = ActionScale.preset(args.action_scale)
    per_step = scale.yaw_rate_rads * args.control_period / np.pi  # heading change per step at the limit
    return _add_views(agent, args, lambda recorded, rng: lost_views(recorded, rng, yaw_step_at_limit=per_step),
                      args.bc_lost_copies, 30, prime=_prime_lost_forward)


def _prime_lost_forward(pid: Any, stack: np.ndarray) -> None:
    """The PID keeps ``lost_forward`` x its last forward command while lost (its memory, not in the
    stack): just lost, take that command as the forward speed flown (index 4, the velocity the
    autopilot held); lost for longer, the speed flown is already the search's, so it is kept."""
    flown = max(float(stack[-1, 4]), 0.0)
    just_lost = stack[-2, 0] != NO_BOX
    pid.last_forward = min(flown if just_lost else flown / max(pid.gains.lost_forward, 1e-6), 1.0)


def _add_views(agent: Any, args: argparse.Namespace, make: Any, copies: int, seed_offset: int,
               prime: Any = None) -> int:
    pid = demonstrator(args)
    rng = np.random.default_rng(args.seed + seed_offset)
    recorded = agent.demo_obs.copy()
    added = 0
    for _ in range(copies):
        views = make(recorded, rng)
        labels = []
        for stack in views:
            pid.reset()  # the label is a function of this stack alone (and ``prime``'s reading of it)
            if prime is not None:
                prime(pid, stack)
            labels.append(pid.act(stack))
        agent.add_demonstrations(views, np.array(labels, dtype=np.float32))
        added += len(views)
    return added


def prepare_from_demonstrations(env: Any, agent: Any, args: argparse.Namespace) -> dict[str, Any]:
    """Steps 1-3 of the module docstring, for a new run; returns what to record in run.json."""
    t0 = time.monotonic()
    rows = collect_demonstrations(env, agent, args)
    done: dict[str, Any] = {"demo_episodes": len(rows), "demo_transitions": int(sum(r["steps"] for r in rows)),
                            "demo_tracked": int(sum(r["tracked"] for r in rows)), "demo_s": time.monotonic() - t0}
    if args.bc_lost_copies and len(agent.demo_actions):  # before the close views: made from the flown states
        done["lost_views"] = add_lost_views(agent, args)
    if args.bc_close_copies and len(agent.demo_actions):
        done["close_views"] = add_close_views(agent, args)
    if args.bc_pretrain_steps and len(agent.demo_actions):
        done["bc_pretrain_loss"] = agent.pretrain_actor(args.bc_pretrain_steps)
    t1 = time.monotonic()
    for _ in range(args.critic_warmup if len(agent.replay) >= agent.config.batch_size else 0):
        metrics = agent.update(agent.replay.sample(agent.config.batch_size), update_actor=False)
        done["critic_warmup_loss"] = metrics["critic_loss"]
    done["pretrain_s"] = time.monotonic() - t1
    log.info("from demonstrations: %s", done)
    return done


def run(args: argparse.Namespace) -> int:
    problem = detector_problem(args)
    if problem:
        log.error("%s", problem)
        return 2
    run_dir: Path = args.out
    run_dir.mkdir(parents=True, exist_ok=True)
    agent = _make_agent(args, run_dir)
    start_episode = agent.episodes
    if args.resume:
        _truncate_csv(run_dir / TRAIN_CSV, start_episode)
    fresh_demos = args.demo_episodes > 0 and not args.resume  # --episodes 0 then writes the cloned policy
    if start_episode >= args.episodes and not fresh_demos:
        log.info("already trained %d of %d episodes", start_episode, args.episodes)
        return 0
    env_cfg = env_config_from_args(args, args.connect or "")
    agent.metadata.update(
        action_scale=asdict(env_cfg.action_scale), reward=asdict(env_cfg.reward), source=args.source,
        control_period_s=args.control_period, seed=args.seed, camera_pitch_deg=env_cfg.camera_mount_pitch_deg,
        box_frame=env_cfg.box_frame, level_hold_down_deg=env_cfg.level_hold_down_deg,
    )
    (run_dir / "run.json").write_text(json.dumps({
        "command": shlex.join([Path(sys.argv[0]).name] + sys.argv[1:]), "resumed_at_episode": start_episode,
        "ddpg": asdict(agent.config), "metadata": agent.metadata,
    }, indent=2, default=str))

    writer = None
    if not args.no_tensorboard:
        from torch.utils.tensorboard import SummaryWriter

        writer = SummaryWriter(str(run_dir / "tb"), purge_step=start_episode + 1 if args.resume else None)
    from tqdm import tqdm

    expert = demonstrator(args) if args.expert_labels else None
    started = time.monotonic()
    wall_offset = float(agent.metadata.get("wall_s", 0.0))
    with open_env(args, run_dir, env_cfg) as env, CsvLogger(run_dir / TRAIN_CSV, TRAIN_COLUMNS) as csv_log:
        if fresh_demos:
            agent.metadata["demonstrations"] = prepare_from_demonstrations(env, agent, args)
            agent.save(run_dir / CHECKPOINT, replay=not args.no_replay_save)
        bar = tqdm(total=args.episodes, initial=start_episode, unit="ep", disable=args.no_progress,
                   dynamic_ncols=True)
        try:
            for episode in range(start_episode, args.episodes):
                row = train_episode(env, agent, train_seed(args.seed, episode), expert)
                row["episode"] = episode + 1
                row["wall_s"] = wall_offset + time.monotonic() - started
                csv_log.write(row)
                _log_tensorboard(writer, row, agent)
                bar.set_postfix(reward=f"{row['total_reward']:.0f}", steps=row["steps"], tracked=row["tracked"])
                bar.update(1)
                if (episode + 1) % args.checkpoint_every == 0 or episode + 1 == args.episodes:
                    agent.metadata["wall_s"] = row["wall_s"]
                    agent.save(run_dir / CHECKPOINT, replay=not args.no_replay_save)
        finally:
            bar.close()
            if writer is not None:
                writer.close()
    agent.save(run_dir / FINAL)
    log.info("trained %d episodes in %.0f s; policy %s", args.episodes - start_episode,
             time.monotonic() - started, run_dir / FINAL)
    return 0


def train_episode(env: Any, agent: Any, sim_seed: int, expert: Any = None) -> dict[str, Any]:
    """One exploring episode with a DDPG update per step; returns its ``train.csv`` row.

    ``expert`` (``--expert-labels``): a PID flown in the shadow on the same observations; its actions
    on the states the learner visits join the demonstration set (DAgger-style labels for the BC term)."""
    obs, _ = env.reset(options={"sim_seed": sim_seed})
    agent.start_episode()
    if expert is not None:
        expert.reset()
    observations, actions, rewards, labels = [], [], [], []
    sums = {"align": 0.0, "track": 0.0, "penalty": 0.0}
    losses: dict[str, list[float]] = {"critic_loss": [], "actor_loss": []}
    terminated = truncated = False
    info: dict[str, Any] = {}
    while not (terminated or truncated):
        action = agent.act(obs, explore=True)
        if expert is not None:
            labels.append(expert.act(obs))
        env.step_async(action)
        metrics = agent.train_step()  # learns while the simulator flies the step (two processes, two cores)
        next_obs, reward, terminated, truncated, info = env.step_wait()
        agent.observe(obs, action, reward, next_obs, terminated)
        if metrics:
            for k in losses:
                losses[k].append(metrics[k])
        observations.append(obs)
        actions.append(action)
        rewards.append(reward)
        for k in sums:
            sums[k] += float(info.get(k, 0.0))
        obs = next_obs
    agent.end_episode()
    if labels:
        agent.add_demonstrations(np.array(observations), np.array(labels))
    bootstrap = 0.0
    if truncated:  # the time limit is not the end of the chase: compare Q with a bootstrapped return
        bootstrap = float(agent.q_values(obs[None], agent.act(obs, explore=False)[None])[0])
    value_error = agent.episode_value_error(np.array(observations), np.array(actions), np.array(rewards), bootstrap)
    if info.get("failure"):
        log.warning("episode ended by the vehicle: %s", info["failure"])
    return {
        "steps": len(rewards),
        "total_reward": float(np.sum(rewards)),
        **sums,
        "abs_value_error": value_error,
        "critic_loss": float(np.mean(losses["critic_loss"])) if losses["critic_loss"] else math.nan,
        "actor_loss": float(np.mean(losses["actor_loss"])) if losses["actor_loss"] else math.nan,
        "tracked": bool(truncated and not terminated),
    }


def _log_tensorboard(writer: Any, row: dict[str, Any], agent: Any) -> None:
    if writer is None:
        return
    ep = row["episode"]
    for key in ("total_reward", "align", "track", "penalty", "steps", "abs_value_error", "critic_loss",
                "actor_loss", "tracked"):
        value = float(row[key])
        if math.isfinite(value):
            writer.add_scalar(f"episode/{key}", value, ep)
    writer.add_scalar("train/replay_size", len(agent.replay), ep)
    writer.add_scalar("train/noise_sigma", float(agent.noise.sigma), ep)
    writer.add_scalar("train/bc_weight", agent.bc_weight_now(), ep)
