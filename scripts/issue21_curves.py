"""Issue 21's learning curves: greedy validation SR and SPL per tier against training
frames for a set of DQN runs, beside A*'s score on the same validation episodes.

    python scripts/issue21_curves.py reference --version v1     # A* on the validation sets, once
    python scripts/issue21_curves.py plot --runs planner-s0,planner-demo-s0 --version v1 --out results/issue21/curves-v1.png
    python scripts/issue21_curves.py export --runs planner-s0,planner-demo-s0   # results/issue21/validation_<run>.json
    python scripts/issue21_curves.py outcomes --version v2 --agents astar,dqn,s0=dqn@runs/issue21/v2pd-stuck-s0/checkpoint/best.pt

The reference is written to ``results/issue21/astar_validation_<version>.json``. The
held-out sets play no part here: these are the validation checks that pick ``best.pt``.
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

import torch

from mjnav.training.dqn.checkpoint import run_checkpoint

RESULTS = Path("results/issue21")


def reference(version: str, episodes: int = 50) -> Path:
    """A*'s validation SR and SPL per tier (the first ``episodes`` of each validation set)."""
    from mjnav.agents.astar import make_policy
    from mjnav.sim.tiers import tier_names
    from mjnav.training.dqn.validation import Validator

    tiers = tier_names(None if version == "v2" else version)
    results = Validator(tiers, episodes).run(make_policy())
    out = RESULTS / f"astar_validation_{version}.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"agent": "astar", "episodes_per_tier": episodes, "split": "validation",
                               "tiers": {t.split("-")[0]: {"success_rate": sr, "spl": spl}
                                         for t, (sr, spl) in results.items()}}, indent=2) + "\n")
    return out


def _checks(run: Path) -> list[tuple[int, dict]]:
    """(frames, {tier: (SR, SPL)}) of each validation check of a run: from its checkpoint,
    or from its committed export when the run folder is gone."""
    if not run_checkpoint(run).is_file():
        exported = RESULTS / f"validation_{run.name}.json"
        if not exported.is_file():
            raise SystemExit(f"no checkpoint under {run} and no export {exported}")
        doc = json.loads(exported.read_text())
        return [(int(c["frames"]), {t.split("-")[0]: (v["success_rate"], v["spl"]) for t, v in c["tiers"].items()})
                for c in doc["validation_checks"]]
    last = torch.load(run_checkpoint(run), map_location="cpu", weights_only=False)
    frames = {int(row[0]): float(row[1]) for row in csv.reader(open(run / "log" / "dqn" / "scalars" / "frames.csv"))}
    out = []
    for check in last["history"]["validation"]:
        tiers = {t.split("-")[0]: v for t, v in check["tiers"].items()}
        out.append((int(frames.get(check["episode"], 0)), tiers))
    return out


def export(root: Path, names: list[str]) -> list[Path]:
    """Write each run's validation checks (frames, episode, per-tier SR and SPL), its
    config and counters to ``results/issue21/validation_<run>.json`` (committed; the run
    folders are not)."""
    written = []
    for name in names:
        run = root / name
        last = torch.load(run_checkpoint(run), map_location="cpu", weights_only=False)
        frames = {int(r[0]): float(r[1]) for r in csv.reader(open(run / "log" / "dqn" / "scalars" / "frames.csv"))}
        checks = [{"episode": c["episode"], "frames": int(frames.get(c["episode"], 0)),
                   "tiers": {t: {"success_rate": sr, "spl": spl} for t, (sr, spl) in c["tiers"].items()}}
                  for c in last["history"]["validation"]]
        successes = last["history"]["successes"]
        doc = {"run": name, "config": last["config"], "counters": last["counters"],
               "training_success_last_250": (sum(successes[-250:]) / max(1, len(successes[-250:]))),
               "validation_checks": checks}
        out = RESULTS / f"validation_{name}.json"
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(doc, indent=1) + "\n")
        written.append(out)
    return written


