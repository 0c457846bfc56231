"""The navigation task: drive to a goal across a tier's terrain, obstacles and movers.

One composer ``Task`` serves every tier; the tier is a frozen ``TierSpec``. Hooks:
``initialize_episode`` builds the world from a seed and writes it into the model;
``before_step`` maps the discrete action to wheel speeds; ``before_substep`` moves
the mocap obstacles along precomputed trajectories; ``after_substep`` watches for
collisions; ``after_step`` casts the LiDAR once, then computes observation, reward
terms and outcome.

Observations (dict; optional blocks such as ``proprio``, ``subgoal``, ``scan_pooled``: ``mjnav.tasks.perception``):
  state  float32 (12,)  [0:8] LiDAR sector minima / max_range (sector 0 ahead, CCW)
                        [8]   goal distance / arena diagonal (28.28 m), clipped to 1
                        [9]   heading error to the goal / pi, in [-1, 1] (+ = goal to the left)
                        [10]  forward speed / max_linear_speed
                        [11]  yaw rate / max_angular_speed
  lidar  float32 (B,)   the full scan in m, beam i at 360 i / B degrees CCW from ahead
  pose   float64 (3,)   x, y, yaw (privileged: for classical planners)
  goal   float64 (2,)   goal x, y (privileged)
Per-episode physics statistics and the stuck check: ``mjnav.tasks.episode_stats``.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
from dm_env import specs

from mjnav.sim.dm_control_quiet import composer, observable
from mjnav.sim.arena import NavArena
from mjnav.sim.lidar import ScanProcessor, ray_cull_candidates
from mjnav.tasks.episode_stats import EpisodeStats
from mjnav.tasks.perception import Perception
from mjnav.sim.robot import DiffDriveRobot, twist_to_wheel_speeds
from mjnav.seeds import TRAIN_SEED_LIMIT
from mjnav.tasks.spaces import (LEFT, N_ACTIONS, REWARD_TERMS, RIGHT, STATE_GOAL_DISTANCE, STATE_SECTORS,
                                STATE_SIZE, parse_action)
from mjnav.sim.tiers import TierSpec
from mjnav.sim.world import World, generate_world

_REVERSALS = {(LEFT, RIGHT), (RIGHT, LEFT)}
_SENSOR_OFF = int(mujoco.mjtDisableBit.mjDSBL_SENSOR)
CONTACT_CHECK_MARGIN = 0.15
"""Slack (m) added to the reach + closing distance that gates the per-substep collision check."""
RAY_CULL_MARGIN = 0.05
"""Slack (m) beyond the LiDAR range before a geom is left out of a scan (see ``_cast_lidar``)."""


class Navigate(composer.Task):
    """Point-goal navigation for a differential-drive robot on a tier's world."""

    def __init__(self, spec: TierSpec, world_seeds=None, perception=()):
        """Args:
          spec: the tier.
          world_seeds: optional sequence of world seeds, used in order (cycling) by
            successive resets; by default each reset draws a seed from the
            environment's random state.
          perception: optional extra observation blocks, any of
            ``mjnav.tasks.perception.PERCEPTION_OPTIONS``; none by default.
        """
        self._spec = spec
        self._perception = Perception(spec, perception)
        self._arena = NavArena(spec)
        self._robot = DiffDriveRobot(spec.robot, spec.lidar)
        self._freejoint = self._arena.attach_robot(self._robot).freejoint
        self.set_timesteps(control_timestep=spec.control_dt, physics_timestep=spec.physics_dt)
        self._scan_processor = ScanProcessor(spec.lidar)
        closing_speed = spec.robot.max_linear_speed + spec.moving_speed[1]
        self._contact_check_range = spec.robot.footprint_radius + closing_speed * spec.control_dt + CONTACT_CHECK_MARGIN
        self._contact_check_needed = True
        # Leave geoms that no beam can reach out of each scan (same readings, cheaper).
        self.ray_culling = True
        self._wheel_targets = np.array([twist_to_wheel_speeds(v, w, spec.robot) for v, w in spec.actions.twists()])
        self._world_seeds = None if world_seeds is None else [int(s) for s in world_seeds]
        self._resets = 0
        self._world: World | None = None
        # Shape/dtype templates: composer probes observables once at compile time,
        # before the first episode exists.
        self._obs: dict[str, np.ndarray] = {
            "state": np.zeros(STATE_SIZE, np.float32), "lidar": np.zeros(spec.lidar.beams, np.float32),
            "pose": np.zeros(3), "goal": np.zeros(2),
            **{key: np.zeros(shape, np.float32) for key, shape in self._perception.shapes.items()
               if key not in ("pose", "goal")}}
        self._observables = {}
        for key in self._obs:
            obs = observable.Generic(lambda physics, key=key: self._obs[key])
            obs.enabled = True
            # Default interval with a one-item buffer: composer's fast path schedules a
            # single read at the end of each control step.
            obs.buffer_size = 1
            self._observables[key] = obs
        self.reward_terms = dict.fromkeys(REWARD_TERMS, 0.0)
        self.outcome: str | None = None
        # Ground friction follows the world's surface map (v2 tiers; see before_step).
        self._surface_friction = spec.features.any and not spec.flat_terrain
        self.stats = EpisodeStats(spec)  # public: the TorchRL and Gymnasium envs read its still_steps

    # ---- composer plumbing -------------------------------------------------
    @property
    def root_entity(self):
        return self._arena

    @property
    def task_observables(self):
        return self._observables

    @property
    def spec(self) -> TierSpec:
        """The tier spec this task was built from."""
        return self._spec

    @property
    def world(self) -> World | None:
        """The current episode's world (terrain, obstacles, start, goal, static map)."""
        return self._world

    @property
    def arena(self) -> NavArena:
        """The arena entity."""
        return self._arena

    @property
    def robot(self) -> DiffDriveRobot:
        """The robot entity."""
        return self._robot

    @property
    def step_count(self) -> int:
        """Control steps taken in this episode."""
        return self._steps

    @property
    def path_length(self) -> float:
        """Planar length (m) of the path driven so far this episode."""
        return self._path_length

    @property
    def episode_stats(self) -> dict:
        """Physics statistics of the episode so far: ``max_roll_deg``, ``max_pitch_deg``,
        ``wheel_slip`` (m/s) and ``energy_j`` (see ``mjnav.tasks.episode_stats``)."""
        return self.stats.as_dict()

    def action_spec(self, physics):
        return specs.DiscreteArray(num_values=N_ACTIONS, dtype=np.int64, name="action")

    def after_compile(self, physics, random_state):
        model = physics.model.ptr
        self._robot_geom_ids = np.asarray(physics.bind(self._robot.mjcf_model.find_all("geom")).element_id)
        # Only robot geoms have a contype, so every contact involves the robot and a
        # contact with an obstacle geom is a collision (one lookup per substep).
        others = np.setdiff1d(np.flatnonzero(model.geom_contype), self._robot_geom_ids)
        if others.size:
            raise RuntimeError(f"geoms other than the robot's have a contype: {others.tolist()}")
        self._obstacle_ids = frozenset(int(g) for g in physics.bind(self._arena.obstacle_geoms()).element_id)
        self._chassis_id = physics.bind(self._robot.chassis).element_id
        self._qpos_adr = int(np.ravel(physics.bind(self._freejoint).qposadr)[0])
        self._dof_adr = int(np.ravel(physics.bind(self._freejoint).dofadr)[0])
        self._actuator_ids = physics.bind(self._robot.actuators).element_id
        self._wheel_dofs = np.asarray(physics.bind(self._robot.wheel_joints).dofadr).ravel()
        if self._wheel_dofs[1] != self._wheel_dofs[0] + 1 or self._actuator_ids[1] != self._actuator_ids[0] + 1:
            raise RuntimeError("wheel dofs or actuators are not contiguous")
        self._wheel_geom_ids = np.asarray(physics.bind(self._robot.wheel_geoms).element_id)
        self._wheel_body_ids = np.asarray(physics.bind([g.parent for g in self._robot.wheel_geoms]).element_id)
        sensors = physics.bind(self._robot.rangefinders)
        adr = sensors.adr
        if not np.all(np.diff(adr) == 1):
            raise RuntimeError("rangefinder sensordata is not contiguous")
        self._scan_slice = slice(int(adr[0]), int(adr[0]) + len(adr))
        bodies = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, b.full_identifier)
                  for b in self._arena.mover_bodies]
        mocap = [int(model.body_mocapid[b]) for b in bodies]
        # Movers are declared first, so their mocap ids are 0..n-1: a slice, not a gather.
        if mocap != list(range(len(mocap))):
            raise RuntimeError("mover mocap ids are not contiguous from 0")
        self._n_movers = len(mocap)
        self._lidar_site_id = int(physics.bind(self._robot.rangefinders[0].site).element_id)
        self._cull, self._cull_candidate = ray_cull_candidates(model, self._robot_geom_ids)
        # Buffers for the looks of the slice, saved before each culled scan.
        self._cull_matid = model.geom_matid[self._cull].copy()
        self._cull_alpha = model.geom_rgba[self._cull, 3].copy()
        # Rangefinders are evaluated once per control step (``_cast_lidar``), never
        # inside the physics substeps: FACTS.md measured them dominating otherwise.
        model.opt.disableflags |= _SENSOR_OFF

    # ---- episode -------------------------------------------------------------
    def _next_world_seed(self, random_state) -> int:
        if self._world_seeds:
            seed = self._world_seeds[self._resets % len(self._world_seeds)]
        else:
            seed = int(random_state.randint(0, TRAIN_SEED_LIMIT))
        self._resets += 1
        return seed

    def initialize_episode(self, physics, random_state):
        spec = self._spec
        world = generate_world(spec, self._next_world_seed(random_state))
        self._world = world
        self._arena.apply_world(physics, world)
        model, data = physics.model.ptr, physics.data.ptr
        self._model, self._data = model, data
        x, y, yaw = world.start
        half_track = spec.robot.wheelbase / 2
        c, s = math.cos(yaw), math.sin(yaw)
        contacts = np.array([[0, half_track], [0, -half_track], [0.2, 0], [-0.2, 0]])
        contact_xy = np.array([x, y]) + contacts @ np.array([[c, s], [-s, c]])
        z = float(np.max(world.terrain_height(contact_xy))) + spec.robot.wheel_radius + 0.002
        data.qpos[self._qpos_adr:self._qpos_adr + 7] = [x, y, z, math.cos(yaw / 2), 0, 0, math.sin(yaw / 2)]
        # One sample per physics step of the longest episode, plus one spare so the
        # last substep needs no bounds check.
        n_samples = spec.max_steps * spec.n_substeps + 2
        self._mover_traj = world.mover_trajectories(n_samples, spec.physics_dt)
        if self._n_movers:
            data.mocap_pos[:self._n_movers] = self._mover_traj[0]
        # Views into MjData stay valid for the episode: no per-substep wrapper objects.
        self._mover_pos_view = data.mocap_pos[:self._n_movers]
        self._raw_scan = data.sensordata[self._scan_slice]
        self._chassis_xmat = data.xmat[self._chassis_id]
        self._chassis_xpos = data.xpos[self._chassis_id]
        self._root_qvel = data.qvel[self._dof_adr:self._dof_adr + 6]
        self._lidar_xy = data.site_xpos[self._lidar_site_id, :2]
        w0, a0 = int(self._wheel_dofs[0]), int(self._actuator_ids[0])
        self._wheel_qvel = data.qvel[w0:w0 + 2]
        self._motor_force = data.actuator_force[a0:a0 + 2]
        self.stats.reset(x, y)
        # Squared planar distance beyond which a candidate geom is out of every beam's
        # reach: the LiDAR range plus the geom's bounding radius (slots are resized
        # per episode, so this is computed after ``apply_world``).
        reach = spec.lidar.max_range + model.geom_rbound[self._cull] + RAY_CULL_MARGIN
        self._cull_reach_sq = np.where(self._cull_candidate, reach * reach, np.inf)
        self._cull_xy = data.geom_xpos[self._cull, :2]
        self._cull_matid_view = model.geom_matid[self._cull]
        self._cull_alpha_view = model.geom_rgba[self._cull, 3]
        n_cull = self._cull_xy.shape[0]
        self._cull_offset = np.empty((n_cull, 2))
        self._cull_dist_sq = np.empty(n_cull)
        self._cull_far = np.empty(n_cull, bool)
        self._substep = 0
        self._steps = 0
        self._path_length = 0.0
        self._collided = False
        self._prev_action = 3
        self._goal = np.array(world.goal, dtype=np.float64)
        self._goal_xy = (float(world.goal[0]), float(world.goal[1]))
        self._diagonal = spec.arena_size * math.sqrt(2)
        self._noise_rng = np.random.default_rng(np.random.SeedSequence([world.seed, 1]))
        mujoco.mj_forward(model, data)
        if self._surface_friction:
            self._apply_surface_friction(world)
        self.reward_terms = dict.fromkeys(REWARD_TERMS, 0.0)
        self.outcome = None
        self._action = 3
        self._perception.reset(world)
        self._update_observation()
        self._prev_xy = self._obs["pose"][:2].copy()
        self._prev_goal_distance = self._goal_distance

    def before_step(self, physics, action, random_state):
        a = parse_action(action)
        self._action = a
        self._prev_goal_distance = self._goal_distance
        self._data.ctrl[self._actuator_ids] = self._wheel_targets[a]
        if self._surface_friction:
            self._apply_surface_friction(self._world)

    def _apply_surface_friction(self, world: World) -> None:
        # MuJoCo takes the larger of two geoms' frictions. The v2 terrain geom carries
        # the lowest surface friction, so writing the local surface's friction into
        # each tyre before a control step makes the tyre/ground contacts use it
        # (surfaces are patches metres wide; the robot moves at most 0.12 m per step).
        xy = self._data.xpos[self._wheel_body_ids, :2]
        self._model.geom_friction[self._wheel_geom_ids, 0] = world.surface_friction(xy)

    def before_substep(self, physics, action, random_state):
        self._substep += 1
        if self._n_movers:
            self._mover_pos_view[...] = self._mover_traj[self._substep]

    def after_substep(self, physics, random_state):
        self.stats.substep(self._motor_force, self._wheel_qvel)
        # Checked every substep, so that a brief brush with a mover is not missed,
        # whenever the last scan put an obstacle within reach of this control step.
        if self._contact_check_needed and not self._collided and self._data.ncon:
            # A handful of contacts: a set test beats a numpy lookup at this size.
            self._collided = not self._obstacle_ids.isdisjoint(self._data.contact.geom.ravel().tolist())

    def after_step(self, physics, random_state):
        spec = self._spec
        self._steps += 1
        self._update_observation()
        xy = self._obs["pose"][:2]
        self._path_length += float(math.hypot(xy[0] - self._prev_xy[0], xy[1] - self._prev_xy[1]))
        self._prev_xy = xy.copy()
        stuck = self.stats.step(float(xy[0]), float(xy[1]), self._roll, self._pitch, self._forward_speed,
                                 self._yaw_rate, self._wheel_qvel)
        tipped = max(abs(self._roll), abs(self._pitch)) > spec.tip_limit
        success = self._goal_distance < spec.goal_radius
        if self._collided:
            outcome = "collision"
        elif tipped:
            outcome = "tipped"
        elif success:
            outcome = "success"
        elif stuck:
            outcome = "stuck"
        elif self._steps >= spec.max_steps:
            outcome = "timeout"
        else:
            outcome = None
        self.outcome = outcome
        r = spec.reward
        self.reward_terms = {
            "goal": r.goal if outcome == "success" else 0.0,
            "collision": r.collision if outcome == "collision" else 0.0,
            "tipover": r.tipover if outcome == "tipped" else 0.0,
            "stuck": r.stuck if outcome == "stuck" else 0.0,
            "time": r.time,
            "progress": r.progress if self._prev_goal_distance - self._goal_distance > r.progress_epsilon else 0.0,
            "turn_reversal": r.turn_reversal if (self._prev_action, self._action) in _REVERSALS else 0.0,
        }
        self._prev_action = self._action

    def get_reward(self, physics):
        return float(sum(self.reward_terms.values()))

    def should_terminate_episode(self, physics):
        return self.outcome is not None

    def get_discount(self, physics):
        # Goal, collision, tip-over and stuck are true terminations; the step limit is a
        # truncation and keeps discount 1 (TorchRL/Gymnasium convention).
        return 0.0 if self.outcome in ("success", "collision", "tipped", "stuck") else 1.0

    # ---- sensing -------------------------------------------------------------
    def _cast_lidar(self) -> np.ndarray:
        model, data = self._model, self._data
        # Substeps run plain mj_step, which leaves poses one substep old: refresh them.
        mujoco.mj_kinematics(model, data)
        model.opt.disableflags &= ~_SENSOR_OFF
        if self.ray_culling:
            # A rangefinder tests every geom against every beam. Geoms whose bounding
            # sphere lies wholly beyond the range (planar distance is a lower bound
            # on the 3D one) cannot give a reading below max_range, so they are made
            # invisible to rays (alpha 0, no material) for this one sensor pass, and
            # their looks are put back straight after. Readings are unchanged: a hit
            # beyond the range and a miss both read max_range; a test checks it.
            offset, far = self._cull_offset, self._cull_far
            np.subtract(self._cull_xy, self._lidar_xy, out=offset)
            np.einsum("ij,ij->i", offset, offset, out=self._cull_dist_sq)
            np.greater(self._cull_dist_sq, self._cull_reach_sq, out=far)
            np.copyto(self._cull_matid, self._cull_matid_view)
            np.copyto(self._cull_alpha, self._cull_alpha_view)
            np.copyto(self._cull_matid_view, -1, where=far)
            np.copyto(self._cull_alpha_view, 0.0, where=far)
            try:
                mujoco.mj_sensorPos(model, data)
            finally:
                np.copyto(self._cull_matid_view, self._cull_matid)
                np.copyto(self._cull_alpha_view, self._cull_alpha)
        else:
            mujoco.mj_sensorPos(model, data)
        model.opt.disableflags |= _SENSOR_OFF
        raw = self._raw_scan
        # Broadphase for the per-substep collision check, from the noiseless scan:
        # every obstacle is a vertical prism taller than the scan plane, so if none
        # is within the robot's reach plus the largest closing distance of one
        # control step, no robot/obstacle contact can start before the next scan.
        hits = raw[raw >= 0]
        self._contact_check_needed = bool(hits.size) and float(hits.min()) < self._contact_check_range
        return self._scan_processor.scan(raw, self._noise_rng)

    def _update_observation(self):
        spec = self._spec
        scan = self._cast_lidar()
        r = self._chassis_xmat.tolist()  # row-major 3x3, as Python floats
        x, y, _ = self._chassis_xpos.tolist()
        yaw = math.atan2(r[3], r[0])
        self._pitch = math.asin(max(-1.0, min(1.0, -r[6])))
        self._roll = math.atan2(r[7], r[8])
        vx, vy, vz, wx, wy, wz = self._root_qvel.tolist()
        forward_speed = r[0] * vx + r[3] * vy + r[6] * vz
        yaw_rate = r[6] * wx + r[7] * wy + r[8] * wz  # body-frame angular velocity to world z
        self._forward_speed, self._yaw_rate = forward_speed, yaw_rate
        gx, gy = self._goal_xy
        dx, dy = gx - x, gy - y
        self._goal_distance = math.hypot(dx, dy)
        bearing = math.atan2(dy, dx) - yaw
        heading_error = math.atan2(math.sin(bearing), math.cos(bearing))
        state = np.empty(STATE_SIZE, np.float32)
        state[STATE_SECTORS] = self._scan_processor.sector_minima(scan)
        state[STATE_SECTORS] /= spec.lidar.max_range
        state[STATE_GOAL_DISTANCE:] = (min(self._goal_distance / self._diagonal, 1.0), heading_error / math.pi,
                     max(-1.0, min(1.0, forward_speed / spec.robot.max_linear_speed)),
                     max(-1.0, min(1.0, yaw_rate / spec.robot.max_angular_speed)))
        self._obs = {"state": state, "lidar": scan, "pose": np.array([x, y, yaw]), "goal": self._goal}
        if self._perception.shapes:
            self._obs.update(self._perception.observe(
                self._world, self._chassis_xpos, yaw, self._roll, self._pitch, (wx, wy, wz), self._wheel_qvel,
                scan=scan, prev_action=self._action))
