"""Training-speed report behind ``mjnav perf --train``: every figure measured in one run.

:func:`run_train_perf` measures, on one tier:

* **learner**: ms per DQN update (the trainer's :class:`Learner`: TorchRL ``DQNLoss``
  + Adam + ``HardUpdate``, batch 64, sampled from a full ``LazyTensorStorage``)
  against a plain-torch reference update of the same network (indices from a
  preallocated ring, forward, the same squared TD error against a target network,
  backward, Adam). The two run in alternating blocks, so machine load hits both
  alike; the ratio is of their median block times;
* **collection**: frames/s of TorchRL collectors running the exploring DQN policy
  with 1 and ``num_envs`` worlds, synchronous (``Collector`` in this process) and
  asynchronous (``AsyncCollector``, a worker process) with nothing else running;
* **training**: end-to-end frames/s of short trainings at one update per frame,
  sync and async, over the frames after the first update (the warm-up: filling
  ``learning_starts``, starting the worker, compiling the loss);
* **resets**: ms per ``env.reset()`` of a composer env and ms per world generation.
"""

from __future__ import annotations

import json
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

import torch
from tensordict import TensorDict
from torch import nn

from mjnav.envs.dm import make_env
from mjnav.errors import MjnavError
from mjnav.sim.tiers import get_tier, resolve_tier
from mjnav.sim.world import generate_world
from mjnav.tasks.spaces import N_ACTIONS, STATE_SIZE
from mjnav.training.dqn import DQNConfig, train
from mjnav.training.dqn.factories import make_collector, make_parts


def _filled_parts(cfg: DQNConfig, transitions: int):
    """DQN parts whose replay buffer holds ``transitions`` random transitions."""
    parts = make_parts(cfg)
    g = torch.Generator().manual_seed(cfg.seed)
    n = transitions
    parts.buffer.extend(TensorDict({
        "observation": torch.rand(n, STATE_SIZE, generator=g), "action": torch.randint(N_ACTIONS, (n,), generator=g),
        "next": {"observation": torch.rand(n, STATE_SIZE, generator=g), "reward": torch.randn(n, 1, generator=g),
                 "done": torch.zeros(n, 1, dtype=torch.bool), "terminated": torch.rand(n, 1, generator=g) < 0.01,
                 "truncated": torch.zeros(n, 1, dtype=torch.bool)}}, batch_size=[n]))
    return parts


class _ReferenceUpdate:
    """Plain-torch DQN update of the same network: the yardstick for the learner."""

    def __init__(self, cfg: DQNConfig, storage: TensorDict):
        sizes = [STATE_SIZE, *cfg.hidden, N_ACTIONS]

        def mlp():
            layers = []
            for a, b in zip(sizes[:-1], sizes[1:]):
                layers += [nn.Linear(a, b), nn.ReLU()]
            return nn.Sequential(*layers[:-1])

        self.net, self.target = mlp(), mlp()
        self.target.load_state_dict(self.net.state_dict())
        self.optimizer = torch.optim.Adam(self.net.parameters(), lr=cfg.lr)
        self.gamma = cfg.gamma
        self.obs, self.action = storage["observation"], storage["action"]
        self.next_obs = storage["next", "observation"]
        self.reward = storage["next", "reward"].squeeze(-1)
        self.not_terminal = (~storage["next", "terminated"].squeeze(-1)).float()
        self.ring = torch.randint(len(self.obs), (4096, cfg.batch_size))
        self.k = 0

    def update(self) -> None:
        """One update on the next mini-batch of the index ring."""
        idx = self.ring[self.k % len(self.ring)]
        self.k += 1
        q = self.net(self.obs[idx]).gather(1, self.action[idx].unsqueeze(1)).squeeze(1)
        with torch.no_grad():
            target = self.reward[idx] + self.gamma * self.not_terminal[idx] * self.target(self.next_obs[idx]).amax(1)
        loss = (q - target).pow(2).mean()
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        self.optimizer.step()


def learner_vs_reference(cfg: DQNConfig, blocks: int = 12, block_updates: int = 100) -> dict:
    """Median ms per update of the trainer's learner and of the plain-torch reference."""
    parts = _filled_parts(cfg, 20_000)
    reference = _ReferenceUpdate(cfg, parts.buffer.storage[:len(parts.buffer)])
    started = time.perf_counter()
    for _ in range(3):  # warm-up: the first call compiles the loss
        parts.learner.update()
    warmup_s = time.perf_counter() - started
    for _ in range(20):
        parts.learner.update()
        reference.update()
    times = {"learner": [], "reference": []}
    for _ in range(blocks):
        for name, update in (("learner", parts.learner.update), ("reference", reference.update)):
            t0 = time.perf_counter()
            for _ in range(block_updates):
                update()
            times[name].append((time.perf_counter() - t0) / block_updates * 1e3)
    learner_ms, reference_ms = statistics.median(times["learner"]), statistics.median(times["reference"])
    return {"learner_ms_per_update": learner_ms, "reference_ms_per_update": reference_ms,
            "ratio": learner_ms / reference_ms, "compile": cfg.compile, "warmup_s": warmup_s,
            "block_ms": times}


