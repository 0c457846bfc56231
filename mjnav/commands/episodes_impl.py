"""What ``mjnav episodes`` does once its arguments are parsed (:func:`run`): the heavy half
of :mod:`mjnav.commands.episodes`, which imports this module only when the command runs."""

from __future__ import annotations

import os
from pathlib import Path

from mjnav.errors import MjnavError
from mjnav.io import check_output_dir
from mjnav.eval.episodes import SPLITS, load_episode_set, verify_episode_set, write_episode_set
from mjnav.sim.tiers import expand_tiers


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
