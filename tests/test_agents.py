"""Baselines complete episodes on every tier; the registry loads agents and rejects bad ones."""

import json

import numpy as np
import pytest
import torch
from tensordict import TensorDict

import mjnav
from mjnav.agents import qlearning
from mjnav.agents.dqn import WEIGHTS_FORMAT, make_q_network
from mjnav.errors import MjnavError
from mjnav.agents.registry import SHIPPED_AGENTS, load_agent
from mjnav.eval.episodes import validation_seeds
from mjnav.eval.rollout import run_episode
from mjnav.tasks.spaces import OUTCOMES
from mjnav.training.qlearning import train as train_qlearning

TIERS = tuple(mjnav.TIERS)
BASELINES = ("astar", "reactive", "qlearning")
EMPTY = dict(n_static=0, n_moving=0, n_debris_patches=0, n_passages=0, n_chicanes=0)


@pytest.mark.parametrize("tier", TIERS)
def test_each_baseline_completes_an_episode(tier):
    env = mjnav.make_env(tier, world_seeds=validation_seeds(tier, 1))
    for name in BASELINES:
        record = run_episode(env, load_agent(name, tier), name)
        assert record.outcome in OUTCOMES
        assert 1 <= record.steps <= env.task.spec.max_steps
        assert record.agent == name and record.tier == tier


def test_astar_reaches_the_goal_in_an_empty_world():
    env = mjnav.make_env("low-v1", world_seeds=[5], **EMPTY)
    record = run_episode(env, load_agent("astar", "low-v1"), "astar")
    assert record.outcome == "success"
    assert record.path_length < 1.3 * record.shortest_path_length


def test_agents_are_deterministic():
    env = mjnav.make_env("medium-v1", world_seeds=validation_seeds("medium-v1", 1))
    for name in BASELINES:
        a = run_episode(env, load_agent(name, "medium-v1"), name)
        b = run_episode(env, load_agent(name, "medium-v1"), name)
        assert a == b


def test_shipped_agents_and_unknown_names():
    assert set(SHIPPED_AGENTS) == {"astar", "reactive", "qlearning", "dqn-paper", "dqn", "astar-oracle"}
    with pytest.raises(MjnavError, match="unknown agent 'nope'"):
        load_agent("nope", "low-v1")
    with pytest.raises(MjnavError):
        load_agent("", "low-v1")


def test_dqn_loads_or_says_weights_are_missing():
    try:
        policy = load_agent("dqn", "low-v1")
    except MjnavError as e:
        assert "DQN weights are not available" in str(e)
    else:
        assert callable(policy)


def test_broken_plugins_give_clear_errors(tmp_path):
    with pytest.raises(MjnavError, match="does not import"):
        load_agent("no_such_package.agent:make_policy", "low-v1")
    with pytest.raises(MjnavError, match="has no callable 'missing'"):
        load_agent("examples.my_agent:missing", "low-v1")
    with pytest.raises(MjnavError, match="package.module:factory"):
        load_agent("examples.my_agent:", "low-v1")
    bad = tmp_path / "bad_agent.py"
    bad.write_text("def make_policy():\n    return lambda td: td\n")
    policy = load_agent(f"{bad}:make_policy", "low-v1")
    env = mjnav.make_env("low-v1", world_seeds=validation_seeds("low-v1", 1))
    with pytest.raises(MjnavError, match="wrote no 'action'"):
        run_episode(env, policy, "bad")


def test_plugin_example_runs():
    policy = load_agent("examples.my_agent:make_policy", "low-v1")
    env = mjnav.make_env("low-v1", world_seeds=validation_seeds("low-v1", 1))
    record = run_episode(env, policy, "examples.my_agent:make_policy")
    assert record.outcome in OUTCOMES


def test_qlearning_discretisation_covers_the_table():
    rng = np.random.default_rng(0)
    states = rng.uniform(-1, 1, size=(2000, 12))
    states[:, :8] = rng.uniform(0, 0.3, size=(2000, 8))  # 0-1.8 m: every range bin
    idx = [qlearning.discretise(s) for s in states]
    assert min(idx) >= 0 and max(idx) < qlearning.n_states()
    assert len(set(idx)) > qlearning.n_states() // 3


def test_qlearning_train_writes_a_loadable_table(tmp_path):
    path = train_qlearning("low", 2, seed=3, out_dir=tmp_path, progress=False)
    assert path == tmp_path / "qlearning_low.npz"
    note = json.loads((tmp_path / "qlearning_low.json").read_text())
    assert note["episodes"] == 2 and "command" in note
    policy = qlearning.load_table(path)
    td = TensorDict({"observation": torch.zeros(12)}, batch_size=[])
    assert 0 <= int(policy(td)["action"]) < 4
    with pytest.raises(MjnavError):
        train_qlearning("extreme", 2, seed=0, out_dir=tmp_path, progress=False)


def test_shipped_qlearning_table_and_note():
    path = qlearning.table_path("high-v1")
    assert path.is_file()
    note = json.loads(path.with_suffix(".json").read_text())
    assert note["wall_time_s"] <= 8 * 60 and "command" in note


def test_dqn_at_a_weights_file_loads_that_policy(tmp_path):
    path = tmp_path / "best.pt"
    torch.save({"format": WEIGHTS_FORMAT, "hidden": [8], "q_network": make_q_network((8,)).state_dict()}, path)
    policy = load_agent(f"dqn@{path}", "low-v1")
    env = mjnav.make_env("low-v1", world_seeds=validation_seeds("low-v1", 1))
    assert run_episode(env, policy, "dqn@").steps > 0
    with pytest.raises(MjnavError, match="DQN weights not found"):
        load_agent(f"dqn@{tmp_path / 'missing.pt'}", "low-v1")
