"""The DQN experiments of README ("DQN: presets, ablation, seeds"): train them, resume
them, and tabulate their validation scores.

Every run is ``mjnav train --agent dqn`` on medium-v1 (the paper's setting, the
tiers of issue 11's experiments) unless its flags say otherwise; the ``v2*`` families
train on medium-v2 (issue 12), seed given by its name, into ``<root>/<name>``; a run that
already has a checkpoint is resumed, so killing this script loses at most the
episodes since each run's last checkpoint.

    python scripts/dqn_experiments.py run --runs paper-s0,double-s0 --parallel 2
    python scripts/dqn_experiments.py table            # markdown, validation only
    python scripts/dqn_experiments.py heldout --runs paper-s0,paper-s1,paper-s2   # once, at the end
    python scripts/dqn_experiments.py archive --runs paper-s0 --archive results/issue21/runs   # commit it
    python scripts/dqn_experiments.py restore --runs paper-s0 --archive results/issue21/runs  # a new machine

``archive`` keeps what a run needs to go on when its folder is lost (a new checkout):
its config, logs, ``best.pt`` and ``lean.pt`` (``last.pt`` without the replay buffer,
0.8-1.8 MB); ``restore`` puts them back, and ``run`` then resumes from ``lean.pt``, the
buffer refilling from empty (recorded in the run's history as ``lean_resumes``).

Selection uses the validation sets only (each run's best.pt is its best mean
validation SPL); the held-out sets are read by ``mjnav bench`` alone.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

import torch

from mjnav.training.dqn.checkpoint import LEAN_NAME, run_checkpoint, write_lean

_PLANNER = ["--preset", "planner", "--tier", "all-v1", "--checkpoint-every", "250"]
"""The planner preset on v1's tier mixture. Checkpoints every 250 episodes: each holds the
200k-transition replay buffer (0.4-1.3 GB)."""
_V2PLANNER = ["--preset", "planner", "--tier", "all-v2", "--checkpoint-every", "250", "--observations", "proprio",
              "elevation", "scan_pooled", "prev_action", "subgoal"]
"""The planner preset on v2's tier mixture; v2 adds proprio and elevation."""
_DEMO = ["--demo-episodes", "200", "--demo-pretrain-updates", "5000"]
"""A* demonstrations in the replay buffer and the large-margin pre-training."""
_PD = [*_PLANNER, *_DEMO]
"""planner-demo's flags: the base of issue 21's ablation."""
_V2PD = [*_V2PLANNER, *_DEMO]
"""v2planner-demo's flags."""
_ABLATION = {
    "dueling": ["--dueling", "true"],
    "nstep": ["--n-steps", "3"],
    "curriculum": ["--curriculum", "true"],
    "near": ["--near-obstacle-penalty", "-1.0"],
}
"""Issue 21's four pieces, each tried alone on top of planner-demo, then all together."""
_ALL_FOUR = [flag for piece in _ABLATION.values() for flag in piece]

