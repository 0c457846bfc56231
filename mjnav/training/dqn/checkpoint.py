"""Trainer checkpoints: everything a DQN run needs to resume, written atomically.

``checkpoint/last.pt`` (``CHECKPOINT_FORMAT``) holds the config, the counters,
the loss module (online and target networks), the optimiser, the target
updater's counter, the replay buffer, torch's RNG state, every training world's
random state and the history of returns and validations. ``checkpoint/best.pt``
holds the policy weights with the best mean validation SPL, in the shipped-weights
format of :mod:`mjnav.agents.dqn`.

``checkpoint/lean.pt`` (:func:`write_lean`) is ``last.pt`` without its replay buffer:
about 0.8-1.8 MB instead of 0.4-1.3 GB, small enough to commit, so that a run survives the
loss of its folder. A run resumed from it (only where ``last.pt`` is missing) refills
its buffer from empty before it learns again, so it is no longer bit-identical to an
uninterrupted run; its history records the episode of each such resume
(``lean_resumes``).
"""

from __future__ import annotations

import dataclasses
import fcntl
import io
import json
import math
import os
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from mjnav.agents.dqn import WEIGHTS_FORMAT, q_network_of
from mjnav.errors import MjnavError
from mjnav.io import remove_stale_temp_files, write_bytes_atomic
from mjnav.training.dqn.config import DQNConfig
from mjnav.training.dqn.factories import DQNParts

CHECKPOINT_FORMAT = "mjnav-dqn-checkpoint-v1"
"""``format`` of a trainer checkpoint (``checkpoint/last.pt``)."""


LEAN_NAME = "lean.pt"
"""The replay-free checkpoint beside ``last.pt``."""


def run_checkpoint(run_dir: "str | Path") -> Path:
    """The checkpoint a resume of ``run_dir`` reads: ``last.pt``, or ``lean.pt`` where
    only that is left (``last.pt``'s path when neither exists, for the error)."""
    folder = Path(run_dir) / "checkpoint"
    last, lean = folder / "last.pt", folder / LEAN_NAME
    return lean if not last.exists() and lean.is_file() else last


def is_lean(data: dict) -> bool:
    """Whether a checkpoint payload is a lean one (no replay buffer)."""
    return "buffer" in data and data["buffer"] is None  # a missing key is damage, not leanness


def write_lean(run_dir: "str | Path") -> Path:
    """Write ``checkpoint/lean.pt``: the run's ``last.pt`` without its replay buffer."""
    path = Path(run_dir) / "checkpoint" / "last.pt"
    data = load_checkpoint(path)
    check_counters(path, data)
    data["buffer"] = None
    return save_atomic(data, path.with_name(LEAN_NAME))


def _new_history() -> dict:
    return {"returns": [], "successes": [], "validation": []}


@dataclass
class Progress:
    """Counters and history of a run, carried across resumes by the checkpoint."""

    episodes: int = 0
    frames: int = 0
    updates: int = 0
    update_credit: float = 0.0
    """Fractional updates owed (``utd_ratio`` times frames, less the updates done)."""
    best_spl: float = -math.inf
    """Best mean validation SPL so far (the one ``best.pt`` holds)."""
    stage: int = 0
    """Curriculum stage (0 without a curriculum)."""
    wall_s: float = 0.0
    """Training wall time over all calls (resumes included), up to the last checkpoint."""
    history: dict = field(default_factory=_new_history)
    """``returns`` and ``successes`` per episode; ``validation``: {episode, tiers: {tier: (SR, SPL)}}."""


def save_atomic(obj: Any, path: "str | Path") -> Path:
    """``torch.save`` ``obj`` to ``path`` so that a crash leaves the old file or the new one."""
    buffer = io.BytesIO()
    torch.save(obj, buffer)
    return write_bytes_atomic(path, buffer.getvalue())


def load_checkpoint(path: "str | Path", expected_format: str = CHECKPOINT_FORMAT) -> dict:
    """Read a checkpoint or weights file, turning every failure into an MjnavError."""
    path = Path(path)
    if path.is_dir():
        raise MjnavError(f"{path} is a directory, not a checkpoint file")
    if not path.is_file():
        raise MjnavError(f"no checkpoint at {path}")
    try:
        # weights_only: a checkpoint is tensors and plain containers, never code.
        data = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # truncated zip, bad pickle, not a torch file at all
        detail = (str(e).strip().splitlines() or [""])[0][:120]
        raise MjnavError(f"checkpoint {path} is truncated or corrupt ({type(e).__name__}: {detail})") from None
    if not isinstance(data, dict) or data.get("format") != expected_format:
        found = data.get("format") if isinstance(data, dict) else type(data).__name__
        raise MjnavError(f"{path} is not a {expected_format} file (found {found!r})")
    return data


