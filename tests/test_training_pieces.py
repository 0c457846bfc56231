"""The optional DQN pieces of issue 11, each checked on a hand-made batch: Double
DQN, Huber loss, gradient clipping, n-step returns, soft target updates,
prioritised replay, reward scaling, frame stacking, the tier mixture and presets."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict
from torchrl.envs import CatFrames, TransformedEnv

from mjnav.agents.dqn import FrameStackPolicy, make_actor, make_q_network, policy_from_weights
from mjnav.cli import main
from mjnav.envs.torchrl_env import make_torchrl_env
from mjnav.errors import MjnavError
from mjnav.tasks.spaces import N_ACTIONS, STATE_SIZE
from mjnav.training.dqn import DQNConfig
from mjnav.training.dqn.config import PRESETS, preset_config, world_tiers
from mjnav.training.dqn.factories import ReplayPreprocessing, make_loss, make_parts
from mjnav.tools.perf_train import _filled_parts

SMALL = dict(tier="low", num_envs=1, batch_size=8, collector="sync", compile=False, hidden=(16,))
GAMMA = 0.9


def _transitions(n: int, seed: int = 0, terminated_every: int = 0) -> TensorDict:
    g = torch.Generator().manual_seed(seed)
    terminated = torch.zeros(n, 1, dtype=torch.bool)
    if terminated_every:
        terminated[terminated_every - 1::terminated_every] = True
    return TensorDict({
        "observation": torch.rand(n, STATE_SIZE, generator=g), "action": torch.randint(N_ACTIONS, (n,), generator=g),
        "next": {"observation": torch.rand(n, STATE_SIZE, generator=g), "reward": 10 * torch.randn(n, 1, generator=g),
                 "done": terminated.clone(), "terminated": terminated,
                 "truncated": torch.zeros(n, 1, dtype=torch.bool)}}, batch_size=[n])


def _q(loss, params, obs: torch.Tensor) -> torch.Tensor:
    """Q-values of ``obs`` under the loss's online or target parameters."""
    td = TensorDict({"observation": obs}, batch_size=obs.shape[:1])
    with params.to_module(loss.value_network):
        return loss.value_network(td)["action_value"].detach()


def _loss_and_networks(**fields):
    cfg = DQNConfig(**{**SMALL, "gamma": GAMMA, **fields}).validate()
    torch.manual_seed(0)
    actor = make_actor(make_q_network(cfg.hidden))
    loss, updater = make_loss(cfg, actor)
    # Make the target network differ from the online one, so the targets tell them apart.
    with torch.no_grad():
        for p in loss.target_value_network_params.values(True, True):
            p.add_(0.3 * torch.randn_like(p))
    return cfg, loss, updater


