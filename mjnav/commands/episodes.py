"""``mjnav episodes``: write or check the versioned held-out episode sets.

A published set is never rewritten: when the generator changes the worlds of a
tier, bump the tier's version in ``mjnav/sim/tiers.py`` and write the new
version's set with this command. The parser generates no world; the work is
:mod:`mjnav.commands.episodes_impl`, imported when the command runs.
"""

from __future__ import annotations

from mjnav.eval.episode_splits import EPISODES_DIR, SPLITS
from mjnav.sim.tiers import TIER_HELP


def add_parser(subparsers) -> None:
    """Register ``mjnav episodes``."""
    p = subparsers.add_parser(
        "episodes", help="write or check the held-out and validation episode sets",
        description="Write the held-out (--split test, eval/episode_sets/<tier>-<version>.json) or "
                    "validation (--split validation, <tier>-<version>.validation.json) episode set of a tier "
                    "at its current version, or check that the published sets still regenerate the same "
                    "worlds (--check).")
    p.add_argument("--tier", default="all", help=f"{TIER_HELP} (default all: the newest version)")
    p.add_argument("--split", default="test", help=f"{', '.join(SPLITS)} (default test: the held-out set)")
    p.add_argument("--episodes", type=int, default=None,
                   help="episodes per set when writing (default: 100 for test, 50 for validation)")
    p.add_argument("--check", action="store_true",
                   help="regenerate every world of the published sets and compare them with their entries "
                        "(bit for bit, else within the signature tolerance)")
    p.add_argument("--dir", default=EPISODES_DIR, metavar="DIR",
                   help="folder of the sets (default: the installed eval/episode_sets)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace an existing file (only for a version that was never published)")


def run(args) -> int:
    """Write (or check) the sets of the chosen tiers."""
    import mjnav.commands.episodes_impl as impl  # numpy, the world generator: not at --help time

    return impl.run(args)
