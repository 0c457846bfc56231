"""The top view's map of a featured (v2) terrain: ground coloured by height, shaded by
slope, mud and ice marked, untraversable ground tinted, merged into few boxes.

Used by :class:`mjnav.tools.scene.EpisodeRenderer`; v1 tiers keep their 40 x 40
height-coloured tiles there.
"""

from __future__ import annotations

import numpy as np

from mjnav.sim.traversability import traversability_map

LOW_RGB = np.array([0.24, 0.30, 0.20], np.float32)
"""Colour of the lowest ground (the v1 tiles use the same two colours)."""
HIGH_RGB = np.array([0.86, 0.76, 0.52], np.float32)
"""Colour of the highest ground."""

TERRAIN_GEOM_BUDGET = 4000
"""Most boxes the top view's map of a featured (v2) terrain may use. The map is drawn
at the traversability map's cells (0.1 m) when its merged rectangles fit, else at
2 x 2, 4 x 4 or 8 x 8 cells (0.2, 0.4, 0.8 m; the 0.4 m map has 2500 boxes at most
on the 20 m arena)."""
_LEVELS = 8
"""Height colours of the v2 map, over the tier's whole terrain range (the same colour
is the same height in every world of a tier)."""
_SLOPE_STEPS_DEG = (6.0, 15.0, 30.0)
"""Slopes (degrees, at the robot's scale) where the v2 map's shading darkens a step."""
_SLOPE_SHADE = (1.0, 0.8, 0.62, 0.45)
"""Brightness of ground flatter than the first step, ..., steeper than the last."""
_MUD_RGB = np.array([0.45, 0.29, 0.13], np.float32)
_ICE_RGB = np.array([0.74, 0.88, 1.0], np.float32)
BLOCKED_RGB = np.array([0.86, 0.05, 0.30], np.float32)
"""The tint of untraversable ground in the v2 map (a crimson, set apart from the
LiDAR's red hit points)."""
LEGEND = "red no-go, brown mud, blue ice"
"""The caption's line naming the v2 map's colours."""
_BLOCKED_MIX = 0.7
"""Untraversable cells: this much :data:`BLOCKED_RGB`, the rest their ground's colour
(two height tones, unshaded, so that blocked regions merge into few boxes)."""

def terrain_map_boxes(world, heights: np.ndarray, half_size, centre,
                      budget: int | None = None) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """The v2 ground map of the top view: boxes (half-size, centre, rgba) covering the
    arena, from the model's heightfield in metres (``heights``), the heightfield's
    planar half-size and the terrain geom's position, in at most ``budget`` boxes
    where a coarser map allows (default :data:`TERRAIN_GEOM_BUDGET`)."""
    budget = TERRAIN_GEOM_BUDGET if budget is None else budget
    spec = world.spec
    trav = world.traversability
    if heights.shape != world.heights.shape or not np.allclose(heights, world.heights, rtol=0, atol=1e-4):
        # hfield_data was edited after the world was written: shade what the physics has.
        friction = world.friction if world.friction.shape == heights.shape else np.full(
            heights.shape, spec.features.ground_friction)
        trav = traversability_map(heights, friction, spec)
    else:
        heights = world.heights
    cell_h = 0.25 * (heights[:-1, :-1] + heights[:-1, 1:] + heights[1:, :-1] + heights[1:, 1:])
    n_rows, n_cols = cell_h.shape
    scale, rects = 1, _merge_rectangles(_codes(cell_h, trav.slope, trav.friction, ~trav.traversable, spec))
    for coarser in (2, 4, 8):
        if len(rects) <= budget or n_rows % coarser or n_cols % coarser:
            break
        scale, rects = coarser, _merge_rectangles(_coarsen(cell_h, trav, spec, coarser))
    half_x, half_y = float(half_size[0]), float(half_size[1])
    dx, dy = 2 * half_x / n_cols, 2 * half_y / n_rows
    x0, y0 = centre[0] - half_x, centre[1] - half_y
    # Below the lowest ground the tier can have: nothing the top camera sees is under it.
    z = spec.terrain_range[0] - 0.02
    tiles = []
    for r0, r1, c0, c1, code in rects:
        size = np.array([0.5 * (c1 - c0) * scale * dx, 0.5 * (r1 - r0) * scale * dy, 0.01])
        pos = np.array([x0 + 0.5 * (c0 + c1) * scale * dx, y0 + 0.5 * (r0 + r1) * scale * dy, z])
        tiles.append((size, pos, _PALETTE[code]))
    return tiles


