"""The navigation task as a TorchRL environment, one or many worlds per call.

TorchRL's ``DMControlWrapper`` refuses composer environments (FACTS.md, TorchRL),
so this is a small ``EnvBase`` over ``mjnav.make_env``. With ``num_envs > 1`` it
holds that many composer environments in one process and steps them all in one
call: the TensorDict bookkeeping (~400 us per call, FACTS.md) is then paid once
per batch instead of once per world. Each world resets on its own when its
episode ends (the collector passes a ``_reset`` mask).

Keys (shapes per world; a batched env prepends ``num_envs``):
  observation          float32 (12,)   the task's ``state`` vector
  lidar                float32 (B,)    the full scan in m
  action               int64   ()      0 forward, 1 left, 2 right, 3 stop
  reward               float32 (1,)
  done / terminated / truncated  bool (1,)   terminated on goal, collision,
                                       tip-over or (v2 tiers) no progress
                                       (discount 0); truncated at the step
                                       limit (discount 1)
  success / collision / tipped / stuck  bool (1,)   the step's outcome flags
                                       (``OUTCOME_FLAGS``)
  reward_terms/<name>  float32 (1,)    the named terms (``REWARD_TERMS``); they
                                       sum to reward
  path_length          float32 (1,)    P_i so far this episode, m
  shortest_path_length float32 (1,)    L_i of the current world, m
  still_steps          float32 (1,)    control steps since the robot last moved
                                       ``stuck_distance`` away: the stuck check's clock
                                       (v2 tiers; always 0 on v1)
Optional perception blocks (``perception=("proprio", "elevation")``; absent by default),
batched like ``observation``; see ``mjnav.tasks.perception``:
  proprio              float32 (6,)    roll, pitch, their rates, wheel speeds (normalised)
  elevation            float32 (121,)  11 x 11 terrain heights around the robot,
                                       relative to the chassis, m
  action_mask          bool    (4,)    the actions allowed now (``stop`` only where
                                       A* would wait), for TorchRL's ``action_mask_key``
"""

from __future__ import annotations

import time
from typing import Any, Sequence

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Binary, Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from mjnav.envs.dm import check_seed, make_env
from mjnav.errors import MjnavError
from mjnav.tasks.perception import ACTION_MASK, Perception, check_perception
from mjnav.tasks.spaces import N_ACTIONS, OUTCOME_FLAGS, REWARD_TERMS, STATE_SIZE



def _world_seed(seed: int, index: int) -> int:
    """Seed of world ``index``'s random state: distinct streams per world."""
    return int(np.random.SeedSequence([seed, index]).generate_state(1)[0])


