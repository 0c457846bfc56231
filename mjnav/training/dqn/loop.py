"""The DQN training loop: collect, store, learn, log, validate, checkpoint.

A run directory holds::

    config.json              the DQNConfig of the run
    log/dqn/scalars/*.csv    one row per episode (step = episode number) and per validation
    checkpoint/last.pt       everything needed to resume (atomic writes)
    checkpoint/lean.pt       last.pt without the replay buffer, where one was written (checkpoint.write_lean)
    checkpoint/best.pt       policy weights with the best mean validation SPL
    curve.png                episode returns, moving average, validation SR/SPL per tier
    summary.json             counters and wall-time shares of the last call
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from mjnav import provenance
from mjnav.agents.dqn import with_frame_stack
from mjnav.errors import MjnavError
from mjnav.io import write_bytes_atomic
from mjnav.sim.tiers import get_tier
from mjnav.training.dqn.bookkeeping import EpisodeCounter
from mjnav.training.dqn.checkpoint import (LEAN_NAME, Progress, is_lean, open_run, policy_weights,
                                           restore_trainer_state, save_atomic, trainer_state)
from mjnav.training.dqn.config import DQNConfig, epsilon_after, validation_tiers, world_tiers
from mjnav.training.dqn.curriculum import next_stage
from mjnav.training.dqn.curves import plot_curve
from mjnav.training.dqn.demos import demo_storage, load_or_collect
from mjnav.training.dqn.factories import DQNParts, make_collector, make_env, make_parts
from mjnav.training.dqn.logs import make_logger, truncate_scalar_logs
from mjnav.training.dqn.validation import Validator
from mjnav.training.stopping import StopOnCtrlC, sigint_ignored


def train(cfg: DQNConfig | None = None, out_dir: "str | Path | None" = None, resume: "str | Path | None" = None,
          progress: bool = True, episodes: int | None = None, stop_after_frames: int | None = None,
          time_limit_s: float | None = None) -> Path:
    """Train the DQN; returns the run directory.

    Args:
      cfg: the configuration (ignored when resuming: the run's own config is used).
      out_dir: a new run directory (created; refused if it already holds a run).
      resume: an existing run directory to continue from its last checkpoint.
      progress: show a tqdm bar.
      episodes: when resuming, a new total episode count (to extend a run).
      stop_after_frames: stop early after this many frames in this call
        (perf measurements); the run is checkpointed at exit.
      time_limit_s: stop after this much wall time in this call, checkpointed, so
        that ``resume`` can continue it.
    """
    run_dir, cfg, ckpt = open_run(cfg, out_dir, resume, episodes)
    if ckpt is not None and int(ckpt["counters"]["episodes"]) >= cfg.episodes:
        if progress:
            print(f"dqn: {run_dir} already has its {cfg.episodes} episodes; nothing to train")
        return run_dir  # a finished run is left as it is (its summary describes its last training call)
    torch.set_num_threads(1)  # the machine is small and shared; one thread is fastest here
    (run_dir / "checkpoint").mkdir(parents=True, exist_ok=True)
    _write_json(run_dir / "config.json", cfg.to_dict())
    parts = make_parts(cfg, stage=int(ckpt["counters"].get("stage", 0)) if ckpt is not None else 0)
    state = Progress()
    torch_rng = None
    if ckpt is not None:
        state = restore_trainer_state(ckpt, parts)
        torch_rng = ckpt["torch_rng"]
        truncate_scalar_logs(run_dir / "log", state.episodes)
        if is_lean(ckpt):
            state.history.setdefault("lean_resumes", []).append(state.episodes)
            print(f"dqn: resuming {run_dir} from {LEAN_NAME} at episode {state.episodes}: its replay buffer "
                  f"refills from empty, so the run is no longer bit-identical to an uninterrupted one",
                  file=sys.stderr)
        del ckpt  # the replay buffer's copy is large
    if cfg.demo_episodes > 0:
        demos, demo_summary = load_or_collect(cfg, parts.preprocessing, run_dir, progress)
        parts.learner.set_demonstrations(demo_storage(demos))
        if state.updates == 0 and cfg.demo_pretrain_updates:
            # DQfD's pre-training: the demonstrations alone, before any collected frame.
            for _ in tqdm(range(cfg.demo_pretrain_updates), disable=not progress, unit="upd", desc="pre-training",
                          dynamic_ncols=True):
                last = float(parts.learner.update(demos_only=True))
                if not math.isfinite(last):
                    raise diverged(f"the loss is {last} in pre-training on the demonstrations")
            state.updates += cfg.demo_pretrain_updates
        if progress:
            print(f"dqn: {demo_summary['episodes']} A* demonstrations, {demo_summary['frames']} transitions, "
                  f"{demo_summary['successes']} successes")
    logger = make_logger(cfg.logger, run_dir / "log")
    validator = Validator(validation_tiers(cfg), cfg.eval_episodes, cfg.observations) if cfg.eval_episodes > 0 else None
    # An async or Ray collector copies the policy when it is built, and acts with that
    # copy until the first weight push: give it the epsilon the run has reached.
    parts.exploration.eps.fill_(epsilon_after(state.episodes, cfg, state.frames))
    with sigint_ignored():  # its worker processes leave Ctrl-C to this loop
        collector = make_collector(cfg, parts, frames=state.frames, stage=state.stage)
    if torch_rng is not None:
        # Building a collector draws random numbers (a probe of the policy), as it did
        # at the start of the run: restore the stream as the checkpoint left it.
        torch.set_rng_state(torch_rng)
    timing = {"collect": 0.0, "learner": 0.0, "weight_push": 0.0, "validation": 0.0, "other": 0.0}
    counter = EpisodeCounter(cfg, [get_tier(tier) for tier in world_tiers(cfg, state.stage)])
    start_frames, wall_base = state.frames, state.wall_s
    sim_start = parts.env.sim_seconds if parts.env is not None else None  # the collector's constructor reset the worlds
    sim_base = 0.0  # sim seconds of envs replaced by a curriculum stage
    wall_start = time.perf_counter()
    bar = tqdm(total=cfg.episodes, initial=min(state.episodes, cfg.episodes), disable=not progress,
               unit="ep", dynamic_ncols=True, desc=f"dqn {cfg.tier}")
    postfix = {}
    warm = None  # (time, frames) once the learner has run: the steady state starts there
    with StopOnCtrlC() as ctrl_c:  # the first Ctrl-C stops after this batch, checkpointed
        try:
            done_training = state.episodes >= cfg.episodes
            iterator = iter(collector)
            while not done_training:
                parts.exploration.eps.fill_(epsilon_after(state.episodes, cfg, state.frames))
                t0 = time.perf_counter()
                batch = next(iterator).reshape(cfg.num_envs, -1)  # (world, time)
                timing["collect"] += time.perf_counter() - t0
                frames = batch.numel()
                state.frames += frames
                eval_due, ckpt_due = counter.count(batch["next"], state, float(parts.exploration.eps), logger, bar)
                parts.buffer.extend(parts.preprocessing(batch))
                t0 = time.perf_counter()
                if len(parts.buffer) >= max(cfg.learning_starts, cfg.batch_size):
                    state.update_credit += cfg.utd_ratio * frames
                    n_updates = int(state.update_credit)
                    state.update_credit -= n_updates
                    postfix["loss"] = f"{_learn(parts, state, n_updates):.3g}"
                    if warm is None:  # the first updates (and the compile) are done
                        warm = (time.perf_counter(), state.frames)
                timing["learner"] += time.perf_counter() - t0
                if cfg.collector in ("async", "ray"):
                    # The workers' next batches act with these weights and this epsilon.
                    t0 = time.perf_counter()
                    parts.exploration.eps.fill_(epsilon_after(state.episodes, cfg, state.frames))
                    collector.update_policy_weights_()
                    timing["weight_push"] += time.perf_counter() - t0
                if state.history["returns"]:
                    postfix["eps"] = f"{float(parts.exploration.eps):.3f}"
                    postfix["R100"] = f"{np.mean(state.history['returns'][-100:]):.1f}"
                    postfix["SR100"] = f"{np.mean(state.history['successes'][-100:]):.2f}"
                done_training = state.episodes >= cfg.episodes
                if eval_due and validator is not None:
                    t0 = time.perf_counter()
                    _validate(validator, cfg, parts, state, logger, run_dir, postfix)
                    timing["validation"] += time.perf_counter() - t0
                    stage = next_stage(cfg, state.stage, state.history["validation"][-1]["tiers"])
                    if stage != state.stage and not done_training:
                        # The next curriculum stage: a collector on its worlds.
                        state.stage = stage
                        logger.log_scalar("curriculum_stage", stage, step=state.episodes)
                        collector.shutdown()
                        if parts.env is not None:
                            sim_base += parts.env.sim_seconds - sim_start
                            parts.env.close()
                            parts.env = make_env(cfg, stage)
                            sim_start = parts.env.sim_seconds
                        with sigint_ignored():
                            collector = make_collector(cfg, parts, frames=state.frames, stage=stage)
                        iterator = iter(collector)
                        counter = EpisodeCounter(cfg, [get_tier(tier) for tier in world_tiers(cfg, stage)])
                stop = ((stop_after_frames is not None and state.frames - start_frames >= stop_after_frames)
                        or (time_limit_s is not None and time.perf_counter() - wall_start >= time_limit_s)
                        or ctrl_c.requested)
                if ckpt_due or done_training or stop:
                    t0 = time.perf_counter()
                    state.wall_s = wall_base + (t0 - wall_start)
                    _check_finite(parts, state, run_dir)  # a diverged network is never checkpointed
                    save_atomic(trainer_state(cfg, parts, state), run_dir / "checkpoint" / "last.pt")
                    plot_curve(state.history, run_dir / "curve.png", title=f"DQN on {cfg.tier} (seed {cfg.seed})")
                    timing["other"] += time.perf_counter() - t0
                bar.set_postfix(postfix, refresh=False)
                if stop:
                    break
        finally:
            bar.close()
            collector.shutdown()
    end = time.perf_counter()
    wall = end - wall_start
    returns = state.history["returns"]
    _write_json(run_dir / "summary.json", {
        "episodes": state.episodes, "frames": state.frames, "updates": state.updates,
        "frames_this_call": state.frames - start_frames, "wall_s_this_call": wall,
        "steady_frames_per_s": (state.frames - warm[1]) / (end - warm[0]) if warm and end > warm[0] else None,
        "wall_s_total": wall_base + wall,
        "collector": cfg.collector, "timing_s": timing,
        # Only a synchronous run steps its worlds (and its policy) in this process.
        "env_sim_s": sim_base + parts.env.sim_seconds - sim_start if parts.env is not None else None,
        "curriculum_stage": state.stage,
        "policy_s": type(parts.policy).seconds if parts.env is not None else None,
        "best_mean_val_spl": state.best_spl if math.isfinite(state.best_spl) else None,
        "final_return_mean100": float(np.mean(returns[-100:])) if returns else None,
        # Package versions, CPU and numeric kernels of this call (issue 20).
        "environment": provenance.environment(),
    })
    if progress:
        print(f"dqn: {state.episodes} episodes, {state.frames} frames, {wall:.0f} s this call; run in {run_dir}")
    if ctrl_c.requested and state.episodes < cfg.episodes:
        raise KeyboardInterrupt(f"stopped after episode {state.episodes}, checkpointed; continue with "
                                f"mjnav train --resume {run_dir}")
    return run_dir


def _write_json(path: Path, obj: dict) -> None:
    # Keys in insertion order (write_json_atomic sorts them), as the run files always had.
    write_bytes_atomic(path, (json.dumps(obj, indent=2) + "\n").encode())


def _learn(parts: DQNParts, state: Progress, n_updates: int) -> float:
    """``n_updates`` gradient steps on replay mini-batches; returns the last loss.
    A loss that is not finite stops the run (MjnavError): the training diverged."""
    last = None
    for k in range(n_updates):
        last = float(parts.learner.update())
        if not math.isfinite(last):
            raise diverged(f"the loss is {last} at update {state.updates + k + 1} (episode {state.episodes})")
    state.updates += n_updates
    return last if last is not None else math.nan


def diverged(what: str) -> MjnavError:
    """The one-line error of a run whose network is no longer finite."""
    return MjnavError(f"training diverged: {what}; the last checkpoint (which is finite) is kept and nothing "
                      f"after it is saved: lower --lr, or set --grad-clip")


def _check_finite(parts: DQNParts, state: Progress, run_dir: Path) -> None:
    for name, tensor in parts.loss.named_parameters():
        if not bool(torch.isfinite(tensor).all()):
            raise diverged(f"parameter {name} holds non-finite values at episode {state.episodes}")


def _validate(validator, cfg, parts, state, logger, run_dir: Path, postfix: dict) -> None:
    """Validate, log SR/SPL per tier, and keep the weights of the best mean SPL in ``best.pt``."""
    results = validator.run(with_frame_stack(parts.actor, cfg.frame_stack, cfg.observations))
    state.history["validation"].append({"episode": state.episodes, "tiers": results,
                                        "outcomes": dict(validator.outcomes)})
    for tier, (sr, tier_spl) in results.items():
        logger.log_scalar(f"val_{tier}_sr", sr, step=state.episodes)
        logger.log_scalar(f"val_{tier}_spl", tier_spl, step=state.episodes)
        for outcome in ("collision", "stuck", "tipped"):  # counts over the tier's validation episodes
            logger.log_scalar(f"val_{tier}_{outcome}", validator.outcomes[tier].get(outcome, 0), step=state.episodes)
        postfix[f"{tier[0]}SPL"] = f"{tier_spl:.2f}"
    mean_spl = float(np.mean([tier_spl for _, tier_spl in results.values()])) if results else 0.0
    if results and mean_spl > state.best_spl:
        state.best_spl = mean_spl
        save_atomic({**policy_weights(cfg, parts, state), "validation": results},
                    run_dir / "checkpoint" / "best.pt")