def _chosen(q: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
    return q.gather(-1, action.unsqueeze(-1)).squeeze(-1)


def test_plain_dqn_target_is_the_target_networks_max():
    _cfg, loss, _ = _loss_and_networks()
    batch = _transitions(32, terminated_every=5)
    nxt = batch["next"]
    target = nxt["reward"][:, 0] + GAMMA * (~nxt["terminated"][:, 0]) * _q(
        loss, loss.target_value_network_params, nxt["observation"]).max(-1).values
    pred = _chosen(_q(loss, loss.value_network_params, batch["observation"]), batch["action"])
    assert torch.allclose(loss(batch.clone())["loss"], ((pred - target) ** 2).mean(), rtol=1e-5)


def test_double_dqn_target_takes_the_online_argmax_and_the_target_value():
    _cfg, loss, _ = _loss_and_networks(double_dqn=True)
    batch = _transitions(32, terminated_every=5)
    nxt = batch["next"]
    online_next = _q(loss, loss.value_network_params, nxt["observation"])
    target_next = _q(loss, loss.target_value_network_params, nxt["observation"])
    chosen = online_next.argmax(-1)
    assert (chosen != target_next.argmax(-1)).any()  # the two rules differ on this batch
    target = nxt["reward"][:, 0] + GAMMA * (~nxt["terminated"][:, 0]) * _chosen(target_next, chosen)
    pred = _chosen(_q(loss, loss.value_network_params, batch["observation"]), batch["action"])
    assert torch.allclose(loss(batch.clone())["loss"], ((pred - target) ** 2).mean(), rtol=1e-5)


def test_huber_loss_is_quadratic_near_zero_and_linear_beyond_one():
    _cfg, loss, _ = _loss_and_networks(loss_function="smooth_l1")
    batch = _transitions(32)
    nxt = batch["next"]
    target = nxt["reward"][:, 0] + GAMMA * _q(loss, loss.target_value_network_params, nxt["observation"]).max(-1).values
    pred = _chosen(_q(loss, loss.value_network_params, batch["observation"]), batch["action"])
    err = (pred - target).abs()
    assert (err > 1).any() and (err < 1).any()
    huber = torch.where(err < 1, 0.5 * err ** 2, err - 0.5).mean()
    assert torch.allclose(loss(batch.clone())["loss"], huber, rtol=1e-5)


def _grad_norm(parts) -> float:
    grads = [p.grad for p in parts.learner._parameters if p.grad is not None]
    return float(torch.linalg.vector_norm(torch.stack([torch.linalg.vector_norm(g) for g in grads])))


def test_gradient_clipping_bounds_the_global_norm_of_each_step():
    free = _filled_parts(DQNConfig(**SMALL).validate(), 64)
    clipped = _filled_parts(DQNConfig(**SMALL, grad_clip=0.01).validate(), 64)
    clipped.loss.load_state_dict(free.loss.state_dict())
    torch.manual_seed(2)
    free.learner.update()
    torch.manual_seed(2)
    clipped.learner.update()
    assert _grad_norm(free) > 0.01  # the unclipped gradient is larger than the bound ...
    assert _grad_norm(clipped) == pytest.approx(0.01, rel=1e-4)  # ... and was scaled down to it


def _episode_batch(rewards, terminal_at=None) -> TensorDict:
    """One world, T steps: observation t is t, next observation t + 1."""
    T = len(rewards)
    obs = torch.arange(T, dtype=torch.float32)[None, :, None].expand(1, T, STATE_SIZE).clone()
    done = torch.zeros(1, T, 1, dtype=torch.bool)
    if terminal_at is not None:
        done[0, terminal_at] = True
    return TensorDict({
        "observation": obs, "action": torch.zeros(1, T, dtype=torch.int64),
        "next": {"observation": obs + 1, "reward": torch.tensor(rewards, dtype=torch.float32)[None, :, None],
                 "done": done.clone(), "terminated": done.clone(), "truncated": torch.zeros_like(done)}},
        batch_size=[1, T])


def test_n_step_sums_discounted_rewards_and_never_bootstraps_past_a_terminal():
    pre = ReplayPreprocessing(DQNConfig(**SMALL, gamma=0.5, n_steps=3).validate())
    out = pre(_episode_batch([1.0, 2.0, 4.0, 8.0, 16.0, 32.0], terminal_at=2))
    # Steps 0 and 1 run into the terminal step 2; steps 3.. form a new episode cut by the batch's end.
    assert out["next", "reward"][:, 0].tolist() == [1 + 0.5 * 2 + 0.25 * 4, 2 + 0.5 * 4, 4, 8 + 0.5 * 16 + 0.25 * 32,
                                                    16 + 0.5 * 32, 32]
    assert out["steps_to_next_obs"].tolist() == [3, 2, 1, 3, 2, 1]
    assert out["next", "observation"][:, 0].tolist() == [3, 3, 3, 6, 6, 6]
    # The windows that reach the terminal step are terminal themselves: no bootstrap from it.
    assert out["next", "terminated"][:, 0].tolist() == [True, True, True, False, False, False]


def test_n_step_target_discounts_the_bootstrap_by_gamma_to_the_steps_taken():
    cfg = DQNConfig(**SMALL, gamma=GAMMA, n_steps=3).validate()
    torch.manual_seed(0)
    loss, _ = make_loss(cfg, make_actor(make_q_network(cfg.hidden)))
    batch = ReplayPreprocessing(cfg)(_episode_batch([1.0, 2.0, 4.0, 8.0, 16.0, 32.0]))
    q_next = _q(loss, loss.target_value_network_params, batch["next", "observation"]).max(-1).values
    target = batch["next", "reward"][:, 0] + GAMMA ** batch["steps_to_next_obs"].float() * q_next
    pred = _chosen(_q(loss, loss.value_network_params, batch["observation"]), batch["action"])
    assert torch.allclose(loss(batch.clone())["loss"], ((pred - target) ** 2).mean(), rtol=1e-5)


def test_reward_scaling_multiplies_the_stored_rewards_only():
    raw = _episode_batch([100.0, -120.0, -0.5])
    out = ReplayPreprocessing(DQNConfig(**SMALL, reward_scale=0.01).validate())(raw)
    assert torch.allclose(out["next", "reward"][:, 0], torch.tensor([1.0, -1.2, -0.005]))
    assert raw["next", "reward"][0, :, 0].tolist() == [100.0, -120.0, -0.5]  # the logged batch is untouched


def test_soft_target_update_is_a_polyak_step_towards_the_online_network():
    cfg, loss, updater = _loss_and_networks(target_update="soft", tau=0.1)
    online = [p.detach().clone() for p in loss.value_network_params.values(True, True)]
    before = [p.detach().clone() for p in loss.target_value_network_params.values(True, True)]
    updater.step()
    after = list(loss.target_value_network_params.values(True, True))
    for o, b, a in zip(online, before, after):
        assert torch.allclose(a, 0.9 * b + 0.1 * o, atol=1e-6)


def test_prioritized_replay_is_torchrls_sampler_or_a_clear_error():
    cfg = DQNConfig(**SMALL, prioritized=True).validate()
    try:
        parts = _filled_parts(cfg, 64)
    except MjnavError as e:
        # TorchRL's sum tree is in its C++ extension (not loadable with every torch build).
        assert "prioritized replay is not available" in str(e)
        return
    batch = parts.learner.sample()
    assert "priority_weight" in batch.keys() and "index" in batch.keys()
    parts.learner.update()


def test_frame_stack_policy_sees_what_catframes_builds_in_training():
    k = 3
    env = TransformedEnv(make_torchrl_env("low", seed=5, num_envs=1, max_steps=4),
                         CatFrames(N=k, dim=-1, in_keys=["observation"]))
    raw = make_torchrl_env("low", seed=5, num_envs=1, max_steps=4)
    seen = []

    def spy(td):
        seen.append(td["observation"].clone())
        td.set("action", torch.tensor(0))
        return td

    policy = FrameStackPolicy(spy, k)
    for _episode in range(2):  # the window restarts at every reset
        stacked, single = env.reset(), raw.reset()
        policy.reset_episode({})
        for _ in range(4):
            policy(TensorDict({"observation": single["observation"]}, []))
            assert torch.equal(seen[-1], stacked["observation"])
            action = TensorDict({"action": torch.tensor(0)}, [])
            stacked = env.step(stacked.update(action))["next"]
            single = raw.step(single.update(action))["next"]


def test_frame_stacked_weights_load_as_a_stacking_policy(tmp_path):
    network = make_q_network((8,), frame_stack=2)
    path = tmp_path / "w.pt"
    torch.save({"format": "mjnav-dqn-weights-v1", "hidden": [8], "frame_stack": 2,
                "q_network": network.state_dict()}, path)
    policy = policy_from_weights(path)
    assert isinstance(policy, FrameStackPolicy) and policy.k == 2
    out = policy(TensorDict({"observation": torch.zeros(STATE_SIZE)}, []))
    assert out["observation"].shape == (STATE_SIZE,) and 0 <= int(out["action"]) < N_ACTIONS


def test_frame_stacked_run_trains_a_wider_network():
    parts = make_parts(DQNConfig(**SMALL, frame_stack=4).validate())
    assert parts.env.observation_spec["observation"].shape[-1] == 4 * STATE_SIZE
    assert parts.actor(parts.env.reset())["action"].shape == ()


def test_tier_mixture_puts_world_i_on_tier_i_mod_3():
    cfg = DQNConfig(**{**SMALL, "tier": "all", "num_envs": 4, "frames_per_batch": 8}).validate()
    assert world_tiers(cfg) == ["low", "medium", "high", "low"]
    parts = make_parts(cfg)
    assert [s.name for s in parts.env.world_specs] == ["low", "medium", "high", "low"]


def test_presets():
    assert preset_config("paper") == DQNConfig()
    assert set(PRESETS) == {"paper", "best", "planner"}
    assert preset_config("planner").validate().observations == ("scan_pooled", "prev_action", "subgoal")
    assert preset_config("best", seed=3).seed == 3
    with pytest.raises(MjnavError, match="unknown preset"):
        preset_config("fastest")


@pytest.mark.parametrize("flags, message", [
    (["--loss-function", "l3"], "loss_function must be one of"),
    (["--target-update", "polyak"], "target_update must be one of"),
    (["--n-steps", "0"], "n_steps must be > 0"),
    (["--frame-stack", "100"], "frame_stack <= 16"),
    (["--tau", "0"], "0 < tau <= 1"),
    (["--grad-clip", "-1"], "grad_clip >= 0"),
    (["--reward-scale", "nan"], "reward_scale must be a finite number"),
    (["--preset", "fastest"], "unknown preset"),
])
def test_bad_piece_flags_are_one_line_errors(tmp_path, capsys, flags, message):
    assert main(["train", "--agent", "dqn", "--episodes", "1", "--out", str(tmp_path / "r"), *flags]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_frame_stack_policy_stacks_batches_and_refuses_a_changed_batch_shape():
    seen = []

    def spy(td):
        seen.append(td["observation"].clone())
        td.set("action", torch.zeros(td.batch_size, dtype=torch.int64))
        return td

    policy = FrameStackPolicy(spy, 2)
    first, second = torch.rand(5, STATE_SIZE), torch.rand(5, STATE_SIZE)
    policy(TensorDict({"observation": first}, [5]))
    policy(TensorDict({"observation": second}, [5]))
    assert torch.equal(seen[0], torch.cat([first, first], -1)) and torch.equal(seen[1], torch.cat([first, second], -1))
    with pytest.raises(MjnavError, match="call reset_episode"):
        policy(TensorDict({"observation": torch.rand(STATE_SIZE)}, []))
