"""Factories of the TorchRL parts of a DQN run (the shape of TorchRL's
``sota-implementations/dqn/utils.py``), each one call with the paper's settings.

:func:`make_parts` builds them all in one fixed order after seeding torch: the
Q-network's initial weights come from that stream, so a seed always gives the
same network, and a resumed run replaces every part's state from its checkpoint.
"""

from __future__ import annotations

import functools
import math
import os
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
from torchrl.data import (Categorical, LazyTensorStorage, TensorDictPrioritizedReplayBuffer,
                          TensorDictReplayBuffer)
from torchrl.data.postprocs import MultiStep
from torchrl.envs import CatFrames, Compose, EnvBase, RewardScaling, TransformedEnv
from torchrl.envs.utils import ExplorationType
from torchrl.modules import EGreedyModule, QValueActor
from torchrl.objectives import DQNLoss, HardUpdate, SoftUpdate
from torchrl.objectives.utils import TargetNetUpdater

from mjnav.agents.dqn import action_mask_key, input_key, make_actor, make_input_transform, make_q_network
from mjnav.envs.torchrl_env import NavigationEnv, make_torchrl_env
from mjnav.errors import MjnavError
from mjnav.tasks.perception import check_perception
from mjnav.tasks.spaces import N_ACTIONS
from mjnav.training.dqn.config import DQNConfig, require_ray, world_tiers
from mjnav.training.dqn.learner import Learner
from mjnav.training.dqn.shaping import TrainingReward, reward_options_active

DONE_KEYS = (("next", "done"), ("next", "terminated"), ("next", "truncated"))


def buffer_keys(cfg: DQNConfig) -> tuple:
    """Keys the learner needs: the network's input (``observation``, or ``dqn_input`` with
    declared blocks), the action, and the next input, reward and done flags. The
    360-beam scan and the bookkeeping keys stay out of the replay buffer (they would
    make 50k transitions ~150 MB instead of ~6 MB). With ``action_mask`` declared, the
    mask and the next step's mask too: the loss's greedy target reads the latter."""
    key = input_key(cfg.observations)
    mask = action_mask_key(cfg.observations)
    masks = (mask, ("next", mask)) if mask else ()  # the allowed actions now and at the bootstrap
    return (key, "action", ("next", key), ("next", "reward"), *DONE_KEYS, *masks)


def env_blocks(cfg: DQNConfig) -> tuple[str, ...]:
    """The blocks the training env computes: the network's, plus ``geodesic`` for shaping."""
    extra = ("geodesic",) if cfg.shaping_scale > 0 else ()
    return check_perception((*cfg.observations, *extra))


def make_training_env(tiers: tuple[str, ...], seed: int, cfg: DQNConfig, extra_blocks=(), **env_kwargs) -> EnvBase:
    """The training env: one world per entry of ``tiers`` (world streams seeded by
    ``seed``) with the blocks of :func:`env_blocks`, under TorchRL transforms: the
    training reward (:class:`~mjnav.training.dqn.shaping.TrainingReward`) when
    ``cfg`` asks for one, ``CatTensors`` of the declared blocks, and ``CatFrames``
    when ``cfg.frame_stack > 1``. ``extra_blocks`` are computed too (the demonstrations'
    planner reads ``pose`` and ``goal``); ``env_kwargs`` go to ``make_env`` (``world_seeds``)."""
    tier = tiers[0] if len(set(tiers)) == 1 else tiers
    env = make_torchrl_env(tier, seed=seed, num_envs=len(tiers), max_steps=cfg.max_steps,
                           perception=check_perception((*env_blocks(cfg), *extra_blocks)), **env_kwargs)
    transforms = []
    if reward_options_active(cfg):
        transforms.append(TrainingReward.from_config(cfg, env.tier_spec.lidar.max_range))
    concat = make_input_transform(cfg.observations)
    if concat is not None:
        transforms.append(concat)
    if cfg.frame_stack > 1:
        transforms.append(CatFrames(N=cfg.frame_stack, dim=-1, in_keys=[input_key(cfg.observations)]))
    if not transforms:
        return env
    return TransformedEnv(env, Compose(*transforms))


def make_actor_training_env(tiers: tuple[str, ...], seed: int, cfg: DQNConfig) -> EnvBase:
    """:func:`make_training_env` for a Ray actor, which first seeds the actor's torch
    (its epsilon-greedy draws) with ``seed``: a Ray worker starts on an arbitrary
    torch seed, so the actors would otherwise explore on unrelated, unrepeatable streams."""
    torch.manual_seed(seed)
    return make_training_env(tiers, seed, cfg)


