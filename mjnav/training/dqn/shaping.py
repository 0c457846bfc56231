"""Training-only reward options, as a TorchRL transform on the training env.

The bench never sees them: it scores SR and SPL on the task's own episodes, whatever
reward an agent was trained on. The transform keeps the task's reward under
``task_reward`` (the training log's returns are the task's) and writes into
``reward`` the task's reward plus, each optional (``DQNConfig``):

* shaping on the geodesic distance (m, cost-weighted on v2) from the robot to the goal
  over the static map A* plans on (the ``geodesic`` block of ``mjnav.tasks.perception``
  supplies it), with ``Phi(s) = -shaping_scale * geodesic(s)``, in one of two forms:

  - ``shaping="ng"``: potential-based shaping (Ng, Harada and Russell 1999),
    ``gamma * Phi(s') - Phi(s)`` with ``Phi = 0`` at a terminal state, so that the
    optimal policies are those of the task's reward. With gamma < 1 and a potential
    that is negative away from the goal, standing still earns ``(1 - gamma) *
    shaping_scale * geodesic`` per step: measured on issue 21's first runs, the greedy
    policy learned to stop where it stood (every validation episode a timeout);
  - ``shaping="progress"``: ``Phi(s') - Phi(s) = shaping_scale * (geodesic(s) -
    geodesic(s'))`` at every step, terminal ones included: the reduction of the geodesic
    distance, the reward of Habitat's PointNav. Standing still earns nothing; it is not
    exactly policy-invariant (the shaping of an episode sums to ``shaping_scale`` times
    its net geodesic progress, discounted);
* minus the task's progress term (``progress_term=False``), which is not potential-based;
* a penalty at every step whose nearest LiDAR sector reads under a distance;
* a penalty when an episode ends stuck;
* a penalty at every step from the ``stall_after``-th on that the robot has spent
  within the stuck check's disc (the env's ``still_steps``: control steps since it
  last moved ``stuck_distance`` away; v2 tiers). It comes while the robot is still
  stalled, where the stuck penalty comes only at the end of the window (100 steps on
  v2), discounted to about a third by then at gamma 0.99.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torchrl.data import Composite, Unbounded
from torchrl.envs import Transform

from mjnav.tasks.spaces import STATE_SECTORS

SHAPINGS = ("ng", "progress")
"""``DQNConfig.shaping`` values (see the module docstring)."""
TASK_REWARD_KEY = "task_reward"
"""Where the transform keeps the task's own reward."""


def reward_options_active(cfg) -> bool:
    """Whether ``cfg`` changes the training reward at all."""
    return (cfg.shaping_scale > 0 or not cfg.progress_term or cfg.near_obstacle_penalty != 0
            or cfg.stuck_penalty != 0 or cfg.stall_penalty != 0)


class TrainingReward(Transform):
    """The training reward of ``cfg`` (see the module docstring), from the step's keys."""

    def __init__(self, gamma: float, shaping_scale: float = 0.0, progress_term: bool = True,
                 near_obstacle_penalty: float = 0.0, near_obstacle_distance: float = 0.5,
                 stuck_penalty: float = 0.0, max_range: float = 6.0, shaping: str = "ng",
                 stall_penalty: float = 0.0, stall_after: int = 30):
        super().__init__(in_keys=["reward"], out_keys=["reward"])
        if shaping not in SHAPINGS:
            raise ValueError(f"shaping must be one of {SHAPINGS}, got {shaping!r}")
        self.gamma, self.shaping_scale, self.progress_term = float(gamma), float(shaping_scale), bool(progress_term)
        self.shaping = shaping
        self.near_obstacle_penalty = float(near_obstacle_penalty)
        self.near_fraction = float(near_obstacle_distance) / float(max_range)
        self.stuck_penalty = float(stuck_penalty)
        self.stall_penalty, self.stall_after = float(stall_penalty), int(stall_after)

    @classmethod
    def from_config(cls, cfg, max_range: float) -> "TrainingReward":
        """The transform of a DQNConfig."""
        return cls(cfg.gamma, cfg.shaping_scale, cfg.progress_term, cfg.near_obstacle_penalty,
                   cfg.near_obstacle_distance, cfg.stuck_penalty, max_range, cfg.shaping,
                   cfg.stall_penalty, cfg.stall_after)

    def shaped(self, reward, geodesic, next_geodesic, terminated, progress, next_sectors, stuck,
               next_still=None):
        """The training reward from the step's tensors (each (..., 1) but the sectors (..., 8));
        ``next_still`` (the step's ``still_steps``) is needed only with a stall penalty."""
        out = reward.clone()
        if self.shaping_scale > 0 and self.shaping == "progress":
            out = out + self.shaping_scale * (geodesic - next_geodesic)
        elif self.shaping_scale > 0:
            potential = -self.shaping_scale * geodesic
            next_potential = torch.where(terminated, torch.zeros_like(next_geodesic),
                                         -self.shaping_scale * next_geodesic)
            out = out + self.gamma * next_potential - potential
        if not self.progress_term:
            out = out - progress
        if self.near_obstacle_penalty:
            near = next_sectors.min(dim=-1, keepdim=True).values < self.near_fraction
            out = out + self.near_obstacle_penalty * near.to(out.dtype)
        if self.stuck_penalty:
            out = out + self.stuck_penalty * stuck.to(out.dtype)
        if self.stall_penalty:
            out = out + self.stall_penalty * (next_still >= self.stall_after).to(out.dtype)
        return out

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        reward = next_tensordict.get("reward")
        next_tensordict.set(TASK_REWARD_KEY, reward.clone())
        zeros = torch.zeros_like(reward)
        geodesic = tensordict.get("geodesic", zeros) if self.shaping_scale > 0 else zeros
        next_geodesic = next_tensordict.get("geodesic", zeros) if self.shaping_scale > 0 else zeros
        next_tensordict.set("reward", self.shaped(
            reward, geodesic, next_geodesic, next_tensordict.get("terminated"),
            next_tensordict.get(("reward_terms", "progress")), next_tensordict.get("observation")[..., STATE_SECTORS],
            next_tensordict.get("stuck"), next_tensordict.get("still_steps", zeros)))
        return next_tensordict

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        # The key exists from the reset on, as the spec says (no step reward yet).
        tensordict_reset.set(TASK_REWARD_KEY, torch.zeros((*tensordict_reset.batch_size, 1)))
        return tensordict_reset

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        observation_spec[TASK_REWARD_KEY] = Unbounded(shape=(*observation_spec.shape, 1), dtype=torch.float32)
        return observation_spec
