"""A privileged reference agent: A* that knows where every moving obstacle will be.

**Privileged.** This agent reads ``info["world"]`` in ``reset_episode``: the
episode's :class:`~mjnav.sim.world.World`, whose mover paths give every moving
obstacle's position at every future time. No benchmark agent may read that key
(see :mod:`mjnav.agents.contract`); this one exists to put a ceiling next to the
table's rows, not to compete with them. It adds no observable to the task: it
tracks the episode time by counting its own steps since the reset (the mover at
step ``k`` is where its path puts it at ``k * spec.control_dt``).

It is the A* baseline of :mod:`mjnav.agents.astar` (same static-map planner, same
waypoint follower) with the LiDAR-based mover handling replaced by prediction:

* **Space-time check.** Each step it estimates when the robot would be where along
  the path (turning in place at the follower's turn rate wherever the heading changes
  by more than its turn threshold, driving at the forward speed in between), and
  compares that with the movers' exact positions over the next ``horizon_s``
  seconds, for a start now and for starts delayed by a few steps.
* **Wait.** If starting now comes closer than ``gap`` to a mover but some delayed
  start does not, it holds its position (it keeps turning towards the path if the
  follower is turning, which leaves the position unchanged; else it stops).
* **Re-plan.** If no short delay helps, it re-plans with the static planner on a
  map where the cells each mover will cover over the next ``block_horizon_s``
  seconds, inflated by the largest mover radius plus a margin, are blocked (the planner
  inflates by the robot's footprint on top).
* **Leave detours.** While on such a detour it looks every ``recheck_interval``
  steps for a path shorter by ``recheck_gain``: the static path if at most
  ``wait_limit`` steps of waiting make it safe, else a fresh plan around the movers.
* **Evade.** If even waiting in place would let a mover reach it, it scores a few
  "turn for j steps, then drive" manoeuvres against the predicted movers and the
  static map and takes the first action of the one whose first conflict comes latest.

Per step this costs a few vectorised numpy operations over (delays x horizon x
movers) points, skipped when no mover can come within reach over the horizon; a
re-plan (at most every ``replan_interval`` steps) costs one static-map stamp and the
A* agent's usual planning. On 10 validation episodes of the high tier (shared
2-core machine) a step took 0.43 ms on average, against 0.36 ms for plain A*.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mjnav.agents.astar import AStarAgent, AStarConfig, map_with_discs
from mjnav.sim.geometry import wrap_angle
from mjnav.sim.planning import path_length
from mjnav.tasks.spaces import FORWARD, LEFT, RIGHT, STOP


@dataclass(frozen=True)
class OracleConfig:
    """Tuning of the mover prediction (mjnav choices, set on validation seeds)."""

    horizon_s: float = 2.5
    """How far ahead the robot's motion is checked against the movers, s."""
    gap: float = 0.4
    """Least allowed distance from the robot's centre to a mover's surface, m (the
    footprint radius, 0.3, plus a margin)."""
    delays: tuple[int, ...] = (0, 1, 2, 3, 5, 8, 12, 16, 20)
    """Start delays (control steps) tried before deciding to wait, re-plan or evade."""
    wait_limit: int = 8
    """Longest delay (steps) worth waiting for without re-planning."""
    block_horizon_s: float = 1.5
    """A re-plan blocks the cells every mover will cover over this time, s."""
    block_margin: float = 0.05
    """Margin added to a mover's radius when its future positions are stamped, m."""
    replan_interval: int = 5
    """Minimum control steps between re-plans around the movers."""
    evade_turns: tuple[int, ...] = (0, 2, 4, 7, 10, 13)
    """Turning steps of the evasive manoeuvres, each side: turn j steps, then drive."""
    recheck_interval: int = 10
    """While on a detour around movers, look for a shorter path every this many steps."""
    recheck_gain: float = 0.5
    """A new path replaces a detour when it is shorter by more than this, m."""


