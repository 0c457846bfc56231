"""Versioned episode sets: the held-out benchmark sets and the validation sets.

Two splits, each a file per tier and version:

* ``test`` (the held-out benchmark), ``eval/episode_sets/<tier>-<version>.json``,
  100 episodes from :data:`mjnav.seeds.BENCHMARK_SEED_BASE`; only ``mjnav bench``
  reads it.
* ``validation``, ``eval/episode_sets/<tier>-<version>.validation.json``, 50
  episodes from :data:`mjnav.seeds.VALIDATION_SEED_BASE`; training validates and
  selects checkpoints on it, never on the held-out set.

A set lists, for each evaluation episode, its world seed and the
:meth:`World.fingerprint` of the world that seed generates (terrain, obstacles,
mover paths, start, goal). Episode i takes the i-th seed counting up from its
split's seed base whose world generates (a seed whose obstacles cannot be placed
is skipped, and the file records the seeds actually used). Training draws seeds below
:data:`mjnav.seeds.TRAIN_SEED_LIMIT` and never meets either split; the two splits'
seed ranges are disjoint.

Loading a set regenerates every world and compares fingerprints. A mismatch means
the code now builds different worlds for the same tier version: the benchmark
changed, and the tier's version must be bumped (with a new set written) instead
of editing a published one.

Write the sets with ``mjnav episodes --tier all``.
"""

from __future__ import annotations

import json
import pathlib
from dataclasses import dataclass

from mjnav import __version__
from mjnav.errors import MjnavError
from mjnav.io import write_bytes_atomic
from mjnav.seeds import BENCHMARK_SEED_BASE, VALIDATION_SEED_BASE
from mjnav.sim.tiers import TierSpec, get_tier
from mjnav.sim.world import generate_world

EPISODES_DIR = pathlib.Path(__file__).resolve().parent / "episode_sets"
"""Where the published sets live."""
DEFAULT_EPISODES = 100
"""Episodes per held-out set (issue: 'default 100')."""
SPLITS = {"test": (BENCHMARK_SEED_BASE, DEFAULT_EPISODES, ""),
          "validation": (VALIDATION_SEED_BASE, 50, ".validation")}
"""Split name -> (seed base, default episodes, file-name suffix)."""
MAX_SEED_SKIPS = 1000
"""Give up after this many seeds in a row fail to generate a world."""


@dataclass(frozen=True)
class EpisodeSet:
    """A tier's held-out evaluation episodes."""

    tier: str
    version: str
    seeds: tuple[int, ...]
    fingerprints: tuple[str, ...]
    split: str = "test"

    @property
    def id(self) -> str:
        """Versioned id, e.g. ``high-v1`` (a validation set: ``high-v1.validation``)."""
        return f"{self.tier}-{self.version}{SPLITS[self.split][2]}"

    def __len__(self) -> int:
        return len(self.seeds)

    def prefix(self, n: int) -> "EpisodeSet":
        """The first ``n`` episodes."""
        return EpisodeSet(self.tier, self.version, self.seeds[:n], self.fingerprints[:n], self.split)


def _spec(tier: "str | TierSpec") -> TierSpec:
    return tier if isinstance(tier, TierSpec) else get_tier(tier)


def generatable_seeds(tier: "str | TierSpec", base: int, n: int):
    """The first ``n`` seeds counting up from ``base`` whose worlds generate, with the worlds.

    Returns a list of (seed, World) pairs.
    """
    spec = _spec(tier)
    if not isinstance(n, int) or isinstance(n, bool) or n <= 0:
        raise MjnavError(f"episode count must be a positive integer, got {n!r}")
    found, seed, skipped = [], base, 0
    while len(found) < n:
        try:
            found.append((seed, generate_world(spec, seed)))
            skipped = 0
        except MjnavError:
            skipped += 1
            if skipped >= MAX_SEED_SKIPS:
                raise MjnavError(f"tier {spec.name!r}: {MAX_SEED_SKIPS} seeds in a row from {seed - skipped + 1} "
                                 f"fail to generate a world") from None
        seed += 1
    return found


def validation_seeds(tier: str, n: int = 10) -> list[int]:
    """The first ``n`` world seeds of the validation split, generated (not read from
    the published file; tests use them to get worlds no benchmark run scores).

    Counted up from :data:`mjnav.seeds.VALIDATION_SEED_BASE`, skipping seeds whose
    world does not generate; disjoint from training and from the held-out sets.
    """
    return [seed for seed, _world in generatable_seeds(tier, VALIDATION_SEED_BASE, n)]


def _check_split(split: str) -> None:
    if split not in SPLITS:
        raise MjnavError(f"unknown episode split {split!r}; valid: {', '.join(SPLITS)}")


def set_path(tier: str, version: str | None = None, directory=EPISODES_DIR, split: str = "test") -> pathlib.Path:
    """File of the ``split`` set of ``tier`` (a name or a versioned id) at ``version``
    (default: the tier's own)."""
    _check_split(split)
    spec = get_tier(tier)
    return pathlib.Path(directory) / f"{spec.name}-{version or spec.version}{SPLITS[split][2]}.json"