PIECES = {
    "paper": [],
    "double": ["--double-dqn", "true"],
    "huber": ["--loss-function", "smooth_l1"],
    "clip": ["--grad-clip", "10"],
    "nstep": ["--n-steps", "3"],
    "soft": ["--target-update", "soft", "--tau", "0.005"],
    "scale": ["--reward-scale", "0.01"],
    "stack": ["--frame-stack", "4"],
    "mix": ["--tier", "all-v1"],
    "lr": ["--lr", "3e-4"],
    "best-gamma99": ["--preset", "best", "--gamma", "0.99"],
    "best-lr3e4": ["--preset", "best", "--lr", "3e-4"],
    "best": ["--preset", "best"],
    "v2best": ["--preset", "best", "--tier", "medium-v2"],
    "v2paper": ["--tier", "medium-v2"],
    # Issue 21: the planner preset (sub-goal, pooled scan, previous action, gamma 0.99, lr 3e-4,
    # shaping, linear epsilon) on each version's tier mixture.
    "planner": _PLANNER,
    "v2planner": _V2PLANNER,
    "planner-demo": _PD,
    "v2planner-demo": _V2PD,
    "planner-dueling": [*_PLANNER, *_ABLATION["dueling"]],
    "planner-curriculum": [*_PLANNER, *_ABLATION["curriculum"]],
    # Issue 21's ablation: each piece alone on top of planner-demo (the best so far), then all four.
    **{f"pd-{name}": [*_PD, *piece] for name, piece in _ABLATION.items()},
    "pd-all": [*_PD, *_ALL_FOUR],
    # pd-all's flags toward 2M frames (9000 episodes at pd-all's ~215 frames per episode),
    # resumed from checkpoint/last.pt across sessions; best.pt is the best check so far.
    "pd-all-long": [*_PD, *_ALL_FOUR, "--episodes", "9000"],
    # The same four pieces on v2, on top of v2planner-demo.
    "v2pd-all": [*_V2PD, *_ALL_FOUR],
    # v2pd-all with the training-only stuck penalty (issue 21's one reward option not yet
    # run): -120 more at a stuck ending, so stuck costs twice a collision in training.
    "v2pd-stuck": [*_V2PD, *_ALL_FOUR, "--stuck-penalty", "-120"],
    # v2pd-all with the per-step stall penalty instead: -1 a step from the 30th step within
    # the stuck disc on (the stuck ending comes at the 100th), while the robot is stalled;
    # a 180-degree turn on the spot (26 steps at 1.2 rad/s) stays free.
    "v2pd-stall": [*_V2PD, *_ALL_FOUR, "--stall-penalty", "-1", "--stall-after", "30"],
    # pd-all with the scan_rate block beside the planner preset's three: each pooled bin's range
    # rate from the LiDAR (yaw change taken out), aimed at high-v1's losses, which on the first
    # 50 validation worlds are all collisions with movers (the shipped dqn's 13, A*'s 11).
    "pd-all-rate": [*_PD, *_ALL_FOUR, "--observations", "subgoal", "scan_pooled", "prev_action", "scan_rate"],
    # pd-all with the movers block instead: the three nearest moving objects the LiDAR sees away
    # from the static map (A*'s own test), tracked step to step, with position and velocity.
    # pd-all-rate's range rate did not say where a mover crossing the path is heading; this does.
    "pd-all-movers": [*_PD, *_ALL_FOUR, "--observations", "subgoal", "scan_pooled", "prev_action", "movers"],
    # pd-all-movers with a wider Q-network (256-256 instead of the paper's 128-64-32): the
    # four stacked frames give its first layer 4 x 83 inputs (the 12 values and four blocks).
    "pd-all-movers-wide": [*_PD, *_ALL_FOUR, "--observations", "subgoal", "scan_pooled", "prev_action", "movers",
                           "--hidden", "256", "256"],
    # The same on v2: v2pd-all with the movers block (debris rocks and terrain the LiDAR hits
    # read as still objects there).
    "v2pd-movers": [*_V2PD, *_ALL_FOUR, "--observations", "proprio", "elevation", "scan_pooled", "prev_action",
                    "subgoal", "movers"],
    # v2pd-all (v2's shipped family) with pd-all-movers-wide's 256-256 Q-network: v2's four
    # stacked frames of 195 values (elevation among them) give the first layer 780 inputs,
    # which the paper's 128-64-32 squeezes into 128.
    "v2pd-all-wide": [*_V2PD, *_ALL_FOUR, "--hidden", "256", "256"],
    # v2pd-all-wide with the local_map block: the static map A* plans on around the robot, 2.25 m
    # ahead (its untraversable ground and traversability cost). On the first 50 validation
    # worlds of each v2 tier, 8 of the shipped network's 13 stuck endings came where that map is
    # occupied within the footprint: it drove onto ground A*'s map marks untraversable.
    "v2pd-map-wide": [*_V2PD, *_ALL_FOUR, "--observations", "proprio", "elevation", "scan_pooled", "prev_action",
                      "subgoal", "local_map", "--hidden", "256", "256"],
    # v2pd-map-wide with the action_mask block: stop is allowed only where A* would wait (a moving
    # object the LiDAR sees within 0.7 m ahead), in the greedy argmax, the exploration and the
    # bootstrap target's max. On validation most of v2pd-map-wide's stuck endings were spent on
    # stop on flat ground (6 / 14 / 10 per seed); the same gate at evaluation alone cut them.
    "v2pd-gate-wide": [*_V2PD, *_ALL_FOUR, "--observations", "proprio", "elevation", "scan_pooled", "prev_action",
                       "subgoal", "local_map", "action_mask", "--hidden", "256", "256"],
    "combo": ["--double-dqn", "true", "--loss-function", "smooth_l1", "--grad-clip", "10", "--n-steps", "3",
              "--reward-scale", "0.01", "--frame-stack", "4"],
}
"""Run family -> its flags beside ``--agent dqn`` (paper preset unless it says otherwise)."""


def flags_of(name: str) -> list[str]:
    """``family-sSEED`` -> the flags of ``mjnav train``."""
    family, _, seed = name.rpartition("-s")
    if family not in PIECES or not seed.isdigit():
        raise SystemExit(f"run names look like <family>-s<seed>, family one of {', '.join(PIECES)}; got {name!r}")
    flags = list(PIECES[family])
    if "--tier" not in flags:
        flags += ["--tier", "medium-v1"]
    return flags + ["--seed", seed]


