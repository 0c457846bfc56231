"""Training's side of "nothing crashes, hangs, lies or loses work" (issue 14)."""

from __future__ import annotations

import dataclasses
import os
import signal
import subprocess
import sys
import time

import pytest
import torch

from mjnav.cli import main
from mjnav.errors import MjnavError
from mjnav.training.dqn import DQNConfig, load_checkpoint, read_scalar_log, train

TINY = dict(tier="low", max_steps=10, num_envs=2, frames_per_batch=4, batch_size=4, learning_starts=0,
            checkpoint_every=50, eval_episodes=0, collector="sync", compile=False, seed=1)
FLAGS = ["--agent", "dqn", "--tier", "low", "--episodes", "2", "--max-steps", "10", "--num-envs", "2",
         "--frames-per-batch", "4", "--eval-episodes", "0", "--collector", "sync", "--compile", "false",
         "--no-progress"]


def _one_line_error(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert err.startswith("mjnav train: error:") and "\n" not in err and "Traceback" not in err, err
    return err


@pytest.mark.parametrize("flag,value", [("--lr", "inf"), ("--lr", "nan"), ("--utd-ratio", "inf"),
                                        ("--utd-ratio", "1000"), ("--utd-ratio", "0"), ("--gamma", "nan"),
                                        ("--eps-decay", "inf"), ("--batch-size", "100000")])
def test_non_finite_or_absurd_training_numbers_are_refused(tmp_path, capsys, flag, value):
    assert main(["train", *FLAGS, "--out", str(tmp_path / "run"), flag, value]) == 2
    assert flag.lstrip("-").replace("-", "_") in _one_line_error(capsys)
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("value", ["-1", "0", "inf", "nan"])
def test_time_limit_must_be_positive_and_finite(tmp_path, capsys, value):
    assert main(["train", *FLAGS, "--out", str(tmp_path / "run"), "--time-limit", value]) == 2
    assert "--time-limit" in _one_line_error(capsys)


def test_first_episode_is_checkpointed_even_with_a_long_interval(tmp_path, monkeypatch):
    """A run killed after its first episode can resume (checkpoint_every is 50 here)."""
    from mjnav.training.dqn import loop

    saved_at = []
    real_save = loop.save_atomic

    def recording_save(obj, path):
        if path.name == "last.pt":
            saved_at.append(obj["counters"]["episodes"])
        return real_save(obj, path)

    monkeypatch.setattr(loop, "save_atomic", recording_save)
    run = train(DQNConfig(episodes=4, **TINY), out_dir=tmp_path / "run", progress=False)
    assert saved_at[0] >= 1 and saved_at[0] < 4 and saved_at[-1] == 4
    assert [s for s, _ in read_scalar_log(run, "return")] == [1, 2, 3, 4]


def test_out_on_a_run_without_checkpoint_is_refused_not_appended(tmp_path, capsys):
    run = tmp_path / "run"
    (run / "log" / "dqn" / "scalars").mkdir(parents=True)
    (run / "log" / "dqn" / "scalars" / "return.csv").write_text("1,-10.0\n")
    assert main(["train", *FLAGS, "--out", str(run)]) == 2
    assert "no checkpoint" in _one_line_error(capsys)
    assert (run / "log" / "dqn" / "scalars" / "return.csv").read_text() == "1,-10.0\n"


@pytest.mark.parametrize("flag,value", [("--tier", "high"), ("--seed", "9")])
def test_resume_refuses_a_contradicting_tier_or_seed(tmp_path, capsys, flag, value):
    run = train(DQNConfig(episodes=1, **TINY), out_dir=tmp_path / "run", progress=False)
    assert main(["train", "--resume", str(run), flag, value, "--no-progress"]) == 2
    assert flag.lstrip("-") in _one_line_error(capsys)


def test_resume_accepts_the_runs_own_tier(tmp_path):
    run = train(DQNConfig(episodes=1, **TINY), out_dir=tmp_path / "run", progress=False)
    assert main(["train", "--resume", str(run), "--tier", "low", "--episodes", "2", "--no-progress"]) == 0
    assert [s for s, _ in read_scalar_log(run, "return")] == [1, 2]


def test_resume_removes_temp_files_a_kill_9_left_and_nothing_else(tmp_path):
    run = train(DQNConfig(episodes=1, **TINY), out_dir=tmp_path / "run", progress=False)
    stale = [run / "checkpoint" / ".last.pt.k2_9xq0a", run / ".config.json.abcd1234"]
    kept = [run / "checkpoint" / ".notes", run / ".last.pt.too-long-to-be-ours"]
    for path in stale + kept:
        path.write_bytes(b"partial")
    assert main(["train", "--resume", str(run), "--episodes", "2", "--no-progress"]) == 0
    assert [p.exists() for p in stale + kept] == [False, False, True, True]


def test_resume_with_the_qlearning_agent_is_refused(tmp_path, capsys):
    run = train(DQNConfig(episodes=1, **TINY), out_dir=tmp_path / "run", progress=False)
    assert main(["train", "--agent", "qlearning", "--resume", str(run)]) == 2
    assert "DQN run" in _one_line_error(capsys)


def test_a_resumed_synchronous_run_logs_exactly_what_the_uninterrupted_run_logs(tmp_path):
    # Exact where every world is at an episode boundary at the checkpoint: one world,
    # one frame per batch. The checkpoint keeps each world's random state from before
    # its episode's reset and torch's stream; the resumed collector rebuilds the same world.
    cfg = DQNConfig(**{**TINY, "num_envs": 1, "frames_per_batch": 1, "max_steps": 12, "learning_starts": 8,
                       "episodes": 5, "seed": 5}).validate()
    whole = train(cfg, out_dir=tmp_path / "whole", progress=False)
    split = train(dataclasses.replace(cfg, episodes=2), out_dir=tmp_path / "split", progress=False)
    train(resume=split, episodes=5, progress=False)
    for name in ("return", "length", "frames", "success", "collision", "epsilon"):
        assert read_scalar_log(whole, name) == read_scalar_log(split, name), name


@pytest.mark.parametrize("collector, presses", [("sync", 1), pytest.param("async", 1, marks=pytest.mark.slow),
                                                pytest.param("async", 2, marks=pytest.mark.slow)])
def test_ctrl_c_stops_a_run_checkpointed_and_a_second_one_at_once(tmp_path, collector, presses):
    """A terminal's Ctrl-C (SIGINT to the whole process group, collector workers
    included): the first one ends the run after its batch with a checkpoint of every
    logged episode; a second one interrupts at once. Either way the run resumes with
    each episode logged once."""
    run = tmp_path / "run"
    flags = [f for f in FLAGS if f not in ("--collector", "sync")]
    proc = subprocess.Popen([sys.executable, "-m", "mjnav.cli", "train", *flags, "--episodes", "400",
                             "--max-steps", "30", "--collector", collector, "--out", str(run)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, start_new_session=True,
                            env={**os.environ, "MUJOCO_GL": "egl"})
    log = run / "log" / "dqn" / "scalars" / "return.csv"
    deadline = time.time() + 180
    while not (log.is_file() and len(log.read_text().splitlines()) >= 10):
        assert proc.poll() is None and time.time() < deadline, proc.communicate()
        time.sleep(0.1)
    for k in range(presses):
        time.sleep(0.6 * k)  # more than the half second within which two SIGINTs count as one Ctrl-C
        os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130 and err.startswith("mjnav train: interrupted") and err.count("\n") == 1, err
    logged = [s for s, _ in read_scalar_log(run, "return")]
    if presses == 1:
        assert "checkpointed; continue with mjnav train --resume" in err
        assert load_checkpoint(run / "checkpoint" / "last.pt")["counters"]["episodes"] == len(logged)
    total = len(logged) + 3
    assert main(["train", "--resume", str(run), "--episodes", str(total), "--no-progress"]) == 0
    assert [s for s, _ in read_scalar_log(run, "return")] == list(range(1, total + 1))


def test_a_full_disk_at_a_checkpoint_is_one_line_and_leaves_no_temp_file(tmp_path, capsys, monkeypatch):
    import errno
    import tempfile

    real_mkstemp = tempfile.mkstemp

    def full_for_checkpoints(*args, **kwargs):
        if str(kwargs.get("prefix", "")).startswith(".last.pt"):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real_mkstemp(*args, **kwargs)

    monkeypatch.setattr(tempfile, "mkstemp", full_for_checkpoints)
    run = tmp_path / "run"
    assert main(["train", *FLAGS, "--out", str(run)]) == 2
    err = _one_line_error(capsys)
    assert "last.pt" in err and "No space left on device" in err
    assert [p.name for p in run.rglob(".*")] == []


@pytest.mark.parametrize("layout", ["file", "under_a_file"])
def test_out_where_a_file_is_in_the_way_is_refused_before_training(tmp_path, capsys, layout):
    (tmp_path / "afile").write_text("x")
    out = tmp_path / "afile" if layout == "file" else tmp_path / "afile" / "run"
    for agent in ("dqn", "qlearning"):
        flags = FLAGS if agent == "dqn" else ["--agent", "qlearning", "--tier", "low", "--episodes", "1",
                                              "--no-progress"]
        assert main(["train", *flags, "--agent", agent, "--out", str(out)]) == 2
        assert "afile" in _one_line_error(capsys)


def test_resume_does_not_shorten_a_run(tmp_path, capsys):
    run = train(DQNConfig(episodes=2, **TINY), out_dir=tmp_path / "run", progress=False)
    assert main(["train", "--resume", str(run), "--episodes", "1", "--no-progress"]) == 2
    assert "already has 2 episodes" in _one_line_error(capsys)
    assert main(["train", "--resume", str(run), "--episodes", "2", "--no-progress"]) == 0  # nothing left to do



def test_out_on_a_folder_of_someone_elses_files_is_refused(tmp_path, capsys):
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("mine")
    assert main(["train", *FLAGS, "--out", str(tmp_path / "mine")]) == 2
    assert "not empty and holds no run" in _one_line_error(capsys)
    assert sorted(p.name for p in (tmp_path / "mine").iterdir()) == ["notes.txt"]


def test_a_run_resumes_from_its_lean_checkpoint_alone(tmp_path):
    # lean.pt is last.pt without the replay buffer: what a run keeps when its folder is
    # lost (committed, 0.8-1.8 MB). Resumed from it, the buffer refills before learning.
    import shutil

    from mjnav.training.dqn.checkpoint import LEAN_NAME, write_lean

    cfg = DQNConfig(episodes=2, **{**TINY, "learning_starts": 8})
    full = train(cfg, out_dir=tmp_path / "full", progress=False)
    lean = write_lean(full)
    assert lean == full / "checkpoint" / LEAN_NAME
    last_data, lean_data = load_checkpoint(full / "checkpoint" / "last.pt"), load_checkpoint(lean)
    assert lean_data["buffer"] is None and last_data["buffer"] is not None
    assert lean.stat().st_size < (full / "checkpoint" / "last.pt").stat().st_size
    assert lean_data["counters"] == last_data["counters"]
    assert all(torch.equal(lean_data["loss"][k], last_data["loss"][k]) for k in last_data["loss"])
    kept = tmp_path / "kept"  # what survives: config.json, the logs and lean.pt
    (kept / "checkpoint").mkdir(parents=True)
    shutil.copy(full / "config.json", kept / "config.json")
    shutil.copytree(full / "log", kept / "log")
    shutil.copy(lean, kept / "checkpoint" / LEAN_NAME)
    with pytest.raises(MjnavError, match="already holds a run"):
        train(cfg, out_dir=kept, progress=False)
    assert main(["train", "--resume", str(kept), "--episodes", "4", "--no-progress"]) == 0
    train(resume=full, episodes=4, progress=False)
    resumed, uninterrupted = (load_checkpoint(r / "checkpoint" / "last.pt") for r in (kept, full))
    assert resumed["counters"]["episodes"] == uninterrupted["counters"]["episodes"] == 4
    assert resumed["history"]["lean_resumes"] == [2] and "lean_resumes" not in uninterrupted["history"]
    # The refilled buffer holds only the frames since the resume, and learning waited for it.
    assert resumed["counters"]["updates"] < uninterrupted["counters"]["updates"]
    assert [step for step, _ in read_scalar_log(kept, "return")] == [1, 2, 3, 4]
