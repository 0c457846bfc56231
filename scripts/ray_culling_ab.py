"""A/B of the LiDAR ray culling in one run: median scan time, culled vs not.

    python scripts/ray_culling_ab.py --tier high [--steps 3000]

Two environments of the same tier and seed, one with ``task.ray_culling`` off, step
the same fixed action pattern in alternating blocks of 10 control steps; the time of
every scan (``_cast_lidar``: kinematics, culling, rangefinders, scan processing) is
recorded and the medians are printed. The two runs give identical observations.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from mjnav import make_env
from mjnav.errors import MjnavError
from mjnav.tools.perf import ACTION_PATTERN
from mjnav.tasks.navigation import Navigate


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tier", default="high")
    parser.add_argument("--steps", type=int, default=3000)
    args = parser.parse_args()

    times = {True: [], False: []}
    cast = Navigate._cast_lidar

    def timed_cast(self):
        t0 = time.perf_counter()
        out = cast(self)
        times[self.ray_culling].append(time.perf_counter() - t0)
        return out

    Navigate._cast_lidar = timed_cast
    envs = {}
    for culling in (True, False):
        env = make_env(args.tier, seed=0)
        env.task.ray_culling = culling
        env.reset()
        envs[culling] = env
    for block in range(max(1, args.steps // 10)):
        for env in envs.values():
            for i in range(10):
                if env.step(ACTION_PATTERN[(10 * block + i) % len(ACTION_PATTERN)]).last():
                    env.reset()
    on, off = (1e6 * float(np.median(times[c])) for c in (True, False))
    print(f"{args.tier}: median scan {on:.1f} us with ray culling, {off:.1f} us without "
          f"({len(times[True])} scans each)")


if __name__ == "__main__":
    try:
        main()
    except MjnavError as e:
        print(f"ray_culling_ab: error: {e}", file=sys.stderr)
        sys.exit(2)
