"""Per-episode physics statistics in the records (max roll and pitch, wheel slip,
energy), the ``stuck`` outcome in the metrics, the records' JSON round trip and the
optional perception blocks in the agents' TensorDict (issue 12)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch
from tensordict import TensorDict

from mjnav.envs.dm import make_env
from mjnav.eval import bench, metrics
from mjnav.eval.records import PHYSICS_STATS, EpisodeRecord
from mjnav.eval.rollout import observation_tensordict, run_episode
from mjnav.sim.tiers import get_tier
from mjnav.tasks.spaces import FORWARD, OUTCOME_FLAGS, STOP
from mjnav.training.dqn import bookkeeping

EMPTY = dict(n_static=0, n_moving=0, n_debris_patches=0, n_passages=0, n_chicanes=0)
"""Overrides that leave nothing to run into."""
FLAT = dict(terrain_amplitude=0.0)
"""Overrides that flatten the v1 rolling hills."""


def constant(action: int):
    """A policy that always takes ``action``."""
    return lambda td: td.set("action", torch.tensor(action))


def episode(action: int, tier: str = "low-v1", steps: int = 60, **overrides) -> tuple[EpisodeRecord, dict]:
    """The record of one episode of ``constant(action)``, and the task's ``episode_stats``."""
    env = make_env(tier, world_seeds=[5], max_steps=steps, **overrides)
    record = run_episode(env, constant(action), f"constant-{action}")
    return record, env.task.episode_stats


@pytest.fixture(scope="module")
def forward_on_flat():
    return episode(FORWARD, **EMPTY, **FLAT)


@pytest.fixture(scope="module")
def stop_on_flat():
    return episode(STOP, **EMPTY, **FLAT)


def test_records_carry_the_task_episode_stats(forward_on_flat):
    record, stats = forward_on_flat
    assert set(PHYSICS_STATS) <= set(stats)
    for name in PHYSICS_STATS:
        value = getattr(record, name)
        assert isinstance(value, float) and math.isfinite(value) and value >= 0.0, (name, value)
        assert value == stats[name]


def test_driving_straight_on_flat_ground(forward_on_flat):
    record, _ = forward_on_flat
    assert record.outcome == "timeout" and record.path_length > 4.0  # it drove about 1 m/s for 6 s
    assert record.energy_j > 1.0  # the motors did work
    assert record.max_roll_deg < 1.0  # flat ground, straight line: the chassis stays level
    assert record.max_pitch_deg < 2.0  # (a little pitch as it accelerates)
    speed = record.path_length / record.time_s
    assert record.wheel_slip < 0.05 * speed  # the tyres roll, they barely slip


def test_standing_still_costs_next_to_nothing(forward_on_flat, stop_on_flat):
    record, _ = stop_on_flat
    assert record.outcome == "timeout" and record.path_length < 1e-6
    assert 0.0 <= record.energy_j < 0.1 and record.energy_j < 1e-3 * forward_on_flat[0].energy_j
    assert record.wheel_slip < 1e-3
    assert record.max_roll_deg < 0.1 and record.max_pitch_deg < 0.1


def test_stuck_ends_a_v2_episode_and_is_counted():
    spec = get_tier("low-v2")
    assert spec.stuck_time_s > 0
    record, _ = episode(STOP, tier="low-v2", steps=spec.max_steps, **EMPTY)
    assert (record.tier, record.tier_version, record.outcome) == ("low", "v2", "stuck")
    assert record.steps <= round(spec.stuck_time_s / spec.control_dt) + 2  # ended long before the step limit
    assert all(math.isfinite(getattr(record, name)) for name in PHYSICS_STATS)
    others = [EpisodeRecord(**{**record.to_dict(), "outcome": outcome, "world_seed": k})
              for k, outcome in enumerate(("success", "collision", "tipped", "timeout"))]
    agg = metrics.aggregate([record, *others])
    assert (agg["stuck"], agg["collisions"], agg["tipovers"], agg["timeouts"]) == (1, 1, 1, 1)
    assert agg["success_rate"] == pytest.approx(20.0)
    assert metrics.spl([record]) == 0.0
    document = {"tiers": {"low-v2": {"tier_version": "v2", "episode_set": "low-v2", "episodes": 1,
                                     "agents": {"reactive": metrics.aggregate([record])}}}}
    row = bench.format_table(document, "low-v2").splitlines()[3].split()
    assert row[-7:-4] == ["0", "0", "1"]  # timeouts, tip-overs, stuck