_COUNTERS = {"episodes": int, "frames": int, "updates": int, "update_credit": float, "best_spl": float}


def check_counters(path: Path, data: dict) -> None:
    """MjnavError unless a run checkpoint holds a config and well-formed counters."""
    # A tampered or foreign checkpoint: one line naming what is wrong, before any use.
    counters = data.get("counters")
    if not isinstance(data.get("config"), dict):
        raise MjnavError(f"checkpoint {path} holds no run config; it is damaged or not mjnav's")
    if not isinstance(counters, dict):
        raise MjnavError(f"checkpoint {path} holds no counters; it is damaged or not mjnav's")
    for name, kind in _COUNTERS.items():
        value = counters.get(name)
        ok = isinstance(value, (int, float)) and not isinstance(value, bool)
        if ok and kind is int:
            ok = float(value).is_integer() and 0 <= value < 2 ** 62
        elif ok:
            ok = not math.isnan(value)
        if not ok:
            raise MjnavError(f"checkpoint {path}: counter {name!r} is {value!r}, not a "
                             f"{'non-negative integer' if kind is int else 'number'}; it is damaged")


# numpy's legacy RandomState state is a tuple holding a uint32 array; a checkpoint
# loaded with weights_only takes plain lists only.
def _random_state_to_list(state) -> list:
    name, keys, pos, has_gauss, cached = state
    return [name, keys.tolist(), int(pos), int(has_gauss), float(cached)]


def _random_state_from_list(state) -> tuple:
    name, keys, pos, has_gauss, cached = state
    return (name, np.asarray(keys, dtype=np.uint32), pos, has_gauss, cached)


def trainer_state(cfg: DQNConfig, parts: DQNParts, progress: Progress) -> dict:
    """The checkpoint payload of a run (``CHECKPOINT_FORMAT``)."""
    return {
        "format": CHECKPOINT_FORMAT,
        "config": cfg.to_dict(),
        "counters": {"episodes": progress.episodes, "frames": progress.frames, "updates": progress.updates,
                     "update_credit": progress.update_credit, "best_spl": progress.best_spl,
                     "wall_s": progress.wall_s, "stage": progress.stage},
        "loss": parts.loss.state_dict(),
        "optimizer": parts.optimizer.state_dict(),
        # HardUpdate counts updates between copies; SoftUpdate has no counter.
        "target_updater_counter": (int(parts.target_updater.counter)
                                   if hasattr(parts.target_updater, "counter") else None),
        "buffer": parts.buffer.state_dict(),
        "torch_rng": torch.get_rng_state(),
        # An asynchronous collector's worlds live in its worker; a resume starts them
        # on a fresh stream (``factories.collector_world_seed``). A synchronous run
        # stores each world's state from before its in-flight episode's reset: the
        # resumed collector's first reset rebuilds the same worlds.
        "world_rng": [] if parts.env is None else [_random_state_to_list(state)
                                                   for state in parts.env.episode_start_states],
        "history": progress.history,
    }


def restore_trainer_state(data: dict, parts: DQNParts) -> Progress:
    """Load a checkpoint payload into ``parts``; returns its counters and history.

    Raises MjnavError when the payload does not fit these parts (another network
    size, a missing key).
    """
    try:
        parts.loss.load_state_dict(data["loss"])
        parts.optimizer.load_state_dict(data["optimizer"])
        if not is_lean(data):
            parts.buffer.load_state_dict(data["buffer"])
        counters = data["counters"]
        progress = Progress(episodes=int(counters["episodes"]), frames=int(counters["frames"]),
                            updates=int(counters["updates"]), update_credit=float(counters["update_credit"]),
                            best_spl=float(counters["best_spl"]), wall_s=float(counters.get("wall_s", 0.0)),
                            stage=int(counters.get("stage", 0)))
        if data.get("target_updater_counter") is not None and hasattr(parts.target_updater, "counter"):
            parts.target_updater.counter = int(data["target_updater_counter"])
        torch.set_rng_state(data["torch_rng"])
        if parts.env is not None:
            for world, state in zip(parts.env.worlds, data["world_rng"]):
                world.random_state.set_state(_random_state_from_list(state))
        progress.history = data["history"]
    except (KeyError, RuntimeError, ValueError, TypeError) as e:
        raise MjnavError(f"checkpoint does not match this DQN ({type(e).__name__}: {e})") from None
    return progress


