"""Does the terrain change outcomes? Each agent on the same worlds, with the tier's
terrain and with it flattened (``flat_terrain=True``: the same obstacles, movers,
start and goal; zero heights, ordinary ground friction everywhere).

For every tier it prints, per agent and condition, the Success Rate with its 95 %
bootstrap interval, the mean navigation time of successes with its 95 % bootstrap
interval, and the outcome counts (collision, tipped, stuck, timeout); it says
whether the two conditions' intervals are disjoint. Because the worlds are the same,
it also prints the paired time difference (terrain minus flat) over the worlds that
both conditions solved, with its 95 % bootstrap interval: unlike the unpaired means,
it does not mix in which worlds each condition solved.

    python scripts/terrain_vs_flat.py --tier all --agents astar --split validation
    python scripts/terrain_vs_flat.py --tier all --agents astar,reactive --split test --json tvf.json

``--split validation`` (the default) reads the validation sets, which is where the
terrain generator may be tuned; ``--split test`` reads the held-out sets, for the
figure reported once in README.
"""

from __future__ import annotations

import argparse
import json
import sys
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from mjnav.envs.dm import make_env
from mjnav.errors import MjnavError
from mjnav.eval.bench import load_agent_guarded
from mjnav.eval.episodes import load_episode_set
from mjnav.eval.metrics import bootstrap_ci
from mjnav.eval.records import EpisodeRecord
from mjnav.eval.rollout import run_episode
from mjnav.io import write_bytes_atomic
from mjnav.sim.tiers import expand_tiers

CONDITIONS = ("terrain", "flat")
OUTCOMES = ("collision", "tipped", "stuck", "timeout")


def run_condition(tier: str, condition: str, agent: str, seeds: list[int]) -> list[dict]:
    """Records of ``agent`` on ``seeds`` of ``tier`` in one condition."""
    import torch
    torch.set_num_threads(1)
    env = make_env(tier, world_seeds=seeds, **({"flat_terrain": True} if condition == "flat" else {}))
    policy = load_agent_guarded(agent, tier)
    return [run_episode(env, policy, agent).to_dict() for _ in seeds]


def summarise(records: list[dict]) -> dict:
    """SR and mean time of successes, each with a 95 % bootstrap interval, and outcome counts."""
    recs = [EpisodeRecord(**r) for r in records]
    success = np.array([r.success for r in recs], float)
    times = np.array([r.time_s for r in recs if r.success], float)
    sr_lo, sr_hi = bootstrap_ci(success * 100.0)
    t_lo, t_hi = bootstrap_ci(times) if len(times) > 1 else (float("nan"), float("nan"))
    return {"episodes": len(recs), "success_rate": float(success.mean() * 100.0), "success_rate_ci": [sr_lo, sr_hi],
            "mean_time_s": float(times.mean()) if len(times) else float("nan"), "mean_time_ci": [t_lo, t_hi],
            **{o: sum(r.outcome == o for r in recs) for o in OUTCOMES}}


def paired_time(terrain: list[dict], flat: list[dict]) -> dict:
    """Mean (terrain - flat) time over worlds both solved, with a 95 % bootstrap interval."""
    flat_by_seed = {r["world_seed"]: r for r in flat}
    diffs = np.array([r["time_s"] - flat_by_seed[r["world_seed"]]["time_s"] for r in terrain
                      if r["outcome"] == "success" and flat_by_seed[r["world_seed"]]["outcome"] == "success"])
    lo, hi = bootstrap_ci(diffs) if len(diffs) > 1 else (float("nan"), float("nan"))
    return {"worlds": len(diffs), "mean_s": float(diffs.mean()) if len(diffs) else float("nan"), "ci": [lo, hi]}


def detour_ratios(terrain: list[dict], flat: list[dict]) -> dict:
    """SPL's L_i with the terrain over L_i of the flattened world, per world."""
    flat_by_seed = {r["world_seed"]: r for r in flat}
    ratio = np.array([r["shortest_path_length"] / flat_by_seed[r["world_seed"]]["shortest_path_length"]
                      for r in terrain])
    return {"mean": float(ratio.mean()), "median": float(np.median(ratio)),
            "over_1.1_percent": float((ratio > 1.1).mean() * 100.0)}


