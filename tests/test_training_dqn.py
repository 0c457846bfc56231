"""The seams of mjnav.training.dqn: checkpoints, logs, curve, per-episode SPL,
validation, a tiny run and its resume, and the one-tier refusal of `--tier all`."""

from __future__ import annotations

import json
import math
from collections import Counter

import matplotlib
import pytest
import torch
from tensordict import TensorDict

from mjnav.agents import dqn as policy_module
from mjnav.agents.contract import agent_observations
from mjnav.cli import main
from mjnav.errors import MjnavError
from mjnav.eval.episodes import validation_seeds
from mjnav.eval.metrics import spl, success_rate
from mjnav.eval.rollout import run_episode
from mjnav.envs.dm import make_env
from mjnav.sim.tiers import get_tier
from mjnav.training.dqn import (CHECKPOINT_FORMAT, DQNConfig, load_checkpoint, moving_average, plot_curve,
                                read_scalar_log, train)
from mjnav.training.dqn.bookkeeping import episode_row
from mjnav.training.dqn.checkpoint import save_atomic
from mjnav.training.dqn.logs import truncate_scalar_logs
from mjnav.training.dqn.validation import Validator

# Episodes of 10 steps on 2 worlds, learning from the first mini-batch: a run of seconds.
TINY = dict(tier="low", max_steps=10, num_envs=2, frames_per_batch=4, batch_size=4, learning_starts=0,
            checkpoint_every=1, eval_episodes=0, collector="sync", compile=False)


def _names(folder):
    return sorted(p.name for p in folder.iterdir())


def test_checkpoint_round_trip_leaves_no_temp_file(tmp_path):
    path = tmp_path / "checkpoint" / "last.pt"
    save_atomic({"format": CHECKPOINT_FORMAT, "blob": torch.arange(5)}, path)
    save_atomic({"format": CHECKPOINT_FORMAT, "blob": torch.arange(3)}, path)  # replaces it
    assert _names(path.parent) == ["last.pt"]
    assert torch.equal(load_checkpoint(path)["blob"], torch.arange(3))
    with pytest.raises(MjnavError, match="is a directory"):
        load_checkpoint(tmp_path)
    with pytest.raises(MjnavError, match="no checkpoint at"):
        load_checkpoint(tmp_path / "missing.pt")
    with pytest.raises(MjnavError, match="is not a mjnav-dqn-weights-v1 file"):
        load_checkpoint(path, expected_format=policy_module.WEIGHTS_FORMAT)


def test_truncate_scalar_logs_keeps_rows_up_to_the_checkpoint(tmp_path):
    scalars = tmp_path / "log" / "dqn" / "scalars"
    scalars.mkdir(parents=True)
    (scalars / "return.csv").write_text("1,0.5\n2,-1.0\n3,2.0\n4,7.0\n5,")  # a half-written last line
    truncate_scalar_logs(tmp_path / "log", 3)
    assert read_scalar_log(tmp_path, "return") == [(1, 0.5), (2, -1.0), (3, 2.0)]
    assert _names(scalars) == ["return.csv"]
    truncate_scalar_logs(tmp_path / "nowhere", 3)  # no log yet: nothing to do


def test_plot_curve_writes_a_png_atomically_without_changing_the_backend(tmp_path):
    backend = matplotlib.get_backend()
    history = {"returns": [float(i % 7) for i in range(30)],
               "validation": [{"episode": 10, "tiers": {"low": (0.5, 0.4)}},
                              {"episode": 20, "tiers": {"low": (1.0, 0.9), "high": (0.0, 0.0)}}]}
    path = plot_curve(history, tmp_path / "curve.png", title="t")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert _names(tmp_path) == ["curve.png"]
    assert matplotlib.get_backend() == backend
    assert moving_average([1, 2, 3, 4], window=2).tolist() == [1.0, 1.5, 2.5, 3.5]
    assert moving_average([]).size == 0


