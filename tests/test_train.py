"""`chase train` / `chase eval` through real UDP MAVLink: logs, checkpoints, resume, JSON summary.

The fast versions fly the kinematic lockstep peer; ``test_train_eval_sitl.py`` runs the real SITL.
"""

from __future__ import annotations

import json
import socket

import pytest

from fake_lockstep_sim import FakeLockstepSim

from agent.ddpg import DDPG
from agent.logging_utils import TRAIN_COLUMNS, read_csv
from chase.cli import main


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture()
def sim_url():
    port = _free_port()
    sim = FakeLockstepSim(port).start()
    yield f"udpin:127.0.0.1:{port}"
    sim.close()


def _train(url: str, out, episodes: int, *extra: str) -> int:
    return main(["train", "--connect", url, "--out", str(out), "--episodes", str(episodes), "--max-steps", "40",
                 "--learning-starts", "32", "--batch-size", "32", "--checkpoint-every", "2", "--no-progress", *extra])


def test_two_episodes_write_logs_and_a_loadable_checkpoint(sim_url, tmp_path) -> None:
    out = tmp_path / "run"
    assert _train(sim_url, out, 2) == 0
    cols = read_csv(out / "train.csv")
    assert tuple(cols) == TRAIN_COLUMNS and cols["episode"] == [1.0, 2.0]
    assert all(1 <= s <= 40 for s in cols["steps"])
    agent = DDPG.load(out / "checkpoint.pt", replay=True)
    assert agent.episodes == 2 and len(agent.replay) == sum(cols["steps"]) and agent.updates > 0
    assert agent.metadata["action_scale"]["forward_mps"] == 8.0
    assert list((out / "tb").glob("events.out.tfevents.*"))
    assert DDPG.load(out / "final.pt").episodes == 2


