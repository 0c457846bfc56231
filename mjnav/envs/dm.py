"""The dm_env front-end: ``make_env`` builds a composer ``Environment`` for one tier."""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from mjnav.errors import MjnavError
from mjnav.sim.physics import NavEnvironment
from mjnav.sim.tiers import TierSpec, get_tier
from mjnav.tasks.navigation import Navigate
from mjnav.tasks.perception import PERCEPTION_OPTIONS, check_perception  # noqa: F401  (re-exported)


def check_seed(seed: Any, what: str = "seed") -> int:
    """Return ``seed`` as an int, or raise MjnavError for anything but a non-negative integer."""
    if isinstance(seed, bool) or not isinstance(seed, int):
        try:
            if isinstance(seed, np.integer):
                seed = int(seed)
            else:
                raise TypeError
        except TypeError:
            raise MjnavError(f"{what} must be a non-negative integer, got {seed!r}") from None
    if seed < 0 or seed >= 2**32:
        raise MjnavError(f"{what} must be in [0, 2**32), got {seed}")
    return seed


def make_env(tier: "str | TierSpec" = "medium", seed: int = 0,
             world_seeds: Sequence[int] | None = None, perception: "str | Sequence[str]" = (),
             **overrides: Any):
    """A dm_env-API composer ``Environment`` for one tier.

    Args:
      tier: "low", "medium" or "high" (the newest, v2, tiers), a versioned id such as
        "high-v1", or a ``TierSpec``.
      seed: seeds the environment's random state, which draws each reset's world
        seed; the same seed and actions give the same episodes, bit for bit.
      world_seeds: optional fixed world seeds, used in order by successive resets
        (the held-out evaluation sets use this).
      perception: optional observation blocks beside the paper's 12-value ``state``,
        any of ``PERCEPTION_OPTIONS``: ``"proprio"`` (float32 (6,): roll, pitch, their
        rates, wheel speeds) and ``"elevation"`` (float32 (121,): terrain heights on
        an 11 x 11 grid around the robot, relative to the chassis). See
        ``mjnav.tasks.perception``. None by default: the observation is unchanged.
      **overrides: TierSpec fields to change, e.g. ``n_moving=0`` or
        ``lidar={"beams": 36}``. Unknown names raise an error listing the valid ones.
    """
    perception = check_perception(perception)
    spec = get_tier(tier, **overrides)
    seed = check_seed(seed)
    if world_seeds is not None:
        if isinstance(world_seeds, (str, bytes)) or not hasattr(world_seeds, "__iter__"):
            raise MjnavError(f"world_seeds must be a sequence of seeds, got {world_seeds!r}")
        world_seeds = [check_seed(s, "world seed") for s in world_seeds]
        if not world_seeds:
            raise MjnavError("world_seeds is empty; give at least one seed, or None to draw each world from seed")
    task = Navigate(spec, world_seeds=world_seeds, perception=perception)
    # Plain mj_step per substep (NavPhysics); the task refreshes kinematics once per
    # control step before it reads the state.
    return NavEnvironment(task, random_state=seed, strip_singleton_obs_buffer_dim=True,
                          recompile_mjcf_every_episode=False, raise_exception_on_physics_error=False,
                          legacy_step=False)