def collection_frames_per_second(cfg: DQNConfig, frames: int) -> float:
    """Frames/s of the run's collector (``cfg.collector``, ``cfg.num_envs`` worlds)
    driving the exploring policy, with no learning in between."""
    parts = make_parts(cfg)
    collector = make_collector(cfg, parts)
    try:
        iterator = iter(collector)
        for _ in range(3):  # warm-up: worker start, first resets
            next(iterator)
        n, start = 0, time.perf_counter()
        while n < frames:
            n += next(iterator).numel()
        return n / (time.perf_counter() - start)
    finally:
        collector.shutdown()


def training_frames_per_second(cfg: DQNConfig, frames: int, progress: bool = False) -> dict:
    """A short training at ``cfg``'s settings; frames/s after the warm-up and overall."""
    with tempfile.TemporaryDirectory(prefix="mjnav-perf-train-") as tmp:
        run_dir = train(cfg, out_dir=Path(tmp) / "run", progress=progress, stop_after_frames=frames)
        summary = json.loads((run_dir / "summary.json").read_text())
    return {"frames": summary["frames_this_call"], "wall_s": summary["wall_s_this_call"],
            "frames_per_s": summary["frames_this_call"] / summary["wall_s_this_call"],
            "steady_frames_per_s": summary["steady_frames_per_s"], "timing_s": summary["timing_s"],
            "updates": summary["updates"]}


def reset_milliseconds(tier: str, resets: int = 20, seed: int = 0) -> dict:
    """ms per composer ``env.reset()`` (world generation included) and per world generation."""
    env = make_env(tier, seed=seed)
    env.reset()
    start = time.perf_counter()
    for _ in range(resets):
        env.reset()
    reset_ms = (time.perf_counter() - start) / resets * 1e3
    spec = get_tier(tier)
    start = time.perf_counter()
    for s in range(resets):
        generate_world(spec, 1000 + s)
    return {"reset_ms": reset_ms, "world_generation_ms": (time.perf_counter() - start) / resets * 1e3}


def run_train_perf(tier: str = "medium", frames: int = 16000, num_envs: int = 8, collect_frames: int = 2000,
                   seed: int = 0, progress: bool = False, **config: Any) -> dict:
    """Every training-speed figure of ``mjnav perf --train`` for one tier (see the module doc).

    Args:
      tier: training tier.
      frames: frames of each short training (after its warm-up share).
      num_envs: worlds per collector call ("N").
      collect_frames: frames of each collection measurement.
      seed: seed.
      **config: further ``DQNConfig`` fields (e.g. ``compile=False``).
    """
    resolve_tier(tier)
    if frames <= 0 or collect_frames <= 0:
        raise MjnavError("frames and collect_frames must be > 0")
    base = {"learning_starts": 1000, **config, "tier": tier, "seed": seed, "utd_ratio": 1.0, "eval_episodes": 0,
            "episodes": 10**6, "checkpoint_every": 10**6}
    torch.set_num_threads(1)
    result: dict = {"tier": tier, "num_envs": num_envs, "utd_ratio": 1.0}
    result["learner"] = learner_vs_reference(DQNConfig(**base, num_envs=1).validate())
    result["collection_fps"] = {
        mode: {str(n): collection_frames_per_second(
            DQNConfig(**base, num_envs=n, frames_per_batch=4 * n, collector=mode).validate(), collect_frames)
            for n in (1, num_envs)}
        for mode in ("sync", "async")}
    result["training"] = {
        mode: training_frames_per_second(
            DQNConfig(**base, num_envs=num_envs, frames_per_batch=4 * num_envs, collector=mode).validate(),
            frames, progress)
        for mode in ("sync", "async")}
    result["resets"] = reset_milliseconds(tier, seed=seed)
    return result


def format_report(result: dict) -> str:
    """Human-readable lines for ``mjnav perf --train``."""
    learner, col, n = result["learner"], result["collection_fps"], str(result["num_envs"])
    lines = [
        f"learner ({result['tier']}): {learner['learner_ms_per_update']:.3f} ms/update vs plain-torch reference "
        f"{learner['reference_ms_per_update']:.3f} ms/update = {learner['ratio']:.2f}x "
        f"(compile {learner['compile']}, first updates {learner['warmup_s']:.1f} s)",
        f"collection frames/s: sync 1 world {col['sync']['1']:.0f}, {n} worlds {col['sync'][n]:.0f}; "
        f"async 1 world {col['async']['1']:.0f}, {n} worlds {col['async'][n]:.0f}",
    ]
    for mode, t in result["training"].items():
        lines.append(f"training at utd 1, {mode}: {t['steady_frames_per_s']:.0f} frames/s after warm-up "
                     f"({t['frames']} frames in {t['wall_s']:.1f} s = {t['frames_per_s']:.0f} frames/s overall)")
    r = result["resets"]
    lines.append(f"reset: {r['reset_ms']:.1f} ms per env.reset(), "
                 f"{r['world_generation_ms']:.1f} ms per world generation")
    return "\n".join(lines)