def command(root: Path, name: str, episodes: "int | None" = None) -> list[str]:
    out = root / name
    base = [str(Path(sys.executable).parent / "mjnav"), "train", "--agent", "dqn", "--no-progress"]
    more = ["--episodes", str(episodes)] if episodes else []
    if run_checkpoint(out).exists():
        return base + more + ["--resume", str(out)]  # a resumed run takes --episodes as its new total
    return base + flags_of(name) + more + ["--out", str(out)]


def run(root: Path, names: list[str], parallel: int, episodes: "int | None" = None) -> None:
    root.mkdir(parents=True, exist_ok=True)
    pending, active = list(names), {}
    while pending or active:
        while pending and len(active) < parallel:
            name = pending.pop(0)
            log = open(root / f"{name}.log", "a")
            cmd = command(root, name, episodes)
            print(f"[{time.strftime('%H:%M:%S')}] start {name}: {' '.join(cmd[1:])}", flush=True)
            active[name] = (subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT), log)
        time.sleep(5)
        for name, (proc, log) in list(active.items()):
            if proc.poll() is not None:
                log.close()
                print(f"[{time.strftime('%H:%M:%S')}] done {name}: exit {proc.returncode}", flush=True)
                del active[name]


def _mean_spl(tiers: dict) -> float:
    return sum(v[1] for v in tiers.values()) / len(tiers)


def table(root: Path, names: list[str], upto: "int | None" = None) -> str:
    """Validation scores of each run: the best check (what best.pt selects) and the
    mean over all checks (steadiness), counting only checks at or before ``upto``."""
    rows = ["| run | flags | best check: episode | low SR / SPL | medium SR / SPL | high SR / SPL | mean SPL "
            "| mean SPL over checks |", "|---|---|---|---|---|---|---|---|"]
    for name in names or sorted({p.parent.parent.name for p in root.glob("*/checkpoint/*.pt")}):
        path = run_checkpoint(root / name)
        if not path.exists():
            continue
        last = torch.load(path, map_location="cpu", weights_only=False)
        checks = [v for v in last["history"]["validation"] if upto is None or v["episode"] <= upto]
        if not checks:
            continue
        best = max(checks, key=lambda v: _mean_spl(v["tiers"]))
        val = {t.split("-")[0]: v for t, v in best["tiers"].items()}  # low-v1 -> low
        cells = [f"{100 * val[t][0]:.0f} / {val[t][1]:.2f}" for t in ("low", "medium", "high")]
        steady = sum(_mean_spl(v["tiers"]) for v in checks) / len(checks)
        family = name.rpartition("-s")[0]
        flags = " ".join(PIECES.get(family, [])) or "(paper preset)"
        rows.append(f"| {name} | `{flags}` | {best['episode']} | {' | '.join(cells)} | {_mean_spl(val):.3f} "
                    f"| {steady:.3f} ({len(checks)}) |")
    return "\n".join(rows)


_ARCHIVED = ("config.json", "summary.json", "log", f"checkpoint/{LEAN_NAME}", "checkpoint/best.pt")
"""What ``archive`` keeps of a run (``heldout*.json`` too): everything but the replay
buffer (``last.pt``) and the demonstrations (``demos.pt``, collected again from the seed)."""


def archive(root: Path, names: list[str], dest: Path) -> list[Path]:
    """Copy each run's lean checkpoint, config, logs and best.pt to ``dest/<run>``."""
    written = []
    for name in names:
        run_dir, target = root / name, dest / name
        if not (run_dir / "checkpoint" / "last.pt").is_file():
            raise SystemExit(f"archive: {run_dir} has no checkpoint/last.pt")
        write_lean(run_dir)
        if target.exists():
            shutil.rmtree(target)
        for item in [*_ARCHIVED, *(p.name for p in run_dir.glob("heldout*.json"))]:
            source = run_dir / item
            if source.is_dir():
                shutil.copytree(source, target / item)
            elif source.is_file():
                (target / item).parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(source, target / item)
        written.append(target)
    return written


def restore(root: Path, names: list[str], source: Path) -> list[Path]:
    """Put archived runs back under ``root`` where they hold no checkpoint."""
    restored = []
    for name in names:
        run_dir = root / name
        if run_checkpoint(run_dir).exists():
            print(f"restore: {run_dir} already holds a checkpoint; left as it is")
            continue
        if not (source / name / "checkpoint" / LEAN_NAME).is_file():
            raise SystemExit(f"restore: no archived run {source / name}")
        shutil.copytree(source / name, run_dir, dirs_exist_ok=True)
        restored.append(run_dir)
    return restored