def test_resume_after_a_kill_loses_at_most_the_checkpoint_interval(sim_url, tmp_path) -> None:
    """SIGKILL a real `chase train` process mid-run, then --resume it to the end."""
    import os
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "chase", "train", "--connect", sim_url, "--out", str(out), "--episodes", "400",
           "--max-steps", "40", "--learning-starts", "32", "--batch-size", "32", "--checkpoint-every", "2",
           "--no-progress", "--no-tensorboard"]
    proc = subprocess.Popen(cmd, cwd=os.getcwd(), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 240  # a wait, not a timing: torch's import alone takes ~20 s under load
        while time.monotonic() < deadline:
            if (out / "checkpoint.pt").exists() and len(read_csv(out / "train.csv")["episode"]) >= 3:
                break
            time.sleep(0.2)
        else:
            raise AssertionError("training made no checkpoint")
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
    saved = DDPG.load(out / "checkpoint.pt").episodes
    logged = len(read_csv(out / "train.csv")["episode"])
    assert saved % 2 == 0 and 0 <= logged - saved < 2 + 1  # at most one interval (+ the one being written)
    total = logged + 2
    assert _train(sim_url, out, total, "--resume") == 0
    cols = read_csv(out / "train.csv")
    assert cols["episode"] == [float(i) for i in range(1, total + 1)]  # no gap, no duplicate
    resumed = DDPG.load(out / "checkpoint.pt", replay=True)
    assert resumed.episodes == total and len(resumed.replay) == sum(cols["steps"])
    with pytest.raises(SystemExit, match="already holds a run"):
        _train(sim_url, out, total + 1)


def test_eval_writes_the_json_summary(sim_url, tmp_path) -> None:
    assert _train(sim_url, tmp_path / "run", 1) == 0
    js = tmp_path / "eval.json"
    assert main(["eval", "--connect", sim_url, "--policy", str(tmp_path / "run" / "final.pt"), "--episodes", "3",
                 "--max-steps", "30", "--json", str(js), "--out", str(tmp_path / "ev"), "--no-progress"]) == 0
    summary = json.loads(js.read_text())
    assert summary["episodes"] == 3 and 0 <= summary["tracked"] <= 3
    for key in ("mean_in_view_fraction", "mean_centring_error", "mean_distance_m", "collisions"):
        assert key in summary
    assert len(read_csv(tmp_path / "ev" / "eval.csv")["episode"]) == 3
    assert main(["eval", "--connect", sim_url, "--policy", "pid", "--endurance", "50", "--json", str(js),
                 "--out", str(tmp_path / "en"), "--no-progress"]) == 0
    steps = read_csv(tmp_path / "en" / "endurance_steps.csv")
    assert len(steps["step"]) == json.loads(js.read_text())["endurance_steps"] >= 1


def test_demonstrations_seed_the_replay_and_the_bc_term(sim_url, tmp_path) -> None:
    """--demo-episodes fills the replay with PID episodes, BC-pretrains the actor, warms up the critic,
    and the run resumes with its demonstrations."""
    out = tmp_path / "run"
    assert _train(sim_url, out, 1, "--demo-episodes", "2", "--bc-pretrain-steps", "20", "--critic-warmup", "5",
                  "--bc-weight", "1.0", "--bc-decay-updates", "1000", "--update-every", "2", "--expert-labels") == 0
    agent = DDPG.load(out / "checkpoint.pt", replay=True)
    demos = agent.metadata["demonstrations"]
    flown = read_csv(out / "train.csv")["steps"][0]
    assert demos["demo_episodes"] == 2 and demos["demo_transitions"] > 0
    assert len(agent.demo_actions) == demos["demo_transitions"] + flown  # + the PID's labels of the flown states
    assert len(agent.replay) == demos["demo_transitions"] + flown
    assert agent.config.bc_weight == 1.0 and agent.config.update_every == 2 and 0 < agent.bc_weight_now() < 1.0
    assert _train(sim_url, out, 2, "--resume") == 0
    assert len(DDPG.load(out / "checkpoint.pt", replay=True).demo_actions) == demos["demo_transitions"] + flown
    assert not (out / "final.pt.demos.npz").exists()


def test_close_copies_add_pid_labelled_near_views_to_the_demonstrations(sim_url, tmp_path) -> None:
    """--bc-close-copies K: K more copies of the demonstration states with a box, seen nearer;
    --no-bc-q-filter reaches the agent's configuration."""
    import numpy as np

    from agent.observation import NO_BOX

    out = tmp_path / "run"
    assert _train(sim_url, out, 0, "--demo-episodes", "1", "--bc-close-copies", "2", "--bc-pretrain-steps", "5",
                  "--no-bc-q-filter") == 0
    agent = DDPG.load(out / "checkpoint.pt", replay=True)
    assert agent.config.bc_q_filter is False
    demos = agent.metadata["demonstrations"]
    recorded = demos["demo_transitions"]
    with_box = int(np.sum(agent.demo_obs[:recorded, -1, 0] != NO_BOX))
    assert 0 < demos["close_views"] <= 2 * with_box
    assert len(agent.demo_actions) == recorded + demos["close_views"]
    assert len(agent.replay) == recorded  # made-up states are labels only, never transitions
    near = agent.demo_obs[recorded:, -1]
    far = agent.demo_obs[:recorded, -1]
    assert np.median(near[:, 2] - near[:, 0]) > 1.2 * np.median(far[far[:, 0] != NO_BOX][:, 2] - far[far[:, 0] != NO_BOX][:, 0])


def test_lost_copies_add_pid_labelled_searches_to_the_demonstrations(sim_url, tmp_path) -> None:
    """--bc-lost-copies K: K more copies of the demonstration states with a box, the box lost in the
    newest steps; labelled by the PID, never added to the replay."""
    import numpy as np

    from agent.observation import NO_BOX

    out = tmp_path / "run"
    assert _train(sim_url, out, 0, "--demo-episodes", "1", "--bc-lost-copies", "1", "--bc-pretrain-steps", "5") == 0
    agent = DDPG.load(out / "checkpoint.pt", replay=True)
    demos = agent.metadata["demonstrations"]
    recorded = demos["demo_transitions"]
    with_box = int(np.sum(agent.demo_obs[:recorded, -1, 0] != NO_BOX))
    assert demos["lost_views"] == with_box and len(agent.replay) == recorded
    lost = agent.demo_obs[recorded:]
    assert np.all(lost[:, -1, 0] == NO_BOX)
    turning = (lost[:, -1, 7] - lost[:, -2, 7] + 1.0) % 2.0 - 1.0
    no_box_in_stack = np.all(lost[:, :, 0] == NO_BOX, axis=1) & (np.abs(turning) > 1e-3)
    labels = agent.demo_actions[recorded:]
    assert no_box_in_stack.any()
    assert np.all(np.sign(labels[no_box_in_stack, 3]) == np.sign(turning[no_box_in_stack]))


def test_bc_pretraining_clones_the_demonstrator_and_the_bc_weight_decays() -> None:
    import numpy as np

    from agent.ddpg import DDPGConfig

    rng = np.random.default_rng(0)
    obs = rng.uniform(-1, 1, size=(256, 5, 8)).astype(np.float32)
    acts = np.clip(obs[:, -1, :4] * 0.5, -1, 1)  # a simple demonstrator: half the newest box values
    agent = DDPG(DDPGConfig(bc_weight=2.0, bc_decay_updates=10, batch_size=32, learning_starts=32))
    assert agent.bc_weight_now() == 0.0  # no demonstrations yet
    agent.add_demonstrations(obs, acts)
    before = float(np.mean((np.stack([agent.act(o, explore=False) for o in obs[:64]]) - acts[:64]) ** 2))
    agent.pretrain_actor(300)
    after = float(np.mean((np.stack([agent.act(o, explore=False) for o in obs[:64]]) - acts[:64]) ** 2))
    assert after < 0.3 * before
    for o, a in zip(obs[:40], acts[:40]):
        agent.observe(o, a, 1.0, o, False)
    assert agent.bc_weight_now() == 2.0
    for _ in range(5):
        m = agent.update(agent.replay.sample(32))
    assert np.isfinite(m["actor_loss"]) and agent.bc_weight_now() == 1.0
    m = agent.update(agent.replay.sample(32), update_actor=False)
    assert np.isnan(m["actor_loss"]) and agent.updates == 5  # critic warm-up does not count as an update


def test_zero_episodes_with_demonstrations_writes_the_cloned_policy(sim_url, tmp_path) -> None:
    out = tmp_path / "run"
    assert _train(sim_url, out, 0, "--demo-episodes", "1", "--bc-pretrain-steps", "5") == 0
    final = DDPG.load(out / "final.pt")
    assert final.episodes == 0 and final.updates == 0 and final.metadata["demonstrations"]["demo_episodes"] == 1


def test_eval_only_takes_episode_numbers_and_ranges_and_refuses_bad_ones(capsys) -> None:
    from agent.evaluate import _episode_list

    assert _episode_list("9,26,40-42") == [8, 25, 39, 40, 41]
    assert _episode_list("3, 1-2,3") == [0, 1, 2]
    for bad in ("0", "5-3", "x", "2-y", ""):
        with pytest.raises(Exception, match="episode"):
            _episode_list(bad)
    with pytest.raises(SystemExit):
        main(["eval", "--only", "0", "--policy", "pid"])
    assert "episodes are numbered from 1" in capsys.readouterr().err
