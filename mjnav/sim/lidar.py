"""LiDAR scan processing: raw rangefinder readings to the paper's scan and sectors."""

from __future__ import annotations

import math

import mujoco
import numpy as np

from mjnav.sim.geometry import beam_angles
from mjnav.sim.tiers import LidarSpec

N_SECTORS = 8
"""The paper's state has eight LiDAR distances (Sec. 3)."""


class ScanProcessor:
    """Turns raw rangefinder readings into a quantised scan and 8 sector minima.

    Sector k covers bearings [45k - 22.5, 45k + 22.5) degrees counter-clockwise
    from straight ahead: sector 0 is ahead, 2 left, 4 behind, 6 right.
    """

    def __init__(self, spec: LidarSpec):
        self.spec = spec
        angles = beam_angles(spec.beams)
        width = 2 * math.pi / N_SECTORS
        sector = np.floor(np.mod(angles + width / 2, 2 * math.pi) / width).astype(int)
        self._order = np.argsort(sector, kind="stable")
        self._starts = np.searchsorted(sector[self._order], np.arange(N_SECTORS))

    def scan(self, raw: np.ndarray, rng: np.random.Generator | None) -> np.ndarray:
        """Range per beam in m: misses (-1) and hits beyond the range read max_range,
        noise and dropout are applied when enabled, then readings are rounded to the
        quantum and clipped to [0, max_range]."""
        spec = self.spec
        top = spec.max_range
        ranges = np.where(raw < 0, top, raw)
        np.minimum(ranges, top, out=ranges)
        if spec.noise_std > 0:
            ranges += rng.normal(0.0, spec.noise_std, ranges.shape)
        if spec.dropout > 0:
            ranges[rng.random(ranges.shape) < spec.dropout] = top
        # In place: a few hundred floats, so the cost is the number of numpy calls.
        np.divide(ranges, spec.quantum, out=ranges)
        np.round(ranges, out=ranges)
        np.multiply(ranges, spec.quantum, out=ranges)
        np.clip(ranges, 0.0, top, out=ranges)
        return ranges.astype(np.float32)

    def sector_minima(self, scan: np.ndarray) -> np.ndarray:
        """Minimum range per sector, in m."""
        return np.minimum.reduceat(scan[self._order], self._starts)


def ray_cull_candidates(model, robot_geom_ids) -> tuple[slice, np.ndarray]:
    """The geoms a scan may leave out when they are beyond every beam's reach.

    Candidates are the world geoms a beam can hit (MuJoCo's rays skip alpha-0 geoms; a
    geom with a material takes its alpha from the material), except planes and
    heightfields, which have no bounding sphere to cull by, and the robot's own geoms,
    which are always within reach. They are handled as one contiguous slice of geom
    ids (slice views, no gathers per scan); returns the slice and which geoms inside
    it are candidates (the others are never culled).
    """
    alpha = np.where(model.geom_matid >= 0, model.mat_rgba[model.geom_matid, 3], model.geom_rgba[:, 3])
    unbounded = np.isin(model.geom_type, [mujoco.mjtGeom.mjGEOM_PLANE, mujoco.mjtGeom.mjGEOM_HFIELD])
    candidate = (alpha > 0) & ~unbounded
    candidate[robot_geom_ids] = False
    ids = np.flatnonzero(candidate)
    cull = slice(int(ids[0]), int(ids[-1]) + 1) if ids.size else slice(0, 0)
    return cull, candidate[cull]
