"""Bad inputs give one clear MjnavError."""

import numpy as np
import pytest

import mjnav
from mjnav import MjnavError


def test_unknown_tier_names_valid_ones():
    with pytest.raises(MjnavError, match="low, medium, high"):
        mjnav.make_env("extreme")


def test_unknown_override_lists_valid_fields():
    with pytest.raises(MjnavError, match="valid:.*n_moving"):
        mjnav.make_env("low", n_movers=3)


@pytest.mark.parametrize("override", [{"n_static": "many"}, {"n_static": 2.5}, {"moving_speed": 1.0},
                                      {"lidar": {"beams": 4}}, {"lidar": {"bogus": 1}}, {"passage_gap": 0.3},
                                      {"arena_size": -1}, {"physics_dt": 0.0}, {"lidar": {"beams": 100000}}])
def test_bad_override_values(override):
    with pytest.raises(MjnavError):
        mjnav.make_env("low", **override)


@pytest.mark.parametrize("seed", [-1, 1.5, "3", None, True, 2**40])
def test_bad_seed(seed):
    with pytest.raises(MjnavError, match="seed"):
        mjnav.make_env("low", seed=seed)


@pytest.mark.parametrize("action", [4, -1, 1.5, 2.0, True, np.float64(1.0), "left", None, np.array([0, 1])])
def test_action_out_of_range(action):
    env = mjnav.make_env("low", seed=0)
    env.reset()
    with pytest.raises(MjnavError, match="action must be an integer in 0..3"):
        env.step(action)


def test_override_changes_spec():
    env = mjnav.make_env("low", seed=0, n_moving=2, lidar={"beams": 64})
    assert env.task.spec.n_moving == 2 and env.task.spec.lidar.beams == 64
    assert env.reset().observation["lidar"].shape == (64,)


@pytest.mark.parametrize("overrides,fragment", [
    ({"features": {"mesas": -1}}, "features.mesas"),
    ({"features": {"ice_friction": 0.0}}, "features.ice_friction"),
    ({"features": {"ramp_grade_deg": (10.0, 95.0)}}, "features.ramp_grade_deg"),
    ({"stuck_time_s": -1.0}, "stuck_time_s"),
    ({"flat_terrain": 1}, "flat_terrain"),
])
def test_bad_v2_terrain_overrides_name_the_field(overrides, fragment):
    with pytest.raises(MjnavError, match=fragment):
        mjnav.make_env("low", **overrides)
