"""The optional perception blocks (``proprio``, ``elevation``) in the dm_env, TorchRL and
Gymnasium front-ends (issue 12, item 5)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

import mjnav
from mjnav.errors import MjnavError
from mjnav.tasks.perception import (ELEVATION_AHEAD, ELEVATION_GRID, ELEVATION_SPACING, PERCEPTION_OPTIONS,
                                    PROPRIO_SIZE, Perception, check_perception)
from tests.helpers import EMPTY, place_robot

BOTH = ("proprio", "elevation")
SHAPES = {"proprio": (PROPRIO_SIZE,), "elevation": (ELEVATION_GRID * ELEVATION_GRID,)}
DEFAULT_KEYS = {"state", "lidar", "pose", "goal"}
CENTRE = (ELEVATION_GRID - 1) // 2


def _chassis_z(env) -> float:
    return float(env.physics.bind(env.task.robot.chassis).xpos[2])


# ---- the option check ------------------------------------------------------------
def test_check_perception_canonical_and_errors():
    assert PERCEPTION_OPTIONS[:2] == BOTH  # then issue 21's blocks (tests/test_observations.py)
    assert check_perception(None) == check_perception(()) == ()
    assert check_perception("elevation") == ("elevation",)
    assert check_perception(["elevation", "proprio", "elevation"]) == BOTH
    for bad in (("lidar3d",), "camera", 3, ("proprio", None)):
        with pytest.raises(MjnavError) as info:
            check_perception(bad)
        assert "\n" not in str(info.value)


def test_bad_perception_name_in_every_front_end():
    import gymnasium as gym

    import mjnav.envs.gym_env  # noqa: F401  (registers the ids)

    with pytest.raises(MjnavError, match="perception"):
        mjnav.make_env("low", perception=("depth",))
    with pytest.raises(MjnavError, match="perception"):
        mjnav.make_torchrl_env("low", perception="depth")
    with pytest.raises(MjnavError, match="perception"):
        gym.make("mjnav/Navigate-low-v2", perception=("proprio", "depth"))


def test_elevation_grid_layout():
    """Row-major, rows from behind to ahead, columns from right to left."""
    p = Perception(mjnav.get_tier("low"), BOTH)
    g = p.grid_offsets.reshape(ELEVATION_GRID, ELEVATION_GRID, 2)
    half = CENTRE * ELEVATION_SPACING
    assert np.allclose(g[0, 0], [ELEVATION_AHEAD - half, -half])  # behind, right
    assert np.allclose(g[-1, -1], [ELEVATION_AHEAD + half, half])  # ahead, left
    assert np.allclose(g[CENTRE, CENTRE], [ELEVATION_AHEAD, 0.0])
    assert np.all(np.diff(g[:, 0, 0]) > 0) and np.all(np.diff(g[0, :, 1]) > 0)
    # A robot at (1, 2) facing +y: "ahead" is +y, "left" is -x.
    pts = p.elevation_points(1.0, 2.0, math.pi / 2).reshape(ELEVATION_GRID, ELEVATION_GRID, 2)
    assert np.allclose(pts[CENTRE, CENTRE], [1.0, 2.0 + ELEVATION_AHEAD])
    assert np.allclose(pts[CENTRE, -1], [1.0 - half, 2.0 + ELEVATION_AHEAD])
    assert p.shapes == SHAPES and set(p.bounds) == set(BOTH)


# ---- dm_env ----------------------------------------------------------------------
def test_dm_shapes_and_default_observations_unchanged():
    plain = mjnav.make_env("low", seed=4)
    rich = mjnav.make_env("low", seed=4, perception=BOTH)
    assert set(plain.observation_spec()) == DEFAULT_KEYS
    spec = rich.observation_spec()
    assert set(spec) == DEFAULT_KEYS | set(BOTH)
    for key, shape in SHAPES.items():
        assert spec[key].shape == shape and spec[key].dtype == np.float32
    a, b = plain.reset(), rich.reset()
    for step in range(4):
        for key in DEFAULT_KEYS:
            assert np.array_equal(a.observation[key], b.observation[key]), (step, key)
        for key, shape in SHAPES.items():
            assert b.observation[key].shape == shape and b.observation[key].dtype == np.float32
            lo, hi = rich.task._perception.bounds[key]
            assert np.all((b.observation[key] >= lo) & (b.observation[key] <= hi))
        assert a.reward == b.reward
        a, b = plain.step(0), rich.step(0)
    plain.close()
    rich.close()


@pytest.mark.parametrize("tier, overrides", [("low", {"flat_terrain": True}),
                                             ("low-v1", {"terrain_amplitude": 0.0})])
def test_flat_world_elevation_and_proprio_at_rest(tier, overrides):
    env = mjnav.make_env(tier, seed=1, perception=BOTH, **overrides, **EMPTY)
    env.reset()
    assert np.all(env.task.world.heights == 0.0)
    for _ in range(5):
        ts = env.step(3)  # stop: settle
    obs = ts.observation
    assert np.all(np.abs(obs["elevation"]) < 5e-3), np.abs(obs["elevation"]).max()
    proprio = obs["proprio"]
    assert np.all(np.abs(proprio[:2]) < 0.02), proprio  # roll, pitch / 60 deg: under 1.2 deg
    assert np.all(np.abs(proprio) < 0.05), proprio  # rates and wheel speeds ~0 at rest
    for _ in range(10):
        ts = env.step(0)  # forward
    proprio = ts.observation["proprio"]
    assert np.all(proprio[4:] > 0.8), proprio  # both wheels near full forward speed
    assert np.all(np.abs(proprio[:2]) < 0.02), proprio
    assert np.all(np.abs(ts.observation["elevation"]) < 5e-3)
    env.close()


def _vantage(world, spec, peak_xy):
    """A flat spot 0.6-1.2 m from the peak, well below it, facing it: (x, y, yaw, row)."""
    best = None
    for distance in (0.6, 0.8, 1.0, 1.2):
        for k in range(24):
            yaw = 2 * math.pi * k / 24
            x = peak_xy[0] - distance * math.cos(yaw)
            y = peak_xy[1] - distance * math.sin(yaw)
            ring = np.array([[x + 0.3 * math.cos(a), y + 0.3 * math.sin(a)] for a in np.linspace(0, 2 * math.pi, 12)])
            ground = world.terrain_height(np.vstack([ring, [[x, y]]]))
            if np.ptp(ground) > 0.02:
                continue
            rise = float(world.terrain_height(np.array(peak_xy))) - float(ground[-1])
            if best is None or rise > best[0]:
                row = CENTRE + round((distance - ELEVATION_AHEAD) / ELEVATION_SPACING)
                best = (rise, (x, y, yaw, row))
    return best


def test_elevation_reflects_a_raised_feature():
    """Robot on flat ground facing the world's highest point: the elevation cell on
    the peak reads the rise, and every cell matches the heightfield."""
    for world_seed in range(20):
        env = mjnav.make_env("medium", seed=0, world_seeds=[world_seed], perception=BOTH, **EMPTY)
        env.reset()
        task = env.task
        world, spec = task.world, task.spec
        n = world.heights.shape[0]
        coords = np.linspace(-spec.arena_half, spec.arena_half, n)
        inner = np.abs(coords) < spec.arena_half - 3.0
        masked = np.where(inner[:, None] & inner[None, :], world.heights, -np.inf)
        i, j = np.unravel_index(np.argmax(masked), masked.shape)
        peak = (float(coords[j]), float(coords[i]))  # heights[i, j] sits at x = coords[j], y = coords[i]
        found = _vantage(world, spec, peak)
        if found is not None and found[0] > 0.15:
            break
        env.close()
    else:
        pytest.fail("no world with a raised feature and a flat vantage point")
    rise, (x, y, yaw, row) = found
    ts = place_robot(env, x, y, yaw)
    assert ts.observation["state"] is not None and task.outcome is None
    elevation = ts.observation["elevation"]
    px, py, pyaw = ts.observation["pose"]
    assert math.hypot(px - x, py - y) < 0.05
    # Every cell is the heightfield at its grid point, relative to the axle - wheel radius.
    pts = task._perception.elevation_points(px, py, pyaw)
    expected = world.terrain_height(pts) - (_chassis_z(env) - spec.robot.wheel_radius)
    assert np.allclose(elevation, expected, atol=1e-5)
    # The cell on the peak reads the feature's rise over the robot's ground.
    on_peak = elevation[row * ELEVATION_GRID + CENTRE]
    assert on_peak > 0.1
    assert on_peak == pytest.approx(rise, abs=0.03)
    assert on_peak >= elevation.max() - 0.05
    # The cells just behind the robot are its own flat ground.
    assert np.all(np.abs(elevation[:ELEVATION_GRID]) < 0.04)
    env.close()


def test_same_seed_same_elevation_bits():
    def run():
        env = mjnav.make_env("medium", seed=9, perception=BOTH)
        out = [env.reset().observation]
        for a in (0, 0, 1, 0, 2, 0):
            out.append(env.step(a).observation)
        env.close()
        return [(o["elevation"].tobytes(), o["proprio"].tobytes()) for o in out]

    a, b = run(), run()
    assert a == b
    assert len({e for e, _ in a}) > 1  # the grid moves with the robot


# ---- TorchRL ---------------------------------------------------------------------
@pytest.mark.parametrize("num_envs", [1, 2])
def test_torchrl_specs_and_shapes(num_envs):
    from torchrl.envs.utils import check_env_specs

    env = mjnav.make_torchrl_env("low", seed=0, num_envs=num_envs, perception=BOTH)
    batch = () if num_envs == 1 else (num_envs,)
    check_env_specs(env, seed=0)
    for key, shape in SHAPES.items():
        assert env.observation_spec[key].shape == (*batch, *shape)
        assert env.observation_spec[key].dtype == torch.float32
    td = env.rollout(3, break_when_any_done=False)
    for key, shape in SHAPES.items():
        assert td[key].shape == (*batch, 3, *shape) and td[key].dtype == torch.float32
        assert td["next", key].shape == (*batch, 3, *shape)
        assert env.observation_spec[key].is_in(td["next", key][..., 0, :])
    # The blocks are the dm_env task's, world for world.
    world_obs = env.worlds[0].task._obs
    last = td["next", "elevation"][..., -1, :].reshape(num_envs, -1)[0]
    assert np.array_equal(last.numpy(), world_obs["elevation"])
    env.close()


def test_torchrl_default_keys_unchanged():
    from torchrl.envs.utils import check_env_specs

    plain = mjnav.make_torchrl_env("low", seed=5)
    rich = mjnav.make_torchrl_env("low", seed=5, perception="proprio")
    assert not ({"proprio", "elevation"} & set(plain.observation_spec.keys()))
    assert set(rich.observation_spec.keys()) == set(plain.observation_spec.keys()) | {"proprio"}
    torch.manual_seed(0)
    a = plain.rollout(4, break_when_any_done=False)
    torch.manual_seed(0)
    b = rich.rollout(4, break_when_any_done=False)
    assert torch.equal(a["next", "observation"], b["next", "observation"])
    assert torch.equal(a["next", "lidar"], b["next", "lidar"])
    assert "proprio" not in a.keys(include_nested=True) and "elevation" not in b.keys(include_nested=True)
    check_env_specs(plain, seed=5)
    plain.close()
    rich.close()


# ---- Gymnasium -------------------------------------------------------------------
def test_gymnasium_spaces_and_checker():
    import gymnasium as gym
    from gymnasium.utils.env_checker import check_env

    import mjnav.envs.gym_env  # noqa: F401

    env = gym.make("mjnav/Navigate-low-v2", perception=BOTH)
    space = env.observation_space
    assert set(space.spaces) == {"state", "lidar", *BOTH}
    for key, shape in SHAPES.items():
        assert space[key].shape == shape and space[key].dtype == np.float32
    check_env(env.unwrapped, skip_render_check=True)
    obs, _ = env.reset(seed=3)
    obs, *_ = env.step(0)
    for key, shape in SHAPES.items():
        assert obs[key].shape == shape and obs[key].dtype == np.float32
    assert obs in space
    env.close()
    plain = gym.make("mjnav/Navigate-low-v2")
    assert set(plain.observation_space.spaces) == {"state", "lidar"}
    assert set(plain.reset(seed=3)[0]) == {"state", "lidar"}
    plain.close()


def test_gymnasium_ids_for_every_published_version():
    import gymnasium as gym

    from mjnav.envs import gym_env
    from mjnav.sim.tiers import TIER_VERSIONS, TIERS

    for name, versions in TIER_VERSIONS.items():
        for version, spec in versions.items():
            env_id = f"mjnav/Navigate-{name}-{version}"
            assert env_id in gym.registry
            assert gym_env.VERSIONED_ENV_IDS[spec.id] == env_id
            assert mjnav.get_tier(gym.spec(env_id).kwargs["tier"]) == spec
        assert gym_env.ENV_IDS[name] == f"mjnav/Navigate-{name}-{TIERS[name].version}"
    assert set(gym_env.ENV_IDS.values()) <= set(gym.registry)
    env = gym.make("mjnav/Navigate-high-v1")
    assert env.unwrapped.tier_spec == TIER_VERSIONS["high"]["v1"]
    env.close()
