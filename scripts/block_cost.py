"""What one perception block costs per control step, measured in one run.

    python scripts/block_cost.py --block movers --tier high [--steps 3000]
    python scripts/block_cost.py --block local_map --tier high
    python scripts/block_cost.py --block action_mask --tier high

One environment of the tier with the block steps a fixed action pattern; the time of
every call to the block's per-step work (``MoverTracker.update`` for ``movers``,
``LocalMap.observe`` for ``local_map``, ``wait_gate.action_mask`` for ``action_mask``) and
of every whole ``env.step`` is recorded, and
the medians and their ratio are printed. A second environment of the same tier and seed
without the block steps the same actions in alternating blocks of 10 steps, so the step
time with and without the block comes from the same run on the same machine state.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from mjnav import make_env
from mjnav.errors import MjnavError
from mjnav.tools.perf import ACTION_PATTERN
from mjnav.tasks import perception
from mjnav.tasks.local_map import LocalMap
from mjnav.tasks.movers import MoverTracker

# The block's per-step work: the class (or module) and the method (or function) that does it
# every control step.
TIMED = {"movers": (MoverTracker, "update"), "local_map": (LocalMap, "observe"),
         "action_mask": (perception, "action_mask")}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--block", default="movers", help=f"one of {', '.join(sorted(TIMED))}")
    parser.add_argument("--tier", default="high")
    parser.add_argument("--steps", type=int, default=3000)
    args = parser.parse_args()
    if args.steps < 10:
        raise MjnavError(f"--steps must be at least 10, got {args.steps}")

    if args.block not in TIMED:
        raise MjnavError(f"unknown block {args.block!r}; the blocks it can time are {', '.join(sorted(TIMED))}")
    call_s: list[float] = []
    owner, name = TIMED[args.block]
    method = getattr(owner, name)

    def timed(*a, **k):
        t0 = time.perf_counter()
        out = method(*a, **k)
        call_s.append(time.perf_counter() - t0)
        return out

    setattr(owner, name, timed)
    envs = {"with": make_env(args.tier, seed=0, perception=(args.block,)), "none": make_env(args.tier, seed=0)}
    step_s: dict[str, list[float]] = {key: [] for key in envs}
    for env in envs.values():
        env.reset()
    for block in range(args.steps // 10):
        for key, env in envs.items():
            for i in range(10):
                t0 = time.perf_counter()
                last = env.step(ACTION_PATTERN[(10 * block + i) % len(ACTION_PATTERN)]).last()
                step_s[key].append(time.perf_counter() - t0)
                if last:
                    env.reset()
    call = 1e6 * float(np.median(call_s))
    with_block, without = (1e6 * float(np.median(step_s[key])) for key in ("with", "none"))
    print(f"{args.tier}: median {owner.__name__.rpartition('.')[2]}.{name} {call:.1f} us, median control step {with_block:.1f} us "
          f"with the {args.block} block and {without:.1f} us without ({len(step_s['with'])} steps each); "
          f"{name} / step = {call / with_block:.3f}, step with / without = {with_block / without:.3f}")


if __name__ == "__main__":
    try:
        main()
    except MjnavError as e:
        print(f"block_cost: error: {e}", file=sys.stderr)
        sys.exit(2)
