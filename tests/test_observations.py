"""Issue 21's observation blocks (sub-goal, pooled scan, previous action, geodesic,
pose, goal) and observations an agent declares: the bench, rollouts, the TorchRL and
Gymnasium envs and the DQN weights all build exactly what the agent asks for."""

from __future__ import annotations

import importlib
import math

import numpy as np
import pytest
import torch
from torchrl.envs.utils import check_env_specs

import mjnav
from mjnav.agents.contract import DiscretePolicy, agent_observations
from mjnav.agents.dqn import (WEIGHTS_FORMAT, DeclaredObservationPolicy, input_size, make_q_network,
                              policy_from_weights)
from mjnav.errors import MjnavError
from mjnav.eval.episodes import load_episode_set
from mjnav.eval.rollout import run_episode
from mjnav.sim.planning import build_static_map, distance_field
from mjnav.sim.tiers import get_tier
from mjnav.tasks.perception import POOL_BINS, PERCEPTION_OPTIONS, Perception
from mjnav.tasks.spaces import FORWARD, LEFT, STATE_SIZE
from mjnav.tasks.subgoal import SUBGOAL_LOOKAHEAD, SubgoalGuide

NEW_BLOCKS = ("scan_pooled", "prev_action", "subgoal", "geodesic", "pose", "goal", "scan_rate", "movers", "local_map")


class _World:
    """The parts of a World the guide reads, around a hand-made map."""

    def __init__(self, static_map, start, goal):
        self.static_map, self.start, self.goal = static_map, np.array([*start, 0.0]), np.array(goal, float)


def _wall_map():
    # A 10 x 10 m arena with a wall across x = 0 from y = -5 to y = 2: the way from the
    # left half to the right half goes round its top end.
    wall = [(0.0, -1.5, 0.0, 0.1, 3.5)]  # (x, y, yaw, half x, half y)
    return build_static_map(wall, [], 5.0, 0.1)


def test_subgoal_follows_the_shortest_path_round_a_wall():
    spec = get_tier("low-v1")
    static_map = _wall_map()
    world = _World(static_map, (-2.0, -3.0), (2.0, -3.0))
    guide = SubgoalGuide(spec)
    guide.reset(world)
    # The straight line to the goal crosses the wall; the sub-goal leads up along it.
    wx, wy = guide.waypoint(-2.0, -3.0)
    assert wy > -3.0 + 1.0 and wx < 0.0
    # At most the lookahead along the grid path, plus one diagonal step and half a cell (the robot's offset).
    assert math.hypot(wx + 2.0, wy + 3.0) <= SUBGOAL_LOOKAHEAD + 1.5 * 0.1 * math.sqrt(2)
    # The geodesic distance is the field's, far longer than the straight 4 m.
    dist, _ = distance_field(static_map, world.goal, 0.4, use_cost=True)
    r, c = static_map.world_to_cell((-2.0, -3.0))
    assert guide.geodesic(-2.0, -3.0) == pytest.approx(dist[r, c]) and dist[r, c] > 10.0
    block = guide.observe(-2.0, -3.0, yaw=0.0)  # facing +x: the sub-goal is to the left
    assert block[1] > 0.5 and block[0] == pytest.approx(1.0, abs=0.1)
    assert block[3] == pytest.approx(dist[r, c] / (spec.arena_size * math.sqrt(2)), rel=1e-6)
    # Within the lookahead of the goal, the goal itself is the sub-goal.
    assert np.allclose(guide.waypoint(2.0, -2.5), world.goal)
    # Inside the wall's inflation the robot reads the nearest cell the field reaches.
    assert math.isfinite(guide.geodesic(0.05, -3.0))


def test_scan_pooled_and_prev_action_blocks():
    spec = get_tier("low-v1")
    blocks = Perception(spec, ("scan_pooled", "prev_action"))
    beams = spec.lidar.beams
    scan = np.full(beams, spec.lidar.max_range, np.float32)
    per_bin = beams // POOL_BINS
    scan[0] = 1.5        # straight ahead: bin 0
    scan[beams - 1] = 3.0  # just right of ahead: still bin 0 (bins are centred)
    scan[per_bin] = 0.6  # 15 degrees left: bin 1
    out = blocks.observe(None, np.zeros(3), 0.0, 0.0, 0.0, (0, 0, 0), (0, 0), scan=scan, prev_action=LEFT)
    pooled = out["scan_pooled"] * spec.lidar.max_range
    assert pooled.shape == (2 * POOL_BINS,)
    assert pooled[0] == pytest.approx(1.5) and pooled[1] == pytest.approx(0.6) and pooled[2] == pytest.approx(6.0)
    mean0 = (1.5 + 3.0 + (per_bin - 2) * 6.0) / per_bin
    assert pooled[POOL_BINS] == pytest.approx(mean0, rel=1e-5)
    assert out["prev_action"].tolist() == [0.0, 1.0, 0.0, 0.0]


