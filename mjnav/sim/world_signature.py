"""A world's signature: what the benchmark checks instead of the last bit.

``World.fingerprint()`` hashes every bit of a world. Two machines whose arithmetic
differs in the last place (another SIMD level, another BLAS kernel, another
architecture) can give worlds that differ by 1e-16 m and hash differently, though
no agent could tell them apart. The signature summarises the same data in a few
numbers per part of the world and compares them with a tolerance
(:data:`SIGNATURE_TOLERANCE`, far above such noise and far below any change a
robot could feel):

* ``terrain`` and ``surface friction``: a weighted sum of the heightfield grid
  (friction grid) in each of 4 x 4 blocks of the arena;
* ``obstacles`` (static boxes and passage walls), ``cylinders``, ``rocks`` and
  ``movers``: one weighted sum per object of its numbers (position, yaw, size;
  a mover's kind, speed, radius, phase and waypoints);
* ``start``, ``goal``: their coordinates; ``shortest path``: L for SPL.

Every weight lies in [1, 1.5), so one value moved by d moves its sum by at least d:
a heightfield point or an obstacle moved by 1 mm fails the check, naming the block
or the object. The sums use numpy's elementwise products and its pairwise sum, whose
order does not depend on the CPU.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

SIGNATURE_TOLERANCE = 1e-6
"""Largest difference (m, rad or m/s) between a signature entry and the published one
that still counts as the same world. Kernel noise is below 1e-11 here."""
TERRAIN_BLOCKS = 4
"""The terrain signature sums the grid in TERRAIN_BLOCKS x TERRAIN_BLOCKS blocks."""
MOVER_KINDS = ("shuttle", "loop", "tour")
_PHI = 0.6180339887498949


def _weights(n: int) -> np.ndarray:
    # 1 + frac(i * phi) / 2: n distinct weights in [1, 1.5), the same bits everywhere
    # (an exact product of small integers and one constant, then a subtraction).
    x = np.arange(1, n + 1, dtype=np.float64) * _PHI
    return 1.0 + (x - np.floor(x)) * 0.5


def _weighted(values) -> float:
    v = np.ascontiguousarray(values, dtype=np.float64).ravel()
    return float(np.sum(v * _weights(v.size)))


def _block_edges(n: int) -> list[int]:
    return [round(k * n / TERRAIN_BLOCKS) for k in range(TERRAIN_BLOCKS + 1)]


def _grid_blocks(grid: np.ndarray) -> list[float]:
    rows, cols = _block_edges(grid.shape[0]), _block_edges(grid.shape[1])
    return [_weighted(grid[rows[i]:rows[i + 1], cols[j]:cols[j + 1]])
            for i in range(TERRAIN_BLOCKS) for j in range(TERRAIN_BLOCKS)]


def _mover_row(mover) -> np.ndarray:
    return np.concatenate([[MOVER_KINDS.index(mover.kind), mover.speed, mover.radius, mover.phase],
                           np.asarray(mover.waypoints, dtype=np.float64).ravel()])


def world_signature(world) -> dict[str, list[float]]:
    """The signature of a :class:`mjnav.sim.world.World` (see the module docstring)."""
    parts = {"terrain": _grid_blocks(world.heights)}
    if world.spec.features.any:  # v1 friction is one number everywhere
        parts["surface friction"] = _grid_blocks(world.friction)
    parts["obstacles"] = [_weighted(row) for row in world.boxes]
    parts["cylinders"] = [_weighted(row) for row in world.cylinders]
    parts["rocks"] = [_weighted(row) for row in world.rocks]
    parts["movers"] = [_weighted(_mover_row(m)) for m in world.movers]
    parts["start"] = [float(v) for v in world.start]
    parts["goal"] = [float(v) for v in world.goal]
    parts["shortest path"] = [float(world.shortest_path_length)]
    return parts


def _block_name(world, index: int) -> str:
    i, j = divmod(index, TERRAIN_BLOCKS)
    size, half = world.spec.arena_size, world.spec.arena_half
    step = size / TERRAIN_BLOCKS
    # Rows run along +y, columns along +x (World.heights).
    return (f"block x {-half + j * step:+.0f}..{-half + (j + 1) * step:+.0f} m, "
            f"y {-half + i * step:+.0f}..{-half + (i + 1) * step:+.0f} m")


def _object_name(world, part: str, index: int) -> str:
    if part == "obstacles":
        row = world.boxes[index]
        kind = "static box" if index < world.n_static_boxes else "passage wall"
        return f"{kind} {index} at ({row[0]:.2f}, {row[1]:.2f})"
    if part == "cylinders":
        row = world.cylinders[index]
        return f"cylinder {index} at ({row[0]:.2f}, {row[1]:.2f})"
    if part == "rocks":
        row = world.rocks[index]
        return f"rock {index} at ({row[0]:.2f}, {row[1]:.2f})"
    if part == "movers":
        return f"{world.movers[index].kind} mover {index}"
    if part in ("terrain", "surface friction"):
        return _block_name(world, index)
    return ("x", "y", "yaw")[index] if part in ("start", "goal") else "L"


@dataclass(frozen=True)
class SignatureDifference:
    """One part of a world that differs from its published signature."""

    part: str
    where: str
    deviation: float
    """Largest absolute difference of its signature entries; inf when counts differ."""

    def describe(self) -> str:
        """One phrase, e.g. ``terrain (block x -10..-5 m, y +0..+5 m) off by 1.2e-03``."""
        if not np.isfinite(self.deviation):
            return f"{self.part}: {self.where}"
        return f"{self.part} ({self.where}) off by {self.deviation:.1e}"


def compare_signatures(expected: dict, world, tolerance: float = SIGNATURE_TOLERANCE
                       ) -> tuple[float, list[SignatureDifference]]:
    """Compare ``world`` with a published signature.

    Returns the largest difference over every entry (0.0 for a bit-identical world,
    inf when the parts or their counts differ) and the parts that differ by more
    than ``tolerance``, largest first (empty when the world is the published one).
    """
    actual = world_signature(world)
    worst_overall, out = 0.0, []
    for part in list(actual) + [p for p in expected if p not in actual]:
        want, got = expected.get(part), actual.get(part)
        if want is None or got is None:
            worst_overall = float("inf")
            out.append(SignatureDifference(part, "present in only one of the two worlds", worst_overall))
            continue
        if len(want) != len(got):
            worst_overall = float("inf")
            out.append(SignatureDifference(part, f"{len(got)} entries, the set has {len(want)}", worst_overall))
            continue
        if not got:
            continue
        dev = np.abs(np.asarray(got, dtype=np.float64) - np.asarray(want, dtype=np.float64))
        dev = np.where(np.isnan(dev), np.inf, dev)
        worst = int(np.argmax(dev))
        worst_overall = max(worst_overall, float(dev[worst]))
        if dev[worst] > tolerance:
            out.append(SignatureDifference(part, _object_name(world, part, worst), float(dev[worst])))
    return worst_overall, sorted(out, key=lambda d: -d.deviation)