def plot(root: Path, names: list[str], version: str, out: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ref_path = RESULTS / f"astar_validation_{version}.json"
    ref = json.loads(ref_path.read_text())["tiers"] if ref_path.is_file() else {}
    fig, axes = plt.subplots(2, 3, figsize=(14, 7), sharex=True, sharey="row")
    for name in names:
        checks = _checks(root / name)
        if not checks:
            continue
        xs = [f / 1e6 for f, _ in checks]
        for j, tier in enumerate(("low", "medium", "high")):
            axes[0, j].plot(xs, [100 * c[tier][0] for _, c in checks], marker=".", label=name)
            axes[1, j].plot(xs, [c[tier][1] for _, c in checks], marker=".", label=name)
    for j, tier in enumerate(("low", "medium", "high")):
        if tier in ref:
            axes[0, j].axhline(100 * ref[tier]["success_rate"], color="k", ls="--", label="A* (same episodes)")
            axes[1, j].axhline(ref[tier]["spl"], color="k", ls="--", label="A* (same episodes)")
        axes[0, j].set_title(f"{tier}-{version}")
        axes[1, j].set_xlabel("training frames (millions)")
    axes[0, 0].set_ylabel("validation success rate (%)")
    axes[1, 0].set_ylabel("validation SPL")
    axes[0, 0].legend(fontsize=7)
    fig.suptitle("Greedy validation checks (50 episodes per tier) against training frames")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=90)
    return out


def _tier_outcomes(job: tuple[str, str, int]) -> tuple[str, float, float, dict]:
    from mjnav.agents.contract import agent_observations
    from mjnav.agents.registry import load_agent
    from mjnav.training.dqn.validation import Validator

    agent, tier, episodes = job
    policy = load_agent(agent, tier)
    validator = Validator([tier], episodes, agent_observations(policy, agent))
    ((sr, spl),) = validator.run(policy).values()
    return tier, sr, spl, dict(validator.outcomes[tier])


def outcomes(version: str, agents: list[str], episodes: int = 50, workers: int = 2, out: "Path | None" = None) -> Path:
    """SR, SPL and the outcome counts (collision, stuck, tipped, timeout) of each agent on the
    first ``episodes`` of each validation set: ``label=agent`` or a bench agent name
    (``dqn@best.pt`` for a run's weights). Validation only; the held-out sets are not read."""
    from concurrent.futures import ProcessPoolExecutor

    from mjnav.sim.tiers import tier_names

    labelled = [item.partition("=")[::2] if "=" in item else (item, item) for item in agents]
    jobs = [(agent, tier, episodes) for _, agent in labelled for tier in tier_names(None if version == "v2" else version)]
    with ProcessPoolExecutor(max_workers=workers) as pool:
        done = list(pool.map(_tier_outcomes, jobs))
    per_tier = len(done) // len(labelled)
    doc = {"split": "validation", "episodes_per_tier": episodes, "agents": {}}
    for i, (label, agent) in enumerate(labelled):
        doc["agents"][label] = {"agent": agent, "tiers": {
            tier.split("-")[0]: {"success_rate": sr, "spl": spl, "outcomes": counts}
            for tier, sr, spl, counts in done[i * per_tier:(i + 1) * per_tier]}}
    out = Path(out or RESULTS / f"validation_outcomes_{version}.json")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(doc, indent=2) + "\n")
    for label, entry in doc["agents"].items():
        cells = [f"{t}: SR {v['success_rate']:.2f} SPL {v['spl']:.3f} stuck {v['outcomes'].get('stuck', 0)} "
                 f"collision {v['outcomes'].get('collision', 0)}" for t, v in entry["tiers"].items()]
        print(f"{label:>16} | " + " | ".join(cells))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("action", choices=("reference", "plot", "export", "outcomes"))
    parser.add_argument("--agents", default="", help="outcomes: comma-separated [label=]agent")
    parser.add_argument("--workers", type=int, default=2, help="outcomes: processes")
    parser.add_argument("--episodes", type=int, default=50, help="outcomes: validation episodes per tier")
    parser.add_argument("--version", default="v1", choices=("v1", "v2"))
    parser.add_argument("--runs", default="")
    parser.add_argument("--root", default="runs/issue21")
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    if args.action == "reference":
        print(reference(args.version))
    elif args.action == "outcomes":
        agents = [a for a in args.agents.split(",") if a]
        if not agents:
            raise SystemExit("outcomes: name the agents with --agents")
        print(outcomes(args.version, agents, args.episodes, args.workers, args.out))
    elif args.action == "export":
        for path in export(Path(args.root), [n for n in args.runs.split(",") if n]):
            print(path)
    else:
        names = [n for n in args.runs.split(",") if n]
        print(plot(Path(args.root), names, args.version, Path(args.out or RESULTS / f"curves-{args.version}.png")))


if __name__ == "__main__":
    main()
