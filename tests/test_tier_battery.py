"""One battery, run over every tier (dm_control suite_test style)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from dm_env import test_utils

import mjnav
from mjnav.sim.world import generate_world
from tests.helpers import EMPTY, FLAT, TIER_NAMES, place_box, place_robot


@pytest.fixture(scope="module", params=TIER_NAMES)
def tier(request):
    return request.param


def test_compile_and_reset(tier):
    env = mjnav.make_env(tier, seed=0)
    ts = env.reset()
    obs = ts.observation
    assert ts.first()
    assert obs["state"].shape == (12,) and obs["state"].dtype == np.float32
    assert obs["lidar"].shape == (env.task.spec.lidar.beams,)
    assert obs["pose"].shape == (3,) and obs["goal"].shape == (2,)
    assert np.all(obs["state"][:8] >= 0) and np.all(obs["state"][:8] <= 1)
    assert -1 <= obs["state"][9] <= 1
    spec = env.observation_spec()
    for key, value in obs.items():
        assert spec[key].shape == value.shape
        assert spec[key].dtype == value.dtype


def _conformance_class(tier_name):
    class Conformance(test_utils.EnvironmentTestMixin):
        def make_object_under_test(self):
            return mjnav.make_env(tier_name, seed=3)

        def make_action_sequence(self):
            rng = np.random.default_rng(0)
            for _ in range(60):
                yield np.int64(rng.integers(4))

    return Conformance


import unittest  # noqa: E402

for _name in TIER_NAMES:
    globals()[f"TestConformance_{_name}"] = type(
        f"TestConformance_{_name}", (_conformance_class(_name), unittest.TestCase), {})


def _rollout(env, actions):
    out = [env.reset().observation]
    for a in actions:
        ts = env.step(a)
        out.append(ts.observation)
        if ts.last():
            out.append(env.reset().observation)
    return out


def test_determinism(tier):
    actions = np.random.default_rng(1).integers(0, 4, 80)
    a = _rollout(mjnav.make_env(tier, seed=11), actions)
    b = _rollout(mjnav.make_env(tier, seed=11), actions)
    assert len(a) == len(b)
    for oa, ob in zip(a, b):
        for key in oa:
            assert np.array_equal(oa[key], ob[key]), key


def test_world_is_pure_function_of_seed(tier):
    spec = mjnav.get_tier(tier)
    w1, w2, w3 = generate_world(spec, 5), generate_world(spec, 5), generate_world(spec, 6)
    assert w1.fingerprint() == w2.fingerprint()
    assert np.array_equal(w1.heights, w2.heights)
    assert w1.fingerprint() != w3.fingerprint()
    assert not np.array_equal(w1.heights, w3.heights)


def test_different_env_seeds_give_different_worlds(tier):
    e1, e2 = mjnav.make_env(tier, seed=1), mjnav.make_env(tier, seed=2)
    e1.reset(), e2.reset()
    assert e1.task.world.fingerprint() != e2.task.world.fingerprint()


def test_goal_distance_and_reachability_over_many_worlds(tier):
    spec = mjnav.get_tier(tier)
    for seed in range(25):
        w = generate_world(spec, seed)
        d = float(np.hypot(*(w.goal - w.start[:2])))
        assert spec.goal_distance[0] <= d <= spec.goal_distance[1]
        assert math.isfinite(w.shortest_path_length) and w.shortest_path_length >= d - 1e-9
        assert w.static_map.clearance[w.static_map.world_to_cell(w.start[:2])] > spec.robot.footprint_radius
        for mover in w.movers:
            assert spec.moving_speed[0] <= mover.speed <= spec.moving_speed[1]
            p0 = mover.positions(np.zeros(1))[0]
            assert np.linalg.norm(p0 - w.start[:2]) > 1.0 and np.linalg.norm(p0 - w.goal) > 1.0


def test_obstacle_counts_match_spec(tier):
    spec = mjnav.get_tier(tier)
    w = generate_world(spec, 0)
    assert w.n_static_boxes + len(w.cylinders) == spec.n_static
    assert len(w.movers) == spec.n_moving
    assert len(w.rocks) == spec.n_debris_patches * spec.rocks_per_patch


@pytest.mark.parametrize("action,expect_distance,expect_turn", [(0, 1.0, 0.0), (1, 0.0, 1.2), (2, 0.0, -1.2)])
def test_kinematics_on_flat_ground(tier, action, expect_distance, expect_turn):
    env = mjnav.make_env(tier, seed=0, **FLAT, **EMPTY)
    env.reset()
    ts = place_robot(env, 0.0, 0.0, 0.3)
    p0 = ts.observation["pose"].copy()
    for _ in range(10):  # 1 s at the 0.1 s control period
        ts = env.step(action)
    p1 = ts.observation["pose"]
    dist = float(np.hypot(*(p1[:2] - p0[:2])))
    turn = math.atan2(math.sin(p1[2] - p0[2]), math.cos(p1[2] - p0[2]))
    if expect_distance:
        assert dist == pytest.approx(expect_distance, rel=0.1)
        assert abs(turn) < 0.1
    else:
        assert dist < 0.05
        assert turn == pytest.approx(expect_turn, rel=0.1)


def test_lidar_reads_obstacle_at_known_distance(tier):
    env = mjnav.make_env(tier, seed=0, **{**EMPTY, **FLAT, "n_static": 1})
    env.reset()
    place_box(env, 0, 2.0, 0.0, 0.25)  # near face 1.75 m ahead of a robot at the origin
    ts = place_robot(env, 0.0, 0.0, 0.0)
    assert np.allclose(ts.observation["pose"][:2], 0.0, atol=0.02), ts.observation["pose"]
    scan = ts.observation["lidar"]
    spec = env.task.spec.lidar
    assert scan[0] == pytest.approx(1.75, abs=spec.quantum)
    assert np.allclose(np.round(scan / spec.quantum) * spec.quantum, scan, atol=1e-5)
    # Behind the robot the nearest wall is ~9.9 m away: beyond range reads max range.
    assert scan[len(scan) // 2] == pytest.approx(spec.max_range)
    assert ts.observation["state"][0] == pytest.approx(scan[0] / spec.max_range, abs=1e-3)


def test_collision_ends_episode_with_collision_term(tier):
    env = mjnav.make_env(tier, seed=0, **{**EMPTY, **FLAT, "n_static": 1})
    env.reset()
    place_box(env, 0, 1.0, 0.0, 0.25)
    place_robot(env, 0.0, 0.0, 0.0)
    for _ in range(30):
        ts = env.step(0)
        if ts.last():
            break
    assert env.task.outcome == "collision"
    assert env.task.reward_terms["collision"] == mjnav.get_tier(tier).reward.collision
    assert ts.discount == 0.0


def test_driving_over_debris_is_not_a_collision(tier):
    spec = mjnav.get_tier(tier)
    env = mjnav.make_env(tier, seed=0, n_static=0, n_moving=0, n_passages=0, n_chicanes=0,
                         n_debris_patches=1, rocks_per_patch=8, **FLAT)
    env.reset()
    model, data = env.physics.model.ptr, env.physics.data.ptr
    rock_ids = env.physics.bind(env.task.arena._rocks).element_id
    xs = np.linspace(0.6, 1.6, len(rock_ids))
    for gid, x, side in zip(rock_ids, xs, np.tile([1, -1], len(rock_ids))):
        xy = np.array([x, side * spec.robot.wheelbase / 2])  # under the wheels
        model.geom_pos[gid] = [xy[0], xy[1], float(env.task.world.terrain_height(xy))]
    place_robot(env, 0.0, 0.0, 0.0)
    touched = False
    for _ in range(25):
        ts = env.step(0)
        for c in data.contact:
            touched |= bool(np.isin(c.geom, rock_ids).any())
        assert not (ts.last() and env.task.outcome == "collision")
    assert touched, "the wheels never touched the rocks"
    assert ts.observation["pose"][0] > 1.8


def test_reward_terms_sum_to_reward(tier):
    env = mjnav.make_env(tier, seed=4)
    env.reset()
    rng = np.random.default_rng(2)
    for _ in range(120):
        ts = env.step(int(rng.integers(4)))
        assert ts.reward == pytest.approx(sum(env.task.reward_terms.values()))
        assert env.task.reward_terms["time"] == -0.5
        if ts.last():
            assert env.task.outcome in ("success", "collision", "tipped", "timeout")
            assert ts.discount == (1.0 if env.task.outcome == "timeout" else 0.0)
            env.reset()


def test_turn_reversal_penalty(tier):
    env = mjnav.make_env(tier, seed=0, **FLAT, **EMPTY)
    env.reset()
    env.step(1)
    assert env.task.reward_terms["turn_reversal"] == 0.0
    env.step(2)
    assert env.task.reward_terms["turn_reversal"] == -10.0
    env.step(2)
    assert env.task.reward_terms["turn_reversal"] == 0.0


def test_timeout_is_truncation(tier):
    env = mjnav.make_env(tier, seed=0, max_steps=5, **FLAT, **EMPTY)
    env.reset()
    for _ in range(5):
        ts = env.step(3)
    assert ts.last() and env.task.outcome == "timeout" and ts.discount == 1.0


def test_moving_obstacle_hitting_a_standing_robot_is_a_collision(tier):
    spec = mjnav.get_tier(tier)
    env = mjnav.make_env(tier, seed=0, **{**EMPTY, **FLAT, "n_moving": 1})
    env.reset()
    place_robot(env, 0.0, 0.0, 0.0)
    task = env.task
    # Re-aim the mover: from 3 m ahead straight through the robot at the tier's top speed.
    speed = spec.moving_speed[1]
    t = np.arange(len(task._mover_traj)) * spec.physics_dt
    x = 3.0 - speed * (t - t[task._substep])
    task._mover_traj[:, 0, 0] = x
    task._mover_traj[:, 0, 1] = 0.0
    for _ in range(60):
        ts = env.step(3)
        if ts.last():
            break
    assert task.outcome == "collision"
    assert ts.discount == 0.0


def test_collision_broadphase_changes_nothing(tier):
    """Gating the per-substep contact check by the scan gives the same episodes as checking always."""
    def episodes(always_check):
        # v2 on flattened terrain: random driving there mostly ends stuck before it meets
        # an obstacle, and the check under test is about obstacles only.
        flat = FLAT if mjnav.get_tier(tier).features.any else {}
        env = mjnav.make_env(tier, seed=21, **flat)
        if always_check:
            env.task._contact_check_range = float("inf")
        rng = np.random.default_rng(5)
        out = []
        env.reset()
        for _ in range(300):
            ts = env.step(int(rng.choice(4, p=[0.7, 0.1, 0.1, 0.1])))
            if ts.last():
                out.append((env.task.outcome, env.task.step_count))
                env.reset()
        return out

    gated, always = episodes(False), episodes(True)
    assert gated == always
    assert any(outcome == "collision" for outcome, _ in always)


@pytest.mark.parametrize("sees_terrain", [False, True])
def test_ray_culling_changes_no_reading(tier, sees_terrain):
    """Leaving out-of-range geoms out of the scan gives the same observations, bit for bit."""
    def make(culling):
        env = mjnav.make_env(tier, seed=8, lidar={"sees_terrain": sees_terrain})
        env.task.ray_culling = culling
        return env

    culled, full = make(True), make(False)
    rng = np.random.default_rng(2)
    obs_c, obs_f = culled.reset().observation, full.reset().observation
    n_culled = 0
    for _ in range(250):
        for key in obs_c:
            np.testing.assert_array_equal(obs_c[key], obs_f[key], err_msg=key)
        task = culled.task
        offset = culled.physics.data.geom_xpos[task._cull, :2] - task._lidar_xy
        n_culled += int(np.sum(np.einsum("ij,ij->i", offset, offset) > task._cull_reach_sq))
        action = int(rng.choice(4, p=[0.7, 0.1, 0.1, 0.1]))
        ts_c, ts_f = culled.step(action), full.step(action)
        assert ts_c.reward == ts_f.reward and ts_c.step_type == ts_f.step_type
        obs_c, obs_f = ts_c.observation, ts_f.observation
        if ts_c.last():
            obs_c, obs_f = culled.reset().observation, full.reset().observation
    assert n_culled > 0  # the check is not vacuous: geoms really were left out
    # The culled geoms got their looks back after every scan.
    model = culled.physics.model
    np.testing.assert_array_equal(model.geom_matid, full.physics.model.geom_matid)
    np.testing.assert_array_equal(model.geom_rgba, full.physics.model.geom_rgba)


def test_observation_is_fresh_after_every_step(tier):
    """The dm_env observation is the state at the end of the step, not a substep earlier."""
    env = mjnav.make_env(tier, seed=8)
    env.reset()
    for a in [0, 0, 1, 0, 2, 3, 0]:
        ts = env.step(a)
        model, data = env.physics.model.ptr, env.physics.data.ptr
        import mujoco
        mujoco.mj_kinematics(model, data)
        chassis = env.task._chassis_id
        assert np.allclose(ts.observation["pose"][:2], data.xpos[chassis][:2])
        assert np.array_equal(ts.observation["lidar"], env.task._obs["lidar"])


def test_divergence_ends_episode_without_a_trace(tier):
    env = mjnav.make_env(tier, seed=0)
    env.reset()
    env.physics.data.ptr.qvel[:] = 1e12  # blow the state up
    ts = env.step(0)
    # composer's divergence path (NavPhysics raised PhysicsError): reward 0, not the task's.
    assert ts.last() and ts.discount == 0.0 and ts.reward == 0.0


def test_lidar_noise_and_dropout_are_seeded(tier):
    noisy = {"lidar": {"noise_std": 0.05, "dropout": 0.1}}

    def first_scans(**overrides):
        env = mjnav.make_env(tier, seed=2, **overrides)
        scans = [env.reset().observation["lidar"]]
        scans += [env.step(3).observation["lidar"] for _ in range(3)]
        return np.stack(scans)

    clean, a, b = first_scans(), first_scans(**noisy), first_scans(**noisy)
    assert np.array_equal(a, b)  # same seed, same noise
    assert not np.array_equal(a, clean)
    spec = mjnav.get_tier(tier).lidar
    assert np.all((a >= 0) & (a <= spec.max_range))
    assert np.allclose(np.round(a / spec.quantum) * spec.quantum, a, atol=1e-5)
    dropped = (a == spec.max_range) & (clean < spec.max_range)
    assert 0.03 < dropped.mean() / max((clean < spec.max_range).mean(), 1e-9) < 0.3


def test_robot_fits_the_collision_broadphase_reach(tier):
    """The broadphase assumes every robot collision geom lies within footprint_radius of the scan axis."""
    env = mjnav.make_env(tier, seed=0)
    env.reset()
    model, data = env.physics.model.ptr, env.physics.data.ptr
    task = env.task
    centre = data.xpos[task._chassis_id][:2]
    for gid in task._robot_geom_ids:
        if model.geom_contype[gid] == 0 and model.geom_conaffinity[gid] == 0:
            continue  # visual only
        reach = np.linalg.norm(data.geom_xpos[gid][:2] - centre) + model.geom_rbound[gid]
        assert reach <= task.spec.robot.footprint_radius + 1e-9, model.geom(gid).name
