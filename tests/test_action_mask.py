"""The ``action_mask`` block: A*'s wait test as an action mask, and a DQN that honours it
in its argmax, its exploration, its bootstrap target and its large-margin loss."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict
from torchrl.envs.utils import ExplorationType, check_env_specs, set_exploration_type

from mjnav.agents.astar import AStarAgent
from mjnav.agents.dqn import WEIGHTS_FORMAT, input_size, make_actor, make_q_network, policy_from_weights
from mjnav.envs.dm import make_env
from mjnav.envs.torchrl_env import make_torchrl_env
from mjnav.eval.rollout import observation_tensordict
from mjnav.tasks.spaces import N_ACTIONS, STOP
from mjnav.training.dqn.config import DQNConfig
from mjnav.training.dqn.factories import buffer_keys, make_exploration, make_loss
from mjnav.training.dqn.learner import large_margin_loss

MASKED = ("subgoal", "action_mask")


@pytest.mark.parametrize("tier, seeds", [("high", [2, 11]), ("high-v1", [4, 5])])  # worlds where A* waits
def test_astar_stops_exactly_where_the_mask_allows_stop(tier, seeds):
    env = make_env(tier, seed=0, world_seeds=seeds, perception=("action_mask",))
    agent = AStarAgent()
    stops = allowed = steps = 0
    for _ in range(2):
        timestep = env.reset()
        task = env.task
        agent.reset_episode({"static_map": task.world.static_map, "spec": task.spec})
        while not timestep.last():
            td = observation_tensordict(timestep.observation)
            assert td["action_mask"].dtype == torch.bool
            assert td["action_mask"][:STOP].all()
            action = int(agent(td)["action"])
            assert (action == STOP) == bool(td["action_mask"][STOP]), f"step {task.step_count}"
            stops += action == STOP
            allowed += int(td["action_mask"][STOP])
            steps += 1
            timestep = env.step(action)
    assert stops > 0 and stops == allowed and steps > stops  # the worlds do make A* wait


def test_torchrl_env_emits_a_bool_mask_that_its_spec_holds():
    env = make_torchrl_env("high", seed=1, num_envs=2, perception=MASKED)
    check_env_specs(env)
    rollout = env.rollout(30)
    mask = rollout["next", "action_mask"]
    assert mask.dtype == torch.bool and mask.shape == (2, 30, N_ACTIONS)
    assert mask[..., :STOP].all()
    env.close()


def test_the_mask_is_not_a_network_input():
    assert input_size(MASKED) == input_size(("subgoal",))
    cfg = DQNConfig(observations=MASKED)
    assert {"action_mask", ("next", "action_mask")} <= set(buffer_keys(cfg))
    assert "action_mask" not in buffer_keys(DQNConfig(observations=("subgoal",)))


def _fixed_actor(values, observations=("action_mask",)):
    """A masked QValueActor whose Q-values are ``values`` whatever the input."""
    net = make_q_network((8,), 1, observations)
    with torch.no_grad():
        net[-1].weight.zero_()
        net[-1].bias.copy_(torch.tensor(values, dtype=torch.float32))
    return make_actor(net, observations)


def _batch(n, mask_now, mask_next, action=0, reward=1.0):
    obs = torch.zeros(n, 12)
    mask = lambda m: torch.tensor(m, dtype=torch.bool).expand(n, N_ACTIONS).clone()  # noqa: E731
    return TensorDict({
        "observation": obs, "action_mask": mask(mask_now), "action": torch.full((n,), action),
        "next": {"observation": obs.clone(), "action_mask": mask(mask_next), "reward": torch.full((n, 1), reward),
                 "done": torch.zeros(n, 1, dtype=torch.bool), "terminated": torch.zeros(n, 1, dtype=torch.bool),
                 "truncated": torch.zeros(n, 1, dtype=torch.bool)},
    }, batch_size=[n])


def test_masked_argmax_never_takes_a_disallowed_action():
    actor = _fixed_actor([1.0, 2.0, 3.0, 10.0])
    out = actor(_batch(4, [True, True, True, False], [True] * 4))
    assert (out["action"] == 2).all() and torch.allclose(out["chosen_action_value"], torch.tensor(3.0))
    out = actor(_batch(4, [True] * 4, [True] * 4))
    assert (out["action"] == STOP).all()


def test_masked_exploration_draws_only_allowed_actions():
    cfg = DQNConfig(observations=("action_mask",))
    exploration = make_exploration(cfg)
    exploration.eps.fill_(1.0)  # every action random
    torch.manual_seed(0)
    td = _batch(400, [True, True, True, False], [True] * 4)
    td.set("action", torch.full((400,), STOP))
    with set_exploration_type(ExplorationType.RANDOM):
        actions = exploration(td)["action"]
    assert set(actions.tolist()) == {0, 1, 2}
    td = _batch(400, [True] * 4, [True] * 4)
    with set_exploration_type(ExplorationType.RANDOM):
        assert STOP in exploration(td)["action"].tolist()


@pytest.mark.parametrize("double_dqn", [False, True])
def test_bootstrap_target_maxes_over_the_next_steps_allowed_actions(double_dqn):
    gamma, reward = 0.5, 1.0
    cfg = DQNConfig(observations=("action_mask",), gamma=gamma, double_dqn=double_dqn)
    values = [1.0, 2.0, 3.0, 10.0]
    loss, _ = make_loss(cfg, _fixed_actor(values))
    for mask_next, best_next in (([True, True, True, False], 3.0), ([True] * 4, 10.0)):
        batch = _batch(3, [True] * 4, mask_next, action=0, reward=reward)
        loss(batch)
        target = reward + gamma * best_next
        expected = (values[0] - target) ** 2
        assert torch.allclose(batch["td_error"].reshape(-1), torch.tensor(expected)), (mask_next, batch["td_error"])


def test_large_margin_loss_ignores_disallowed_actions():
    cfg = DQNConfig(observations=("action_mask",))
    loss, _ = make_loss(cfg, _fixed_actor([1.0, 0.0, 0.0, 5.0]))
    batch = _batch(2, [True, True, True, False], [True] * 4, action=0)
    batch.set("demo", torch.ones(2, dtype=torch.bool))
    # Allowed: forward leads left and right by 1 >= the margin 0.8: no loss; stop (5) is masked.
    assert float(large_margin_loss(loss, batch, 0.8).detach()) == 0.0
    batch.set("action_mask", torch.ones(2, N_ACTIONS, dtype=torch.bool))
    assert float(large_margin_loss(loss, batch, 0.8).detach()) == pytest.approx(5.8 - 1.0)


def test_a_weights_file_that_declares_the_mask_honours_it(tmp_path):
    actor = _fixed_actor([1.0, 2.0, 3.0, 10.0], MASKED)
    q_network = actor.module[0].module
    path = tmp_path / "w.pt"
    torch.save({"format": WEIGHTS_FORMAT, "hidden": [8], "q_network": q_network.state_dict(),
                "observations": list(MASKED)}, path)
    policy = policy_from_weights(path)
    assert "action_mask" in policy.observations
    env = make_env("high", seed=0, world_seeds=[11], perception=MASKED)
    td = observation_tensordict(env.reset().observation)
    td.set("action_mask", torch.tensor([1.0, 1.0, 1.0, 0.0]))  # a float mask is read as bool
    assert int(policy(td)["action"]) == 2
    td = observation_tensordict(env.reset().observation)
    td.set("action_mask", torch.ones(N_ACTIONS, dtype=torch.bool))
    assert int(policy(td)["action"]) == STOP
