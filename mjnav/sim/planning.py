"""The episode's static map and the one shortest-path routine mjnav uses.

World generation (reachability), SPL's shortest length L_i and the A* agent all
call :func:`shortest_path` on a :class:`StaticMap`, so the three can never disagree.
The map is rasterised from the generator's obstacle list, never from rendering.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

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
        cols = np.clip(np.floor((points[:, 0] - self.origin[0]) / self.cell_size).astype(int), 0, self.shape[1] - 1)
        rows = np.clip(np.floor((points[:, 1] - self.origin[1]) / self.cell_size).astype(int), 0, self.shape[0] - 1)
        return rows, cols

    def cell_to_world(self, row, col) -> np.ndarray:
        """World (x, y) of cell centres; accepts scalars or arrays."""
        return np.stack([self.origin[0] + (np.asarray(col) + 0.5) * self.cell_size,
                         self.origin[1] + (np.asarray(row) + 0.5) * self.cell_size], axis=-1)

    def free(self, radius: float) -> np.ndarray:
        """Cells where a disc of ``radius`` fits (the map inflated by ``radius``)."""
        return self.clearance > radius

    def line_is_free(self, a, b, radius: float) -> bool:
        """True if every point of segment a-b has clearance above ``radius``."""
        a = np.asarray(a, float)
        b = np.asarray(b, float)
        n = max(2, int(np.ceil(np.linalg.norm(b - a) / (0.5 * self.cell_size))) + 1)
        t = np.linspace(0.0, 1.0, n)[:, None]
        pts = a + t * (b - a)
        rows, cols = self.world_to_cells(pts)
        return bool(np.all(self.clearance[rows, cols] > radius))


def build_static_map(boxes, cylinders, arena_half: float, cell_size: float) -> StaticMap:
    """Rasterise obstacles onto the grid.

    Args:
      boxes: iterable of (x, y, yaw, half_x, half_y) footprints (walls included).
      cylinders: iterable of (x, y, radius) footprints.
      arena_half: half side of the square arena, m.
      cell_size: grid resolution, m.
    """
    n = int(round(2 * arena_half / cell_size))
    origin = (-arena_half, -arena_half)
    centres = -arena_half + (np.arange(n) + 0.5) * cell_size
    gx, gy = np.meshgrid(centres, centres)  # gx[i, j] = x of column j
    occ = np.zeros((n, n), dtype=bool)

    def window(x, y, reach):
        # Only the cells within an obstacle's bounding square can be inside it; the
        # test per cell is the same as over the whole grid.
        c0, c1 = np.searchsorted(centres, [x - reach - cell_size, x + reach + cell_size])
        r0, r1 = np.searchsorted(centres, [y - reach - cell_size, y + reach + cell_size])
        return slice(r0, r1), slice(c0, c1)

    for x, y, yaw, hx, hy in boxes:
        c, s = math.cos(yaw), math.sin(yaw)
        w = window(x, y, math.hypot(hx, hy))
        dx, dy = gx[w] - x, gy[w] - y
        lx, ly = c * dx + s * dy, -s * dx + c * dy
        occ[w] |= (np.abs(lx) <= hx) & (np.abs(ly) <= hy)
    for x, y, r in cylinders:
        w = window(x, y, r)
        occ[w] |= (gx[w] - x) ** 2 + (gy[w] - y) ** 2 <= r * r
    # The arena edge itself is a wall: treat the outermost ring as occupied.
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    clearance = ndimage.distance_transform_edt(~occ) * cell_size
    return StaticMap(occupancy=occ, clearance=clearance.astype(np.float32),
                     cell_size=cell_size, origin=origin)


@functools.lru_cache(maxsize=4)
def _grid_edges(rows: int, cols: int, cell_size: float):
    """Every 8-neighbour move of a rows x cols grid, ordered by (source cell, direction).

    Returns (src, dst, corner_a, corner_b, weight): a diagonal move also needs both
    orthogonal cells it passes (no corner cutting); for straight moves the corners
    are the destination itself. Built once per grid shape.
    """
    i, j = np.divmod(np.arange(rows * cols), cols)
    src, dst, ca, cb, w = [], [], [], [], []
    for di, dj in _NEIGHBOURS:
        ti, tj = i + di, j + dj
        ok = (ti >= 0) & (ti < rows) & (tj >= 0) & (tj < cols)
        src.append(np.where(ok, i * cols + j, -1))
        dst.append(np.where(ok, ti * cols + tj, 0))
        ca.append(np.where(ok, ti * cols + j, 0) if di and dj else dst[-1])
        cb.append(np.where(ok, i * cols + tj, 0) if di and dj else dst[-1])
        w.append(np.full(rows * cols, cell_size * math.hypot(di, dj)))
    # Stack direction-minor: edges of one source cell are contiguous, in _NEIGHBOURS order.
    src, dst, ca, cb, w = (np.stack(a, axis=1).ravel() for a in (src, dst, ca, cb, w))
    keep = src >= 0
    return src[keep], dst[keep], ca[keep], cb[keep], w[keep]


def _grid_graph(free: np.ndarray, cell_size: float) -> csr_matrix:
    rows, cols = free.shape
    src, dst, ca, cb, w = _grid_edges(rows, cols, float(cell_size))
    flat = free.ravel()
    ok = flat[src] & flat[dst] & flat[ca] & flat[cb]
    indptr = np.zeros(rows * cols + 1, dtype=np.int64)
    np.cumsum(np.bincount(src[ok], minlength=rows * cols), out=indptr[1:])
    return csr_matrix((w[ok], dst[ok], indptr), shape=(rows * cols, rows * cols))


def distance_field(static_map: StaticMap, start_xy, radius: float):
    """Grid geodesic distances (m) from ``start_xy`` over cells free at ``radius``.

    Returns (distances[rows, cols] with inf where unreachable, predecessors).
    """
    free = static_map.free(radius)
    graph = _grid_graph(free, static_map.cell_size)
    r, c = static_map.world_to_cell(start_xy)
    source = r * static_map.shape[1] + c
    dist, pred = dijkstra(graph, directed=True, indices=source, return_predecessors=True)
    return dist.reshape(static_map.shape), pred


def shortest_path(static_map: StaticMap, start_xy, goal_xy, radius: float, field=None):
    """Shortest collision-free path from start to goal for a disc of ``radius``.

    An 8-connected Dijkstra on the inflated grid gives the topology; a greedy
    line-of-sight pass (string pulling) then removes grid zig-zag, so the result
    is close to the any-angle shortest path. The returned waypoints start at
    ``start_xy`` and end at ``goal_xy``. Returns None when the goal is unreachable.

    Args:
      field: optional (distances, predecessors) from :func:`distance_field` for the
        same start and radius, to reuse one Dijkstra run.
    """
    dist, pred = field if field is not None else distance_field(static_map, start_xy, radius)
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
    return _string_pull(static_map, pts, radius)


def _string_pull(static_map: StaticMap, pts: np.ndarray, radius: float) -> np.ndarray:
    # Greedy forward shortcutting: from each anchor, extend while the straight
    # segment stays in free space. Each point is tested about once: O(n) checks.
    out = [pts[0]]
    i, n = 0, len(pts)
    while i < n - 1:
        j = i + 1
        while j + 1 < n and static_map.line_is_free(pts[i], pts[j + 1], radius):
            j += 1
        out.append(pts[j])
        i = j
    return np.array(out)


def path_length(points) -> float:
    """Length of a polyline given as an (N, 2) array, m."""
    pts = np.asarray(points, float)
    if len(pts) < 2:
        return 0.0
    return float(np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1)))


def shortest_path_length(static_map: StaticMap, start_xy, goal_xy, radius: float, field=None) -> float:
    """L_i for SPL: the smoothed shortest path's length, never below the straight line.

    Returns inf when the goal is unreachable.
    """
    path = shortest_path(static_map, start_xy, goal_xy, radius, field)
    if path is None:
        return math.inf
    straight = float(np.linalg.norm(np.asarray(goal_xy, float) - np.asarray(start_xy, float)))
    return max(path_length(path), straight)