def test_still_steps_is_the_stuck_checks_clock():
    """``still_steps`` counts control steps since the robot last left the stuck disc: it
    rises by one a step while the robot stands, drops to 0 when it drives out of the
    disc, reaches the window at the stuck ending and stays 0 where there is no check."""
    from mjnav.tasks.episode_stats import EpisodeStats

    spec = get_tier("low-v2")
    window = round(spec.stuck_time_s / spec.control_dt)
    stats = EpisodeStats(spec)
    stats.reset(0.0, 0.0)
    wheels = np.zeros(2)
    seen = []
    for _ in range(5):
        stats.step(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, wheels)
        seen.append(stats.still_steps)
    assert seen == [1, 2, 3, 4, 5]
    stats.step(spec.stuck_distance * 0.9, 0.0, 0.0, 0.0, 0.0, 0.0, wheels)  # inside the disc
    assert stats.still_steps == 6
    stats.step(spec.stuck_distance * 1.1, 0.0, 0.0, 0.0, 0.0, 0.0, wheels)  # out of it: a new anchor
    assert stats.still_steps == 0
    stuck = [stats.step(spec.stuck_distance * 1.1, 0.0, 0.0, 0.0, 0.0, 0.0, wheels) for _ in range(window)]
    assert stuck.index(True) == window - 1 and stats.still_steps == window
    v1 = EpisodeStats(get_tier("low-v1"))
    v1.reset(0.0, 0.0)
    for _ in range(5):
        v1.step(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, wheels)
    assert v1.still_steps == 0


