"""Rewrite the published episode sets' fingerprints once, in format 2 (issue 20).

The format-1 sets held one SHA-256 per world over every bit. They were written on a
machine with AVX-512, whose numpy and libm round sin, cos, exp and arctan
differently in the last place, and no other machine regenerated them. World
generation now computes those functions itself (mjnav/sim/portable_math.py) and
the sets carry signatures checked within a tolerance (mjnav/sim/world_signature.py).

This script keeps every set's seeds and rewrites its entries, and refuses unless
every world is still the published one as far as the old file can tell:

* the seeds the split's base yields are the set's seeds, in order;
* every world's L (shortest path, stored to 4 decimals) is the published one.

It then writes format 2 (fingerprint, signature, provenance) and a history entry.
Run once: `python scripts/migrate_episode_sets.py` (add --check to only compare).
"""

from __future__ import annotations

import argparse
import json
import sys

from mjnav.eval import episodes
from mjnav.io import write_bytes_atomic
from mjnav.sim.tiers import TIER_IDS, get_tier
from mjnav.sim.world import generate_world

HISTORY = ("2026-12-16 (issue 20): format-1 fingerprints, written on an AVX-512 machine and not reproducible on "
           "other CPUs, replaced by format 2 (fingerprint, signature, provenance) after world generation stopped "
           "using CPU-dependent kernels. Same seeds; every world's L equal to the published 4 decimals; the worlds "
           "moved by at most 1e-14 against the previous code on the rewriting machine.")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="compare only; write nothing")
    args = parser.parse_args(argv)
    problems = 0
    for set_id in TIER_IDS:
        spec = get_tier(set_id)
        for split in episodes.SPLITS:
            path = episodes.set_path(set_id, spec.version, episodes.EPISODES_DIR, split)
            doc = json.loads(path.read_text())
            if doc.get("format", 1) >= episodes.SET_FORMAT:
                print(f"{path.name}: already format {doc['format']}")
                continue
            old = doc["episodes"]
            pairs = episodes.generatable_seeds(spec, doc["seed_base"], len(old))
            bad = [e["world_seed"] for e, (seed, world) in zip(old, pairs)
                   if seed != e["world_seed"] or round(world.shortest_path_length, 4) != e["shortest_path_length"]]
            problems += len(bad)
            print(f"{path.name}: {len(old)} worlds, {len(bad)} differ{': ' + str(bad[:5]) if bad else ''}")
            if bad or args.check:
                continue
            new = episodes.set_document(spec, split, pairs)
            new["history"] = [*doc.get("history", []), HISTORY]
            write_bytes_atomic(path, episodes.encode_set(new))
    if problems:
        print(f"{problems} worlds differ from their sets: nothing was written for those sets", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