def _ground_palette() -> np.ndarray:
    """RGBA of every colour code: code = ((level * 4 + shade) * 3 + surface) * 2 + blocked."""
    n_shades = len(_SLOPE_SHADE)
    palette = np.zeros((_LEVELS * n_shades * 3 * 2, 4), np.float32)
    for level in range(_LEVELS):
        for shade in range(n_shades):
            for surface in range(3):
                for blocked in range(2):
                    code = ((level * n_shades + shade) * 3 + surface) * 2 + blocked
                    base = (LOW_RGB + (HIGH_RGB - LOW_RGB) * np.float32(level / (_LEVELS - 1)),
                            _MUD_RGB, _ICE_RGB)[surface]
                    rgb = base * np.float32(_SLOPE_SHADE[shade])
                    if blocked:
                        rgb = _BLOCKED_MIX * BLOCKED_RGB + (1 - _BLOCKED_MIX) * rgb
                    palette[code, :3] = rgb
                    palette[code, 3] = 1.0
    return palette


_PALETTE = _ground_palette()


def _codes(cell_h, slope, friction, blocked, spec) -> np.ndarray:
    """Per-cell colour codes (indices into ``_PALETTE``) of the v2 map."""
    floor, ceiling = spec.terrain_range
    level = np.clip(((cell_h - floor) / (ceiling - floor) * _LEVELS).astype(int), 0, _LEVELS - 1)
    shade = np.digitize(np.degrees(slope), _SLOPE_STEPS_DEG)
    f = spec.features
    surface = np.where(friction <= f.ice_friction + 1e-6, 2, np.where(friction <= f.mud_friction + 1e-6, 1, 0))
    level = np.where(surface > 0, 0, level)
    # Blocked ground: two height tones, unshaded, under the tint.
    level = np.where(blocked, np.where(level >= _LEVELS // 2, _LEVELS - 1, 0), level)
    shade = np.where(blocked, 0, shade)
    return ((level * len(_SLOPE_SHADE) + shade) * 3 + surface) * 2 + blocked.astype(int)


def _coarsen(cell_h, trav, spec, scale: int) -> np.ndarray:
    """Colour codes on cells ``scale`` x ``scale`` times larger: mean height, steepest
    slope, lowest friction; blocked where any of its cells is."""
    n_rows, n_cols = cell_h.shape

    def pool(a, reduce):
        return reduce(reduce(a.reshape(n_rows // scale, scale, n_cols // scale, scale), axis=3), axis=1)

    return _codes(pool(cell_h, np.mean), pool(trav.slope, np.max), pool(trav.friction, np.min),
                  pool(~trav.traversable, np.max), spec)


def _merge_rectangles(codes: np.ndarray) -> list[tuple[int, int, int, int, int]]:
    """Cover a grid of colour codes with rectangles of one code each, greedily: from
    each uncovered cell, the longest run along its row, then down the rows while the
    whole run has its code. Returns (row0, row1, col0, col1, code), ends exclusive."""
    n_rows, n_cols = codes.shape
    done = np.zeros(codes.shape, bool)
    # Where each cell's run of equal codes along its row ends.
    run_end = np.empty(codes.shape, int)
    run_end[:, -1] = n_cols
    for j in range(n_cols - 2, -1, -1):
        run_end[:, j] = np.where(codes[:, j] == codes[:, j + 1], run_end[:, j + 1], j + 1)
    rects = []
    for i in range(n_rows):
        row_done, row_end, row = done[i], run_end[i], codes[i]
        j = 0
        while j < n_cols:
            if row_done[j]:
                j += 1
                continue
            code = int(row[j])
            end = int(row_end[j])
            stop = np.flatnonzero(row_done[j:end])
            if len(stop):
                end = j + int(stop[0])
            r = i + 1
            while r < n_rows and not done[r, j:end].any() and (codes[r, j:end] == code).all():
                r += 1
            done[i:r, j:end] = True
            rects.append((i, r, j, end, code))
            j = end
    return rects
