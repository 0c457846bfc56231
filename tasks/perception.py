"""Optional perception blocks beside the paper's 12-value state.

The paper's state (LiDAR sectors, goal, speeds) stays the default observation.
Agents that should perceive the terrain ask for extra blocks by name:

``proprio``   float32 (6,)  [0] roll / tip limit (+ = right side down), [1] pitch / tip
                            limit (+ = nose down), [2] roll rate, [3] pitch rate (body
                            x and y angular velocity, rad/s, / max_angular_speed),
                            [4] left and [5] right wheel speed / the wheel speed of full
                            forward speed (+ = rolling forward). Each clipped to
                            +-PROPRIO_LIMIT.
``elevation`` float32 (E*E,) terrain heights on an E x E grid around the robot, in the
                            robot's heading frame (row-major: rows from behind to
                            ahead, columns from right to left, so entry [i * E + j]
                            lies ahead_i ahead and left_j to the left, both
                            increasing), relative to the chassis origin (the axle)
                            minus the wheel radius, so flat ground under the robot
                            reads 0. Sampled straight from the heightfield (bilinear;
                            points beyond the arena edge take the edge's height), as
                            legged-locomotion environments sample "measured
                            heights"; not ray cast, so obstacles and debris rocks
                            (geoms) do not show, heightfield boulders do. Clipped to
                            +-``Perception.elevation_limit``.

``scan_pooled`` float32 (2N,)  the full scan pooled into N = ``POOL_BINS`` equal angular bins,
                            bin k centred on 360 k / N degrees CCW from ahead: [0:N] the
                            bins' minima, [N:2N] their means, both / max range.
``scan_rate`` float32 (N,)  how fast each ``scan_pooled`` bin's minimum range changes: (minimum
                            now - minimum ``SCAN_RATE_STEPS`` control steps ago) / that time,
                            in m/s / ``SCAN_RATE_SCALE``, clipped to [-1, 1] (- = closing in).
                            The older scan is first rotated by the robot's yaw change (whole
                            beams), so a bin compares the same world direction and turning on
                            the spot reads 0 against still obstacles; driving at v m/s reads
                            about -v cos(b) / SCAN_RATE_SCALE for a still obstacle at bearing
                            b. It is the robot's own LiDAR, differenced: a
                            mover's approach in one reading, where ``scan_pooled`` changes by
                            one 5 cm quantum per step. 0 at a reset; the first steps
                            difference against the reset's scan.
``movers``    float32 (15,) the three nearest moving objects the LiDAR sees away from the static
                            map (A*'s own test), tracked from step to step: for each, present,
                            where it is and its ground velocity in the heading frame
                            (``mjnav.tasks.movers``).
``local_map`` float32 (121,) the static map A* plans on, around the robot: on an 11 x 11 grid in the
                            heading frame, 2.5 m wide, reaching 2.25 m ahead, each point's extra
                            traversability cost, 1 where occupied or untraversable, pooled over
                            0.5 m (``mjnav.tasks.local_map``).
``prev_action`` float32 (4,) one-hot of the action taken at the last step (``stop`` at a reset).
``subgoal``   float32 (4,)  a waypoint 2 m ahead on the shortest path to the goal over the
                            static map A* plans on, and the geodesic distance to the goal
                            (``mjnav.tasks.subgoal``).
``geodesic``  float32 (1,)  the geodesic distance to the goal (m, cost-weighted on v2) over
                            that map: what potential-based reward shaping reads.
``action_mask`` float32 (4,) 1 for each action allowed now: forward, left and right always; ``stop``
                            only where the A* agent would wait, a moving obstacle (a LiDAR hit off
                            the static map) within 0.7 m inside the 35-degree front cone
                            (``mjnav.tasks.wait_gate``). Not a network input: a DQN that declares
                            it takes its argmax, its exploration and its bootstrap target's max over
                            the allowed actions (as TorchRL's ``action_mask_key``). The TorchRL env
                            and ``run_episode`` hand it over as bool.
``pose``, ``goal``  float32 (3,), (2,)  the robot's x, y, yaw and the goal's x, y: what the
                            A* agent reads (the task's ``pose`` and ``goal`` observations).

None of them is privileged: each is what the A* agent receives (the static map, its
cost, the pose and goal) or what the robot senses. The blocks are clipped to sound, documented bounds (as legged_gym clips its measured
heights), so that the TorchRL specs and Gymnasium spaces built from
``Perception.bounds`` always hold the observations.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Sequence

import numpy as np

from mjnav.errors import MjnavError
from mjnav.sim.tiers import TierSpec
from mjnav.tasks.local_map import LOCAL_MAP_SIZE, LocalMap, heading_points
from mjnav.tasks.movers import MOVERS_SIZE, MoverTracker
from mjnav.tasks.spaces import N_ACTIONS
from mjnav.tasks.subgoal import GEODESIC_LIMIT, SUBGOAL_SIZE, SubgoalGuide
from mjnav.tasks.wait_gate import action_mask

PERCEPTION_OPTIONS = ("proprio", "elevation", "scan_pooled", "prev_action", "subgoal", "geodesic", "pose", "goal",
                      "scan_rate", "movers", "local_map", "action_mask")
"""The optional observation blocks, by name, in the order a network input concatenates them
(``scan_rate``, ``movers`` and ``local_map`` came last, so earlier weights files keep their
input layout; ``action_mask`` is never concatenated)."""
ACTION_MASK = "action_mask"
"""The block that masks actions instead of feeding the network (see :func:`network_blocks`)."""
PROPRIO_SIZE = 6
"""Entries of the ``proprio`` block."""
ELEVATION_GRID = 11
"""Points per side of the ``elevation`` grid (mjnav choice)."""
ELEVATION_SPACING = 0.2
"""Spacing of the ``elevation`` grid, m: 11 points span 2 m, about four robot lengths
(mjnav choice)."""
ELEVATION_AHEAD = 0.6
"""The grid's centre lies this far ahead of the robot, m: it looks mostly forward
(mjnav choice)."""
PROPRIO_LIMIT = 5.0
"""Bound on every ``proprio`` entry (they are clipped to +-this). Driving stays well
inside: |roll|, |pitch| < 1 until a tip-over ends the episode, wheel speeds about 1 at
full forward speed (the actuators' control range is 1.6); only a tumbling robot
reaches it (mjnav choice)."""
POOL_BINS = 24
"""Angular bins of the ``scan_pooled`` block (mjnav choice: 15 degrees each)."""
SCAN_RATE_STEPS = 3
"""``scan_rate`` differences against the scan this many control steps ago (0.3 s at 10 Hz:
the readings' 5 cm quantum then resolves about 0.17 m/s; mjnav choice)."""
SCAN_RATE_SCALE = 2.0
"""m/s that ``scan_rate`` reads as 1: above the robot's full forward speed (1 m/s) plus the
fastest mover (0.8 m/s), the quickest a still obstacle or a mover closes in."""
ELEVATION_MARGIN = 0.5
"""Slack (m) of the ``elevation`` bound beyond the tier's terrain span (mjnav choice)."""


def elevation_limit(spec: TierSpec) -> float:
    """Bound (m) on every ``elevation`` entry: the tier's terrain span (ceiling - floor,
    the largest difference a grounded robot can read) plus ``ELEVATION_MARGIN`` for a
    chassis off the ground (on a rock, tipping)."""
    floor, ceiling = spec.terrain_range
    return float(ceiling - floor + ELEVATION_MARGIN)


def check_perception(options) -> tuple[str, ...]:
    """The requested blocks as a tuple in canonical order; MjnavError on anything else."""
    if options is None:
        return ()
    if isinstance(options, str):
        options = (options,)
    try:
        requested = list(options)
    except TypeError:
        raise MjnavError(f"perception must be a sequence of names from {PERCEPTION_OPTIONS}, "
                         f"got {options!r}") from None
    for name in requested:
        if name not in PERCEPTION_OPTIONS:
            raise MjnavError(f"unknown perception block {name!r}; valid: {', '.join(PERCEPTION_OPTIONS)}")
    return tuple(name for name in PERCEPTION_OPTIONS if name in requested)


def network_blocks(options) -> tuple[str, ...]:
    """The requested blocks a network input concatenates: all but ``action_mask``."""
    return tuple(name for name in check_perception(options) if name != ACTION_MASK)


class Perception:
    """Computes the requested blocks from the robot's state and the episode's world."""

    def __init__(self, spec: TierSpec, options: Sequence[str] = ()):
        self.spec = spec
        self.options = check_perception(options)
        self.elevation_limit = elevation_limit(spec)
        self.shapes: dict[str, tuple[int, ...]] = {}
        """Shape of each requested block, by name (canonical order)."""
        self.bounds: dict[str, tuple[float, float]] = {}
        """(low, high) of each requested block's entries, by name."""
        if "proprio" in self.options:
            self.shapes["proprio"] = (PROPRIO_SIZE,)
            self.bounds["proprio"] = (-PROPRIO_LIMIT, PROPRIO_LIMIT)
        if "elevation" in self.options:
            self.shapes["elevation"] = (ELEVATION_GRID * ELEVATION_GRID,)
            self.bounds["elevation"] = (-self.elevation_limit, self.elevation_limit)
        if "scan_pooled" in self.options:
            if spec.lidar.beams % POOL_BINS:
                raise MjnavError(f"scan_pooled needs a beam count divisible by {POOL_BINS}, got {spec.lidar.beams}")
            self.shapes["scan_pooled"] = (2 * POOL_BINS,)
            self.bounds["scan_pooled"] = (0.0, 1.0)
        if "scan_rate" in self.options:
            if spec.lidar.beams % POOL_BINS:
                raise MjnavError(f"scan_rate needs a beam count divisible by {POOL_BINS}, got {spec.lidar.beams}")
            self.shapes["scan_rate"] = (POOL_BINS,)
            self.bounds["scan_rate"] = (-1.0, 1.0)
        self._scans: "deque[tuple[np.ndarray, float]]" = deque(maxlen=SCAN_RATE_STEPS + 1)
        self._tracker = None
        if "movers" in self.options:
            self.shapes["movers"] = (MOVERS_SIZE,)
            self.bounds["movers"] = (-1.0, 1.0)
            self._tracker = MoverTracker(spec.lidar.beams, spec.lidar.max_range, spec.control_dt)
        self._local_map = None
        if "local_map" in self.options:
            self.shapes["local_map"] = (LOCAL_MAP_SIZE,)
            self.bounds["local_map"] = (0.0, 1.0)
            self._local_map = LocalMap()
        if ACTION_MASK in self.options:
            self.shapes[ACTION_MASK] = (N_ACTIONS,)
            self.bounds[ACTION_MASK] = (0.0, 1.0)
        if "prev_action" in self.options:
            self.shapes["prev_action"] = (N_ACTIONS,)
            self.bounds["prev_action"] = (0.0, 1.0)
        diagonal = spec.arena_size * math.sqrt(2)
        if "subgoal" in self.options:
            self.shapes["subgoal"] = (SUBGOAL_SIZE,)
            self.bounds["subgoal"] = (-1.0, GEODESIC_LIMIT)
        if "geodesic" in self.options:
            self.shapes["geodesic"] = (1,)
            self.bounds["geodesic"] = (0.0, GEODESIC_LIMIT * diagonal)
        if "pose" in self.options:
            self.shapes["pose"] = (3,)
            self.bounds["pose"] = (-max(spec.arena_half, math.pi) - 1.0, max(spec.arena_half, math.pi) + 1.0)
        if "goal" in self.options:
            self.shapes["goal"] = (2,)
            self.bounds["goal"] = (-spec.arena_half, spec.arena_half)
        self._guide = SubgoalGuide(spec) if {"subgoal", "geodesic"} & set(self.options) else None
        offsets = (np.arange(ELEVATION_GRID) - (ELEVATION_GRID - 1) / 2) * ELEVATION_SPACING
        ahead, left = np.meshgrid(offsets + ELEVATION_AHEAD, offsets, indexing="ij")
        self._grid_body = np.stack([ahead.ravel(), left.ravel()], axis=-1)  # (E*E, 2) in the heading frame
        self._full_wheel_speed = spec.actions.forward_speed / spec.robot.wheel_radius

    @property
    def grid_offsets(self) -> np.ndarray:
        """(E*E, 2) the ``elevation`` points in the heading frame: (ahead, left), m."""
        return self._grid_body.copy()

    def elevation_points(self, x: float, y: float, yaw: float) -> np.ndarray:
        """(E*E, 2) world x, y of the ``elevation`` points for a robot at (x, y, yaw)."""
        return heading_points(self._grid_body, x, y, yaw)

    def reset(self, world) -> None:
        """A new episode on ``world`` (the sub-goal's distance field is computed here)."""
        if self._guide is not None:
            self._guide.reset(world)
        if self._tracker is not None:
            self._tracker.reset(world.static_map)
        if self._local_map is not None:
            self._local_map.reset(world)
        self._scans.clear()

    def geodesic(self, x: float, y: float) -> float:
        """Geodesic distance (m) from (x, y) to the goal; needs ``subgoal`` or ``geodesic``."""
        return self._guide.geodesic(x, y)

    def observe(self, world, chassis_xpos, yaw: float, roll: float, pitch: float, body_angvel,
                wheel_speeds, scan=None, prev_action: int = 3) -> dict[str, np.ndarray]:
        """The requested blocks for the current step (``pose`` and ``goal`` come from the task)."""
        out = {}
        spec = self.spec
        if "scan_pooled" in self.options:
            bins = _bins(np.asarray(scan, np.float32)) / np.float32(spec.lidar.max_range)
            out["scan_pooled"] = np.concatenate([bins.min(axis=1), bins.mean(axis=1)]).astype(np.float32)
        if "scan_rate" in self.options:
            out["scan_rate"] = self._scan_rate(np.asarray(scan, np.float32), yaw)
        if self._tracker is not None:
            out["movers"] = self._tracker.update(scan, float(chassis_xpos[0]), float(chassis_xpos[1]), yaw)
        if self._local_map is not None:
            out["local_map"] = self._local_map.observe(float(chassis_xpos[0]), float(chassis_xpos[1]), yaw)
        if ACTION_MASK in self.options:
            out[ACTION_MASK] = action_mask(scan, (chassis_xpos[0], chassis_xpos[1], yaw), world.static_map,
                                           spec.lidar.max_range)
        if "prev_action" in self.options:
            one_hot = np.zeros(N_ACTIONS, np.float32)
            one_hot[prev_action] = 1.0
            out["prev_action"] = one_hot
        if self._guide is not None:
            x, y = float(chassis_xpos[0]), float(chassis_xpos[1])
            if "subgoal" in self.options:
                out["subgoal"] = self._guide.observe(x, y, yaw)
            if "geodesic" in self.options:
                out["geodesic"] = np.array([min(self._guide.geodesic(x, y),
                                                GEODESIC_LIMIT * self._guide.diagonal)], np.float32)
        if "proprio" in self.options:
            wx, wy, _wz = body_angvel
            wl, wr = (float(w) for w in wheel_speeds)
            proprio = np.array([
                roll / spec.tip_limit, pitch / spec.tip_limit,
                wx / spec.robot.max_angular_speed, wy / spec.robot.max_angular_speed,
                wl / self._full_wheel_speed, wr / self._full_wheel_speed], np.float32)
            out["proprio"] = np.clip(proprio, -PROPRIO_LIMIT, PROPRIO_LIMIT, out=proprio)
        if "elevation" in self.options:
            x, y, z = (float(v) for v in chassis_xpos)
            heights = world.terrain_height(self.elevation_points(x, y, yaw))
            elevation = (heights - (z - spec.robot.wheel_radius)).astype(np.float32)
            limit = self.elevation_limit
            out["elevation"] = np.clip(elevation, -limit, limit, out=elevation)
        return out

    def _scan_rate(self, beams: np.ndarray, yaw: float) -> np.ndarray:
        self._scans.append((beams.copy(), yaw))
        old, old_yaw = self._scans[0]
        steps = len(self._scans) - 1
        if steps == 0:
            return np.zeros(POOL_BINS, np.float32)
        # Beam i points i * 360 / beams degrees CCW from ahead: after a CCW yaw change of
        # d beams, what the old scan saw at beam i + d is now at beam i.
        turn = math.remainder(yaw - old_yaw, 2 * math.pi)
        aligned = np.roll(old, -int(round(turn / (2 * math.pi) * beams.size)))
        change = _bins(beams).min(axis=1) - _bins(aligned).min(axis=1)
        rate = change / np.float32(steps * self.spec.control_dt * SCAN_RATE_SCALE)
        return np.clip(rate, -1.0, 1.0).astype(np.float32)


def _bins(beams: np.ndarray) -> np.ndarray:
    """(POOL_BINS, beams / POOL_BINS) view of a scan, bin 0 centred ahead: beams -per_bin/2 ..
    +per_bin/2 (rolled so bin k is contiguous)."""
    per_bin = beams.size // POOL_BINS
    return np.roll(beams, per_bin // 2).reshape(POOL_BINS, per_bin)
