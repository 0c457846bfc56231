"""The episode's static map and the one shortest-path routine mjnav uses.

World generation (reachability), SPL's shortest length L_i and the A* agent all
call :func:`shortest_path` on a :class:`StaticMap`, so the three can never disagree.
The map is rasterised from the generator's obstacle list, never from rendering.
"""

from __future__ import annotations

import bisect
import functools
import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from mjnav.sim import portable_math as pmath

_NEIGHBOURS = [(-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)]


@dataclass(frozen=True)
class StaticMap:
    """Occupancy of the static world on a square grid.

    ``occupancy[i, j]`` is True where a wall, static obstacle or passage wall covers
    the centre of cell (i, j); row i runs along +y, column j along +x. Cell (i, j)
    has its centre at ``origin + (j + 0.5, i + 0.5) * cell_size``. ``clearance`` is
    the distance (m) from each cell centre to the nearest occupied cell centre.
    Terrain and debris are traversable and are not in the map.
    """

    occupancy: np.ndarray
    clearance: np.ndarray
    cell_size: float
    origin: tuple[float, float]
    cost: np.ndarray | None = None
    """Optional planning cost per metre of each cell (>= 1; the v2 tiers' terrain
    traversability cost). Only planners that ask for it use it; SPL's L_i is a length."""

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, cols)."""
        return self.occupancy.shape

    def world_to_cell(self, xy) -> tuple[int, int]:
        """(row, col) of the cell containing world point (x, y), clipped to the grid."""
        col = int(math.floor((xy[0] - self.origin[0]) / self.cell_size))
        row = int(math.floor((xy[1] - self.origin[1]) / self.cell_size))
        rows, cols = self.shape
        return min(max(row, 0), rows - 1), min(max(col, 0), cols - 1)

    def world_to_cells(self, points) -> tuple[np.ndarray, np.ndarray]:
        """(rows, cols) index arrays of the cells containing world points ``(N, 2)``,
        clipped to the grid: the vectorised :meth:`world_to_cell`."""
        points = np.asarray(points)
        rows, cols = self.shape
        # minimum/maximum: the same integers as np.clip, at a fraction of its per-call cost.
        if points.dtype == np.float64 and points.ndim == 2 and points.shape[1] == 2:
            # Both coordinates in one pass of each operation; elementwise the same
            # float64 arithmetic as the per-column form below.
            cells = np.floor((points - self.origin) / self.cell_size).astype(int)
            np.maximum(cells, 0, out=cells)
            np.minimum(cells, (cols - 1, rows - 1), out=cells)
            return cells[:, 1], cells[:, 0]
        # Other dtypes: per column, where a float32 input stays float32 arithmetic.
        c = np.minimum(np.maximum(np.floor((points[:, 0] - self.origin[0]) / self.cell_size).astype(int), 0), cols - 1)
        r = np.minimum(np.maximum(np.floor((points[:, 1] - self.origin[1]) / self.cell_size).astype(int), 0), rows - 1)
        return r, c

    def cell_to_world(self, row, col) -> np.ndarray:
        """World (x, y) of cell centres; accepts scalars or arrays."""
        return np.stack([self.origin[0] + (np.asarray(col) + 0.5) * self.cell_size,
                         self.origin[1] + (np.asarray(row) + 0.5) * self.cell_size], axis=-1)

    def free(self, radius: float) -> np.ndarray:
        """Cells where a disc of ``radius`` fits (the map inflated by ``radius``)."""
        return self.clearance > radius

    def line_is_free(self, a, b, radius: float) -> bool:
        """True if every point of segment a-b has clearance above ``radius``."""
        return bool(self.lines_are_free(a, np.asarray(b, float)[None], radius)[0])

    def lines_are_free(self, a, ends, radius: float, cost_bounds=None) -> np.ndarray:
        """:meth:`line_is_free` for the segments from ``a`` to each row of ``ends`` ``(K, 2)``.

        Every segment is sampled at the same points, with the same arithmetic, as
        :meth:`line_is_free` samples it alone, so the answers agree bit for bit.
        With ``cost_bounds`` (one per segment), a segment must also keep every sample's
        :attr:`cost` at or below its bound.
        """
        a = np.asarray(a, float)
        d = np.asarray(ends, float).reshape(-1, 2) - a
        if not len(d):
            return np.zeros(0, dtype=bool)
        step = 0.5 * self.cell_size
        # Segment lengths from squares and one add (no BLAS dot: its kernel, and so its
        # last bit, depends on the CPU).
        counts = [max(2, math.ceil(pmath.hypot(dx, dy) / step) + 1) for dx, dy in d.tolist()]
        t = np.concatenate([_unit_samples(n) for n in counts])
        pts = a + t[:, None] * np.repeat(d, counts, axis=0)
        rows, cols = self.world_to_cells(pts)
        ok = self.clearance[rows, cols] > radius
        if cost_bounds is not None:
            ok &= self.cost[rows, cols] <= np.repeat(np.asarray(cost_bounds, float), counts)
        starts = np.zeros(len(counts), dtype=np.intp)
        np.cumsum(counts[:-1], out=starts[1:])
        return np.logical_and.reduceat(ok, starts)


@functools.lru_cache(maxsize=1024)
def _unit_samples(n: int) -> np.ndarray:
    """``np.linspace(0, 1, n)``, computed once per n (read-only)."""
    t = np.linspace(0.0, 1.0, n)
    t.flags.writeable = False
    return t


@functools.lru_cache(maxsize=4)
def _cell_centres(n: int, arena_half: float, cell_size: float):
    """Cell-centre coordinates of an n x n map and their meshgrid, built once (read-only)."""
    centres = -arena_half + (np.arange(n) + 0.5) * cell_size
    gx, gy = np.meshgrid(centres, centres)
    for a in (centres, gx, gy):
        a.flags.writeable = False
    return centres, gx, gy


def build_static_map(boxes, cylinders, arena_half: float, cell_size: float, blocked=None, cost=None) -> StaticMap:
    """Rasterise obstacles onto the grid.

    Args:
      boxes: iterable of (x, y, yaw, half_x, half_y) footprints (walls included).
      cylinders: iterable of (x, y, radius) footprints.
      arena_half: half side of the square arena, m.
      cell_size: grid resolution, m.
      blocked: optional boolean grid of cells that are occupied for another reason
        (untraversable terrain).
      cost: optional planning cost per metre of each cell (see ``StaticMap.cost``).
    """
    n = int(round(2 * arena_half / cell_size))
    origin = (-arena_half, -arena_half)
    centres, gx, gy = _cell_centres(n, float(arena_half), float(cell_size))  # gx[i, j] = x of column j
    centre_list = centres.tolist()
    occ = np.zeros((n, n), dtype=bool)

    def window(x, y, reach_x, reach_y):
        # Only the cells within an obstacle's bounding box (plus one cell, far more
        # than any rounding in the per-cell test) can be inside it; the test per cell
        # is the same as over the whole grid. bisect_left on the list is
        # np.searchsorted (side "left") on the array, without its per-call cost.
        c0 = bisect.bisect_left(centre_list, x - reach_x - cell_size)
        c1 = bisect.bisect_left(centre_list, x + reach_x + cell_size)
        r0 = bisect.bisect_left(centre_list, y - reach_y - cell_size)
        r1 = bisect.bisect_left(centre_list, y + reach_y + cell_size)
        return slice(r0, r1), slice(c0, c1)

    for x, y, yaw, hx, hy in boxes:
        c, s = pmath.cos(yaw), pmath.sin(yaw)
        # The rotated box's axis-aligned half extents: for the long arena and passage
        # walls far tighter than the bounding circle (10 m -> the whole grid).
        w = window(x, y, abs(c) * hx + abs(s) * hy, abs(s) * hx + abs(c) * hy)
        dx, dy = gx[w] - x, gy[w] - y
        lx, ly = c * dx + s * dy, -s * dx + c * dy
        occ[w] |= (np.abs(lx) <= hx) & (np.abs(ly) <= hy)
    for x, y, r in cylinders:
        w = window(x, y, r, r)
        occ[w] |= (gx[w] - x) ** 2 + (gy[w] - y) ** 2 <= r * r
    # The arena edge itself is a wall: treat the outermost ring as occupied.
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    if blocked is not None:
        occ |= blocked
    clearance = ndimage.distance_transform_edt(~occ) * cell_size
    return StaticMap(occupancy=occ, clearance=clearance.astype(np.float32),
                     cell_size=cell_size, origin=origin, cost=cost)


@functools.lru_cache(maxsize=4)
def _grid_moves(rows: int, cols: int, cell_size: float):
    """Destination cell and length of every 8-neighbour move slot of a rows x cols grid.

    Returns (dst, weight), flat arrays of rows * cols * 8 slots ordered by (source
    cell, direction in ``_NEIGHBOURS`` order); slots that leave the grid hold
    garbage and are never selected. Built once per grid shape (read-only).
    """
    cell = np.arange(rows * cols, dtype=np.int32).reshape(rows, cols)
    dst = np.empty((rows, cols, len(_NEIGHBOURS)), dtype=np.int32)
    for k, (di, dj) in enumerate(_NEIGHBOURS):
        dst[:, :, k] = cell + (di * cols + dj)
    step = np.array([cell_size * pmath.hypot(float(di), float(dj)) for di, dj in _NEIGHBOURS])
    weight = np.tile(step, rows * cols)
    dst = dst.ravel()
    dst.flags.writeable = weight.flags.writeable = False
    return dst, weight


def _grid_graph(free: np.ndarray, cell_size: float, cost=None) -> csr_matrix:
    # The 8-connected move graph over free cells. A diagonal move also needs both
    # orthogonal cells it passes (no corner cutting). Edges are ordered by (source
    # cell, _NEIGHBOURS direction) -- the order Dijkstra's tie-breaking sees, so it
    # must not change. Each direction's moves come from shifted views of a padded
    # grid (the border is blocked), not from per-edge gathers.
    rows, cols = free.shape
    pad = np.zeros((rows + 2, cols + 2), dtype=bool)
    pad[1:-1, 1:-1] = free
    ok = np.empty((rows, cols, len(_NEIGHBOURS)), dtype=bool)
    counts = np.zeros((rows, cols), dtype=np.int32)
    for k, (di, dj) in enumerate(_NEIGHBOURS):
        move = free & pad[1 + di:1 + di + rows, 1 + dj:1 + dj + cols]
        if di and dj:
            move &= pad[1 + di:1 + di + rows, 1:1 + cols]
            move &= pad[1:1 + rows, 1 + dj:1 + dj + cols]
        ok[:, :, k] = move
        counts += move
    ok = ok.ravel()
    dst, weight = _grid_moves(rows, cols, float(cell_size))
    indptr = np.zeros(rows * cols + 1, dtype=np.int32)
    np.cumsum(counts.ravel(), out=indptr[1:])
    weights = weight[ok]
    if cost is not None:
        # A move costs its length times the mean cost per metre of its two cells.
        flat = np.asarray(cost, float).ravel()
        src = np.repeat(np.arange(rows * cols), len(_NEIGHBOURS))[ok]
        weights = weights * 0.5 * (flat[src] + flat[dst[ok]])
    return csr_matrix((weights, dst[ok], indptr), shape=(rows * cols, rows * cols))


def distance_field(static_map: StaticMap, start_xy, radius: float, use_cost: bool = False):
    """Grid geodesic distances (m) from ``start_xy`` over cells free at ``radius``.

    With ``use_cost`` (and a map that has a :attr:`StaticMap.cost`) the distances
    are cost-weighted: each metre counts its cells' cost.
    Returns (distances[rows, cols] with inf where unreachable, predecessors).
    """
    free = static_map.free(radius)
    cost = static_map.cost if use_cost else None
    graph = _grid_graph(free, static_map.cell_size, cost)
    r, c = static_map.world_to_cell(start_xy)
    source = r * static_map.shape[1] + c
    dist, pred = dijkstra(graph, directed=True, indices=source, return_predecessors=True)
    return dist.reshape(static_map.shape), pred


def shortest_path(static_map: StaticMap, start_xy, goal_xy, radius: float, field=None, use_cost: bool = False):
    """Shortest collision-free path from start to goal for a disc of ``radius``.

    An 8-connected Dijkstra on the inflated grid gives the topology; a greedy
    line-of-sight pass (string pulling) then removes grid zig-zag, so the result
    is close to the any-angle shortest path. The returned waypoints start at
    ``start_xy`` and end at ``goal_xy``. Returns None when the goal is unreachable.

    Args:
      field: optional (distances, predecessors) from :func:`distance_field` for the
        same start and radius, to reuse one Dijkstra run.
      use_cost: plan on the map's traversability cost (v2 terrain) instead of length
        alone: the cheapest path, and string pulling only where a shortcut costs
        no more per metre than the stretch of path it replaces. SPL's L_i never uses it.
    """
    use_cost = use_cost and static_map.cost is not None
    dist, pred = field if field is not None else distance_field(static_map, start_xy, radius, use_cost)
    gr, gc = static_map.world_to_cell(goal_xy)
    if not np.isfinite(dist[gr, gc]):
        return None
    cols = static_map.shape[1]
    node = gr * cols + gc
    cells = []
    while node >= 0:
        cells.append(node)
        node = pred[node]
    cells.reverse()
    cells = np.array(cells)
    pts = static_map.cell_to_world(cells // cols, cells % cols)
    pts = np.concatenate([np.asarray(start_xy, float)[None], pts[1:-1], np.asarray(goal_xy, float)[None]])
    return _string_pull(static_map, pts, radius, use_cost)


def _string_pull(static_map: StaticMap, pts: np.ndarray, radius: float, use_cost: bool = False) -> np.ndarray:
    # Greedy forward shortcutting: from each anchor, extend while the straight
    # segment stays in free space. Each point is tested about once: O(n) checks.
    # The checks from one anchor run in batches of growing size (lines_are_free);
    # the first blocked one ends the extension, exactly as one check at a time
    # would, and checks past it are discarded.
    out = [pts[0]]
    i, n = 0, len(pts)
    point_cost = None
    if use_cost:
        rows, cols = static_map.world_to_cells(pts)
        point_cost = static_map.cost[rows, cols].astype(float)
    while i < n - 1:
        j = i + 1
        batch = 8
        while j + 1 < n:
            ends = pts[j + 1:j + 1 + batch]
            bounds = None
            if point_cost is not None:
                # A shortcut may not cross ground costlier than the path it replaces.
                bounds = np.maximum.accumulate(point_cost[i:j + 1 + len(ends)])[j + 1 - i:] + 1e-6
            free = static_map.lines_are_free(pts[i], ends, radius, bounds)
            if not free.all():
                j += int(np.argmin(free))  # first blocked end is pts[j + 1 + argmin]
                break
            j += len(ends)
            batch *= 2
        out.append(pts[j])
        i = j
    return np.array(out)


def path_length(points) -> float:
    """Length of a polyline given as an (N, 2) array, m."""
    pts = np.asarray(points, float)
    if len(pts) < 2:
        return 0.0
    d = np.diff(pts, axis=0)
    return float(np.sum(pmath.hypot(d[:, 0], d[:, 1])))


def shortest_path_length(static_map: StaticMap, start_xy, goal_xy, radius: float, field=None) -> float:
    """L_i for SPL: the smoothed shortest path's length, never below the straight line.

    Returns inf when the goal is unreachable.
    """
    path = shortest_path(static_map, start_xy, goal_xy, radius, field)
    if path is None:
        return math.inf
    dx, dy = (np.asarray(goal_xy, float) - np.asarray(start_xy, float)).tolist()
    straight = pmath.hypot(dx, dy)
    return max(path_length(path), straight)
