"""Run one bench under two numeric-kernel settings and compare (issue 20, item 7).

    python scripts/compare_kernels.py --tier high --out runs/kernels

runs ``mjnav bench --tier TIER --json`` twice, first with this machine's default
kernels, then with numpy's SIMD dispatch switched off above its baseline, OpenBLAS
forced to an older core and torch's CPU kernels at their default (no AVX2) level,
and prints, per agent, SR and SPL with their intervals under both, and how many
episodes came out bit-identical. Episodes need not be bit-identical across kernel
settings (the DQN's arithmetic runs on torch's kernels); SR and SPL must agree within
the intervals.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import subprocess
import sys

from mjnav import provenance

OTHER = {"OPENBLAS_CORETYPE": "Sandybridge", "ATEN_CPU_CAPABILITY": "default"}
"""The second setting; NPY_DISABLE_CPU_FEATURES is added from this CPU's dispatch levels."""


def _bench(tier: str, out: pathlib.Path, settings: dict, workers: int) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("OPENBLAS_CORETYPE", "NPY_DISABLE_CPU_FEATURES",
                                                            "ATEN_CPU_CAPABILITY")}
    env.update(settings)
    cmd = [sys.executable, "-m", "mjnav.cli", "bench", "--tier", tier, "--workers", str(workers), "--no-progress",
           "--json", str(out)]
    print(f"$ {' '.join(f'{k}={v}' for k, v in settings.items())} mjnav bench --tier {tier} --json {out}",
          flush=True)
    done = subprocess.run(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    if done.returncode != 0:
        last = (done.stderr.strip().splitlines() or [f"exit status {done.returncode}"])[-1]
        print(f"compare_kernels: error: {last}", file=sys.stderr)
        sys.exit(2)
    sys.stderr.write(done.stderr)
    return json.loads(out.read_text())


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tier", default="high")
    parser.add_argument("--out", default="runs/kernels")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args(argv)
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    found = provenance.numpy_simd()["dispatch_found"]
    other = dict(OTHER, **({"NPY_DISABLE_CPU_FEATURES": " ".join(found)} if found else {}))
    docs = [_bench(args.tier, out / "default.json", {}, args.workers),
            _bench(args.tier, out / "other.json", other, args.workers)]
    tier = next(iter(docs[0]["tiers"]))
    print(f"\ntier {docs[0]['tiers'][tier]['episode_set']}: default kernels | {other}")
    rows = []
    for agent in docs[0]["agents"]:
        a, b = (d["tiers"][tier]["agents"][agent] for d in docs)
        ra = [r for r in docs[0]["records"] if r["agent"] == agent]
        rb = [r for r in docs[1]["records"] if r["agent"] == agent]
        same = sum(x == y for x, y in zip(ra, rb))
        overlap = (max(a["success_rate_ci95"][0], b["success_rate_ci95"][0])
                   <= min(a["success_rate_ci95"][1], b["success_rate_ci95"][1])
                   and max(a["spl_ci95"][0], b["spl_ci95"][0]) <= min(a["spl_ci95"][1], b["spl_ci95"][1]))
        rows.append(overlap)
        print(f"  {agent:13s} SR {a['success_rate']:5.1f} {a['success_rate_ci95']} | {b['success_rate']:5.1f} "
              f"{b['success_rate_ci95']}; SPL {a['spl']:.3f} | {b['spl']:.3f}; {same}/{len(ra)} episodes "
              f"bit-identical; intervals {'overlap' if overlap else 'DO NOT overlap'}")
    return 0 if all(rows) else 1


if __name__ == "__main__":
    sys.exit(main())