def make_env_factory(cfg: DQNConfig, seed: int, stage: int = 0) -> Callable[[], EnvBase]:
    """A picklable factory of the training env: ``cfg.num_envs`` worlds of ``cfg.tier``
    (``all``: a mixture, see ``config.world_tiers``) in one TorchRL env whose world
    streams are seeded by ``seed``."""
    return functools.partial(make_training_env, tuple(world_tiers(cfg, stage)), seed, cfg)


def make_env(cfg: DQNConfig, stage: int = 0) -> EnvBase:
    """The training env of a synchronous run (at curriculum ``stage``), seeded by ``cfg.seed``."""
    return make_env_factory(cfg, cfg.seed, stage)()


def collector_world_seed(cfg: DQNConfig, frames: int) -> int:
    """World seed of an asynchronous collector started after ``frames`` frames: the
    run's seed at the start, a fresh stream derived from it on each resume."""
    if frames == 0:
        return cfg.seed
    return int(np.random.SeedSequence([cfg.seed, frames]).generate_state(1)[0])


def ray_world_seed(cfg: DQNConfig, frames: int, index: int) -> int:
    """World seed of Ray collector ``index`` started after ``frames`` frames: its own
    stream, derived from ``(cfg.seed, frames, index)``, so that no two collectors of
    a run, and no two of its starts (the first call and each resume, which start
    after different frame counts), draw their worlds from the same stream."""
    return int(np.random.SeedSequence([cfg.seed, frames, index]).generate_state(1)[0])


def make_ray_env_factories(cfg: DQNConfig, frames: int = 0, stage: int = 0) -> list[Callable[[], EnvBase]]:
    """One picklable env factory per Ray collector: collector k steps worlds
    ``k*m .. k*m+m-1`` of the run's ``cfg.num_envs`` (``m = num_envs / collectors``,
    their tiers from ``config.world_tiers``); ``ray_world_seed(cfg, frames, k)`` seeds
    its worlds' streams and its actor's torch (:func:`make_actor_training_env`)."""
    tiers, m = world_tiers(cfg, stage), cfg.num_envs // cfg.collectors
    return [functools.partial(make_actor_training_env, tuple(tiers[k * m:(k + 1) * m]),
                              ray_world_seed(cfg, frames, k), cfg)
            for k in range(cfg.collectors)]


def ray_init_kwargs(cfg: DQNConfig) -> dict:
    """``ray.init`` arguments when this process has no Ray runtime: join the cluster
    named by ``RAY_ADDRESS`` if set, else start a fresh local runtime (never one found
    running on the machine) with a CPU slot per collector, at least this machine's
    cores, and no dashboard; the workers' output is kept out of ours."""
    quiet = {"log_to_driver": False, "logging_level": "error"}
    if os.environ.get("RAY_ADDRESS"):
        return quiet
    return {"address": "local", "num_cpus": max(cfg.collectors, os.cpu_count() or 1), "include_dashboard": False,
            **quiet}


def action_spec() -> Categorical:
    """The task's four discrete actions as a TorchRL spec (one world, unbatched)."""
    return Categorical(N_ACTIONS, dtype=torch.int64)


def make_exploration(cfg: DQNConfig) -> EGreedyModule:
    """``EGreedyModule`` over the task's actions (the allowed ones, with ``action_mask``
    declared); the loop sets its ``eps`` once per finished episode (paper Table 1
    schedule), so its own annealing is unused."""
    return EGreedyModule(action_spec(), eps_init=cfg.eps_init, eps_end=cfg.eps_end,
                         action_mask_key=action_mask_key(cfg.observations))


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


def make_collector(cfg: DQNConfig, parts: "DQNParts", frames: int = 0, stage: int = 0):
    """An endless collector of ``cfg.frames_per_batch`` frames per batch, exploring.

    ``sync``: a ``Collector`` over the run's env in this process. ``async``: an
    ``AsyncCollector`` that builds its own env (``make_env_factory``) in a worker
    process with one torch thread and keeps stepping it while the learner trains;
    the loop pushes the policy's weights and epsilon to it after every batch with
    ``update_policy_weights_()``. ``ray``: see :func:`make_ray_collector`.
    """
    if cfg.collector == "sync":
        return Collector(parts.env, parts.policy, frames_per_batch=cfg.frames_per_batch, total_frames=-1,
                         exploration_type=ExplorationType.RANDOM, auto_register_policy_transforms=False)
    policy = TensorDictSequential(parts.actor, parts.exploration)
    if cfg.collector == "ray":
        return make_ray_collector(cfg, policy, frames, stage)
    return AsyncCollector(make_env_factory(cfg, collector_world_seed(cfg, frames), stage), policy,
                          frames_per_batch=cfg.frames_per_batch, total_frames=-1,
                          exploration_type=ExplorationType.RANDOM, num_sub_threads=1)


