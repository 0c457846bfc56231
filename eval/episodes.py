"""Versioned episode sets: the held-out benchmark sets and the validation sets.

Two splits, each a file per tier and version:

* ``test`` (the held-out benchmark), ``eval/episode_sets/<tier>-<version>.json``,
  100 episodes from :data:`mjnav.seeds.BENCHMARK_SEED_BASE`; only ``mjnav bench``
  reads it.
* ``validation``, ``eval/episode_sets/<tier>-<version>.validation.json``, 50
  episodes from :data:`mjnav.seeds.VALIDATION_SEED_BASE`; training validates and
  selects checkpoints on it, never on the held-out set.

A set lists, for each evaluation episode, its world seed, the
:meth:`World.fingerprint` of the world that seed generates (SHA-256 over every bit of
its terrain, obstacles, mover paths, start and goal) and its signature
(:mod:`mjnav.sim.world_signature`: the same data summarised per part, compared
with a tolerance of :data:`~mjnav.sim.world_signature.SIGNATURE_TOLERANCE`). Episode i takes the i-th seed counting up from its
split's seed base whose world generates (a seed whose obstacles cannot be placed
is skipped, and the file records the seeds actually used). Training draws seeds below
:data:`mjnav.seeds.TRAIN_SEED_LIMIT` and never meets either split; the two splits'
seed ranges are disjoint.

Loading a set regenerates every world and compares it with its entry: an equal
fingerprint is the same world bit for bit; otherwise the signature decides, so a
machine whose arithmetic differs in the last place (another CPU, SIMD level or
BLAS) still runs the published worlds. A world beyond the tolerance fails with an
error that names the part that moved and by how much, and says whether the
benchmark changed (the tier's numbers or the world-generation code differ from
those recorded in the file, :mod:`mjnav.provenance`) or this machine computes
differently (they do not). A changed benchmark gets a new tier version and a new
set instead of an edited one.

Write the sets with ``mjnav episodes --tier all``.
"""

from __future__ import annotations

import json
import pathlib
from dataclasses import dataclass

from mjnav import __version__, provenance
from mjnav.errors import MjnavError
from mjnav.eval.episode_splits import DEFAULT_EPISODES, EPISODES_DIR, SPLITS  # noqa: F401  (re-exported)
from mjnav.io import write_bytes_atomic
from mjnav.seeds import VALIDATION_SEED_BASE
from mjnav.sim.tiers import TierSpec, get_tier
from mjnav.sim.world import World, generate_world
from mjnav.sim.world_signature import SIGNATURE_TOLERANCE, compare_signatures, world_signature

MAX_SEED_SKIPS = 1000
"""Give up after this many seeds in a row fail to generate a world."""
SET_FORMAT = 2
"""Format of a set file: 2 adds signatures and the writer's provenance (format 1,
fingerprints only, still loads and is checked bit for bit)."""
SIGNATURE_DECIMALS = 9
"""Signature entries are stored rounded to 1e-9, far below the tolerance."""


@dataclass(frozen=True)
class EpisodeSet:
    """A tier's held-out evaluation episodes."""

    tier: str
    version: str
    seeds: tuple[int, ...]
    fingerprints: tuple[str, ...]
    split: str = "test"
    signatures: "tuple[dict | None, ...] | None" = None
    """Per episode, the published :func:`world_signature` (None: a format-1 set)."""
    written_by: "dict | None" = None
    """The file's provenance: {"spec", "generator", "environment"} (None: format 1)."""

    @property
    def id(self) -> str:
        """Versioned id, e.g. ``high-v1`` (a validation set: ``high-v1.validation``)."""
        return f"{self.tier}-{self.version}{SPLITS[self.split][2]}"

    def __len__(self) -> int:
        return len(self.seeds)

    def prefix(self, n: int) -> "EpisodeSet":
        """The first ``n`` episodes."""
        return EpisodeSet(self.tier, self.version, self.seeds[:n], self.fingerprints[:n], self.split,
                          None if self.signatures is None else self.signatures[:n], self.written_by)

    def subset(self, indices) -> "EpisodeSet":
        """The episodes at ``indices``, in that order (one worker's share of a bench)."""
        pick = list(indices)
        return EpisodeSet(self.tier, self.version, tuple(self.seeds[i] for i in pick),
                          tuple(self.fingerprints[i] for i in pick), self.split,
                          None if self.signatures is None else tuple(self.signatures[i] for i in pick),
                          self.written_by)

    def expected(self, i: int) -> "tuple[str, dict | None]":
        """(fingerprint, signature) of episode ``i``: what :func:`check_world` compares."""
        return self.fingerprints[i], None if self.signatures is None else self.signatures[i]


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
    doc = set_document(spec, split, [(seed, world) for seed, world in pairs])
    return write_bytes_atomic(path, encode_set(doc))


