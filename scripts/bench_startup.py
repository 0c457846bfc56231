"""Start-up time of the ``mjnav`` command line: how long ``--help``, ``--version`` and a
usage error take, each in a fresh process, next to importing the heavy libraries.

    python scripts/bench_startup.py                    # 10 runs of each, a markdown table
    python scripts/bench_startup.py --runs 20 --json startup.json

Every case runs ``--runs`` times in a fresh interpreter (rounds interleaved, after one
untimed warm-up round that fills the file cache), through the installed ``mjnav``
console script when it sits beside this Python, else ``python -c "...entry(...)"``.
The reference, ``python -c "import torch, torchrl, mujoco, dm_control"``, runs in the
same rounds, so the ratio compares figures of one machine at one moment. Run it on a
quiet machine: other work on the cores inflates every figure.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

import mjnav
from mjnav.errors import MjnavError
from mjnav.io import check_output_path, write_json_atomic

CASES = (
    ("mjnav --help", ("--help",), 0),
    ("mjnav bench --help", ("bench", "--help"), 0),
    ("mjnav train --help", ("train", "--help"), 0),
    ("mjnav bench --no-such-flag (usage error)", ("bench", "--no-such-flag"), 2),
    ("mjnav --version", ("--version",), 0),
)
"""(label, arguments, expected exit status) of each timed command."""
REFERENCE_CODE = "import torch, torchrl, mujoco, dm_control"
REFERENCE_LABEL = f'python -c "{REFERENCE_CODE}" (reference)'
ENTRY_CODE = "import sys; from mjnav.cli import entry; sys.exit(entry(sys.argv[1:]))"


def launcher() -> list[str]:
    """How ``mjnav`` is started: the console script beside this Python, else its entry point."""
    script = Path(sys.executable).with_name("mjnav")
    if script.is_file() and os.access(script, os.X_OK):
        return [str(script)]
    return [sys.executable, "-c", ENTRY_CODE]


def time_once(argv: list[str], expected: int, env: dict) -> float:
    """Wall-clock seconds of one fresh process running ``argv``; its exit status must be ``expected``."""
    started = time.perf_counter()
    proc = subprocess.run(argv, env=env, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                          stderr=subprocess.PIPE, text=True)
    elapsed = time.perf_counter() - started
    if proc.returncode != expected:
        raise SystemExit(f"bench_startup: {' '.join(argv)} exited {proc.returncode}, expected {expected}: "
                         f"{' '.join(proc.stderr.split())[:300]}")
    return elapsed


def summary(times: list[float]) -> dict:
    return {"times_s": [round(t, 4) for t in times], "min_s": round(min(times), 4),
            "median_s": round(statistics.median(times), 4), "max_s": round(max(times), 4)}


def machine() -> dict:
    info = {"platform": platform.platform(), "cpu_count": os.cpu_count(), "python": platform.python_version(),
            "mjnav": mjnav.__version__}
    if hasattr(os, "getloadavg"):
        info["load_average_1m_before"] = round(os.getloadavg()[0], 2)
    return info


def measure(runs: int) -> dict:
    env = {**os.environ}
    env.setdefault("MUJOCO_GL", "egl")  # as the mjnav command sets it
    start = launcher()
    jobs = [(label, [*start, *args], expected) for label, args, expected in CASES]
    jobs.append((REFERENCE_LABEL, [sys.executable, "-c", REFERENCE_CODE], 0))
    info = machine()
    for _label, argv, expected in jobs:  # warm-up round, not counted
        time_once(argv, expected, env)
    times: dict[str, list[float]] = {label: [] for label, _argv, _expected in jobs}
    for _ in range(runs):
        for label, argv, expected in jobs:
            times[label].append(time_once(argv, expected, env))
    reference = summary(times[REFERENCE_LABEL])
    cases = []
    for label, args, expected in CASES:
        row = {"command": label, "argv": list(args), "exit_status": expected, **summary(times[label])}
        row["ratio_to_reference"] = round(row["median_s"] / reference["median_s"], 4)
        cases.append(row)
    return {"runs": runs, "launcher": start[0] if len(start) == 1 else "python -c entry(...)",
            "cases": cases, "reference": {"command": REFERENCE_LABEL, **reference}, "machine": info}


def table(result: dict) -> str:
    ref = result["reference"]
    lines = [f"| command ({result['runs']} runs each) | min s | median s | max s | median / reference |",
             "|---|---:|---:|---:|---:|"]
    for row in result["cases"]:
        lines.append(f"| `{row['command']}` | {row['min_s']:.3f} | {row['median_s']:.3f} | {row['max_s']:.3f} "
                     f"| {row['ratio_to_reference']:.3f} |")
    lines.append(f"| `{ref['command']}` | {ref['min_s']:.3f} | {ref['median_s']:.3f} | {ref['max_s']:.3f} | 1 |")
    m = result["machine"]
    lines.append("")
    lines.append(f"{m['platform']}, {m['cpu_count']} CPUs, Python {m['python']}, mjnav {m['mjnav']}"
                 + (f", load average {m['load_average_1m_before']} before the runs"
                    if "load_average_1m_before" in m else ""))
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", type=int, default=10, help="timed runs of each command (default 10)")
    parser.add_argument("--json", default=None, metavar="PATH",
                        help="also write the figures and the machine to this JSON file (atomically)")
    args = parser.parse_args(argv)
    if args.runs < 1:
        parser.error(f"--runs must be a positive integer, got {args.runs}")
    try:
        json_path = None if args.json is None else check_output_path(args.json, "--json")  # before any run
    except MjnavError as e:
        parser.error(str(e))
    result = measure(args.runs)
    print(table(result))
    if json_path is not None:
        print(f"\nfigures: {write_json_atomic(json_path, result, '--json')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