def policy_weights(cfg: DQNConfig, parts: DQNParts, progress: Progress) -> dict:
    """The policy alone, in the shipped-weights format (what ``best.pt`` holds)."""
    return {"format": WEIGHTS_FORMAT, "hidden": list(cfg.hidden), "frame_stack": cfg.frame_stack,
            "observations": list(cfg.observations), "dueling": cfg.dueling,
            "q_network": q_network_of(parts.actor).state_dict(),
            "episodes": progress.episodes, "frames": progress.frames, "tier": cfg.tier}


def open_run(cfg: "DQNConfig | None", out_dir, resume, episodes: "int | None") -> tuple[Path, DQNConfig, "dict | None"]:
    """(run directory, validated config, checkpoint payload or None) of a new or resumed run.

    A resumed run keeps its own config (``episodes`` may extend it); a new run is
    refused in a directory that already holds one.
    """
    if resume is not None:
        run_dir = Path(resume)
        lock_run(run_dir)
        for folder in (run_dir, run_dir / "checkpoint"):  # left by a kill -9 during a write
            if folder.is_dir():
                remove_stale_temp_files(folder)
        path = run_checkpoint(run_dir)
        if not path.exists() and (run_dir / "config.json").is_file():
            # A run that stopped before its first checkpoint: start it again from its config.
            cfg = _saved_config(run_dir)
            for name in ("log", "summary.json"):
                _remove(run_dir / name)
            if episodes is not None:
                cfg = dataclasses.replace(cfg, episodes=int(episodes))
            return run_dir, cfg.validate(), None
        ckpt = load_checkpoint(path)
        check_counters(path, ckpt)
        cfg = DQNConfig.from_dict(ckpt["config"])
        if episodes is not None:
            cfg = dataclasses.replace(cfg, episodes=int(episodes))
        return run_dir, cfg.validate(), ckpt
    cfg = (cfg or DQNConfig()).validate()
    run_dir = Path(out_dir) if out_dir is not None else Path("runs") / f"dqn-{cfg.tier}-seed{cfg.seed}"
    if run_dir.is_dir():
        lock_run(run_dir)
    if run_checkpoint(run_dir).exists():
        raise MjnavError(f"{run_dir} already holds a run; pass --resume {run_dir} to continue it "
                         "or choose another --out")
    leftovers = [name for name in ("config.json", "log", "summary.json") if (run_dir / name).exists()]
    if leftovers:
        # A run that stopped before its first checkpoint: appending to its logs would mix two runs.
        raise MjnavError(f"{run_dir} holds files of a run that has no checkpoint ({', '.join(leftovers)}); "
                         f"start it again with --resume {run_dir}, or remove them, or choose another --out")
    if run_dir.is_dir() and any(run_dir.iterdir()):  # someone's folder: a run would mix its files in
        raise MjnavError(f"{run_dir} is not empty and holds no run; choose a new or empty --out")
    lock_run(run_dir)
    return run_dir, cfg, None


LOCK_WAIT_S = 10.0
"""How long a training waits for a run folder's lock before calling the run busy."""
_LOCKS: dict = {}
"""Run directory -> the descriptor of it whose lock this process holds until it exits."""


def lock_run(run_dir: Path) -> None:
    """Lock the run directory (``flock`` on the directory itself, so no file is added)
    for the rest of this process, so that two trainings never write one run;
    MjnavError if another process holds it."""
    run_dir = Path(run_dir)
    key = str(run_dir.resolve())
    if key in _LOCKS:
        return
    try:
        run_dir.mkdir(parents=True, exist_ok=True)
        fd = os.open(run_dir, os.O_RDONLY)
    except OSError as e:
        raise MjnavError(f"cannot lock run {run_dir}: {e.strerror or e}") from None
    # A run killed a moment ago may still be dying (its child gets SIGKILL from the
    # kernel as its parent ends): wait a little before calling the run busy.
    deadline = time.monotonic() + LOCK_WAIT_S
    while True:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            break
        except OSError:
            if time.monotonic() < deadline:
                time.sleep(0.1)
                continue
        os.close(fd)
        raise MjnavError(f"run {run_dir} is being trained by another mjnav train right now; wait for it to "
                         f"finish or stop it, then --resume {run_dir}") from None
    _LOCKS[key] = fd


def _saved_config(run_dir: Path) -> DQNConfig:
    try:
        return DQNConfig.from_dict(json.loads((run_dir / "config.json").read_text()))
    except (OSError, ValueError, TypeError, KeyError, AttributeError, RecursionError) as e:
        raise MjnavError(f"{run_dir}/config.json is not a readable run config ({type(e).__name__}); "
                         f"remove the run folder and start again") from None


def _remove(path: Path) -> None:
    if path.is_dir():
        shutil.rmtree(path, ignore_errors=True)
    elif path.exists():
        path.unlink()
