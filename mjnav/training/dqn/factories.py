"""Factories of the TorchRL parts of a DQN run (the shape of TorchRL's
``sota-implementations/dqn/utils.py``), each one call with the paper's settings.

:func:`make_parts` builds them all in one fixed order after seeding torch: the
Q-network's initial weights come from that stream, so a seed always gives the
same network, and a resumed run replaces every part's state from its checkpoint.
"""

from __future__ import annotations

import functools
import time
import warnings
from dataclasses import dataclass
from typing import Callable

import numpy as np
import torch
from tensordict.nn import TensorDictSequential

# dm_control's composer sets DeprecationWarning to "always" for the whole process
# when imported, and importing torchrl.collectors then prints four deprecations of
# torchrl's own internal classes on every `mjnav` command; nothing here can act on them.
with warnings.catch_warnings():
    warnings.simplefilter("ignore", DeprecationWarning)
    from torchrl.collectors import AsyncCollector, Collector
from torchrl.data import Categorical, LazyTensorStorage, TensorDictReplayBuffer
from torchrl.envs.utils import ExplorationType
from torchrl.modules import EGreedyModule, QValueActor
from torchrl.objectives import DQNLoss, HardUpdate

from mjnav.agents.dqn import make_actor, make_q_network
from mjnav.envs.torchrl_env import NavigationEnv, make_torchrl_env
from mjnav.tasks.spaces import N_ACTIONS
from mjnav.training.dqn.config import DQNConfig
from mjnav.training.dqn.learner import Learner

BUFFER_KEYS = ("observation", "action", ("next", "observation"), ("next", "reward"),
               ("next", "done"), ("next", "terminated"), ("next", "truncated"))
"""Keys the learner needs. The 360-beam scan and the bookkeeping keys stay out of
the replay buffer (they would make 50k transitions ~150 MB instead of ~6 MB)."""


def make_env_factory(cfg: DQNConfig, seed: int) -> Callable[[], NavigationEnv]:
    """A picklable factory of the training env: ``cfg.num_envs`` worlds of ``cfg.tier``
    in one TorchRL env whose world streams are seeded by ``seed``."""
    return functools.partial(make_torchrl_env, cfg.tier, seed=seed, num_envs=cfg.num_envs, max_steps=cfg.max_steps)


def make_env(cfg: DQNConfig) -> NavigationEnv:
    """The training env of a synchronous run, seeded by ``cfg.seed``."""
    return make_env_factory(cfg, cfg.seed)()


def collector_world_seed(cfg: DQNConfig, frames: int) -> int:
    """World seed of an asynchronous collector started after ``frames`` frames: the
    run's seed at the start, a fresh stream derived from it on each resume."""
    if frames == 0:
        return cfg.seed
    return int(np.random.SeedSequence([cfg.seed, frames]).generate_state(1)[0])


def action_spec() -> Categorical:
    """The task's four discrete actions as a TorchRL spec (one world, unbatched)."""
    return Categorical(N_ACTIONS, dtype=torch.int64)


def make_exploration(cfg: DQNConfig) -> EGreedyModule:
    """``EGreedyModule`` over the task's actions; the loop sets its ``eps`` once per
    finished episode (paper Table 1 schedule), so its own annealing is unused."""
    return EGreedyModule(action_spec(), eps_init=cfg.eps_init, eps_end=cfg.eps_end)


def make_timed_policy(actor: QValueActor, exploration: EGreedyModule) -> TensorDictSequential:
    """``TensorDictSequential(actor, exploration)`` that adds its forward time to
    ``type(policy).seconds`` (the policy share of ``mjnav perf --train``)."""

    class TimedPolicy(TensorDictSequential):
        """Actor then exploration, timed."""

        # A class attribute, so that a copy the collector may make of the policy
        # still adds to the same counter; a fresh class per run, so that one run's
        # time never adds to the next one's in the same process.
        seconds = 0.0

        def forward(self, tensordict, *args, **kwargs):
            """Run the sequence, adding its wall time to ``seconds``."""
            start = time.perf_counter()
            out = super().forward(tensordict, *args, **kwargs)
            type(self).seconds += time.perf_counter() - start
            return out

    return TimedPolicy(actor, exploration)


