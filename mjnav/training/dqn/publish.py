"""Ship a run's policy as the reference DQN weights, with its provenance.

``publish_weights`` copies a run's ``best.pt`` (the policy with the best mean
validation SPL) to ``agents/weights/dqn_<tier>.pt`` and writes the manifest of the
run's tier version (``agents/weights/dqn.json`` for v1, ``dqn_<version>.json`` for
later ones, see :func:`mjnav.agents.dqn.weights_manifest`): the command, seed, configuration, wall time, machine,
counters, validation scores and which tiers the policy serves.
"""

from __future__ import annotations

import json
import os
import platform
from pathlib import Path

import numpy as np
import torch

from mjnav import provenance
from mjnav.agents.dqn import WEIGHTS_DIR, WEIGHTS_FORMAT, weights_manifest
from mjnav.io import write_bytes_atomic
from mjnav.sim.tiers import TIERS, resolve_tier
from mjnav.training.dqn.checkpoint import load_checkpoint, run_checkpoint, save_atomic
from mjnav.training.dqn.config import DQNConfig, world_tiers


def machine_description() -> str:
    """One line describing this machine, for the provenance record."""
    return (f"{platform.machine()}, {os.cpu_count()} cores, {platform.system()} {platform.release()}, "
            f"Python {platform.python_version()}, torch {torch.__version__}")


def publish_weights(run_dir: "str | Path", command: str, note: str = "", dest_dir: "str | Path" = WEIGHTS_DIR,
                    row: str = "dqn") -> Path:
    """Write ``dest_dir/<row>_<tier>.pt`` from the run's ``best.pt`` and the manifest of the
    bench row ``row`` (``dqn`` or ``dqn-paper``) for the run's tier version, with its
    provenance; one policy, trained on the run's tier, serves every tier of that version.
    Returns the manifest's path."""
    run_dir, dest_dir = Path(run_dir), Path(dest_dir)
    version_manifest = weights_manifest("v1", row)  # checks the row before anything is written
    last = load_checkpoint(run_checkpoint(run_dir))
    best = load_checkpoint(run_dir / "checkpoint" / "best.pt", expected_format=WEIGHTS_FORMAT)
    cfg = DQNConfig.from_dict(last["config"])
    counters = last["counters"]
    name = f"{version_manifest.stem}_{cfg.tier}.pt"
    save_atomic({**best, "seed": cfg.seed}, dest_dir / name)
    summary_path = run_dir / "summary.json"
    summary = json.loads(summary_path.read_text()) if summary_path.is_file() else {}
    returns = last["history"]["returns"]
    record = {
        "command": command,
        "seed": cfg.seed,
        "config": cfg.to_dict(),
        "wall_time_s": round(float(counters.get("wall_s", 0.0)), 1),
        "machine": machine_description(),
        "environment": provenance.environment(),
        "episodes": int(counters["episodes"]),
        "frames": int(counters["frames"]),
        "updates": int(counters["updates"]),
        "last_call": {k: summary.get(k) for k in ("collector", "timing_s", "steady_frames_per_s", "wall_s_this_call")},
        "weights_from": f"best.pt (episode {best.get('episodes')})",
        "validation_of_shipped": best.get("validation"),
        "final_mean_return_100": float(np.mean(returns[-100:])) if returns else None,
        "validation_history": last["history"]["validation"],
        "row": row,
        "tiers": {tier: name for tier in TIERS},
        "note": note,
    }
    version = resolve_tier(world_tiers(cfg)[0]).version
    return write_bytes_atomic(dest_dir / weights_manifest(version, row).name,
                              (json.dumps(record, indent=2) + "\n").encode())
