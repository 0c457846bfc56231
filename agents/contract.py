"""The agent contract every mjnav agent follows.

An agent is a TorchRL-style policy: a module that reads a TensorDict with
``observation`` (the 12-value state, see :mod:`mjnav.tasks.navigation`) and
optionally ``lidar`` (ranges in m, beam i at 360 i / B degrees CCW from ahead),
``pose`` (x, y, yaw) and ``goal`` (x, y), plus the optional observation blocks it
declares, and writes ``action``: an integer in
0..3 (forward, left, right, stop) or a one-hot of 4. A policy may define
``reset_episode(info)``; :func:`mjnav.eval.rollout.run_episode` calls it at every
reset with ``{"static_map": StaticMap, "spec": TierSpec, "world": World}``.

``info["world"]`` is **privileged**: the whole :class:`~mjnav.sim.world.World`,
whose mover paths give every moving obstacle's future positions. A benchmark agent
must not read it (it may read ``static_map`` and ``spec`` only); only agents
labelled privileged (:data:`mjnav.agents.registry.PRIVILEGED_AGENTS`, such as the
``astar-oracle`` reference ceiling) do, and the bench marks their rows as such.

**Declared observations.** An agent states the optional blocks it reads
(:data:`mjnav.tasks.perception.PERCEPTION_OPTIONS`: ``subgoal``, ``scan_pooled``,
``prev_action``, ``proprio``, ``elevation``, ...) in an ``observations`` attribute, a
tuple of names; the default is none, the paper's 12 values. ``mjnav bench``,
``mjnav render``, the bench's videos and training validation build each agent's
environment with exactly those blocks (:func:`agent_observations` reads and checks
the attribute), and the TorchRL and Gymnasium envs take the same names as
``perception=``. None of the blocks is privileged.

:class:`DiscretePolicy` is a small base class for hand-written agents: subclass
it and implement :meth:`DiscretePolicy.act`.
"""

from __future__ import annotations

import numpy as np
import torch
from tensordict.nn import TensorDictModuleBase

from mjnav.errors import MjnavError
from mjnav.sim.geometry import beam_angles, lidar_points, wrap_angle
from mjnav.tasks.perception import check_perception
from mjnav.tasks.spaces import FORWARD, LEFT, N_ACTIONS, RIGHT, STATE_SIZE, STOP

# Re-exported for plug-in authors: the action indices and the angle helpers an
# agent needs, defined once in the task's interface and the simulation's geometry.
__all__ = ["FORWARD", "LEFT", "RIGHT", "STOP", "N_ACTIONS", "STATE_SIZE", "DiscretePolicy", "agent_observations",
           "beam_angles", "lidar_points", "wrap_angle"]


def agent_observations(policy, agent: str = "policy") -> tuple[str, ...]:
    """The optional observation blocks ``policy`` declares in its ``observations``
    attribute, in canonical order; () when it declares none. MjnavError (naming the
    agent) for anything but a sequence of known block names."""
    declared = getattr(policy, "observations", ())
    try:
        return check_perception(declared)
    except MjnavError as e:
        raise MjnavError(f"agent {agent!r} declares observations {declared!r}: {e}") from None


class DiscretePolicy(TensorDictModuleBase):
    """Base for hand-written agents: ``act`` maps numpy inputs to one action index."""

    in_keys = ["observation", "lidar", "pose", "goal"]
    out_keys = ["action"]
    observations: tuple[str, ...] = ()
    """Optional observation blocks this agent reads (none: the paper's state, the scan, pose and goal)."""

    def __init__(self):
        super().__init__()

    def reset_episode(self, info: dict) -> None:
        """Called at every episode reset with the static map and the tier spec (and the
        privileged ``world``, which only privileged agents may read)."""

    def act(self, state: np.ndarray, lidar: np.ndarray, pose: np.ndarray, goal: np.ndarray) -> int:
        """The action for one observation; subclasses implement this."""
        raise NotImplementedError

    def forward(self, tensordict):
        """Read the observation keys, write ``action`` (an int64 scalar)."""
        action = self.act(
            tensordict["observation"].numpy().astype(np.float64),
            tensordict["lidar"].numpy().astype(np.float64) if "lidar" in tensordict.keys() else None,
            tensordict["pose"].numpy().astype(np.float64) if "pose" in tensordict.keys() else None,
            tensordict["goal"].numpy().astype(np.float64) if "goal" in tensordict.keys() else None,
        )
        tensordict.set("action", torch.tensor(int(action), dtype=torch.int64))
        return tensordict
