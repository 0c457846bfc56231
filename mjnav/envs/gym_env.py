"""The navigation task as a Gymnasium environment.

Importing this module registers one id per tier and published version,
``mjnav/Navigate-<tier>-<version>``: ``mjnav/Navigate-high-v1`` (the original tier)
and ``mjnav/Navigate-high-v2`` (the newest, which the bare name ``high`` means
elsewhere), and so on. ``import mjnav`` alone registers nothing (no import-time side
effects); either import this module first or let Gymnasium import it through the
module-prefixed id::

    gymnasium.make("mjnav.envs.gym_env:mjnav/Navigate-high-v1")

Observation: a Dict of ``state`` (Box(-1, 1, (12,)), the task's state vector) and
``lidar`` (Box(0, max_range, (B,)), the scan in m). Action: Discrete(4), 0
forward, 1 left, 2 right, 3 stop. ``terminated`` on goal, collision, tip-over or
(v2 tiers) no progress, ``truncated`` at the step limit. ``info`` carries ``outcome``,
``reward_terms`` (the named terms, ``mjnav.tasks.spaces.REWARD_TERMS``; they sum to
the reward), ``path_length``, ``shortest_path_length``, ``still_steps`` (the stuck
check's clock, as in the TorchRL env), ``world_seed``, ``pose`` and ``goal``.

Optional perception blocks, e.g. ``gymnasium.make(id, perception=("proprio",
"elevation"))``, add ``proprio`` (Box (6,)) and ``elevation`` (Box (121,)) entries to
the observation Dict; see ``mjnav.tasks.perception``. None by default.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from mjnav.envs.dm import check_seed, make_env
from mjnav.errors import MjnavError
from mjnav.sim.tiers import TIER_VERSIONS, TIERS
from mjnav.tasks.perception import Perception, check_perception
from mjnav.tasks.spaces import N_ACTIONS, STATE_SIZE

VERSIONED_ENV_IDS: dict[str, str] = {
    spec.id: f"mjnav/Navigate-{spec.id}" for versions in TIER_VERSIONS.values() for spec in versions.values()}
"""Gymnasium id of every published tier version, by tier id: ``"high-v1"`` ->
``"mjnav/Navigate-high-v1"``; these are the ids registered."""
ENV_IDS: dict[str, str] = {**VERSIONED_ENV_IDS, **{name: VERSIONED_ENV_IDS[spec.id] for name, spec in TIERS.items()}}
"""``VERSIONED_ENV_IDS`` plus each bare tier name, which maps (as before) to its
newest version's id: ``"high"`` -> ``"mjnav/Navigate-high-v2"``."""


class NavigateEnv(gym.Env):
    """One mjnav world of a tier behind Gymnasium's API."""

    metadata = {"render_modes": []}

    def __init__(self, tier: str = "medium", perception=(), **overrides: Any):
        """``tier`` a name or versioned id; ``perception`` any of ``"proprio"`` and
        ``"elevation"``; ``overrides`` TierSpec fields, as for ``mjnav.make_env``."""
        perception = check_perception(perception)
        self._env = make_env(tier, seed=0, perception=perception, **overrides)
        spec = self._env.task.spec
        self.tier_spec = spec
        self.perception = perception
        """The optional observation blocks requested, in canonical order."""
        blocks = Perception(spec, perception)
        self._keys = ("state", "lidar", *blocks.shapes)
        self.observation_space = spaces.Dict({
            "state": spaces.Box(-1.0, 1.0, shape=(STATE_SIZE,), dtype=np.float32),
            "lidar": spaces.Box(0.0, spec.lidar.max_range, shape=(spec.lidar.beams,), dtype=np.float32),
            **{key: spaces.Box(*blocks.bounds[key], shape=shape, dtype=np.float32)
               for key, shape in blocks.shapes.items()},
        })
        self.action_space = spaces.Discrete(N_ACTIONS)

    def _observation(self, timestep) -> dict:
        obs = timestep.observation
        return {key: np.asarray(obs[key], np.float32) for key in self._keys}

    def _info(self, timestep) -> dict:
        task = self._env.task
        world = task.world
        return {
            "outcome": task.outcome,
            "reward_terms": dict(task.reward_terms),
            "path_length": float(task.path_length),
            "shortest_path_length": float(world.shortest_path_length),
            "still_steps": int(task.stats.still_steps),
            "world_seed": int(world.seed),
            "pose": np.asarray(timestep.observation["pose"], np.float64),
            "goal": np.asarray(timestep.observation["goal"], np.float64),
        }

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode on a new world; ``seed`` reseeds the world draws."""
        super().reset(seed=seed)
        env = self._live_env()
        if seed is not None:
            env.random_state.seed(check_seed(seed))
        timestep = env.reset()
        return self._observation(timestep), self._info(timestep)

    def _live_env(self):
        if self._env is None:
            raise MjnavError("this environment is closed; make a new one with gymnasium.make")
        return self._env

    def step(self, action):
        """Apply one of the four discrete actions for one 0.1 s control step."""
        timestep = self._live_env().step(action)  # the task rejects anything but an integer 0..3
        last = timestep.last()
        terminated = bool(last and timestep.discount == 0.0)
        truncated = bool(last and not terminated)
        return self._observation(timestep), float(timestep.reward), terminated, truncated, self._info(timestep)

    def close(self):
        """Release the simulator (safe to call twice)."""
        if self._env is not None:
            self._env.close()
            self._env = None


def register_envs() -> list[str]:
    """Register every published tier version's id with Gymnasium (idempotent); returns the ids."""
    for tier_id, env_id in VERSIONED_ENV_IDS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point="mjnav.envs.gym_env:NavigateEnv",
                         kwargs={"tier": tier_id}, max_episode_steps=None)
    return list(VERSIONED_ENV_IDS.values())


register_envs()
