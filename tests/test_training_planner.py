"""Issue 21's DQN pieces, each checked on hand-made numbers: potential-based shaping
and the other training-only reward options, the linear epsilon schedule, the dueling
head, DQfD's large-margin loss and demonstration batches, and a short run with all
of them that resumes and keeps the task's returns in its log."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict
from torchrl.data import Categorical
from torchrl.modules import EGreedyModule

from mjnav.agents.dqn import DuelingQNetwork, make_actor, make_q_network
from mjnav.errors import MjnavError
from mjnav.training.dqn import DQNConfig, epsilon_after
from mjnav.training.dqn.config import world_tiers
from mjnav.training.dqn.curriculum import next_stage
from mjnav.training.dqn.demos import collect_demonstrations, demo_storage, demo_world_seeds, load_or_collect
from mjnav.training.dqn.factories import ReplayPreprocessing, make_loss, make_parts, make_training_env
from mjnav.training.dqn.learner import large_margin_loss
from mjnav.training.dqn.shaping import TASK_REWARD_KEY, TrainingReward

SMALL = dict(tier="low-v1", num_envs=1, batch_size=8, collector="sync", compile=False, hidden=(16,),
             learning_starts=16, frames_per_batch=16)


def _col(*values, dtype=torch.float32):
    return torch.tensor(values, dtype=dtype).reshape(-1, 1)


def test_potential_shaping_is_gamma_phi_next_minus_phi():
    t = TrainingReward(gamma=0.9, shaping_scale=2.0)
    reward, geo, next_geo = _col(-0.5, -0.5), _col(10.0, 3.0), _col(9.0, 2.5)
    terminated = _col(False, True, dtype=torch.bool)
    sectors = torch.ones(2, 8)
    out = t.shaped(reward, geo, next_geo, terminated, _col(2.0, 2.0), sectors, _col(False, False, dtype=torch.bool))
    # Phi = -2 geodesic; Phi' = 0 at a terminal state.
    assert out[0, 0].item() == pytest.approx(-0.5 + 0.9 * (-18.0) - (-20.0))
    assert out[1, 0].item() == pytest.approx(-0.5 + 0.0 - (-6.0))


def test_shaping_telescopes_over_an_episode():
    # With gamma 1 the shaping terms of an episode sum to -Phi(s0) (Phi = 0 at the end),
    # whatever path was taken: the ordering of returns between episodes from one start is kept.
    t = TrainingReward(gamma=1.0, shaping_scale=1.5)
    g = torch.Generator().manual_seed(0)
    path = torch.rand(20, generator=g) * 10
    geo, next_geo = path[:-1].reshape(-1, 1), path[1:].reshape(-1, 1)
    terminated = torch.zeros(19, 1, dtype=torch.bool)
    terminated[-1] = True
    zeros = torch.zeros(19, 1)
    out = t.shaped(zeros, geo, next_geo, terminated, zeros, torch.ones(19, 8), terminated & False)
    assert out.sum().item() == pytest.approx(1.5 * path[0].item(), rel=1e-5)


def test_progress_near_obstacle_and_stuck_options():
    t = TrainingReward(gamma=0.99, progress_term=False, near_obstacle_penalty=-1.0, near_obstacle_distance=0.6,
                       stuck_penalty=-50.0, max_range=6.0)
    sectors = torch.ones(3, 8)
    sectors[1, 4] = 0.05  # 0.3 m behind: near
    out = t.shaped(_col(1.5, 1.5, -120.0), _col(0, 0, 0), _col(0, 0, 0), _col(False, False, True, dtype=torch.bool),
                   _col(2.0, 2.0, 0.0), sectors, _col(False, False, True, dtype=torch.bool))
    assert out[:, 0].tolist() == pytest.approx([-0.5, -1.5, -170.0])


def test_stall_penalty_applies_from_stall_after_on():
    t = TrainingReward(gamma=0.99, stall_penalty=-2.0, stall_after=20)
    n = 4
    zeros, no = torch.zeros(n, 1), torch.zeros(n, 1, dtype=torch.bool)
    still = _col(0.0, 19.0, 20.0, 57.0)
    out = t.shaped(_col(-0.5, -0.5, -0.5, -0.5), zeros, zeros, no, zeros, torch.ones(n, 8), no, still)
    assert out[:, 0].tolist() == pytest.approx([-0.5, -0.5, -2.5, -2.5])
    # Off by default: the clock is then not needed at all.
    assert TrainingReward(gamma=0.99).shaped(_col(1.0), _col(0.0), _col(0.0), _col(False, dtype=torch.bool),
                                             _col(0.0), torch.ones(1, 8), _col(False, dtype=torch.bool)).item() == 1.0


def test_training_env_charges_the_stall_penalty_on_v2():
    cfg = DQNConfig(**{**SMALL, "tier": "low-v2"}, stall_penalty=-3.0, stall_after=4).validate()
    env = make_training_env(("low-v2",), 0, cfg)
    td = env.rollout(10, policy=lambda td: td.set("action", torch.tensor(3)))  # stop: the clock runs
    nxt = td["next"]
    charged = (nxt["still_steps"] >= 4).float() * -3.0
    assert charged.sum().item() == pytest.approx(-3.0 * 7)  # steps 4..10
    torch.testing.assert_close(nxt["reward"], nxt[TASK_REWARD_KEY] + charged)


def test_training_env_keeps_the_task_reward():
    cfg = DQNConfig(**SMALL, observations=("subgoal",), shaping_scale=1.0, progress_term=False).validate()
    env = make_training_env(("low-v1",), 0, cfg)
    td = env.rollout(30)
    nxt = td["next"]
    task = nxt[TASK_REWARD_KEY]
    expected = task - nxt["reward_terms", "progress"]
    geo, next_geo = td["geodesic"], nxt["geodesic"]
    expected = expected + torch.where(nxt["terminated"], 0.0, -cfg.gamma * next_geo) + geo
    torch.testing.assert_close(nxt["reward"], expected, rtol=1e-5, atol=1e-4)
    assert td["dqn_input"].shape[-1] == 12 + 4


def test_linear_epsilon_matches_egreedy_annealing():
    cfg = DQNConfig(eps_schedule="linear", eps_init=1.0, eps_end=0.1, eps_frames=1000).validate()
    for frames in (0, 1, 250, 999, 1000, 5000):
        m = EGreedyModule(Categorical(4), eps_init=1.0, eps_end=0.1, annealing_num_steps=1000)
        m.step(frames)
        # EGreedyModule subtracts in float32 frame by frame: equal up to its rounding drift.
        assert epsilon_after(123, cfg, frames) == pytest.approx(float(m.eps), abs=1e-4)
    # The paper's schedule ignores frames.
    assert epsilon_after(10, DQNConfig(), 10**6) == pytest.approx(0.995 ** 10)


def test_dueling_head_is_value_plus_centred_advantage():
    torch.manual_seed(0)
    net = DuelingQNetwork(5, (16, 8))
    x = torch.randn(7, 5)
    q = net(x)
    h = net.trunk(x)
    v, a = net.value(h), net.advantage(h)
    torch.testing.assert_close(q, v + a - a.mean(-1, keepdim=True))
    torch.testing.assert_close(q.mean(-1, keepdim=True), v)  # the mean Q over actions is V
    assert isinstance(make_q_network((16, 8), dueling=True), DuelingQNetwork)


def test_large_margin_loss_on_hand_made_q_values():
    cfg = DQNConfig(**SMALL).validate()
    actor = make_actor(make_q_network(cfg.hidden))
    loss, _ = make_loss(cfg, actor)
    batch = TensorDict({"observation": torch.zeros(3, 12), "action": torch.tensor([0, 2, 1]),
                        "demo": torch.tensor([True, True, False])}, [3])
    q = torch.tensor([[5.0, 1.0, 2.0, 3.0],    # demonstrated 0 leads by > 0.8: no loss
                      [1.0, 1.5, 1.2, 0.0],    # demonstrated 2: max(Q + 0.8 off a_E) = 2.3, minus 1.2
                      [9.0, 0.0, 0.0, 0.0]])   # not a demonstration: ignored
    network = loss.value_network.module[0].module
    network.forward = lambda x: q  # noqa: E731  (the Q-values above, whatever the input)
    value = large_margin_loss(loss, batch, margin=0.8)
    assert value.item() == pytest.approx((0.0 + (2.3 - 1.2)) / 2)


def test_demonstrations_are_astar_episodes_and_are_reused(tmp_path):
    cfg = DQNConfig(**SMALL, observations=("subgoal",), demo_episodes=2, n_steps=3, max_steps=120).validate()
    seeds = demo_world_seeds(cfg)
    assert seeds == demo_world_seeds(cfg) and len(seeds) == 2 and all(s < 2**30 for s in seeds)
    preprocessing = ReplayPreprocessing(cfg)
    data, summary = collect_demonstrations(cfg, preprocessing)
    assert summary["episodes"] == 2 and summary["frames"] == data.shape[0] > 0
    assert set(data.keys()) >= {"dqn_input", "action", "steps_to_next_obs"}
    assert int(data["next", "done"].sum()) == 2 or summary["frames"] == 2 * 120
    first, _ = load_or_collect(cfg, preprocessing, tmp_path)
    again, _ = load_or_collect(cfg, preprocessing, tmp_path)  # read back from demos.pt
    assert (tmp_path / "demos.pt").is_file()
    torch.testing.assert_close(first["action"], again["action"])
    torch.testing.assert_close(first["action"], data["action"])


def test_demo_batches_mix_in_the_fraction():
    cfg = DQNConfig(**{**SMALL, "batch_size": 16}, demo_episodes=1, demo_fraction=0.25).validate()
    parts = make_parts(cfg)
    agent = TensorDict({"observation": torch.zeros(40, 12), "action": torch.zeros(40, dtype=torch.int64),
                        "next": {"observation": torch.zeros(40, 12), "reward": torch.zeros(40, 1),
                                 "done": torch.zeros(40, 1, dtype=torch.bool),
                                 "terminated": torch.zeros(40, 1, dtype=torch.bool),
                                 "truncated": torch.zeros(40, 1, dtype=torch.bool)}}, [40])
    parts.buffer.extend(agent)
    demos = agent[:10].clone()
    demos["action"] = torch.full((10,), 3)
    parts.learner.set_demonstrations(demo_storage(demos))
    batch = parts.learner.sample()
    assert int(batch["demo"].sum()) == 4 and batch["action"][batch["demo"]].eq(3).all()
    assert batch["action"][~batch["demo"]].eq(0).all()
    assert parts.learner.sample(demos_only=True)["demo"].all()
    assert torch.isfinite(parts.learner.update())


@pytest.mark.parametrize("field, value, message", [
    ("eps_schedule", "cosine", "eps_schedule must be one of"),
    ("shaping_scale", -1.0, "shaping_scale >= 0"),
    ("near_obstacle_penalty", 1.0, "near_obstacle_penalty <= 0"),
    ("stall_penalty", 0.5, "stall_penalty <= 0"),
    ("stall_after", 0, "stall_after must be > 0"),
    ("demo_fraction", 1.0, "0 < demo_fraction < 1"),
    ("observations", ("xray",), "unknown perception block"),
    ("dueling", "yes", "dueling must be true or false"),
])
def test_bad_reward_and_piece_options(field, value, message):
    with pytest.raises(MjnavError, match=message):
        DQNConfig(**{field: value}).validate()


def test_curriculum_stages_and_threshold():
    cfg = DQNConfig(tier="all-v1", num_envs=4, curriculum=True, curriculum_threshold=0.7).validate()
    assert [world_tiers(cfg, k) for k in range(3)] == [
        ["low-v1"] * 4, ["low-v1", "medium-v1"] * 2, ["low-v1", "medium-v1", "high-v1", "low-v1"]]
    assert world_tiers(cfg) == world_tiers(cfg, 2)  # no stage: the whole mixture
    val = {"low-v1": (0.8, 0.7), "medium-v1": (0.5, 0.4), "high-v1": (0.1, 0.1)}
    assert next_stage(cfg, 0, val) == 1           # low alone: 0.8 >= 0.7
    assert next_stage(cfg, 1, val) == 1           # low and medium: 0.65 < 0.7
    assert next_stage(cfg, 1, {**val, "medium-v1": (0.6, 0.5)}) == 2
    assert next_stage(cfg, 2, {t: (1.0, 1.0) for t in val}) == 2  # the last stage
    plain = DQNConfig(tier="all-v1").validate()
    assert next_stage(plain, 0, {t: (1.0, 1.0) for t in val}) == 0
    with pytest.raises(MjnavError, match="curriculum needs a tier mixture"):
        DQNConfig(tier="low", curriculum=True).validate()


def test_curriculum_moves_on_and_resumes_at_its_stage(tmp_path, monkeypatch):
    from mjnav.training.dqn import loop

    monkeypatch.setattr(loop, "next_stage", lambda cfg, stage, validation: min(stage + 1, 2))
    cfg = DQNConfig(**{**SMALL, "tier": "all-v1", "num_envs": 2, "max_steps": 20, "episodes": 4, "eval_every": 2,
                       "eval_episodes": 1, "eval_tiers": ("low-v1",)}, curriculum=True)
    run = loop.train(cfg, out_dir=tmp_path / "r", progress=False)
    stages = (run / "log" / "dqn" / "scalars" / "curriculum_stage.csv").read_text().split()
    assert [line.split(",")[1] for line in stages] == ["1.0"]  # moved on after the check at episode 2
    ckpt = torch.load(run / "checkpoint" / "last.pt", weights_only=False)
    assert ckpt["counters"]["stage"] == 1
    loop.train(resume=run, episodes=8, progress=False)  # moves on at the check of episode 6
    assert torch.load(run / "checkpoint" / "last.pt", weights_only=False)["counters"]["stage"] == 2


def test_progress_shaping_pays_geodesic_progress_and_nothing_for_standing_still():
    t = TrainingReward(gamma=0.99, shaping_scale=10.0, shaping="progress")
    out = t.shaped(_col(-0.5, -0.5, -120.0), _col(10.0, 10.0, 4.0), _col(9.9, 10.0, 3.9),
                   _col(False, False, True, dtype=torch.bool), _col(0, 0, 0), torch.ones(3, 8),
                   _col(False, False, False, dtype=torch.bool))
    assert out[:, 0].tolist() == pytest.approx([-0.5 + 1.0, -0.5, -120.0 + 1.0], abs=1e-4)
    # Ng's form pays a standing robot (1 - gamma) * scale * geodesic per step: why it is not the preset's.
    ng = TrainingReward(gamma=0.99, shaping_scale=10.0)
    still = ng.shaped(_col(0.0), _col(10.0), _col(10.0), _col(False, dtype=torch.bool), _col(0), torch.ones(1, 8),
                      _col(False, dtype=torch.bool))
    assert still.item() == pytest.approx(0.01 * 10.0 * 10.0)
    with pytest.raises(MjnavError, match="shaping must be one of"):
        DQNConfig(shaping="habitat").validate()
