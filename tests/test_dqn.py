"""The paper's DQN: configuration, training CLI, checkpoints, resume, shipped weights.

The policy side is :mod:`mjnav.agents.dqn`; training is :mod:`mjnav.training.dqn`."""

from __future__ import annotations

import dataclasses
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
from tensordict import TensorDict
from torch import nn

from mjnav.agents import dqn
from mjnav.cli import main
from mjnav.errors import MjnavError
from mjnav.eval.episodes import validation_seeds
from mjnav.training import dqn as training

# A run small enough for CI: short episodes, tiny validation, frequent checkpoints.
SMOKE_FLAGS = ["--max-steps", "30", "--num-envs", "2", "--frames-per-batch", "4", "--learning-starts", "64",
               "--eval-every", "4", "--eval-episodes", "1", "--eval-tiers", "low", "--checkpoint-every", "2",
               "--compile", "false", "--no-progress"]


def _steps(run_dir, name="return"):
    return [step for step, _ in training.read_scalar_log(run_dir, name)]


# ---- configuration ---------------------------------------------------------------
def test_config_defaults_are_table_1():
    cfg = training.DQNConfig()
    assert (cfg.lr, cfg.gamma, cfg.batch_size, cfg.buffer_size) == (1e-3, 0.95, 64, 50_000)
    assert (cfg.episodes, cfg.max_steps, cfg.hidden) == (2000, 500, (128, 64, 32))
    assert (cfg.eps_init, cfg.eps_end, cfg.eps_decay, cfg.target_update_interval) == (1.0, 0.05, 0.995, 500)


def test_every_config_field_has_a_docstring_and_a_flag():
    import argparse

    from mjnav.commands import train as train_cmd

    docs = training.config_field_docs()
    names = [f.name for f in dataclasses.fields(training.DQNConfig)]
    assert set(docs) == set(names)
    table1 = {"episodes", "max_steps", "lr", "gamma", "batch_size", "buffer_size", "hidden", "eps_init",
              "eps_end", "eps_decay"}
    assert all("Table 1" in docs[n] for n in names), "each field says whether Table 1 gives it"
    assert all("paper Table 1:" in docs[n] for n in table1)
    parser = argparse.ArgumentParser()
    train_cmd.add_parser(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["train", "--tier", "low", "--seed", "3", "--episodes", "7", "--lr", "0.01",
                              "--hidden", "16", "8", "--eval-tiers", "low", "--utd-ratio", "0.5",
                              "--logger", "csv", "--num-envs", "4", "--frames-per-batch", "8"])
    cfg = train_cmd._dqn_config(args)
    assert (cfg.tier, cfg.seed, cfg.episodes, cfg.lr, cfg.hidden, cfg.eval_tiers, cfg.utd_ratio) == \
        ("low", 3, 7, 0.01, (16, 8), ("low",), 0.5)
    flags = {a.dest for a in parser._subparsers._group_actions[0].choices["train"]._actions}
    assert {f"cfg_{n}" for n in names if n not in ("tier", "seed", "episodes")} <= flags


def test_epsilon_schedule_per_episode():
    cfg = training.DQNConfig()
    assert training.epsilon_after(0, cfg) == 1.0
    assert training.epsilon_after(1, cfg) == pytest.approx(0.995)
    assert training.epsilon_after(100, cfg) == pytest.approx(0.995 ** 100)
    assert training.epsilon_after(2000, cfg) == 0.05


def test_q_network_is_12_128_64_32_4_relu():
    net = dqn.make_q_network()
    linears = [m for m in net.modules() if isinstance(m, nn.Linear)]
    assert [(m.in_features, m.out_features) for m in linears] == [(12, 128), (128, 64), (64, 32), (32, 4)]
    assert sum(isinstance(m, nn.ReLU) for m in net.modules()) == 3


def test_config_validation():
    with pytest.raises(MjnavError, match="multiple of"):
        training.DQNConfig(num_envs=3, frames_per_batch=4).validate()
    with pytest.raises(MjnavError, match="unknown tier"):
        training.DQNConfig(eval_tiers=("moon",)).validate()
    with pytest.raises(MjnavError, match="eps"):
        training.DQNConfig(eps_end=0.5, eps_init=0.1).validate()


# ---- bad inputs through the CLI ----------------------------------------------------
def test_unknown_agent(capsys):
    assert main(["train", "--agent", "ppo"]) == 2
    assert "unknown agent 'ppo'" in capsys.readouterr().err


def test_bad_tier(capsys):
    assert main(["train", "--tier", "moon", "--no-progress"]) == 2
    assert "unknown tier" in capsys.readouterr().err


