"""Demonstrations for DQfD (Hester et al. 2018): A* episodes in the training env.

Before a run's first update, ``cfg.demo_episodes`` episodes of the shipped A* agent
are rolled out with TorchRL's ``EnvBase.rollout`` in the run's own training env
(the same blocks, training reward, ``CatTensors`` and ``CatFrames``), on worlds drawn
from the training seed range with a stream of their own, the tiers of the run's
worlds in turn. Their transitions pass through the run's replay preprocessing
(n-step returns, reward scaling) and fill a second replay storage that is never
overwritten; every mini-batch then draws ``cfg.demo_fraction`` of its samples from
it, and the learner adds the large-margin loss on those (see
:mod:`mjnav.training.dqn.learner`). A* reads the planner's keys (``pose``, ``goal``,
the scan), which the demonstration env adds; the network never sees them.

The demonstrations are written once to ``<run>/demos.pt`` (atomically) and read back
on resume, so a resumed run learns from the same ones.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from tensordict import TensorDict
from torchrl.data import LazyTensorStorage
from tqdm import tqdm

from mjnav.agents.astar import AStarAgent
from mjnav.errors import MjnavError
from mjnav.seeds import TRAIN_SEED_LIMIT
from mjnav.training.dqn.checkpoint import save_atomic
from mjnav.training.dqn.config import DQNConfig, world_tiers
from mjnav.training.dqn.factories import make_training_env

DEMOS_FORMAT = "mjnav-dqn-demos-v1"
"""``format`` of a run's ``demos.pt``."""
DEMO_SEED_TAG = 0xDE30
"""Mixed into the run's seed for the demonstration worlds' stream (apart from the collector's)."""


def demo_world_seeds(cfg: DQNConfig) -> list[int]:
    """World seeds of the demonstration episodes (training range, their own stream)."""
    rng = np.random.default_rng(np.random.SeedSequence([cfg.seed, DEMO_SEED_TAG]))
    return [int(s) for s in rng.integers(0, TRAIN_SEED_LIMIT, size=cfg.demo_episodes)]


def collect_demonstrations(cfg: DQNConfig, preprocessing, progress: bool = False) -> tuple[TensorDict, dict]:
    """(flat replay transitions of the A* episodes, a summary: episodes, frames, successes)."""
    seeds = demo_world_seeds(cfg)
    tiers = world_tiers(cfg)
    episode_tiers = [tiers[k % len(tiers)] for k in range(len(seeds))]
    envs: dict[str, object] = {}
    agent = AStarAgent()  # a TensorDict policy reading observation, lidar, pose and goal
    chunks, successes, outcomes = [], 0, {}
    bar = tqdm(total=len(seeds), disable=not progress, unit="ep", desc="A* demonstrations", dynamic_ncols=True)
    try:
        for k, tier in enumerate(episode_tiers):
            if tier not in envs:  # one env per tier, its resets going through that tier's seeds in order
                envs[tier] = make_training_env((tier,), 0, cfg, extra_blocks=("pose", "goal"), world_seeds=[
                    seed for seed, t in zip(seeds, episode_tiers) if t == tier])
            env = envs[tier]
            base = env.base_env if hasattr(env, "base_env") else env
            td = env.reset()
            task = base.worlds[0].task
            agent.reset_episode({"static_map": task.world.static_map, "spec": task.spec})
            with torch.no_grad():
                rollout = env.rollout(cfg.max_steps, agent, tensordict=td, auto_reset=False,
                                      break_when_any_done=True)
            chunks.append(preprocessing(rollout.unsqueeze(0)))
            outcome = task.outcome or "timeout"
            outcomes[outcome] = outcomes.get(outcome, 0) + 1
            successes += outcome == "success"
            bar.update(1)
    finally:
        bar.close()
        for env in envs.values():
            env.close()
    data = torch.cat(chunks)
    return data, {"episodes": len(seeds), "frames": int(data.shape[0]), "successes": successes,
                  "outcomes": outcomes}


def demo_storage(data: TensorDict) -> LazyTensorStorage:
    """A storage holding exactly the demonstrations (never overwritten)."""
    storage = LazyTensorStorage(int(data.shape[0]))
    storage.set(torch.arange(int(data.shape[0])), data)
    return storage


def load_or_collect(cfg: DQNConfig, preprocessing, run_dir: Path, progress: bool = False):
    """The run's demonstrations: read from ``run_dir/demos.pt``, or collected and written there."""
    path = Path(run_dir) / "demos.pt"
    if path.is_file():
        try:
            saved = torch.load(path, map_location="cpu", weights_only=False)
            if saved.get("format") != DEMOS_FORMAT:
                raise ValueError("not a demonstrations file")
            return saved["data"], saved["summary"]
        except Exception as e:  # truncated or foreign: collect again (deterministic from the seed)
            print(f"dqn: {path} is unreadable ({type(e).__name__}); collecting the demonstrations again")
    data, summary = collect_demonstrations(cfg, preprocessing, progress)
    if summary["frames"] == 0:
        raise MjnavError("the A* demonstrations hold no transitions")
    save_atomic({"format": DEMOS_FORMAT, "data": data, "summary": summary}, path)
    return data, summary
