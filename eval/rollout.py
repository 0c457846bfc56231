"""The one loop that runs a policy through an episode.

Bench, evaluation while training and video rendering all call
:func:`run_episode`, so an episode means the same thing everywhere.
"""

from __future__ import annotations

import math
from typing import Callable, Optional

import numpy as np
import torch
from tensordict import TensorDict

from mjnav.errors import MjnavError
from mjnav.eval.records import EpisodeRecord
from mjnav.tasks.spaces import N_ACTIONS


def observation_tensordict(observation: dict) -> TensorDict:
    """dm_env observation dict to the TensorDict agents read.

    Keys: ``observation`` (the 12-value state), ``lidar``, ``pose``, ``goal``.
    """
    return TensorDict({
        "observation": torch.as_tensor(np.asarray(observation["state"], np.float32)),
        "lidar": torch.as_tensor(np.asarray(observation["lidar"], np.float32)),
        "pose": torch.as_tensor(np.asarray(observation["pose"], np.float32)),
        "goal": torch.as_tensor(np.asarray(observation["goal"], np.float32)),
    }, batch_size=[])


def action_from_tensordict(td, agent: str = "policy") -> int:
    """The discrete action a policy wrote: an integer index or a one-hot of 4.

    Raises MjnavError when the policy wrote no valid action.
    """
    if td is None or "action" not in td.keys():
        raise MjnavError(f"agent {agent!r} wrote no 'action' key into the TensorDict")
    action = td["action"]
    if action.numel() == N_ACTIONS and action.dim() >= 1:
        return int(torch.argmax(action.reshape(-1)).item())
    if action.numel() != 1:
        raise MjnavError(f"agent {agent!r} wrote an action of shape {tuple(action.shape)}; "
                         f"expected an index in 0..{N_ACTIONS - 1} or a one-hot of {N_ACTIONS}")
    value = float(action.reshape(()).item())
    if not value.is_integer() or not 0 <= value < N_ACTIONS:
        raise MjnavError(f"agent {agent!r} wrote action {value}; valid actions are 0..{N_ACTIONS - 1}")
    return int(value)


def run_episode(env, policy: Callable, agent_name: str = "policy",
                on_step: Optional[Callable] = None) -> EpisodeRecord:
    """Reset ``env`` and run ``policy`` until the episode ends.

    ``policy`` maps a TensorDict (see :func:`observation_tensordict`) to one with
    ``action``. If it has a ``reset_episode(info)`` method, that is called first
    with ``info = {"static_map": ..., "spec": ...}``: the episode's known static
    map, for planners. ``on_step(env, timestep)`` is called after the reset and
    after every step (renderers use it).
    """
    timestep = env.reset()
    task = env.task
    world = task.world
    if hasattr(policy, "reset_episode"):
        policy.reset_episode({"static_map": world.static_map, "spec": task.spec})
    if on_step is not None:
        on_step(env, timestep)
    total = 0.0
    with torch.no_grad():
        while not timestep.last():
            action = action_from_tensordict(policy(observation_tensordict(timestep.observation)), agent_name)
            timestep = env.step(action)
            total += float(timestep.reward)
            if on_step is not None:
                on_step(env, timestep)
    spec = task.spec
    return EpisodeRecord(
        tier=spec.name, tier_version=spec.version, world_seed=world.seed, agent=agent_name,
        outcome=task.outcome or "diverged", steps=task.step_count, time_s=task.step_count * spec.control_dt,
        path_length=task.path_length, shortest_path_length=world.shortest_path_length,
        straight_line=float(math.hypot(*(world.goal - world.start[:2]))), episode_return=total,
    )