def _batch_next(success, collision, path_length, shortest):
    flag = lambda v: torch.tensor([[[v]]])  # noqa: E731  (world, time, 1)
    return TensorDict({"success": flag(success), "collision": flag(collision), "tipped": flag(False),
                       "path_length": flag(path_length), "shortest_path_length": flag(shortest)},
                      batch_size=[1, 1])


def test_episode_row_scores_spl_with_the_eval_metrics():
    spec = get_tier("low")
    row = episode_row(_batch_next(True, False, 12.5, 10.0), 0, 0, spec, 150.0, 40)
    assert row["spl"] == pytest.approx(10.0 / 12.5)
    assert (row["return"], row["length"], row["success"], row["timeout"]) == (150.0, 40, True, False)
    crash = episode_row(_batch_next(False, True, 3.0, 10.0), 0, 0, spec, -100.0, 5)
    assert crash["spl"] == 0.0 and crash["collision"] and not crash["timeout"]
    assert episode_row(_batch_next(False, False, 3.0, 10.0), 0, 0, spec, 0.0, 500)["timeout"]


def test_validator_scores_like_the_benchmark():
    actor = policy_module.load_policy("low")
    actor.train()
    blocks = agent_observations(actor, "dqn")  # what the shipped weights read, as the bench builds it
    results = Validator(["low"], 1, blocks).run(actor)
    assert actor.training, "the actor's mode is restored"
    env = make_env("low", seed=0, world_seeds=validation_seeds("low", 1), perception=blocks)
    records = [run_episode(env, policy_module.load_policy("low"), "dqn")]
    assert results == {"low": (success_rate(records) / 100.0, spl(records))}
    validator = Validator(["low"], 2, blocks)
    validator.run(actor)
    env = make_env("low", seed=0, world_seeds=validation_seeds("low", 2), perception=blocks)
    more = [run_episode(env, policy_module.load_policy("low"), "dqn") for _ in range(2)]
    assert validator.outcomes == {"low": dict(Counter(r.outcome for r in more))}


def test_tiny_run_is_reproducible_and_resumes(tmp_path):
    a = train(DQNConfig(episodes=2, seed=7, **TINY), out_dir=tmp_path / "a", progress=False)
    b = train(DQNConfig(episodes=2, seed=7, **TINY), out_dir=tmp_path / "b", progress=False)
    qa, qb = (load_checkpoint(r / "checkpoint" / "last.pt")["loss"] for r in (a, b))
    assert qa.keys() == qb.keys() and all(torch.equal(qa[k], qb[k]) for k in qa)
    assert read_scalar_log(a, "return") == read_scalar_log(b, "return")
    assert json.loads((a / "config.json").read_text()) == DQNConfig(episodes=2, seed=7, **TINY).to_dict()
    with pytest.raises(MjnavError, match="already holds a run"):
        train(DQNConfig(episodes=2, seed=7, **TINY), out_dir=a, progress=False)
    train(resume=a, episodes=4, progress=False)
    assert [step for step, _ in read_scalar_log(a, "return")] == [1, 2, 3, 4]
    ckpt = load_checkpoint(a / "checkpoint" / "last.pt")
    assert ckpt["counters"]["episodes"] == 4 and ckpt["config"]["episodes"] == 4
    summary = json.loads((a / "summary.json").read_text())
    assert summary["episodes"] == 4 and summary["best_mean_val_spl"] is None
    assert math.isfinite(summary["final_return_mean100"])
    assert not [p for p in a.rglob("*") if p.name.startswith(".")], "no temp file is left behind"


def test_cli_dqn_tier_all_trains_on_the_tier_mixture(tmp_path):
    run = tmp_path / "run"
    assert main(["train", "--agent", "dqn", "--tier", "all", "--episodes", "2", "--max-steps", "10", "--num-envs", "3",
                 "--frames-per-batch", "3", "--learning-starts", "0", "--batch-size", "4", "--eval-episodes", "0",
                 "--collector", "sync", "--compile", "false", "--out", str(run), "--no-progress"]) == 0
    assert json.loads((run / "config.json").read_text())["tier"] == "all"
    assert [s for s, _ in read_scalar_log(run, "return")] == [1, 2]