def write_episode_set(tier: str, n: int | None = None, directory=EPISODES_DIR,
                      overwrite: bool = False, split: str = "test") -> pathlib.Path:
    """Generate and write the ``split`` set of ``tier`` at its current version
    (``n`` episodes, default the split's size).

    Refuses to replace an existing file unless ``overwrite``, and refuses
    ``overwrite`` for a version that was published (mjnav ships its set): a
    published set is never changed, in place or in a copy.
    """
    _check_split(split)
    base, default_n, _suffix = SPLITS[split]
    spec = get_tier(tier)
    path = set_path(spec.id, spec.version, directory, split)
    published = set_path(spec.id, spec.version, EPISODES_DIR, split)
    if overwrite and published.is_file():
        raise MjnavError(f"--overwrite is only for a version that was never published, and mjnav ships "
                         f"{published.name}; bump the tier version in mjnav/sim/tiers.py to publish a new one")
    if path.exists() and not overwrite:
        raise MjnavError(f"{path} exists: a published set is not rewritten; bump the tier version "
                         f"in mjnav/sim/tiers.py to publish a new one")
    pairs = generatable_seeds(spec, base, default_n if n is None else n)
    doc = {
        "tier": spec.name,
        "version": spec.version,
        **({} if split == "test" else {"split": split}),
        "seed_base": base,
        "mjnav_version": __version__,
        "episodes": [{"index": i, "world_seed": seed, "fingerprint": world.fingerprint(),
                      "shortest_path_length": round(world.shortest_path_length, 4)}
                     for i, (seed, world) in enumerate(pairs)],
    }
    return write_bytes_atomic(path, (json.dumps(doc, indent=1) + "\n").encode())


def load_episode_set(tier: "str | TierSpec", n: int | None = None, verify: bool = True,
                     directory=EPISODES_DIR, split: str = "test") -> EpisodeSet:
    """Read the ``split`` set of a tier (its first ``n`` episodes) and check it.

    Args:
      tier: tier name, or a spec (its name and version pick the file; its numbers
        regenerate the worlds).
      n: episodes wanted, a prefix of the set; default all.
      verify: regenerate each world and compare its fingerprint. The bench runner
        passes False and compares fingerprints of the worlds it runs instead.

    Raises MjnavError when the file is missing, ``n`` is out of range, or a world
    no longer matches its fingerprint (the benchmark changed).
    """
    spec = _spec(tier)
    path = set_path(spec.id, spec.version, directory, split)
    what = "held-out" if split == "test" else split
    if not path.is_file():
        raise MjnavError(f"no {what} episode set for {spec.id} ({path}); write it with "
                         f"`mjnav episodes --tier {spec.name} --split {split}`")
    try:
        doc = json.loads(path.read_text())
        seeds = tuple(int(e["world_seed"]) for e in doc["episodes"])
        fingerprints = tuple(str(e["fingerprint"]) for e in doc["episodes"])
    except (OSError, UnicodeDecodeError, ValueError, TypeError, KeyError, AttributeError) as e:
        reason = e.strerror if isinstance(e, OSError) else f"{type(e).__name__}: {e}"
        raise MjnavError(f"{what} episode set {path} is not a readable episode set ({reason}); restore it from "
                         f"the mjnav release, or write it with `mjnav episodes --tier {spec.name} --split {split}`"
                         ) from None
    if (doc.get("tier") != spec.name or doc.get("version") != spec.version
            or doc.get("split", "test") != split):
        raise MjnavError(f"{path} holds {doc.get('tier')}-{doc.get('version')} "
                         f"({doc.get('split', 'test')}), not {spec.id} ({split})")
    if n is None:
        n = len(seeds)
    if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= len(seeds):
        raise MjnavError(f"episode count must be an integer in 1..{len(seeds)} for {spec.id}, got {n!r}")
    episode_set = EpisodeSet(spec.name, spec.version, seeds[:n], fingerprints[:n], split)
    if verify:
        for seed, expected in zip(episode_set.seeds, episode_set.fingerprints):
            try:
                actual = generate_world(spec, seed).fingerprint()
            except MjnavError as e:
                raise benchmark_changed(episode_set.id, seed, f"it no longer generates ({e})") from None
            if actual != expected:
                raise benchmark_changed(episode_set.id, seed, f"fingerprint {actual[:12]} != {expected[:12]}")
    return episode_set


def benchmark_changed(set_id: str, seed: int, detail: str) -> MjnavError:
    """The error for a held-out world that no longer regenerates as published."""
    tier = set_id.rsplit("-", 1)[0]
    what = "validation" if set_id.endswith(".validation") else "held-out"
    return MjnavError(
        f"{what} set {set_id}: world seed {seed} regenerates a different world ({detail}). "
        f"The benchmark changed: bump the version of tier {tier!r} in mjnav/sim/tiers.py and write a new set "
        f"with `mjnav episodes --tier {tier}` instead of editing the published one")