def test_the_torchrl_env_reports_still_steps():
    from mjnav.envs.torchrl_env import make_torchrl_env

    env = make_torchrl_env("low-v2", seed=0, **EMPTY)
    td = env.rollout(6, policy=constant(STOP))
    # 0 at the reset; standing still, one more each step.
    assert td["still_steps"].reshape(-1).tolist() == [0.0, 1.0, 2.0, 3.0, 4.0, 5.0]
    assert td["next", "still_steps"].reshape(-1).tolist() == [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
    env.close()
    v1 = make_torchrl_env("low-v1", seed=0, **EMPTY)
    td = v1.rollout(4, policy=constant(STOP))
    assert td["next", "still_steps"].reshape(-1).tolist() == [0.0] * 4
    v1.close()


def test_the_gymnasium_info_reports_still_steps():
    import gymnasium as gym

    import mjnav.envs.gym_env  # noqa: F401

    env = gym.make("mjnav/Navigate-low-v2", max_steps=20, **EMPTY)
    _, info = env.reset(seed=3)
    assert info["still_steps"] == 0
    seen = [env.step(STOP)[4]["still_steps"] for _ in range(3)]
    assert seen == [1, 2, 3]
    env.close()


class _Set:
    """The episode-set fields ``results_document`` reads."""

    tier, version, id = "low", "v1", "low-v1"

    def __len__(self):
        return 2


def test_records_json_round_trip(forward_on_flat, tmp_path):
    record, _ = forward_on_flat
    back = EpisodeRecord.from_dict(json.loads(json.dumps(record.to_dict(), allow_nan=False)))
    assert back == record  # floats survive JSON bit for bit

    # Training's records measure no physics: NaN in memory, null in the bench's JSON, NaN again.
    unmeasured = EpisodeRecord(**{k: v for k, v in record.to_dict().items() if k not in PHYSICS_STATS})
    assert all(math.isnan(getattr(unmeasured, name)) for name in PHYSICS_STATS)
    document = bench.results_document([record.to_dict(), unmeasured.to_dict()], {"low-v1": _Set()},
                                      [record.agent])
    path = bench.write_json_atomic(tmp_path / "results.json", document)
    doc = json.loads(path.read_text())
    measured_json, unmeasured_json = doc["records"]
    assert {name: measured_json[name] for name in PHYSICS_STATS} == {n: getattr(record, n) for n in PHYSICS_STATS}
    assert all(unmeasured_json[name] is None for name in PHYSICS_STATS)
    assert EpisodeRecord.from_dict(measured_json) == record
    again = EpisodeRecord.from_dict(unmeasured_json)
    assert all(math.isnan(getattr(again, name)) for name in PHYSICS_STATS)
    assert {k: v for k, v in again.to_dict().items() if k not in PHYSICS_STATS} == \
        {k: v for k, v in unmeasured.to_dict().items() if k not in PHYSICS_STATS}

    # The aggregates: the means skip the unmeasured episode; stuck is counted.
    m = doc["tiers"]["low-v1"]["agents"][record.agent]
    assert m["stuck"] == 0 and m["timeouts"] == 2
    assert m["mean_energy_j"] == record.energy_j and m["mean_max_roll_deg"] == record.max_roll_deg
    assert m["mean_max_pitch_deg"] == record.max_pitch_deg and m["mean_wheel_slip_m_s"] == record.wheel_slip

    # A record written before the statistics existed reads back as not measured.
    old = {k: v for k, v in measured_json.items() if k not in PHYSICS_STATS}
    assert math.isnan(EpisodeRecord.from_dict(old).energy_j)
    with pytest.raises(ValueError, match="unknown field"):
        EpisodeRecord.from_dict({**measured_json, "trajectory_sha256": "x"})


def test_training_rows_map_the_stuck_flag_to_the_stuck_outcome(monkeypatch):
    assert "stuck" in OUTCOME_FLAGS and "stuck" in bookkeeping.EPISODE_SCALARS
    seen = []
    real_spl = bookkeeping.spl
    monkeypatch.setattr(bookkeeping, "spl", lambda records: seen.extend(records) or real_spl(records))
    flag = lambda v: torch.tensor([[[v]]])  # noqa: E731  (world, time, 1)
    nxt = TensorDict({**{name: flag(name == "stuck") for name in OUTCOME_FLAGS},
                      "path_length": flag(0.3), "shortest_path_length": flag(10.0)}, batch_size=[1, 1])
    row = bookkeeping.episode_row(nxt, 0, 0, get_tier("low-v2"), -120.0, 101)
    assert row["stuck"] and not row["timeout"] and not row["success"] and row["spl"] == 0.0
    (record,) = seen
    assert record.outcome == "stuck"
    assert all(math.isnan(getattr(record, name)) for name in PHYSICS_STATS)  # not measured in training
    assert metrics.aggregate(seen)["stuck"] == 1  # metrics take training's records as they are


def test_perception_blocks_reach_the_agent():
    observation = {"state": np.zeros(12), "lidar": np.zeros(360), "pose": np.zeros(3), "goal": np.zeros(2)}
    assert set(observation_tensordict(observation).keys()) == {"observation", "lidar", "pose", "goal"}
    seen = []

    def policy(td):
        seen.append({key: td[key].clone() for key in ("proprio", "elevation") if key in td.keys()})
        return td.set("action", torch.tensor(STOP))

    env = make_env("low-v1", world_seeds=[5], max_steps=3, perception=("proprio", "elevation"))
    run_episode(env, policy, "perceiver")
    assert len(seen) == 3
    for blocks in seen:
        assert blocks["proprio"].shape == (6,) and blocks["elevation"].shape == (121,)
        assert blocks["proprio"].dtype == blocks["elevation"].dtype == torch.float32
        assert torch.isfinite(blocks["proprio"]).all() and torch.isfinite(blocks["elevation"]).all()