def test_resume_missing_checkpoint(tmp_path, capsys):
    assert main(["train", "--resume", str(tmp_path / "nowhere"), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "no checkpoint at" in err and "Traceback" not in err


@pytest.mark.parametrize("content", [b"", b"not a checkpoint", None], ids=["empty", "garbage", "truncated"])
def test_resume_corrupt_checkpoint(tmp_path, capsys, content):
    ckpt = tmp_path / "run" / "checkpoint" / "last.pt"
    ckpt.parent.mkdir(parents=True)
    if content is None:  # a real torch file cut in half
        torch.save({"format": training.CHECKPOINT_FORMAT, "blob": torch.zeros(10000)}, ckpt)
        data = ckpt.read_bytes()
        ckpt.write_bytes(data[: len(data) // 2])
    else:
        ckpt.write_bytes(content)
    assert main(["train", "--resume", str(tmp_path / "run"), "--no-progress"]) == 2
    assert "truncated or corrupt" in capsys.readouterr().err


def test_resume_mismatched_checkpoint(tmp_path, capsys):
    ckpt = tmp_path / "run" / "checkpoint" / "last.pt"
    ckpt.parent.mkdir(parents=True)
    torch.save({"format": "someone-else"}, ckpt)
    assert main(["train", "--resume", str(tmp_path / "run"), "--no-progress"]) == 2
    assert "is not a mjnav-dqn-checkpoint-v1 file" in capsys.readouterr().err


def test_load_policy_errors(tmp_path):
    with pytest.raises(MjnavError, match="unknown tier"):
        dqn.load_policy("moon")
    with pytest.raises(MjnavError, match="not found"):
        dqn.policy_from_weights(tmp_path / "missing.pt")
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"\x00" * 10)
    with pytest.raises(MjnavError, match="corrupt"):
        dqn.policy_from_weights(bad)
    wrong = tmp_path / "wrong.pt"
    torch.save({"format": dqn.WEIGHTS_FORMAT, "hidden": [8], "q_network": dqn.make_q_network().state_dict()}, wrong)
    with pytest.raises(MjnavError, match="do not match"):
        dqn.policy_from_weights(wrong)


# ---- shipped weights ---------------------------------------------------------------
@pytest.mark.parametrize("tier", ["low", "medium", "high", "low-v1", "medium-v1", "high-v1"])
def test_shipped_weights_load_and_act(tier):
    import mjnav
    from mjnav.agents.contract import agent_observations

    policy = dqn.load_policy(tier)
    # The input the bench gives it: the env built with the blocks the weights declare.
    env = mjnav.make_torchrl_env(tier, world_seeds=validation_seeds(tier, 1), max_steps=5,
                                 perception=agent_observations(policy, "dqn"))
    out = policy(env.reset())
    assert out["action"].shape == () and 0 <= int(out["action"]) < 4
    if hasattr(policy, "reset_episode"):  # a frame-stacking policy keeps one window per episode
        policy.reset_episode({})
    batch = policy(env.observation_spec.rand((5,)))
    assert batch["action"].shape == (5,)


def test_shipped_weights_need_their_declared_blocks():
    """Weights trained on extra blocks refuse an input without them (the paper's 12 values alone)."""
    from mjnav.agents.contract import agent_observations

    policy = dqn.load_policy("medium-v1")
    assert agent_observations(policy, "dqn"), "the shipped v1 weights declare their blocks"
    with pytest.raises(Exception, match="CatTensor|expected input keys"):
        policy(TensorDict({"observation": torch.zeros(12)}, batch_size=[]))


def test_shipped_weights_drive_an_episode():
    import mjnav
    from mjnav.agents.contract import agent_observations
    from mjnav.eval.rollout import run_episode

    policy = dqn.load_policy("medium")
    env = mjnav.make_env("medium", world_seeds=[2**31 + 5_000_000], max_steps=40,
                         perception=agent_observations(policy, "dqn"))
    record = run_episode(env, policy, "dqn")
    assert record.steps <= 40 and record.outcome in ("success", "collision", "tipped", "stuck", "timeout")


@pytest.mark.parametrize("version", ["v1", "v2"])
def test_weights_record_is_complete(version):
    import json

    meta = json.loads(dqn.weights_manifest(version).read_text())
    for key in ("command", "seed", "wall_time_s", "machine", "episodes", "tiers"):
        assert key in meta, key
    # Weights live in git, not LFS, so each file stays small. v2's 256-256 network on its
    # 780 stacked inputs has 267k float32 parameters (1.07 MB); 2 MB leaves room for that
    # and catches a checkpoint with a replay buffer or an optimiser in it (hundreds of MB).
    for name in set(meta["tiers"].values()):
        path = dqn.WEIGHTS_DIR / name
        assert path.stat().st_size < 2_000_000


# ---- end to end ------------------------------------------------------------------
@pytest.mark.slow
def test_smoke_training_through_cli(tmp_path):
    run_dir = tmp_path / "run"
    assert main(["train", "--agent", "dqn", "--tier", "low", "--episodes", "8", "--seed", "1",
                 "--out", str(run_dir), *SMOKE_FLAGS]) == 0
    assert _steps(run_dir) == list(range(1, 9))
    frames = training.read_scalar_log(run_dir, "frames")[-1][1]
    assert frames >= 100
    for name in ("success", "collision", "epsilon", "spl", "val_low_sr", "val_low_spl", "val_low_stuck",
                 "val_low_collision", "val_low_tipped"):
        assert (run_dir / "log" / "dqn" / "scalars" / f"{name}.csv").is_file(), name
    eps = [v for _, v in training.read_scalar_log(run_dir, "epsilon")]
    assert eps[0] == 1.0 and eps[-1] < 1.0
    assert (run_dir / "checkpoint" / "last.pt").is_file()
    assert (run_dir / "checkpoint" / "best.pt").is_file()
    assert (run_dir / "curve.png").stat().st_size > 1000
    ckpt = training.load_checkpoint(run_dir / "checkpoint" / "last.pt")
    assert ckpt["counters"]["episodes"] == 8 and len(ckpt["buffer"]) > 0
    for check in ckpt["history"]["validation"]:  # each check's outcome counts cover its episodes
        assert sum(check["outcomes"]["low"].values()) == ckpt["config"]["eval_episodes"]
    # The best-SPL weights load as a policy.
    policy = dqn.policy_from_weights(run_dir / "checkpoint" / "best.pt")
    assert policy(TensorDict({"observation": torch.zeros(12)}, batch_size=[]))["action"].shape == ()
    # A second run into the same directory is refused, not overwritten.
    assert main(["train", "--out", str(run_dir), "--tier", "low", *SMOKE_FLAGS]) == 2


@pytest.mark.slow
@pytest.mark.parametrize("collector", ["sync", "async"])
def test_resume_after_sigkill_loses_and_duplicates_no_episode(tmp_path, collector):
    run_dir = tmp_path / "run"
    episodes = 16
    # Checkpoints every 4 episodes leave a window of 3 logged-but-not-checkpointed
    # episodes to kill in (argparse keeps the last --checkpoint-every).
    cmd = [sys.executable, "-m", "mjnav.cli", "train", "--agent", "dqn", "--tier", "low", "--episodes",
           str(episodes), "--seed", "4", "--out", str(run_dir), *SMOKE_FLAGS, "--checkpoint-every", "4",
           "--collector", collector]
    proc = subprocess.Popen(cmd, env={**os.environ, "MUJOCO_GL": "egl"},
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    ckpt_path = run_dir / "checkpoint" / "last.pt"
    log_path = run_dir / "log" / "dqn" / "scalars" / "return.csv"
    deadline = time.time() + 240
    killed_with_extra = False
    try:
        # Kill once a checkpoint exists and the log has run past it (episodes that
        # the resumed run must drop and redo), or at least after a checkpoint.
        while time.time() < deadline and proc.poll() is None:
            if ckpt_path.is_file() and log_path.is_file():
                saved = training.load_checkpoint(ckpt_path)["counters"]["episodes"]
                logged = len(log_path.read_text().splitlines())
                if 4 <= saved < episodes - 4 and logged > saved:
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
    saved = training.load_checkpoint(ckpt_path)["counters"]["episodes"]
    before = training.read_scalar_log(run_dir, "return")
    assert len(before) > saved
    assert main(["train", "--resume", str(run_dir), "--no-progress"]) == 0
    after = training.read_scalar_log(run_dir, "return")
    assert [s for s, _ in after] == list(range(1, episodes + 1))
    # Episodes up to the checkpoint are kept exactly as first logged.
    assert after[:saved] == before[:saved]
    for name in ("success", "epsilon", "frames", "length"):
        assert _steps(run_dir, name) == list(range(1, episodes + 1)), name
    eps = dict(training.read_scalar_log(run_dir, "epsilon"))
    assert eps[saved + 1] == pytest.approx(0.995 ** saved, rel=1e-5)
    assert training.load_checkpoint(ckpt_path)["counters"]["episodes"] == episodes
    assert Path(run_dir / "curve.png").is_file()


def test_corrupt_checkpoint_is_one_line_error(tmp_path, capsys):
    from mjnav.cli import main
    (tmp_path / "checkpoint").mkdir()
    (tmp_path / "checkpoint" / "last.pt").write_bytes(b"garbage")
    assert main(["train", "--agent", "dqn", "--resume", str(tmp_path)]) == 2
    err = [line for line in capsys.readouterr().err.splitlines() if "GLFW" not in line and line.strip()]
    assert len(err) == 1 and "truncated or corrupt" in err[0]