class AStarOracleAgent(AStarAgent):
    """A* on the static map, re-planning around the movers' known future positions."""

    privileged = True
    """Reads ``info["world"]``: a reference ceiling, not a benchmark competitor."""

    def __init__(self, config: AStarConfig = AStarConfig(), oracle: OracleConfig = OracleConfig()):
        super().__init__(config)
        self.oracle = oracle
        self._movers = np.zeros((0, 0, 2))
        self._mover_radii = np.zeros(0)
        self._step = 0
        self._dt = 0.1
        self._speed = 1.0
        self._turn_rate = 1.2
        self._horizon = 0
        self._reach = 0.0
        self._detour = False
        self._since_recheck = 0

    def reset_episode(self, info: dict) -> None:
        """The A* reset, plus the movers' positions at every control step of the episode."""
        super().reset_episode(info)
        spec = info["spec"]
        world = info.get("world")
        if world is None:
            raise RuntimeError("the A* oracle is a privileged agent: it needs info['world'] in reset_episode() "
                               "(mjnav.eval.rollout.run_episode passes it)")
        self._dt = spec.control_dt
        self._speed = spec.actions.forward_speed
        self._turn_rate = spec.actions.turn_rate
        self._horizon = int(round(self.oracle.horizon_s / self._dt))
        n = spec.max_steps + self._horizon + 2
        self._movers = world.mover_trajectories(n, self._dt)[:, :, :2]  # (n, M, 2) at t = k * dt
        self._mover_radii = np.array([m.radius for m in world.movers], dtype=float)
        self._reach = self._speed + max((m.speed for m in world.movers), default=0.0)
        self._step = 0
        self._detour = False
        self._since_recheck = 0

    # ---- prediction ------------------------------------------------------------
    def _future(self, k: int) -> np.ndarray:
        """(H + 1, M, 2) mover positions at steps k .. k + H."""
        end = k + self._horizon + 1
        if end > len(self._movers):  # past the step limit: hold the last samples
            idx = np.minimum(np.arange(k, end), len(self._movers) - 1)
            return self._movers[idx]
        return self._movers[k:end]

    def _gaps(self, robot: np.ndarray, future: np.ndarray) -> np.ndarray:
        """Distance (m) from robot positions ``(..., H + 1, 2)`` to the nearest mover's
        surface at the same steps: ``(..., H + 1)``."""
        d = robot[..., :, None, :] - future
        return (np.sqrt(d[..., 0] ** 2 + d[..., 1] ** 2) - self._mover_radii).min(axis=-1)

    def _path_trajectories(self, xy: np.ndarray, yaw: float) -> np.ndarray:
        """(D, H + 1, 2) robot positions along the path for each start delay."""
        cfg = self.config
        seg = np.diff(np.concatenate([xy[None], self._path]), axis=0)
        length = np.sqrt(seg[:, 0] ** 2 + seg[:, 1] ** 2)
        keep = length > 1e-9  # repeated points add no segment
        pts = np.concatenate([xy[None], self._path[keep]])
        seg, length = seg[keep], length[keep]
        steps = np.arange(self._horizon + 1)
        delays = np.asarray(self.oracle.delays)
        if len(seg) == 0:
            return np.broadcast_to(xy, (len(delays), len(steps), 2))
        heading = np.arctan2(seg[:, 1], seg[:, 0])
        turns = np.abs(wrap_angle(np.diff(np.concatenate([[yaw], heading]))))
        dwell = np.where(turns > cfg.turn_start, turns / self._turn_rate, 0.0)
        drive = length / self._speed
        # Knots: arrive at vertex j, turn there, drive to vertex j + 1.
        times = np.cumsum(np.stack([dwell, drive], axis=1).ravel())
        knot_t = np.concatenate([[0.0], times])
        knot_xy = np.concatenate([pts[:1], np.stack([pts[:-1], pts[1:]], axis=1).reshape(-1, 2)])
        t = np.maximum(steps[None, :] - delays[:, None], 0) * self._dt
        return np.stack([np.interp(t, knot_t, knot_xy[:, 0]), np.interp(t, knot_t, knot_xy[:, 1])], axis=-1)

    def _safe_delays(self, xy: np.ndarray, yaw: float, future: np.ndarray) -> np.ndarray:
        """(D,) whether following the path after each start delay keeps ``gap`` from every mover."""
        return self._gaps(self._path_trajectories(xy, yaw), future).min(axis=1) >= self.oracle.gap

    def _manoeuvres(self, xy: np.ndarray, yaw: float):
        """First actions and (K, H + 1, 2) positions of "turn j steps, then drive", plus a stop."""
        steps = np.arange(self._horizon + 1)
        first, sign, turn = [STOP], [0.0], [self._horizon + 1]
        for j in self.oracle.evade_turns:
            for action, s in ((LEFT, 1.0), (RIGHT, -1.0)):
                if j == 0 and s < 0:
                    continue
                first.append(FORWARD if j == 0 else action)
                sign.append(s)
                turn.append(j)
        sign, turn = np.asarray(sign), np.asarray(turn)
        heading = yaw + sign * np.minimum(turn, self._horizon) * self._turn_rate * self._dt
        run = np.maximum(steps[None, :] - turn[:, None], 0) * self._speed * self._dt
        pos = xy + run[..., None] * np.stack([np.cos(heading), np.sin(heading)], axis=-1)[:, None, :]
        return first, pos

    def _evasion(self, robot: np.ndarray, future: np.ndarray, xy: np.ndarray) -> int:
        """Index of the trajectory in ``robot`` ``(K, H + 1, 2)`` whose first conflict (a mover
        within ``gap``, or a static obstacle closer than the footprint or than it is now)
        comes latest; ties go to the larger closest approach to a mover, then to the first."""
        gaps = self._gaps(robot, future)
        bad = gaps < self.oracle.gap
        m = self._static_map
        rows, cols = m.world_to_cells(robot.reshape(-1, 2))
        r, c = m.world_to_cell(xy)
        limit = min(self._footprint, float(m.clearance[r, c]) - 0.05)
        bad |= (m.clearance[rows, cols] <= limit).reshape(bad.shape)
        bad[:, 0] = False  # the present is the same for every manoeuvre
        conflict = np.where(bad.any(axis=1), bad.argmax(axis=1), bad.shape[1])
        closest = gaps[:, 1:].min(axis=1)
        return int(np.lexsort((-closest, -conflict))[0])

    def _plan_around_movers(self, k: int, xy: np.ndarray, goal: np.ndarray):
        """A* path on the static map with the movers' next ``block_horizon_s`` blocked."""
        cfg = self.oracle
        n = int(round(cfg.block_horizon_s / self._dt)) + 1
        future = self._future(k)[:n]  # (n, M, 2)
        centres = future.reshape(-1, 2)
        radius = float(self._mover_radii.max()) + cfg.block_margin
        return self._plan(map_with_discs(self._static_map, centres, radius), xy, goal)

    def _leave_detour(self, k: int, xy: np.ndarray, yaw: float, goal: np.ndarray, future: np.ndarray) -> None:
        """Swap a detour for a path shorter by ``recheck_gain``: the static path if waiting
        at most ``wait_limit`` steps makes it safe, else a fresh plan around the movers."""
        delays = np.asarray(self.oracle.delays)
        current = self._path
        remaining = path_length(np.concatenate([xy[None], current]))
        static = self._plan(self._static_map, xy, goal)
        if static is None:
            return
        if path_length(np.concatenate([xy[None], static])) < remaining - self.oracle.recheck_gain:
            self._path = static
            safe = self._safe_delays(xy, yaw, future)
            if safe[delays <= self.oracle.wait_limit].any():
                self._detour = False
                return
            self._path = current
        around = self._plan_around_movers(k, xy, goal)
        shorter = around is not None and (
            path_length(np.concatenate([xy[None], around])) < remaining - self.oracle.recheck_gain)
        if shorter:
            self._path = around

    # ---- acting ----------------------------------------------------------------
    def act(self, state, lidar, pose, goal) -> int:
        """One step: follow the A* path unless the predicted movers say wait, re-plan or evade."""
        if self._static_map is None:
            raise RuntimeError("the A* oracle needs reset_episode() with the world before acting")
        k = self._step
        self._step += 1
        xy, yaw = pose[:2], float(pose[2])
        if self._path is None:
            self._path = self._plan(self._static_map, xy, goal)
            if self._path is None:
                self._path = np.asarray(goal, float)[None]
        self._since_replan += 1
        if len(self._mover_radii) == 0:
            return self._follow_path(xy, pose)
        future = self._future(k)
        if self._detour:
            self._since_recheck += 1
            if self._since_recheck >= self.oracle.recheck_interval:
                self._since_recheck = 0
                self._leave_detour(k, xy, yaw, goal, future)
        action = self._follow_path(xy, pose)
        # No mover can come within the gap over the horizon: nothing to check.
        now = future[0] - xy
        reach = self._reach * self.oracle.horizon_s + self.oracle.gap
        if np.all(np.sqrt(now[:, 0] ** 2 + now[:, 1] ** 2) - self._mover_radii > reach):
            return action

        delays = np.asarray(self.oracle.delays)
        safe = self._safe_delays(xy, yaw, future)
        if safe[0]:
            return action
        if not safe[delays <= self.oracle.wait_limit].any() and self._since_replan >= self.config.replan_interval:
            self._since_replan = 0
            path = self._plan_around_movers(k, xy, goal)
            if path is not None:
                self._path = path
                self._detour, self._since_recheck = True, 0
                action = self._follow_path(xy, pose)
                safe = self._safe_delays(xy, yaw, future)
                if safe[0]:
                    return action
        if safe.any():
            # Waiting in place is safe for a while: turning in place keeps the position.
            if action in (LEFT, RIGHT):
                return action
            self._turning = False
            return STOP
        first, robot = self._manoeuvres(xy, yaw)
        self._turning = False
        return first[self._evasion(robot, future, xy)]


def make_policy(tier: str | None = None) -> AStarOracleAgent:
    """The privileged A* reference with its default configuration (the same for every tier)."""
    return AStarOracleAgent()
