"""``mjnav perf``: environment speed vs raw physics (and, with --train, training speed).

The parser loads nothing heavy; the measurements are :mod:`mjnav.commands.perf_impl`,
imported when the command runs."""

from __future__ import annotations

from mjnav.sim.tiers import TIER_HELP


def add_parser(sub):
    """Register ``mjnav perf``."""
    p = sub.add_parser("perf", help="measure env speed against raw physics in one run")
    p.add_argument("--tier", default="high", help=f"{TIER_HELP} (default high, the newest version)")
    p.add_argument("--steps", type=int, default=2000, help="control steps per measurement")
    p.add_argument("--beams", type=int, default=None, help="LiDAR beam count (default: the tier's, 360)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", default=None, help="write results to this JSON file")
    p.add_argument("--train", action="store_true",
                   help="measure DQN training speed instead: learner vs a plain-torch update, collection sync "
                        "and async, end-to-end training at one update per frame, resets")
    p.add_argument("--frames", type=int, default=16000,
                   help="--train: frames of each end-to-end training measurement (default 16000)")


def run(args) -> int:
    """Measure env speed (or, with ``--train``, DQN training speed) per tier; print and optionally save."""
    import mjnav.commands.perf_impl as impl  # mujoco, torch: not at --help time

    return impl.run(args)