def make_ray_collector(cfg: DQNConfig, policy: TensorDictSequential, frames: int = 0, stage: int = 0):
    """TorchRL's ``RayCollector`` over ``cfg.collectors`` Ray actors (one CPU each), each
    a ``Collector`` over its share of the worlds (:func:`make_ray_env_factories`),
    synchronous: every batch stacks one sub-batch per actor, so that it has the
    (world, time) layout of the other modes, world i of collector k being world
    ``k*m + i`` of the run.

    A Ray runtime is started (:func:`ray_init_kwargs`) only if none is up in this
    process, and then shut down with the collector; one started by the caller is
    left running. The actors receive the policy once here and, like the async
    collector's worker, its weights and epsilon after every batch
    (``update_policy_weights_()``, TorchRL's ``RayWeightSyncScheme``).

    Resume, as with ``async``: the actors' worlds are not in the checkpoint, so a
    resumed run starts every actor on a fresh stream (``ray_world_seed`` of the
    checkpoint's frame count); the episodes in flight at the checkpoint are dropped
    from the log and redone on new worlds, so no episode is lost or logged twice,
    but the resumed run is not bit for bit the uninterrupted one.
    """
    ray = require_ray()
    with warnings.catch_warnings():  # torchrl's own deprecations, as at the top of this module
        warnings.simplefilter("ignore", DeprecationWarning)
        from torchrl.collectors.distributed import RayCollector

    class MjnavRayCollector(RayCollector):
        """``RayCollector`` whose ``shutdown`` also stops the Ray runtime it started, and
        which lets go of its actors when its constructor fails (e.g. an actor that died
        building its env): else its ``__del__`` would call ``ray.kill`` after Ray is shut
        down, and Ray would start a new runtime for it at exit."""

        owns_ray = False

        def __init__(self, *args, **kwargs):
            try:
                super().__init__(*args, **kwargs)
            except BaseException:
                for actor in self.__dict__.pop("_remote_collectors", []):
                    try:
                        ray.kill(actor, no_restart=True)
                    except Exception:
                        pass
                if "_runtime_lease" in self.__dict__:
                    self._runtime_lease.release()
                raise

        def shutdown(self, timeout: float | None = None, shutdown_ray: bool = False) -> None:
            """Stop the actors, then Ray itself if this collector started it."""
            try:
                super().shutdown(timeout=timeout, shutdown_ray=False)
            finally:
                if self.owns_ray or shutdown_ray:
                    self.owns_ray = False
                    ray.shutdown()

    started = not ray.is_initialized()
    if started:
        ray.init(**ray_init_kwargs(cfg))
    cpus = ray.cluster_resources().get("CPU", 0)
    if cpus < cfg.collectors:  # the actors would wait for a CPU forever
        if started:
            ray.shutdown()
        raise MjnavError(f"the Ray runtime has {cpus:g} CPUs, fewer than the {cfg.collectors} collectors "
                         f"(one CPU each); start it with more or pass fewer --collectors")
    collector = None
    try:
        collector = MjnavRayCollector(
            # total_frames: RayCollector stops at once on -1 (the endless value of the other collectors).
            make_ray_env_factories(cfg, frames, stage), policy, frames_per_batch=cfg.frames_per_batch,
            total_frames=math.inf, exploration_type=ExplorationType.RANDOM, sync=True,
            remote_configs={"num_cpus": 1}, collector_kwargs={"auto_register_policy_transforms": False})
        collector.owns_ray = started
        collector.update_policy_weights_()  # connect the weight sync before the first batch
    except BaseException:
        if collector is not None:
            collector.owns_ray = False
            collector.shutdown()
        if started:
            ray.shutdown()
        raise
    return collector


def make_replay_buffer(cfg: DQNConfig) -> TensorDictReplayBuffer:
    """Replay over ``LazyTensorStorage(cfg.buffer_size)``, mini-batches of ``cfg.batch_size``:
    uniform, or prioritised by the loss's ``td_error`` (``cfg.prioritized``, TorchRL's
    ``TensorDictPrioritizedReplayBuffer`` with ``cfg.per_alpha`` and ``cfg.per_beta``)."""
    storage = LazyTensorStorage(cfg.buffer_size)
    if cfg.prioritized:
        try:
            return TensorDictPrioritizedReplayBuffer(alpha=cfg.per_alpha, beta=cfg.per_beta, storage=storage,
                                                     batch_size=cfg.batch_size, priority_key="td_error")
        except RuntimeError:  # the sum tree lives in TorchRL's C++ extension
            raise MjnavError(f"prioritized replay is not available here: TorchRL's sampler needs its C++ "
                             f"extension, which does not load with torch {torch.__version__}") from None
    return TensorDictReplayBuffer(storage=storage, batch_size=cfg.batch_size)


