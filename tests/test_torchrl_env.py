"""The TorchRL and Gymnasium faces of the navigation task."""

from __future__ import annotations

import subprocess
import sys

import pytest
import torch

import mjnav
from mjnav.errors import MjnavError
from mjnav.sim.tiers import TIERS
from mjnav.envs.torchrl_env import make_torchrl_env
from mjnav.tasks.spaces import OUTCOME_FLAGS, REWARD_TERMS


def _terms_sum(td):
    return sum(td["next", "reward_terms", k] for k in REWARD_TERMS)


@pytest.mark.parametrize("tier", list(TIERS))
def test_check_env_specs_every_tier(tier):
    from torchrl.envs.utils import check_env_specs

    env = make_torchrl_env(tier, seed=0)
    check_env_specs(env, seed=0)
    env.close()


def test_check_env_specs_batched():
    from torchrl.envs.utils import check_env_specs

    env = make_torchrl_env("medium", seed=1, num_envs=3)
    assert env.batch_size == torch.Size([3])
    check_env_specs(env, seed=1)
    env.close()


def test_top_level_factory_and_keys():
    env = mjnav.make_torchrl_env("low", seed=0)
    td = env.rollout(5)
    for key in ("observation", "lidar", "action", ("next", "reward"), ("next", "done"), ("next", "terminated"),
                ("next", "truncated"), *(("next", f) for f in OUTCOME_FLAGS),
                *(("next", "reward_terms", k) for k in REWARD_TERMS), ("next", "path_length"),
                ("next", "shortest_path_length")):
        assert key in td.keys(include_nested=True), key
    assert td["observation"].shape == (5, 12) and td["lidar"].shape == (5, TIERS["low"].lidar.beams)
    assert td["observation"].dtype == torch.float32
    env.close()


def test_reward_terms_sum_and_truncation():
    env = make_torchrl_env("medium", seed=2, num_envs=2, max_steps=6)
    td = env.rollout(6, break_when_any_done=False)
    assert torch.allclose(_terms_sum(td), td["next", "reward"])
    nxt = td["next"]
    # Every world ended by step 6: terminated (with its outcome flag) or truncated, never both.
    assert nxt["done"][:, -1].all()
    assert not (nxt["terminated"] & nxt["truncated"]).any()
    assert torch.equal(nxt["done"], nxt["terminated"] | nxt["truncated"])
    flags = nxt["success"] | nxt["collision"] | nxt["tipped"]
    assert torch.equal(flags, nxt["terminated"])
    env.close()


def test_independent_partial_reset_and_distinct_worlds():
    env = make_torchrl_env("low", seed=3, num_envs=3)
    td = env.reset()
    lengths = td["shortest_path_length"].reshape(-1)
    assert len(set(lengths.tolist())) == 3, "each world must get its own seed"
    td["action"] = torch.zeros(3, dtype=torch.int64)
    stepped = env.step(td)["next"]
    # What the collector does when world 0 alone is done: reset with a mask.
    mask = torch.tensor([[True], [False], [False]])
    after = env.reset(stepped.clone().set("_reset", mask))
    assert [w.task.step_count for w in env.worlds] == [0, 1, 1]
    assert torch.equal(after["observation"][1:], stepped["observation"][1:])
    assert not after["done"].any()
    assert after["shortest_path_length"][0] != lengths[0]
    env.close()


def test_same_seed_same_rollout():
    def run():
        env = make_torchrl_env("low", seed=7, num_envs=2)
        torch.manual_seed(0)
        td = env.rollout(8, break_when_any_done=False)
        env.close()
        return td

    a, b = run(), run()
    assert torch.equal(a["next", "observation"], b["next", "observation"])
    assert torch.equal(a["action"], b["action"])


def test_bad_inputs():
    with pytest.raises(MjnavError, match="num_envs"):
        make_torchrl_env("low", num_envs=0)
    with pytest.raises(MjnavError, match="unknown tier"):
        make_torchrl_env("extreme")
    with pytest.raises(MjnavError, match="seed"):
        make_torchrl_env("low", seed=-1)


# ---- Gymnasium -----------------------------------------------------------------
def test_gymnasium_checker_and_registration():
    import gymnasium as gym
    from gymnasium.utils.env_checker import check_env

    import mjnav.envs.gym_env as gym_env

    assert set(gym_env.ENV_IDS.values()) <= set(gym.registry)
    env = gym.make("mjnav/Navigate-medium-v1")
    check_env(env.unwrapped, skip_render_check=True)
    env.close()


def test_gymnasium_episode_semantics():
    import gymnasium as gym

    import mjnav.envs.gym_env  # noqa: F401

    env = gym.make("mjnav/Navigate-low-v1", max_steps=5)
    obs, info = env.reset(seed=11)
    assert obs["state"].shape == (12,) and info["world_seed"] >= 0
    for _ in range(5):
        obs, reward, terminated, truncated, info = env.step(0)
        assert reward == pytest.approx(sum(info["reward_terms"].values()))
        if terminated or truncated:
            break
    assert terminated or truncated
    assert terminated == (info["outcome"] in ("success", "collision", "tipped"))
    assert truncated == (info["outcome"] == "timeout")
    _, info2 = env.reset(seed=11)
    _, info3 = env.reset(seed=11)
    assert info2["world_seed"] == info3["world_seed"]
    env.close()


def test_import_mjnav_registers_nothing():
    code = ("import gymnasium, mjnav; "
            "assert not any(k.startswith('mjnav/') for k in gymnasium.registry); "
            "gymnasium.make('mjnav.envs.gym_env:mjnav/Navigate-high-v1').close()")
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120,
                   env={**__import__("os").environ, "MUJOCO_GL": "egl"})


def test_front_ends_pass_actions_through_to_the_task_check():
    """A fractional action is refused, not truncated, by every front-end."""
    import gymnasium as gym

    import mjnav.envs.gym_env  # noqa: F401  (registers the ids)
    from mjnav.errors import MjnavError

    env = make_torchrl_env("low", seed=0)
    td = env.reset()
    td["action"] = torch.tensor(2.7)
    with pytest.raises(MjnavError):
        env.step(td)
    genv = gym.make("mjnav/Navigate-low-v1")
    genv.reset(seed=0)
    with pytest.raises(MjnavError):
        genv.unwrapped.step(2.7)


@pytest.mark.parametrize("num_envs, action", [(1, [1, 1, 0, 0]), (1, [0, 0, 0, 0]), (2, [[0, 1, 0, 0], [1, 0, 0, 0]])])
def test_an_action_that_is_not_one_index_per_world_is_refused(num_envs, action):
    env = mjnav.make_torchrl_env("low-v1", num_envs=num_envs)
    td = env.reset()
    td["action"] = torch.tensor(action)
    with pytest.raises(MjnavError, match="one integer in 0..3 per world"):
        env.step(td)
    td["action"] = torch.zeros((num_envs,) if num_envs > 1 else (), dtype=torch.int64)
    env.step(td)  # a right action still steps
