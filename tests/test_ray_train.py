"""DQN training with ``--collector ray``: TorchRL's RayCollector over several Ray
actors feeding the one learner (issue 13, item 2).

The tests that need Ray skip without it (``pip install "mjnav[ray]"``); the
one-line error of a missing Ray runs everywhere.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest
import torch

from mjnav.agents.dqn import q_network_of
from mjnav.cli import main
from mjnav.training.dqn import DQNConfig, load_checkpoint, read_scalar_log, train
from mjnav.training.dqn.factories import make_collector, make_parts, make_ray_env_factories, ray_world_seed

TINY = dict(tier="low", max_steps=10, num_envs=2, frames_per_batch=4, batch_size=4, learning_starts=0,
            checkpoint_every=1, eval_episodes=0, collector="ray", collectors=2, compile=False, seed=2)
FLAGS = ["train", "--agent", "dqn", "--tier", "low", "--max-steps", "10", "--num-envs", "2",
         "--frames-per-batch", "4", "--eval-episodes", "0", "--compile", "false", "--no-progress"]


@pytest.fixture(scope="module")
def ray_runtime():
    """A local Ray runtime of two CPUs for the in-process tests (left to the trainer to respect)."""
    ray = pytest.importorskip("ray")
    started = not ray.is_initialized()
    if started:
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, logging_level="error")
    yield ray
    if started:
        ray.shutdown()


def _steps(run, name="return"):
    return [step for step, _ in read_scalar_log(run, name)]


def _one_line_error(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert err.startswith("mjnav train: error:") and "\n" not in err and "Traceback" not in err, err
    return err


# ---- no Ray needed -------------------------------------------------------------------
def test_without_ray_the_ray_collector_is_a_one_line_error(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` now raises ImportError
    assert main([*FLAGS, "--collector", "ray", "--collectors", "2", "--out", str(tmp_path / "run")]) == 2
    assert 'pip install "mjnav[ray]"' in _one_line_error(capsys)
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("flags,message", [
    (["--collector", "ray", "--collectors", "0"], "collectors must be an integer >= 1"),
    (["--collector", "async", "--collectors", "2"], "collector=ray only"),
    (["--collector", "ray", "--collectors", "3"], "multiple of collectors"),  # 2 worlds over 3 actors
])
def test_collectors_flag_is_checked(tmp_path, capsys, flags, message):
    assert main([*FLAGS, *flags, "--out", str(tmp_path / "run")]) == 2
    assert message in _one_line_error(capsys)


def test_each_ray_collector_has_its_own_worlds_and_fresh_ones_on_resume():
    cfg = DQNConfig(**{**TINY, "tier": "all", "num_envs": 6, "collectors": 3})
    seeds = {(frames, k): ray_world_seed(cfg, frames, k) for frames in (0, 640) for k in range(3)}
    assert len(set(seeds.values())) == 6
    assert ray_world_seed(cfg, 640, 1) == seeds[640, 1]
    # Collector k steps worlds 2k, 2k+1 of the run: the tiers of the mixture keep their places.
    factories = make_ray_env_factories(cfg, frames=0)
    assert [f.args[0] for f in factories] == [("low", "medium"), ("high", "low"), ("medium", "high")]
    assert [f.args[1] for f in factories] == [seeds[0, k] for k in range(3)]


# ---- with Ray ------------------------------------------------------------------------
def test_ray_actors_act_with_the_pushed_weights_and_epsilon(ray_runtime):
    cfg = DQNConfig(**{**TINY, "frames_per_batch": 16}).validate()
    parts = make_parts(cfg)
    collector = make_collector(cfg, parts)
    try:
        batches = iter(collector)
        assert next(batches).reshape(cfg.num_envs, -1).shape == (2, 8)  # (world, time): one actor each
        last = list(q_network_of(parts.actor).parameters())
        with torch.no_grad():
            for p in last:
                p.zero_()
            last[-1].copy_(torch.tensor([0.0, 0.0, 1.0, 0.0]))  # greedy action: 2, whatever the state
        parts.exploration.eps.fill_(0.0)
        collector.update_policy_weights_()
        assert (next(batches)["action"] == 2).all()
        parts.exploration.eps.fill_(1.0)
        collector.update_policy_weights_()
        actions = next(batches).reshape(cfg.num_envs, -1)["action"]
        assert not (actions == 2).all()  # 16 random actions: all 2 with chance 4**-16
        assert not torch.equal(actions[0], actions[1])  # the two actors draw their own exploration
    finally:
        collector.shutdown()
    assert ray_runtime.is_initialized()  # the caller's runtime is left running


def test_ray_training_logs_every_episode_once_and_resumes(ray_runtime, tmp_path):
    run = train(DQNConfig(**TINY, episodes=3), out_dir=tmp_path / "run", progress=False)
    assert _steps(run) == [1, 2, 3]
    summary = json.loads((run / "summary.json").read_text())
    assert summary["collector"] == "ray" and summary["updates"] > 0 and summary["env_sim_s"] is None
    ckpt = load_checkpoint(run / "checkpoint" / "last.pt")
    assert ckpt["counters"]["episodes"] == 3 and ckpt["config"]["collectors"] == 2 and len(ckpt["buffer"]) > 0
    train(resume=run, episodes=5, progress=False)
    assert _steps(run) == [1, 2, 3, 4, 5]
    for name in ("success", "epsilon", "frames", "length"):
        assert _steps(run, name) == [1, 2, 3, 4, 5], name
    assert ray_runtime.is_initialized()


@pytest.mark.slow
def test_ray_run_killed_after_a_checkpoint_resumes_without_gaps_or_duplicates(tmp_path):
    """SIGKILL the trainer (and so its Ray runtime) once the log has run past the
    last checkpoint; ``--resume`` drops those episodes and logs 1..N once each."""
    pytest.importorskip("ray")
    run, episodes = tmp_path / "run", 12
    cmd = [sys.executable, "-m", "mjnav.cli", *FLAGS, "--episodes", str(episodes), "--seed", "4",
           "--out", str(run), "--checkpoint-every", "3", "--learning-starts", "16", "--max-steps", "20",
           "--collector", "ray", "--collectors", "2"]
    proc = subprocess.Popen(cmd, env={**os.environ, "MUJOCO_GL": "egl"},
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    ckpt_path, log_path = run / "checkpoint" / "last.pt", run / "log" / "dqn" / "scalars" / "return.csv"
    deadline, killed_with_extra = time.time() + 150, False
    try:
        while time.time() < deadline and proc.poll() is None:
            if ckpt_path.is_file() and log_path.is_file():
                saved = load_checkpoint(ckpt_path)["counters"]["episodes"]
                if 3 <= saved < episodes - 3 and len(log_path.read_text().splitlines()) > saved:
                    killed_with_extra = True
                    break
            time.sleep(0.05)
        assert proc.poll() is None, "trainer finished before it could be killed; make the run longer"
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        if proc.poll() is None:
            os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    assert killed_with_extra
    saved = load_checkpoint(ckpt_path)["counters"]["episodes"]
    before = read_scalar_log(run, "return")
    # Usually the log is ahead of the checkpoint here (episodes to drop on resume); a
    # checkpoint written between the check above and the kill can catch it up, which
    # leaves nothing to drop but must resume just as cleanly.
    assert len(before) >= saved
    assert main(["train", "--resume", str(run), "--no-progress"]) == 0
    after = read_scalar_log(run, "return")
    assert [s for s, _ in after] == list(range(1, episodes + 1))
    assert after[:saved] == before[:saved]  # episodes up to the checkpoint are kept as first logged
    for name in ("epsilon", "frames", "length"):
        assert _steps(run, name) == list(range(1, episodes + 1)), name
    assert load_checkpoint(ckpt_path)["counters"]["episodes"] == episodes