def make_loss(cfg: DQNConfig, actor: QValueActor) -> tuple[DQNLoss, TargetNetUpdater]:
    """``DQNLoss`` (``cfg.loss_function``, target network, Double DQN when
    ``cfg.double_dqn``, discount ``cfg.gamma``) and its target updater: ``HardUpdate``
    every ``cfg.target_update_interval`` updates, or ``SoftUpdate`` with ``cfg.tau``."""
    loss = DQNLoss(actor, loss_function=cfg.loss_function, delay_value=True, double_dqn=cfg.double_dqn,
                   action_space=action_spec())
    loss.make_value_estimator(gamma=cfg.gamma)
    if cfg.target_update == "soft":
        target_updater = SoftUpdate(loss, tau=cfg.tau)
    else:
        target_updater = HardUpdate(loss, value_network_update_interval=cfg.target_update_interval)
    return loss, target_updater


class ReplayPreprocessing:
    """What happens to a collected batch (world, time) before the replay buffer:
    TorchRL's ``MultiStep`` (``cfg.n_steps > 1``), then ``RewardScaling``
    (``cfg.reward_scale != 1``), then the learner's keys, flattened.

    ``MultiStep`` sums up to n discounted rewards within the batch, moves ``next``
    to the observation n steps on (fewer at an episode's end or the batch's end)
    and records ``steps_to_next_obs``, from which the TD(0) estimator discounts by
    gamma**steps. It leaves the done flags at the first step, though, so a window
    that runs into a terminal step would bootstrap from the terminal observation;
    the flags are therefore taken from the window's last step (a unit test checks
    the target).
    """

    def __init__(self, cfg: DQNConfig):
        self.multi_step = MultiStep(gamma=cfg.gamma, n_steps=cfg.n_steps) if cfg.n_steps > 1 else None
        self.scaling = (RewardScaling(loc=0.0, scale=cfg.reward_scale, in_keys=[("next", "reward")])
                        if cfg.reward_scale != 1.0 else None)
        self.buffer_keys = buffer_keys(cfg)
        self.keys = self.buffer_keys + (("steps_to_next_obs",) if self.multi_step is not None else ())

    def __call__(self, batch):
        """The flat replay transitions of ``batch`` (world, time)."""
        batch = batch.select(*self.buffer_keys)
        if self.multi_step is not None:
            done_flags = {key: batch.get(key) for key in DONE_KEYS}
            batch = self.multi_step(batch)
            steps = batch.get("steps_to_next_obs")
            last = (torch.arange(steps.shape[-1]) + steps - 1).unsqueeze(-1)
            for key, flag in done_flags.items():
                batch.set(key, flag.gather(1, last))
        if self.scaling is not None:
            batch = self.scaling(batch)
        return batch.select(*self.keys).reshape(-1)


def make_optimizer(cfg: DQNConfig, loss: DQNLoss) -> torch.optim.Adam:
    """Adam at ``cfg.lr`` over the loss's trainable parameters."""
    return torch.optim.Adam(loss.parameters(), lr=cfg.lr)


@dataclass
class DQNParts:
    """The TorchRL modules of one run."""

    env: "NavigationEnv | None"
    """The training env of a synchronous run (an async or Ray collector builds its own)."""
    actor: QValueActor
    exploration: EGreedyModule
    policy: TensorDictSequential
    loss: DQNLoss
    target_updater: TargetNetUpdater
    optimizer: torch.optim.Adam
    buffer: TensorDictReplayBuffer
    learner: Learner
    preprocessing: ReplayPreprocessing


def make_parts(cfg: DQNConfig, stage: int = 0) -> DQNParts:
    """Seed torch with ``cfg.seed``, then build every part in a fixed order (the
    order fixes which random numbers initialise the Q-network); a synchronous run's
    env is that of curriculum ``stage``."""
    torch.manual_seed(cfg.seed)
    env = make_env(cfg, stage) if cfg.collector == "sync" else None
    actor = make_actor(make_q_network(cfg.hidden, cfg.frame_stack, cfg.observations, cfg.dueling), cfg.observations)
    exploration = make_exploration(cfg)
    policy = make_timed_policy(actor, exploration)
    loss, target_updater = make_loss(cfg, actor)
    optimizer = make_optimizer(cfg, loss)
    buffer = make_replay_buffer(cfg)
    learner = Learner(loss, target_updater, optimizer, buffer, cfg.batch_size, compile=cfg.compile,
                      grad_clip=cfg.grad_clip, prioritized=cfg.prioritized, demo_fraction=cfg.demo_fraction,
                      margin=cfg.margin, margin_weight=cfg.margin_weight)
    return DQNParts(env, actor, exploration, policy, loss, target_updater, optimizer, buffer, learner,
                    ReplayPreprocessing(cfg))