def make_collector(cfg: DQNConfig, parts: "DQNParts", frames: int = 0):
    """An endless collector of ``cfg.frames_per_batch`` frames per batch, exploring.

    ``sync``: a ``Collector`` over the run's env in this process. ``async``: an
    ``AsyncCollector`` that builds its own env (``make_env_factory``) in a worker
    process with one torch thread and keeps stepping it while the learner trains;
    the loop pushes the policy's weights and epsilon to it after every batch with
    ``update_policy_weights_()``.
    """
    if cfg.collector == "sync":
        return Collector(parts.env, parts.policy, frames_per_batch=cfg.frames_per_batch, total_frames=-1,
                         exploration_type=ExplorationType.RANDOM, auto_register_policy_transforms=False)
    policy = TensorDictSequential(parts.actor, parts.exploration)
    return AsyncCollector(make_env_factory(cfg, collector_world_seed(cfg, frames)), policy,
                          frames_per_batch=cfg.frames_per_batch, total_frames=-1,
                          exploration_type=ExplorationType.RANDOM, num_sub_threads=1)


def make_replay_buffer(cfg: DQNConfig) -> TensorDictReplayBuffer:
    """Uniform replay over ``LazyTensorStorage(cfg.buffer_size)``, mini-batches of ``cfg.batch_size``."""
    return TensorDictReplayBuffer(storage=LazyTensorStorage(cfg.buffer_size), batch_size=cfg.batch_size)


def make_loss(cfg: DQNConfig, actor: QValueActor) -> tuple[DQNLoss, HardUpdate]:
    """``DQNLoss`` (squared error, target network, discount ``cfg.gamma``) and the
    ``HardUpdate`` that copies the target every ``cfg.target_update_interval`` updates."""
    loss = DQNLoss(actor, loss_function="l2", delay_value=True, action_space=action_spec())
    loss.make_value_estimator(gamma=cfg.gamma)
    target_updater = HardUpdate(loss, value_network_update_interval=cfg.target_update_interval)
    return loss, target_updater


def make_optimizer(cfg: DQNConfig, loss: DQNLoss) -> torch.optim.Adam:
    """Adam at ``cfg.lr`` over the loss's trainable parameters."""
    return torch.optim.Adam(loss.parameters(), lr=cfg.lr)


@dataclass
class DQNParts:
    """The TorchRL modules of one run."""

    env: "NavigationEnv | None"
    """The training env of a synchronous run (an asynchronous collector builds its own)."""
    actor: QValueActor
    exploration: EGreedyModule
    policy: TensorDictSequential
    loss: DQNLoss
    target_updater: HardUpdate
    optimizer: torch.optim.Adam
    buffer: TensorDictReplayBuffer
    learner: Learner


def make_parts(cfg: DQNConfig) -> DQNParts:
    """Seed torch with ``cfg.seed``, then build every part in a fixed order (the
    order fixes which random numbers initialise the Q-network)."""
    torch.manual_seed(cfg.seed)
    env = make_env(cfg) if cfg.collector == "sync" else None
    actor = make_actor(make_q_network(cfg.hidden))
    exploration = make_exploration(cfg)
    policy = make_timed_policy(actor, exploration)
    loss, target_updater = make_loss(cfg, actor)
    optimizer = make_optimizer(cfg, loss)
    buffer = make_replay_buffer(cfg)
    learner = Learner(loss, target_updater, optimizer, buffer, cfg.batch_size, compile=cfg.compile)
    return DQNParts(env, actor, exploration, policy, loss, target_updater, optimizer, buffer, learner)
