"""What the ``movers`` block costs per control step, measured in one run.

    python scripts/movers_cost.py --tier high [--steps 3000]

One environment of the tier with the ``movers`` block steps a fixed action pattern; the
time of every ``MoverTracker.update`` (its ``detect`` clustering and the track matching)
and of every whole ``env.step`` is recorded, and the medians and their ratio are
printed. A second environment of the same tier and seed without the block steps the
same actions in alternating blocks of 10 steps, so the step time with and without the
block comes from the same run on the same machine state.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from mjnav import make_env
from mjnav.errors import MjnavError
from mjnav.tools.perf import ACTION_PATTERN
from mjnav.tasks.movers import MoverTracker


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tier", default="high")
    parser.add_argument("--steps", type=int, default=3000)
    args = parser.parse_args()
    if args.steps < 10:
        parser.error(f"--steps must be at least 10, got {args.steps}")

    update_s: list[float] = []
    update = MoverTracker.update

    def timed_update(self, *a, **k):
        t0 = time.perf_counter()
        out = update(self, *a, **k)
        update_s.append(time.perf_counter() - t0)
        return out

    MoverTracker.update = timed_update
    envs = {"movers": make_env(args.tier, seed=0, perception=("movers",)), "none": make_env(args.tier, seed=0)}
    step_s: dict[str, list[float]] = {name: [] for name in envs}
    for env in envs.values():
        env.reset()
    for block in range(args.steps // 10):
        for name, env in envs.items():
            for i in range(10):
                t0 = time.perf_counter()
                last = env.step(ACTION_PATTERN[(10 * block + i) % len(ACTION_PATTERN)]).last()
                step_s[name].append(time.perf_counter() - t0)
                if last:
                    env.reset()
    up = 1e6 * float(np.median(update_s))
    with_block, without = (1e6 * float(np.median(step_s[n])) for n in ("movers", "none"))
    print(f"{args.tier}: median MoverTracker.update {up:.1f} us, median control step {with_block:.1f} us "
          f"with the movers block and {without:.1f} us without ({len(step_s['movers'])} steps each); "
          f"update / step = {up / with_block:.3f}, step with / without = {with_block / without:.3f}")


if __name__ == "__main__":
    try:
        main()
    except MjnavError as e:
        print(f"movers_cost: error: {e}", file=sys.stderr)
        sys.exit(2)
