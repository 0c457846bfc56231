"""Tabular Q-learning training (mjnav.training.qlearning) and its one command line, `mjnav train --agent qlearning`."""

from __future__ import annotations

import json

import pytest
import torch
from tensordict import TensorDict

from mjnav.agents import qlearning as policy_module
from mjnav.cli import main
from mjnav.envs.dm import make_env
from mjnav.errors import MjnavError
from mjnav.training import qlearning


def test_train_writes_a_loadable_table(tmp_path):
    path = qlearning.train("low", 2, seed=3, out_dir=tmp_path, progress=False)
    assert path == tmp_path / "qlearning_low.npz"
    note = json.loads((tmp_path / "qlearning_low.json").read_text())
    assert note["episodes"] == 2 and note["tier"] == "low"
    assert note["command"] == f"mjnav train --agent qlearning --tier low --episodes 2 --seed 3 --out {tmp_path}"
    policy = policy_module.load_table(path)
    assert 0 <= int(policy(TensorDict({"observation": torch.zeros(12)}, batch_size=[]))["action"]) < 4
    with pytest.raises(MjnavError, match="unknown tier"):
        qlearning.train("extreme", 2, seed=0, out_dir=tmp_path, progress=False)
    with pytest.raises(MjnavError, match="positive integer"):
        qlearning.train("low", 0, seed=0, out_dir=tmp_path, progress=False)


def test_cli_tier_all_cycles_the_three_tiers_and_writes_atomically(tmp_path, monkeypatch, capsys):
    built = []

    def spy(tier, **kwargs):
        built.append(tier)
        return make_env(tier, **kwargs)

    monkeypatch.setattr(qlearning, "make_env", spy)
    out = tmp_path / "weights"
    assert main(["train", "--agent", "qlearning", "--tier", "all", "--episodes", "3", "--seed", "0",
                 "--out", str(out), "--no-progress"]) == 0
    assert built == ["low", "medium", "high"]
    # Table and note only: no temp file of the atomic writes is left behind.
    assert sorted(p.name for p in out.iterdir()) == ["qlearning_all.json", "qlearning_all.npz"]
    note = json.loads((out / "qlearning_all.json").read_text())
    assert note["command"] == f"mjnav train --agent qlearning --tier all --episodes 3 --seed 0 --out {out}"
    assert note["tier"] == "all" and note["episodes"] == 3 and sum(note["outcomes"].values()) == 3
    assert policy_module.load_table(out / "qlearning_all.npz").table.any()
    assert "qlearning: trained" in capsys.readouterr().out


def test_cli_refuses_dqn_only_flags(capsys):
    assert main(["train", "--agent", "qlearning", "--lr", "0.1", "--no-progress"]) == 2
    assert "apply to --agent dqn only" in capsys.readouterr().err


def test_the_policy_module_has_no_trainer():
    # One command line (`mjnav train`); the agents layer never imports training.
    assert not hasattr(policy_module, "train") and not hasattr(policy_module, "main")