class NavigationEnv(EnvBase):
    """``num_envs`` independent mjnav worlds behind TorchRL's API, all of one tier or
    one tier per world (``tier`` a sequence of ``num_envs`` names: a tier mixture).

    ``num_envs == 1`` gives an unbatched env (``batch_size == ()``), as TorchRL's
    own wrappers do; ``num_envs > 1`` gives ``batch_size == (num_envs,)``.
    ``perception`` adds the named optional blocks (``proprio``, ``elevation``) to the
    observation spec and to every reset/step TensorDict.
    """

    def __init__(self, tier: "str | Sequence[str]" = "medium", seed: int = 0, num_envs: int = 1,
                 perception: "str | Sequence[str]" = (), **overrides: Any):
        if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
            raise MjnavError(f"num_envs must be a positive integer, got {num_envs!r}")
        tiers = [tier] * num_envs if isinstance(tier, str) else list(tier)
        if len(tiers) != num_envs:
            raise MjnavError(f"got {len(tiers)} tiers for {num_envs} worlds; pass one tier or one per world")
        seed = check_seed(seed)
        perception = check_perception(perception)
        check_world_memory(num_envs)
        batch_size = torch.Size([]) if num_envs == 1 else torch.Size([num_envs])
        super().__init__(batch_size=batch_size, device="cpu")
        self.num_envs = num_envs
        self.tier = tier if isinstance(tier, str) else "+".join(tiers)
        self._envs = [make_env(t, seed=_world_seed(seed, i), perception=perception, **overrides)
                      for i, t in enumerate(tiers)]
        self.perception = perception
        """The optional observation blocks requested, in canonical order."""
        self.world_specs = [env.task.spec for env in self._envs]
        """The TierSpec of each world."""
        if len({(s.lidar.beams, s.lidar.max_range) for s in self.world_specs}) > 1:
            raise MjnavError("the worlds of one env must share their LiDAR (beams and range)")
        spec = self._envs[0].task.spec
        self.tier_spec = spec
        beams = spec.lidar.beams
        # Shapes agree across worlds; bounds may differ by tier (elevation's follows the
        # terrain span), so the spec takes the widest.
        blocks = [Perception(s, perception) for s in self.world_specs]
        self._block_shapes = dict(blocks[0].shapes)
        block_bounds = {key: (min(b.bounds[key][0] for b in blocks), max(b.bounds[key][1] for b in blocks))
                        for key in self._block_shapes}
        bs = tuple(batch_size)
        flag = lambda: Categorical(2, shape=(*bs, 1), dtype=torch.bool)  # noqa: E731
        scalar = lambda: Unbounded(shape=(*bs, 1), dtype=torch.float32)  # noqa: E731
        self.observation_spec = Composite(
            observation=Bounded(-1.0, 1.0, shape=(*bs, STATE_SIZE), dtype=torch.float32),
            lidar=Bounded(0.0, spec.lidar.max_range, shape=(*bs, beams), dtype=torch.float32),
            **{name: flag() for name in OUTCOME_FLAGS},
            reward_terms=Composite({name: scalar() for name in REWARD_TERMS}, shape=bs),
            path_length=scalar(), shortest_path_length=scalar(), still_steps=scalar(),
            **{key: Bounded(*block_bounds[key], shape=(*bs, *shape), dtype=torch.float32)
               for key, shape in self._block_shapes.items() if key != ACTION_MASK},
            **({ACTION_MASK: Binary(n=N_ACTIONS, shape=(*bs, N_ACTIONS), dtype=torch.bool)}
               if ACTION_MASK in self._block_shapes else {}),
            shape=bs,
        )
        self.action_spec = Categorical(N_ACTIONS, shape=bs, dtype=torch.int64)
        self.reward_spec = Unbounded(shape=(*bs, 1), dtype=torch.float32)
        self.done_spec = Composite(done=flag(), terminated=flag(), truncated=flag(), shape=bs)
        n = num_envs
        # Host-side buffers, one row per world, turned into tensors once per call.
        self._obs = np.zeros((n, STATE_SIZE), np.float32)
        self._lidar = np.zeros((n, beams), np.float32)
        self._blocks = {key: np.zeros((n, *shape), np.float32) for key, shape in self._block_shapes.items()}
        self._flags = np.zeros((n, len(OUTCOME_FLAGS)), bool)
        self._terms = np.zeros((n, len(REWARD_TERMS)), np.float32)
        self._lengths = np.zeros((n, 3), np.float32)  # path, shortest path, still steps
        self._reward = np.zeros((n, 1), np.float32)
        self._done = np.zeros((n, 3), bool)  # done, terminated, truncated
        self._was_reset = np.zeros(n, bool)  # a world stepped before its first reset has no episode
        self._episode_start_states = [env.random_state.get_state() for env in self._envs]
        self.sim_seconds = 0.0
        """Wall time spent inside the composer environments (physics, LiDAR, world
        generation), as opposed to TorchRL bookkeeping; read by the perf report."""

    # ---- helpers -------------------------------------------------------------
    @property
    def worlds(self):
        """The underlying dm_env composer environments, one per world."""
        return self._envs

    @property
    def episode_start_states(self) -> list:
        """Each world's random state just before the reset that began its current episode:
        restored into a fresh env, the next reset rebuilds that episode's world (a
        checkpoint stores these, so a resumed run replays the in-flight episodes)."""
        return list(self._episode_start_states)

    def _record(self, i: int, timestep, stepped: bool):
        env = self._envs[i]
        task = env.task
        obs = timestep.observation
        self._obs[i] = obs["state"]
        self._lidar[i] = obs["lidar"]
        for key, buffer in self._blocks.items():
            buffer[i] = obs[key]
        self._lengths[i] = (task.path_length, task.world.shortest_path_length, task.stats.still_steps)
        if stepped:
            outcome = task.outcome
            self._flags[i] = [outcome == name for name in OUTCOME_FLAGS]
            self._terms[i] = [task.reward_terms[k] for k in REWARD_TERMS]
            self._reward[i, 0] = timestep.reward
            last = timestep.last()
            terminated = last and timestep.discount == 0.0
            self._done[i] = (last, terminated, last and not terminated)
        else:
            self._flags[i] = False
            self._terms[i] = 0.0
            self._reward[i, 0] = 0.0
            self._done[i] = False

    def _as_td(self, with_reward: bool) -> TensorDictBase:
        shape = self.batch_size

        def t(a):
            x = torch.from_numpy(a.copy())
            return x.reshape(*shape, *x.shape[1:]) if shape else x[0]

        flags, done, lengths, terms = t(self._flags), t(self._done), t(self._lengths), t(self._terms)
        data = {
            "observation": t(self._obs),
            "lidar": t(self._lidar),
            **{name: flags[..., j:j + 1] for j, name in enumerate(OUTCOME_FLAGS)},
            "reward_terms": TensorDict({k: terms[..., j:j + 1] for j, k in enumerate(REWARD_TERMS)},
                                       batch_size=shape),
            "path_length": lengths[..., 0:1], "shortest_path_length": lengths[..., 1:2],
            "still_steps": lengths[..., 2:3],
            **{key: t(buffer) if key != ACTION_MASK else t(buffer > 0.5) for key, buffer in self._blocks.items()},
            "done": done[..., 0:1], "terminated": done[..., 1:2], "truncated": done[..., 2:3],
        }
        if with_reward:
            data["reward"] = t(self._reward)
        return TensorDict(data, batch_size=shape)

    # ---- EnvBase hooks -------------------------------------------------------
    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        mask = None
        if tensordict is not None and "_reset" in tensordict.keys():
            mask = tensordict.get("_reset").reshape(-1).numpy()
        start = time.perf_counter()
        for i, env in enumerate(self._envs):
            if mask is None or mask[i]:
                self._was_reset[i] = True
                self._episode_start_states[i] = env.random_state.get_state()
                self._record(i, env.reset(), stepped=False)
            else:
                # Worlds not being reset keep their state; report it unchanged
                # with done cleared, as TorchRL expects from a reset.
                self._done[i] = False
        self.sim_seconds += time.perf_counter() - start
        return self._as_td(with_reward=False)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        if not self._was_reset.all():
            raise MjnavError("step() before reset(): call reset() first (the worlds have no episode yet)")
        action = tensordict.get("action")
        if tuple(action.shape) not in (tuple(self.batch_size), (*self.batch_size, 1)):
            # One index per world (a one-hot or any other shape is not this env's action).
            raise MjnavError(f"action must hold one integer in 0..3 per world, shape {tuple(self.batch_size)}, "
                             f"got shape {tuple(action.shape)}: {action.tolist()}")
        actions = action.reshape(-1).tolist()
        start = time.perf_counter()
        for i, env in enumerate(self._envs):
            # Passed as given: the task rejects anything but an integer 0..3.
            self._record(i, env.step(actions[i]), stepped=True)
        self.sim_seconds += time.perf_counter() - start
        return self._as_td(with_reward=True)

    def set_seed(self, seed: int | None = None, *args, **kwargs):
        """Seed the worlds' draws (a non-negative integer; MjnavError otherwise)."""
        if seed is not None:
            check_seed(seed)
        return super().set_seed(seed, *args, **kwargs)

    def _set_seed(self, seed: int | None) -> None:
        seed = 0 if seed is None else check_seed(seed)
        for i, env in enumerate(self._envs):
            env.random_state.seed(_world_seed(seed, i))

    def close(self, *, raise_if_closed: bool = True):  # noqa: D102
        for env in self._envs:
            env.close()
        self._envs = []
        super().close(raise_if_closed=raise_if_closed)