@pytest.mark.parametrize("tier", ["medium-v1", "high-v2"])
def test_new_blocks_in_dm_env_hold_their_bounds(tier):
    env = mjnav.make_env(tier, seed=3, perception=NEW_BLOCKS, max_steps=40)
    bounds = env.task._perception.bounds
    ts = env.reset()
    assert ts.observation["prev_action"].tolist() == [0, 0, 0, 1]  # stop at a reset
    world = env.task.world
    first = float(ts.observation["geodesic"][0])
    assert first >= world.shortest_path_length - 0.2  # cost-weighted on v2, never much shorter than L
    np.testing.assert_allclose(ts.observation["goal"], world.goal)
    while not ts.last():
        ts = env.step(FORWARD)
        assert ts.observation["prev_action"].tolist() == [1, 0, 0, 0]
        for key in NEW_BLOCKS:
            value = ts.observation[key]
            lo, hi = bounds[key]
            assert np.all(value >= lo) and np.all(value <= hi), key
        x, y = ts.observation["pose"][:2]
        assert float(ts.observation["geodesic"][0]) == pytest.approx(env.task._perception.geodesic(x, y), rel=1e-6)


def test_torchrl_and_gym_envs_take_every_block():
    env = mjnav.make_torchrl_env("low", seed=1, num_envs=2, perception=PERCEPTION_OPTIONS)
    check_env_specs(env)
    td = env.reset()
    assert td["subgoal"].shape == (2, 4) and td["scan_pooled"].shape == (2, 2 * POOL_BINS)
    gymnasium = pytest.importorskip("gymnasium")
    from gymnasium.utils.env_checker import check_env

    importlib.import_module("mjnav.envs.gym_env")  # registers the ids
    genv = gymnasium.make("mjnav/Navigate-low-v1", perception=("subgoal", "prev_action"))
    check_env(genv.unwrapped, skip_render_check=True)
    obs, _ = genv.reset(seed=0)
    assert obs["subgoal"].shape == (4,)


class _SubgoalFollower(DiscretePolicy):
    """A plug-in that declares the sub-goal and turns towards it."""

    observations = ("subgoal",)

    def __init__(self):
        super().__init__()
        self.in_keys = ["observation", "subgoal"]
        self.seen = 0

    def forward(self, tensordict):
        sub = tensordict["subgoal"]  # raises KeyError if the env was built without it
        self.seen += 1
        action = FORWARD if float(sub[2]) > 0.9 else LEFT if float(sub[1]) > 0 else 2
        tensordict.set("action", torch.tensor(action))
        return tensordict


def test_declared_observations_reach_the_agent_in_the_bench(monkeypatch):
    from mjnav.eval import bench_pool

    agent = _SubgoalFollower()
    monkeypatch.setattr(bench_pool, "load_agent_guarded", lambda name, tier, timeout: agent)
    episode_set = load_episode_set("low-v1", 1)
    (record,) = bench_pool.run_chunk("low-v1", episode_set, ["follower"])
    assert agent.seen == record["steps"] > 0


def test_agent_observations_checked():
    assert agent_observations(object()) == ()
    assert agent_observations(_SubgoalFollower()) == ("subgoal",)
    bad = _SubgoalFollower()
    bad.observations = ("xray",)
    with pytest.raises(MjnavError, match=r"agent 'x' declares observations .*unknown perception block 'xray'"):
        agent_observations(bad, "x")


def test_dqn_weights_with_blocks_declare_them(tmp_path):
    blocks = ("scan_pooled", "subgoal")
    torch.manual_seed(0)
    net = make_q_network((16,), frame_stack=2, observations=blocks, dueling=True)
    assert input_size(blocks) == STATE_SIZE + 2 * POOL_BINS + 4
    path = tmp_path / "w.pt"
    torch.save({"format": WEIGHTS_FORMAT, "hidden": [16], "frame_stack": 2, "observations": list(blocks),
                "dueling": True, "q_network": net.state_dict()}, path)
    policy = policy_from_weights(path)
    assert isinstance(policy, DeclaredObservationPolicy) and agent_observations(policy) == blocks
    env = mjnav.make_env("low-v1", seed=0, perception=blocks, max_steps=5)
    record = run_episode(env, policy, "dqn")
    assert record.steps == 5 or record.outcome != "timeout"
    # The same file cannot load as a network without the blocks.
    torch.save({"format": WEIGHTS_FORMAT, "hidden": [16], "frame_stack": 2, "q_network": net.state_dict()}, path)
    with pytest.raises(MjnavError, match="do not match the network"):
        policy_from_weights(path)
