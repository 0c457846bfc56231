"""The lean learner and the collection modes of the DQN trainer."""

from __future__ import annotations

import json
import os

import pytest
import torch

from mjnav.cli import main
from mjnav.errors import MjnavError
from mjnav.tools.perf_train import _filled_parts
from mjnav.training.dqn import DQNConfig, read_scalar_log, train
from mjnav.training.dqn.factories import collector_world_seed

SMALL = dict(tier="low", num_envs=1, batch_size=8, collector="sync", compile=False)


def test_learner_samples_uniformly_from_the_filled_storage():
    parts = _filled_parts(DQNConfig(**SMALL).validate(), 50)
    torch.manual_seed(0)
    seen = torch.cat([parts.learner.sample()["observation"] for _ in range(200)])
    stored = parts.buffer.storage[:50]["observation"]
    rows = {tuple(r.tolist()) for r in seen}
    assert rows <= {tuple(r.tolist()) for r in stored} and len(rows) > 40
    assert parts.learner.sample().batch_size == torch.Size([8])


def test_learner_update_is_dqn_loss_then_adam_then_target_update():
    cfg = DQNConfig(**SMALL, target_update_interval=2).validate()
    parts = _filled_parts(cfg, 64)
    params = [p.detach().clone() for p in parts.loss.value_network_params.values(True, True)]
    torch.manual_seed(1)
    batch = parts.learner.sample()
    expected = parts.loss(batch)["loss"].detach()
    torch.manual_seed(1)
    loss = parts.learner.update()
    assert torch.equal(loss, expected)  # the same batch, the same DQNLoss
    after = list(parts.loss.value_network_params.values(True, True))
    assert any(not torch.equal(a, b) for a, b in zip(params, after))  # Adam stepped
    targets = list(parts.loss.target_value_network_params.values(True, True))
    assert any(not torch.equal(a, t) for a, t in zip(after, targets))  # not copied yet (interval 2)
    parts.learner.update()
    targets = list(parts.loss.target_value_network_params.values(True, True))
    assert any(not torch.equal(a, t) for a, t in zip(after, targets))
    parts.learner.update()  # HardUpdate copies when its counter reaches the interval: on the 3rd step
    targets = list(parts.loss.target_value_network_params.values(True, True))
    online = list(parts.loss.value_network_params.values(True, True))
    assert all(torch.equal(a, t) for a, t in zip(online, targets))  


@pytest.mark.slow
def test_compiled_loss_equals_the_eager_loss():
    eager = _filled_parts(DQNConfig(**SMALL).validate(), 64)
    compiled = _filled_parts(DQNConfig(**{**SMALL, "compile": True}).validate(), 64)
    compiled.loss.load_state_dict(eager.loss.state_dict())
    torch.manual_seed(3)
    a = eager.learner.update()
    torch.manual_seed(3)
    b = compiled.learner.update()
    assert torch.allclose(a, b, rtol=1e-5, atol=1e-6)


def test_config_checks_collector_and_compile():
    with pytest.raises(MjnavError, match="collector"):
        DQNConfig(collector="bogus").validate()
    with pytest.raises(MjnavError, match="compile"):
        DQNConfig(compile="yes").validate()


def test_boolean_flags_parse_true_and_false(tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_info:  # argparse's usage error, exit status 2
        main(["train", "--agent", "dqn", "--tier", "low", "--compile", "maybe", "--out", str(tmp_path / "r")])
    assert exit_info.value.code == 2
    assert "expected true or false" in capsys.readouterr().err


def test_async_worlds_start_on_the_runs_seed_and_a_fresh_stream_on_resume():
    cfg = DQNConfig(seed=5)
    assert collector_world_seed(cfg, 0) == 5
    assert collector_world_seed(cfg, 640) != collector_world_seed(cfg, 1280) != 5
    assert collector_world_seed(cfg, 640) == collector_world_seed(cfg, 640)


def test_async_training_logs_every_episode_once_and_resumes(tmp_path):
    cfg = DQNConfig(tier="low", max_steps=10, num_envs=2, frames_per_batch=4, batch_size=4, learning_starts=0,
                    checkpoint_every=1, eval_episodes=0, collector="async", compile=False, episodes=3, seed=2)
    run = train(cfg, out_dir=tmp_path / "run", progress=False)
    assert [s for s, _ in read_scalar_log(run, "return")] == [1, 2, 3]
    summary = json.loads((run / "summary.json").read_text())
    assert summary["collector"] == "async" and summary["updates"] > 0 and summary["env_sim_s"] is None
    train(resume=run, episodes=5, progress=False)
    assert [s for s, _ in read_scalar_log(run, "return")] == [1, 2, 3, 4, 5]
    assert not [p for p in os.listdir(run / "checkpoint") if p.endswith(".tmp") or p.startswith(".")]


def test_publish_ships_best_weights_with_provenance(tmp_path):
    from mjnav.agents.dqn import policy_from_weights
    from mjnav.training.dqn.publish import publish_weights

    cfg = DQNConfig(tier="low", max_steps=10, num_envs=2, frames_per_batch=4, batch_size=4, learning_starts=0,
                    checkpoint_every=1, eval_every=2, eval_episodes=1, eval_tiers=("low",), collector="sync",
                    compile=False, episodes=2, seed=3)
    run = train(cfg, out_dir=tmp_path / "run", progress=False)
    record_path = publish_weights(run, command="mjnav train ...", dest_dir=tmp_path / "weights")
    record = json.loads(record_path.read_text())
    for key in ("command", "seed", "config", "wall_time_s", "machine", "episodes", "frames", "updates", "tiers"):
        assert key in record, key
    assert record["tiers"] == {"low": "dqn_low.pt", "medium": "dqn_low.pt", "high": "dqn_low.pt"}
    policy_from_weights(tmp_path / "weights" / "dqn_low.pt")


def test_resuming_a_finished_run_changes_nothing(tmp_path):
    cfg = DQNConfig(tier="low", max_steps=10, num_envs=2, frames_per_batch=4, batch_size=4, learning_starts=0,
                    checkpoint_every=1, eval_episodes=0, collector="sync", compile=False, episodes=2, seed=4)
    run = train(cfg, out_dir=tmp_path / "run", progress=False)
    before = {p: p.read_bytes() for p in run.rglob("*") if p.is_file()}
    assert train(resume=run, progress=False) == run
    assert {p: p.read_bytes() for p in run.rglob("*") if p.is_file()} == before
