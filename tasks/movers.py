"""Moving obstacles tracked from the LiDAR against the static map: the ``movers`` block.

The A* agent finds movers the same way at every step: it projects the scan into the
world with the pose it is given and keeps the hits that lie away from every static
obstacle of the episode's static map (walls, static obstacles, passage walls). This
module does that, then what A* does not: it groups those hits into objects and follows
each object from step to step, so that an agent reads where the nearest movers are
*and where they are heading*.

Each control step, :class:`MoverTracker`

1. keeps the beams that hit something whose cell lies more than ``STATIC_TOLERANCE``
   from the static map's obstacles (A*'s own test and tolerance);
2. splits them into clusters of consecutive beams whose hits lie within
   ``CLUSTER_GAP`` of each other, and drops clusters wider than ``CLUSTER_WIDTH``
   (a mover is a cylinder of 0.2-0.3 m radius);
3. puts each cluster's centre ``CENTRE_OFFSET`` behind the mean of its hits, along the
   ray from the robot (the hits lie on the near side of a cylinder);
4. matches centres to the tracks of the last step, nearest pairs first, within
   ``TRACK_GATE``; an unmatched centre starts a track, a track unmatched for more
   than ``TRACK_PATIENCE`` steps ends;
5. gives each track's velocity as its centre's displacement over up to
   ``TRACK_HISTORY`` steps, divided by that time.

The block is ``MOVER_SLOTS`` slots of ``MOVER_FIELDS`` values, the tracks seen this step
nearest first, empty slots all 0: [0] 1 (a track is in the slot), [1] ahead and [2]
left of the robot (its centre in the heading frame, / the LiDAR's max range), [3], [4]
its ground velocity along the robot's heading and to its left (m/s / ``VELOCITY_SCALE``;
0 in a track's first step). All entries are clipped to [-1, 1].

Nothing privileged: the static map and the pose are what A* receives, the scan is the
robot's own, and no mover's true position or path is read. On v2, debris rocks and
terrain that the LiDAR hits are not in the static map either; they read as still
objects.
"""

from __future__ import annotations

import math

import numpy as np

from mjnav.sim.geometry import beam_angles
from mjnav.tasks.wait_gate import STATIC_TOLERANCE  # A*'s own tolerance

MOVER_SLOTS = 3
"""Tracks the block reports, nearest first (mjnav choice)."""
MOVER_FIELDS = 5
"""Values per slot: present, ahead, left, v_ahead, v_left."""
MOVERS_SIZE = MOVER_SLOTS * MOVER_FIELDS
"""Entries of the ``movers`` block."""
CLUSTER_GAP = 0.3
"""Consecutive hits farther apart than this (m) start a new cluster (mjnav choice)."""
CLUSTER_WIDTH = 1.0
"""Clusters wider than this (m, first to last hit) are not a mover (diameter 0.4-0.6 m); mjnav choice."""
CENTRE_OFFSET = 0.2
"""A cluster's centre lies this far (m) behind the mean of its hits along the robot's ray:
about 2/pi of a 0.25 m radius, the mean depth of a cylinder's visible half (mjnav choice)."""
TRACK_GATE = 0.4
"""A centre continues a track whose last centre lies within this distance (m): a mover
moves at most 0.08 m in a 0.1 s step, the rest is the centre's jitter (mjnav choice)."""
TRACK_PATIENCE = 2
"""Steps a track survives unseen (an occlusion, a missed cluster); mjnav choice."""
TRACK_HISTORY = 5
"""Steps (0.5 s at 10 Hz) the velocity is measured over: the 5 cm range quantum then
gives about 0.1 m/s of jitter (mjnav choice)."""
VELOCITY_SCALE = 1.0
"""m/s that a velocity entry reads as 1 (the fastest mover moves at 0.8 m/s)."""


class _Track:
    __slots__ = ("centres", "missed")

    def __init__(self, centre: np.ndarray):
        self.centres = [centre]
        self.missed = 0


