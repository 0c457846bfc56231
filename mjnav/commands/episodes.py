"""``mjnav episodes``: write or check the versioned held-out episode sets.

A published set is never rewritten: when the generator changes the worlds of a
tier, bump the tier's version in ``mjnav/sim/tiers.py`` and write the new
version's set with this command.
"""

from __future__ import annotations

import os
from pathlib import Path

from mjnav.errors import MjnavError
from mjnav.io import check_output_dir
from mjnav.eval.episodes import EPISODES_DIR, SPLITS, load_episode_set, verify_episode_set, write_episode_set
from mjnav.sim.tiers import TIER_HELP, expand_tiers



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
    if args.split not in SPLITS:
        raise MjnavError(f"unknown --split {args.split!r}; valid: {', '.join(SPLITS)}")
    tiers = expand_tiers(args.tier)
    if not str(args.dir).strip():
        raise MjnavError("--dir needs a folder (an empty name would mean the current one)")
    if not args.check:  # before any world is generated; a missing --dir is created
        check_output_dir(args.dir, "--dir")
    elif len(os.fsencode(str(args.dir))) >= 4096 or any(len(os.fsencode(p)) > 255 for p in Path(args.dir).parts):
        raise MjnavError(f"--dir {str(args.dir)[:60]!r}... is too long a directory name")
    for tier in tiers:
        if args.check:
            episode_set = load_episode_set(tier, verify=False, directory=args.dir, split=args.split)
            check = verify_episode_set(episode_set)
            print(f"{episode_set.id}: {len(episode_set)} episodes regenerate their published worlds "
                  f"({check.describe()})")
        else:
            print(write_episode_set(tier, args.episodes, directory=args.dir, overwrite=args.overwrite,
                                    split=args.split))
    return 0