WORLD_MEMORY_BYTES = 12 * 2**20
"""Memory one world takes (its compiled model, data, renderer-free scene and buffers):
9.6 MB measured on high-v2, rounded up; building one takes about 0.3 s."""


def check_world_memory(num_envs: int) -> None:
    """MjnavError when ``num_envs`` worlds cannot fit in this machine's available memory."""
    try:
        with open("/proc/meminfo") as f:
            available = next(int(line.split()[1]) * 1024 for line in f if line.startswith("MemAvailable:"))
    except (OSError, StopIteration, ValueError, IndexError):
        return
    need = num_envs * WORLD_MEMORY_BYTES
    if need > 0.8 * available:
        raise MjnavError(f"{num_envs} worlds need about {need / 2**30:.1f} GiB (about "
                         f"{WORLD_MEMORY_BYTES / 2**20:.0f} MiB each) and this machine has "
                         f"{available / 2**30:.1f} GiB available; use fewer worlds per env, or several processes")


def make_torchrl_env(tier: "str | Sequence[str]" = "medium", seed: int = 0, num_envs: int = 1,
                     perception: "str | Sequence[str]" = (), **overrides: Any) -> NavigationEnv:
    """A TorchRL environment over ``num_envs`` worlds of ``tier``.

    Args:
      tier: "low", "medium" or "high" (v2), a versioned id ("high-v1"), or a sequence of
        ``num_envs`` of them (world i on tier[i]).
      seed: seeds every world's random state (world ``i`` gets its own stream
        derived from ``(seed, i)``), which draws each reset's world seed.
      num_envs: worlds stepped per call; 1 gives an unbatched env.
      perception: optional observation blocks, any of ``"proprio"`` and
        ``"elevation"`` (see ``mjnav.tasks.perception``), added as TensorDict
        entries beside ``observation``; none by default.
      **overrides: TierSpec fields, as for ``mjnav.make_env``.
    """
    return NavigationEnv(tier, seed=seed, num_envs=num_envs, perception=perception, **overrides)