def heldout(root: Path, names: list[str], workers: int, tag: str = "") -> str:
    """Score each run's best.pt once on the held-out sets (``mjnav bench --tier all``),
    then tabulate per family the mean over seeds with a 95 % t interval across seeds.

    The scores go to ``<run>/heldout.json``, or ``<run>/heldout-<tag>.json`` with a tag
    (a second read of a run at a later budget, once its best.pt has changed); a read
    already there is reused, never repeated."""
    from mjnav.eval.metrics import across_seeds

    mjnav = str(Path(sys.executable).parent / "mjnav")
    scores: dict[str, dict[str, list]] = {}
    for name in names:
        out = root / name / (f"heldout-{tag}.json" if tag else "heldout.json")
        if not out.exists():
            agent = f"dqn@{root / name / 'checkpoint' / 'best.pt'}"
            tiers = "all" if name.startswith("v2") else "all-v1"
            subprocess.run([mjnav, "bench", "--tier", tiers, "--agents", agent, "--workers", str(workers),
                            "--json", str(out), "--no-progress"], check=True, stdout=subprocess.DEVNULL)
        doc = json.loads(out.read_text())
        family = scores.setdefault(name.rpartition("-s")[0], {})
        for tier, t in doc["tiers"].items():
            (m,) = t["agents"].values()
            family.setdefault(tier.split("-")[0], []).append((m["success_rate"], m["spl"], name))
    rows = ["| DQN preset (seeds) | low SR % / SPL | medium SR % / SPL | high SR % / SPL |", "|---|---|---|---|"]
    for family, tiers in scores.items():
        cells = []
        for tier in ("low", "medium", "high"):
            values = tiers.get(tier, [])
            if len(values) < 2:
                cells.append(" / ".join(f"{v[0]:.1f} / {v[1]:.2f}" for v in values) or "-")
                continue
            sr, lo, hi = across_seeds([v[0] for v in values])
            spl, slo, shi = across_seeds([v[1] for v in values])
            cells.append(f"{sr:.1f} [{lo:.1f}, {hi:.1f}] / {spl:.2f} [{slo:.2f}, {shi:.2f}]")
        seeds = ", ".join(v[2].rpartition("-s")[2] for v in tiers.get("low", []))
        rows.append(f"| {family} ({seeds}) | {' | '.join(cells)} |")
    per_seed = ["", "| run | low SR / SPL | medium SR / SPL | high SR / SPL |", "|---|---|---|---|"]
    for family, tiers in scores.items():
        for i, (name) in enumerate(v[2] for v in tiers["low"]):
            per_seed.append(f"| {name} | " + " | ".join(f"{tiers[t][i][0]:.1f} / {tiers[t][i][1]:.2f}"
                                                      for t in ("low", "medium", "high")) + " |")
    return "\n".join(rows + per_seed)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("action", choices=("run", "table", "flags", "heldout", "archive", "restore"))
    parser.add_argument("--workers", type=int, default=2, help="heldout: bench worker processes")
    parser.add_argument("--runs", default="", help="comma-separated run names, e.g. paper-s0,double-s0")
    parser.add_argument("--parallel", type=int, default=1)
    parser.add_argument("--root", default="runs/experiments")
    parser.add_argument("--episodes", type=int, default=None,
                        help="each run's total: a new run's, or a resumed run's new one (default: the preset's, "
                             "or the run's own)")
    parser.add_argument("--upto", type=int, default=None, help="table: only checks at or before this episode")
    parser.add_argument("--tag", default="", help="heldout: name of this read (heldout-<tag>.json), e.g. 3000ep")
    parser.add_argument("--archive", default="results/issue21/runs", help="archive/restore: the committed folder")
    args = parser.parse_args()
    root = Path(args.root)
    names = [n for n in args.runs.split(",") if n]
    if args.action == "run":
        run(root, names, args.parallel, args.episodes)
    elif args.action == "heldout":
        if args.tag and not args.tag.replace("-", "").isalnum():
            raise SystemExit(f"--tag is letters, digits and '-', got {args.tag!r}")
        print(heldout(root, names, args.workers, args.tag))
    elif args.action in ("archive", "restore"):
        if not names:
            raise SystemExit(f"{args.action}: name the runs with --runs")
        done = (archive if args.action == "archive" else restore)(root, names, Path(args.archive))
        for path in done:
            print(f"{args.action}: {path}")
    elif args.action == "flags":
        for name in names:
            print(name, " ".join(flags_of(name)))
    else:
        print(table(root, names, args.upto))


if __name__ == "__main__":
    main()