def disjoint(a, b) -> bool:
    """Whether two intervals do not overlap."""
    return a[1] < b[0] or b[1] < a[0]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--tier", default="all", help="tier name or id, all, all-v1 (default all: the newest)")
    p.add_argument("--agents", default="astar", help="comma-separated agents (default astar)")
    p.add_argument("--split", default="validation", choices=("validation", "test"))
    p.add_argument("--episodes", type=int, default=None, help="a prefix of each set (default: the whole set)")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--json", default=None, help="write the summaries and records here")
    args = p.parse_args(argv)
    tiers = expand_tiers(args.tier)
    agents = [a.strip() for a in args.agents.split(",") if a.strip()]
    jobs = []
    for tier in tiers:
        seeds = list(load_episode_set(tier, args.episodes, verify=False, split=args.split).seeds)
        for agent in agents:
            for condition in CONDITIONS:
                # Two halves per job, so that two workers share a tier's work evenly.
                for part in (seeds[0::2], seeds[1::2]):
                    jobs.append((tier, condition, agent, part))
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        results = list(pool.map(run_condition, *zip(*jobs)))
    by_key: dict = {}
    for (tier, condition, agent, _seeds), records in zip(jobs, results):
        by_key.setdefault((tier, agent, condition), []).extend(records)
    doc = {"split": args.split, "tiers": {}}
    print(f"Terrain versus flat, same worlds ({args.split} split); 95 % bootstrap intervals")
    print(f"{'tier':10} {'agent':10} {'cond':8} {'SR %':>6} {'SR CI':>14} {'time s':>7} {'time CI':>14} "
          + " ".join(f"{o:>9}" for o in OUTCOMES))
    for tier in tiers:
        doc["tiers"][tier] = {}
        first = agents[0]
        detour = detour_ratios(by_key[(tier, first, "terrain")], by_key[(tier, first, "flat")])
        doc["tiers"][tier]["_detour"] = detour
        print(f"{tier:10} L_i terrain / flat: mean {detour['mean']:.3f}, median {detour['median']:.3f}, "
              f"over 1.1 in {detour['over_1.1_percent']:.0f} % of worlds")
        for agent in agents:
            summary = {c: summarise(by_key[(tier, agent, c)]) for c in CONDITIONS}
            for c in CONDITIONS:
                s = summary[c]
                print(f"{tier:10} {agent:10} {c:8} {s['success_rate']:6.1f} "
                      f"[{s['success_rate_ci'][0]:5.1f},{s['success_rate_ci'][1]:5.1f}] {s['mean_time_s']:7.1f} "
                      f"[{s['mean_time_ci'][0]:5.1f},{s['mean_time_ci'][1]:5.1f}] "
                      + " ".join(f"{s[o]:9d}" for o in OUTCOMES))
            t, f = summary["terrain"], summary["flat"]
            sr_sep = disjoint(t["success_rate_ci"], f["success_rate_ci"])
            time_sep = disjoint(t["mean_time_ci"], f["mean_time_ci"])
            paired = paired_time(by_key[(tier, agent, "terrain")], by_key[(tier, agent, "flat")])
            print(f"{'':10} {agent:10} intervals disjoint: SR {'yes' if sr_sep else 'no'}, "
                  f"time {'yes' if time_sep else 'no'}; paired time difference over {paired['worlds']} worlds "
                  f"both solved: {paired['mean_s']:+.1f} s [{paired['ci'][0]:+.1f}, {paired['ci'][1]:+.1f}]")
            doc["tiers"][tier][agent] = {**summary, "sr_disjoint": sr_sep, "time_disjoint": time_sep,
                                         "paired_time": paired,
                                         "records": {c: by_key[(tier, agent, c)] for c in CONDITIONS}}
    if args.json:
        write_bytes_atomic(args.json, (json.dumps(doc, indent=1) + "\n").encode())
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except MjnavError as e:
        print(f"terrain_vs_flat: error: {e}", file=sys.stderr)
        sys.exit(2)