class MoverTracker:
    """Per-episode tracks of the scan's non-static objects (see the module docstring)."""

    def __init__(self, beams: int, max_range: float, control_dt: float):
        self._angles = beam_angles(beams)
        self._max_range = float(max_range)
        self._dt = float(control_dt)
        self._tracks: list[_Track] = []
        self._static_map = None

    def reset(self, static_map) -> None:
        """A new episode on ``static_map``: no tracks."""
        self._static_map = static_map
        self._tracks = []

    def detect(self, scan: np.ndarray, x: float, y: float, yaw: float) -> np.ndarray:
        """(K, 2) world centres of this scan's non-static clusters."""
        scan = np.asarray(scan, np.float64)
        hit = scan < self._max_range - 1e-6
        a = self._angles + yaw
        px, py = x + scan * np.cos(a), y + scan * np.sin(a)
        m = self._static_map
        rows, cols = m.world_to_cells(np.stack([px, py], axis=-1))
        moving = hit & (m.clearance[rows, cols] > STATIC_TOLERANCE)
        idx = np.flatnonzero(moving)
        if idx.size == 0:
            return np.zeros((0, 2))
        # Consecutive moving beams (around the wrap too) whose hits are close form a cluster.
        n = scan.size
        nxt = np.roll(moving, -1)
        step = np.hypot(np.roll(px, -1) - px, np.roll(py, -1) - py)
        joined = moving & nxt & (step <= CLUSTER_GAP)  # beam i joins beam i + 1
        starts = idx[~joined[idx - 1]]  # index -1 is the last beam: the wrap
        if starts.size == 0:  # one cluster all round the robot: every beam joins the next
            starts = idx[:1]
        # Roll the first start to beam 0: no cluster then runs over the end of the arrays.
        # A cluster ends at the first beam from its start that does not join the next
        # (the last beam always, unless the cluster is the whole ring).
        first = int(starts[0])
        px, py = np.roll(px, -first), np.roll(py, -first)
        begin = starts - first
        breaks = np.flatnonzero(~np.roll(joined, -first))
        if breaks.size:
            end = breaks[np.minimum(np.searchsorted(breaks, begin), breaks.size - 1)]
        else:
            end = np.full(begin.shape, n - 1)
        centres = []
        for s, e in zip(begin.tolist(), (end + 1).tolist()):
            cx, cy = px[s:e], py[s:e]
            if math.hypot(cx[-1] - cx[0], cy[-1] - cy[0]) > CLUSTER_WIDTH:
                continue
            mx, my = float(cx.mean()), float(cy.mean())
            d = math.hypot(mx - x, my - y)
            if d > 1e-9:
                mx += CENTRE_OFFSET * (mx - x) / d
                my += CENTRE_OFFSET * (my - y) / d
            centres.append((mx, my))
        return np.array(centres, np.float64).reshape(-1, 2)

    def update(self, scan: np.ndarray, x: float, y: float, yaw: float) -> np.ndarray:
        """Track this step's scan and return the ``movers`` block, float32 (MOVERS_SIZE,)."""
        centres = self.detect(scan, x, y, yaw)
        tracks = self._tracks
        pairs = []
        for t, track in enumerate(tracks):
            last = track.centres[-1]
            for c in range(len(centres)):
                d = math.hypot(centres[c, 0] - last[0], centres[c, 1] - last[1])
                if d <= TRACK_GATE * (1 + track.missed):
                    pairs.append((d, t, c))
        pairs.sort()
        used_t, used_c = set(), set()
        seen = []
        for _d, t, c in pairs:
            if t in used_t or c in used_c:
                continue
            used_t.add(t)
            used_c.add(c)
            track = tracks[t]
            track.centres = (track.centres + [centres[c]])[-(TRACK_HISTORY + 1):]
            track.missed = 0
            seen.append(track)
        kept = []
        for t, track in enumerate(tracks):
            if t not in used_t:
                track.missed += 1
                if track.missed > TRACK_PATIENCE:
                    continue
            kept.append(track)
        for c in range(len(centres)):
            if c not in used_c:
                track = _Track(centres[c])
                kept.append(track)
                seen.append(track)
        self._tracks = kept
        return self._block(seen, x, y, yaw)

    def _block(self, seen, x: float, y: float, yaw: float) -> np.ndarray:
        out = np.zeros((MOVER_SLOTS, MOVER_FIELDS), np.float32)
        cos, sin = math.cos(yaw), math.sin(yaw)
        rows = []
        for track in seen:
            cx, cy = track.centres[-1]
            dx, dy = cx - x, cy - y
            steps = len(track.centres) - 1
            if steps:
                first = track.centres[0]
                vx, vy = (cx - first[0]) / (steps * self._dt), (cy - first[1]) / (steps * self._dt)
            else:
                vx = vy = 0.0
            rows.append((math.hypot(dx, dy), cos * dx + sin * dy, -sin * dx + cos * dy,
                         cos * vx + sin * vy, -sin * vx + cos * vy))
        rows.sort()
        for k, (_d, ahead, left, v_ahead, v_left) in enumerate(rows[:MOVER_SLOTS]):
            out[k] = (1.0, ahead / self._max_range, left / self._max_range,
                      v_ahead / VELOCITY_SCALE, v_left / VELOCITY_SCALE)
        np.clip(out, -1.0, 1.0, out=out)
        return out.ravel()
