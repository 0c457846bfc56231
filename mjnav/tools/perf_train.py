"""Training-speed report behind ``mjnav perf --train``.

:func:`run_train_perf` runs a short DQN training (paper configuration, no
validation, temporary run directory) and reports training frames per second and
where the wall time went, then measures environment frames per second of the
TorchRL env with one world against ``num_envs`` worlds per call (random actions).
"""

from __future__ import annotations

import json
import tempfile
import time
from pathlib import Path
from typing import Any

import torch

from mjnav.envs.torchrl_env import make_torchrl_env
from mjnav.errors import MjnavError
from mjnav.sim.tiers import TIERS
from mjnav.training.dqn import DQNConfig, train


def env_frames_per_second(tier: str, num_envs: int, frames: int, seed: int = 0) -> dict:
    """Random-action frames/s of ``make_torchrl_env(tier, num_envs=num_envs)``.

    Counts every world-step (a batched call of 8 worlds is 8 frames); includes
    TorchRL's per-call bookkeeping and the resets that fall inside the window.
    """
    env = make_torchrl_env(tier, seed=seed, num_envs=num_envs)
    try:
        env.rollout(3, break_when_any_done=False)  # warm-up: first reset, allocations
        steps = max(1, frames // num_envs)
        sim_before = env.sim_seconds
        start = time.perf_counter()
        with torch.no_grad():
            td = env.rollout(steps, break_when_any_done=False)
        wall = time.perf_counter() - start
        n = td.numel()
        return {"num_envs": num_envs, "frames": n, "wall_s": wall, "frames_per_s": n / wall,
                "sim_share": (env.sim_seconds - sim_before) / wall}
    finally:
        env.close()


def run_train_perf(tier: str = "medium", frames: int = 4000, num_envs: int = 8, env_frames: int = 2000,
                   utd_ratio: float = 1.0, seed: int = 0, progress: bool = False, **config: Any) -> dict:
    """Measure DQN training speed on ``tier``.

    Args:
      tier: training tier.
      frames: training frames to run (after ``learning_starts``, which is set to
        one mini-batch so the learner runs from the start).
      num_envs: worlds per collector call for the training run and for the
        batched env measurement.
      env_frames: frames for each env-only measurement (1 world, ``num_envs`` worlds).
      utd_ratio: gradient updates per frame (1 = the paper-style one update per step).
      seed: seed.
      **config: further ``DQNConfig`` fields.

    Returns a dict: ``train_frames_per_s``; ``wall_share`` with ``env`` (inside the
    composer environments), ``policy`` (actor + epsilon-greedy forward),
    ``torchrl_collection_overhead`` (collector and env-wrapper bookkeeping),
    ``learner`` (replay sampling, loss, backward, Adam, target update) and
    ``other`` (checkpoint, logging); ``updates_per_s``; ``env_fps`` for 1 and
    ``num_envs`` worlds and their ``batched_speedup``.
    """
    if tier not in TIERS:
        raise MjnavError(f"unknown tier {tier!r}; valid tiers: {', '.join(TIERS)}")
    if frames <= 0 or env_frames <= 0:
        raise MjnavError("frames and env_frames must be > 0")
    cfg = DQNConfig(tier=tier, seed=seed, num_envs=num_envs, frames_per_batch=num_envs * 4,
                    utd_ratio=utd_ratio, learning_starts=64, eval_episodes=0, episodes=10**6,
                    checkpoint_every=10**6, **config)
    with tempfile.TemporaryDirectory(prefix="mjnav-perf-train-") as tmp:
        run_dir = train(cfg, out_dir=Path(tmp) / "run", progress=progress, stop_after_frames=frames)
        summary = json.loads((run_dir / "summary.json").read_text())
    wall = summary["wall_s_this_call"]
    timing = summary["timing_s"]
    env_s = summary["env_sim_s"]
    policy_s = summary["policy_s"]
    overhead = max(0.0, timing["collect"] - env_s - policy_s)
    accounted = timing["collect"] + timing["learner"]
    shares = {
        "env": env_s / wall,
        "policy": policy_s / wall,
        "torchrl_collection_overhead": overhead / wall,
        "learner": timing["learner"] / wall,
        "other": max(0.0, wall - accounted) / wall,
    }
    single = env_frames_per_second(tier, 1, env_frames, seed)
    batched = env_frames_per_second(tier, num_envs, env_frames, seed)
    return {
        "tier": tier,
        "num_envs": num_envs,
        "utd_ratio": utd_ratio,
        "train_frames": summary["frames_this_call"],
        "train_wall_s": wall,
        "train_frames_per_s": summary["frames_this_call"] / wall,
        "updates": summary["updates"],
        "updates_per_s": summary["updates"] / wall,
        "wall_share": shares,
        "env_fps": {"1": single["frames_per_s"], str(num_envs): batched["frames_per_s"]},
        "env_sim_share": {"1": single["sim_share"], str(num_envs): batched["sim_share"]},
        "batched_speedup": batched["frames_per_s"] / single["frames_per_s"],
    }


def format_report(result: dict) -> str:
    """Human-readable lines for ``mjnav perf --train``."""
    s = result["wall_share"]
    n = result["num_envs"]
    return "\n".join([
        f"training on {result['tier']}: {result['train_frames']} frames in {result['train_wall_s']:.1f} s = "
        f"{result['train_frames_per_s']:.0f} frames/s ({result['updates_per_s']:.0f} updates/s, "
        f"utd {result['utd_ratio']}, {n} worlds per call)",
        "wall time: " + ", ".join(f"{k} {100 * v:.0f}%" for k, v in s.items()),
        f"env frames/s (random actions): 1 world {result['env_fps']['1']:.0f}, {n} worlds "
        f"{result['env_fps'][str(n)]:.0f} ({result['batched_speedup']:.2f}x)",
    ])