def episode_entry(index: int, seed: int, world: World) -> dict:
    """One episode of a set file: seed, fingerprint, signature and L."""
    signature = {part: [round(v, SIGNATURE_DECIMALS) for v in values]
                 for part, values in world_signature(world).items()}
    return {"index": index, "world_seed": seed, "fingerprint": world.fingerprint(),
            "shortest_path_length": round(world.shortest_path_length, 4), "signature": signature}


def set_document(spec: TierSpec, split: str, pairs) -> dict:
    """A set file's content for (seed, world) ``pairs``, with the writer's provenance."""
    return {
        "tier": spec.name,
        "version": spec.version,
        **({} if split == "test" else {"split": split}),
        "format": SET_FORMAT,
        "seed_base": SPLITS[split][0],
        "mjnav_version": __version__,
        "signature_tolerance": SIGNATURE_TOLERANCE,
        "written_by": {"spec": provenance.spec_digest(spec), "generator": provenance.generator_digest(),
                       "environment": provenance.environment()},
        "episodes": [episode_entry(i, seed, world) for i, (seed, world) in enumerate(pairs)],
    }


def encode_set(doc: dict) -> bytes:
    """A set document as the bytes of its file: one line per episode keeps it diffable."""
    head = {k: v for k, v in doc.items() if k != "episodes"}
    lines = json.dumps(head, indent=1)[:-2] + ',\n "episodes": [\n'
    lines += ",\n".join("  " + json.dumps(e, separators=(",", ":")) for e in doc["episodes"])
    return (lines + "\n ]\n}\n").encode()


def _signature_or_none(entry) -> "dict | None":
    sig = entry.get("signature")
    if sig is None:
        return None
    if not isinstance(sig, dict) or not all(
            isinstance(k, str) and isinstance(v, list) and all(isinstance(x, (int, float)) and not isinstance(x, bool)
                                                              for x in v) for k, v in sig.items()):
        raise ValueError("a signature is not a mapping of part names to lists of numbers")
    return sig


def load_episode_set(tier: "str | TierSpec", n: int | None = None, verify: bool = True,
                     directory=EPISODES_DIR, split: str = "test") -> EpisodeSet:
    """Read the ``split`` set of a tier (its first ``n`` episodes) and check it.

    Args:
      tier: tier name, or a spec (its name and version pick the file; its numbers
        regenerate the worlds).
      n: episodes wanted, a prefix of the set; default all.
      verify: regenerate each world and :func:`check_world` it. The bench runner
        passes False and checks the worlds it runs instead.

    Raises MjnavError when the file is missing, ``n`` is out of range, or a world
    no longer matches its entry (see :func:`world_mismatch`).
    """
    spec = _spec(tier)
    path = set_path(spec.id, spec.version, directory, split)
    what = "held-out" if split == "test" else split
    if not path.is_file():
        raise MjnavError(f"no {what} episode set for {spec.id} ({path}); write it with "
                         f"`mjnav episodes --tier {spec.name} --split {split}`")
    try:
        doc = json.loads(path.read_text())
        seeds = tuple(e["world_seed"] for e in doc["episodes"])
        if not all(isinstance(seed, int) and not isinstance(seed, bool) and 0 <= seed < 2**63 for seed in seeds):
            raise ValueError("a world seed is not an integer in [0, 2**63)")
        fingerprints = tuple(str(e["fingerprint"]) for e in doc["episodes"])
        signatures = tuple(_signature_or_none(e) for e in doc["episodes"])
        written_by = doc.get("written_by")
        if written_by is not None and not isinstance(written_by, dict):
            raise ValueError("written_by is not a mapping")
    except (OSError, UnicodeDecodeError, ValueError, TypeError, KeyError, AttributeError, RecursionError,
            OverflowError) as e:
        reason = e.strerror if isinstance(e, OSError) else (
            "nested too deeply" if isinstance(e, RecursionError) else f"{type(e).__name__}: {e}")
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
    episode_set = EpisodeSet(spec.name, spec.version, seeds[:n], fingerprints[:n], split,
                             None if all(sig is None for sig in signatures) else signatures[:n], written_by)
    if verify:
        verify_episode_set(episode_set, spec)
    return episode_set


@dataclass(frozen=True)
class SetCheck:
    """What :func:`verify_episode_set` found: every world matched, and how closely."""

    worlds: int
    bit_identical: int
    max_deviation: float
    """Largest signature difference among the worlds that are not bit-identical (0.0 if none)."""

    def describe(self) -> str:
        """e.g. ``100 bit for bit`` or ``97 bit for bit, 3 within 1e-06 (largest difference 2.2e-16)``."""
        if self.bit_identical == self.worlds:
            return f"{self.worlds} bit for bit"
        return (f"{self.bit_identical} bit for bit, {self.worlds - self.bit_identical} within "
                f"{SIGNATURE_TOLERANCE:g} (largest difference {self.max_deviation:.1e})")


def verify_episode_set(episode_set: EpisodeSet, spec: "TierSpec | None" = None) -> SetCheck:
    """Regenerate every world of a set and :func:`check_world` it; MjnavError at the first mismatch."""
    spec = spec or get_tier(f"{episode_set.tier}-{episode_set.version}")
    identical, worst = 0, 0.0
    for i, seed in enumerate(episode_set.seeds):
        try:
            world = generate_world(spec, seed)
        except MjnavError as e:
            raise world_mismatch(episode_set, spec, seed, f"it no longer generates ({e})") from None
        deviation = check_world(episode_set, spec, i, world)
        identical += deviation == 0.0
        worst = max(worst, deviation)
    return SetCheck(len(episode_set), identical, worst)


def check_world(episode_set: EpisodeSet, spec: TierSpec, i: int, world: World) -> float:
    """Check the world episode ``i`` ran against its entry: 0.0 when bit-identical, else
    its largest signature difference (within the tolerance). Raises the MjnavError of
    :func:`world_mismatch` when the world is another one."""
    fingerprint, signature = episode_set.expected(i)
    if world.fingerprint() == fingerprint:
        return 0.0
    seed = episode_set.seeds[i]
    if signature is None:
        raise world_mismatch(episode_set, spec, seed, "its bit-level fingerprint differs and this format-1 set "
                             "has no signature to tell by how much")
    deviation, differences = compare_signatures(signature, world)
    if differences:
        shown = "; ".join(d.describe() for d in differences[:3])
        more = f"; and {len(differences) - 3} more parts" if len(differences) > 3 else ""
        raise world_mismatch(episode_set, spec, seed, f"{shown}{more} (tolerance {SIGNATURE_TOLERANCE:g})")
    return max(deviation, 5e-324)  # not bit-identical, however close


def world_mismatch(episode_set: EpisodeSet, spec: TierSpec, seed: int, detail: str) -> MjnavError:
    """The error for a published world that regenerates differently, with its likely cause."""
    what = "validation" if episode_set.split == "validation" else "held-out"
    head = f"{what} set {episode_set.id}: world seed {seed} differs from the published world: {detail}. "
    written = episode_set.written_by or {}
    bump = (f"bump the version of tier {spec.name!r} in mjnav/sim/tiers.py and write a new set with "
            f"`mjnav episodes --tier {spec.name}` instead of editing the published one")
    if not written:
        return MjnavError(head + "The set records no provenance, so the cause is unknown: either the benchmark "
                          f"changed ({bump}) or this machine computes differently from the one that wrote it")
    if written.get("spec") != provenance.spec_digest(spec):
        return MjnavError(head + f"The tier's numbers differ from those that wrote the set: the benchmark changed; "
                          f"{bump}")
    if written.get("generator") != provenance.generator_digest():
        return MjnavError(head + f"The world-generation code differs from the code that wrote the set (generator "
                          f"{provenance.generator_digest()}, the set's {written.get('generator')}): the benchmark "
                          f"changed; {bump}. If you did not change mjnav, reinstall it")
    theirs = provenance.describe_machine(written.get("environment") or {})
    ours = provenance.describe_machine(provenance.environment())
    machines = (f"this one: {ours}; the set's: {theirs}" if ours != theirs else
                f"both {ours}: they differ below what is recorded, e.g. in their libm or BLAS build")
    return MjnavError(head + f"The tier's numbers and the world-generation code are those that wrote the set, so "
                      f"this machine computes differently from the one that wrote it ({machines}); results here "
                      f"are not comparable with the published ones, please report it")
