"""MuJoCo against the robot's analytic mobility limits (``mjnav.sim.limits``).

Each test writes a heightfield (a ramp, a step, a side slope) into a tier's compiled
model, sets the wheel/ground friction, puts the robot on it and steps the physics
directly (no task logic), at the tier's own timestep: a grade just under the
climbable grade is climbed and one just over is not; a step just under
``step_limit`` is driven over and one over it is not; a side slope past the tip
angle rolls the robot over, and past the slide angle it slides, while slopes just
under either hold.

Margins: 3 deg on the slope limits (MuJoCo stops gaining height about 1.3 deg
under the climbable grade at mu 1.2; tip and slide agree within 1 deg). The step
limit is conservative (see its docstring), so the step just over it is 2-3 cm over.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from mjnav.envs.dm import make_env
from mjnav.sim import limits
from mjnav.sim.robot import twist_to_wheel_speeds
from mjnav.sim.tiers import RobotSpec

SLOPE_MARGIN = math.radians(3.0)
GROUND_CLEARANCE = 0.001
"""Gap (m) left under the wheels when the robot is placed on the terrain."""


class Scene:
    """One compiled tier model with an empty arena, for terrain experiments."""

    def __init__(self):
        # No reset: the compiled model is all the tests need, and no world is drawn.
        env = make_env("low", seed=0, n_static=0, n_moving=0, n_debris_patches=0, n_passages=0,
                       n_chicanes=0, terrain_amplitude=0.0)
        self.spec = env.task.spec
        self.physics = env.physics
        model = self.model = env.physics.model.ptr
        self.data = env.physics.data.ptr
        def name(kind, n):
            return mujoco.mj_name2id(model, kind, n)
        self.hfield = name(mujoco.mjtObj.mjOBJ_HFIELD, "terrain")
        self.terrain = name(mujoco.mjtObj.mjOBJ_GEOM, "terrain")
        self.wheels = [name(mujoco.mjtObj.mjOBJ_GEOM, f"robot/{w}_wheel") for w in ("left", "right")]
        self.chassis = name(mujoco.mjtObj.mjOBJ_BODY, "robot/chassis")
        self.qpos_adr = int(model.jnt_qposadr[np.flatnonzero(model.jnt_type == mujoco.mjtJoint.mjJNT_FREE)[0]])
        n, half = int(model.hfield_ncol[self.hfield]), float(model.hfield_size[self.hfield][0])
        assert model.hfield_nrow[self.hfield] == n
        self.axis = np.linspace(-half, half, n)
        """Grid coordinates along x (columns) and y (rows), m."""
        self.cell = float(self.axis[1] - self.axis[0])
        self.ground = 0.0

    def set_terrain(self, heights: np.ndarray, mu: float) -> None:
        """Heights (m, >= 0; rows along y) relative to the heightfield's base plane,
        and wheel/ground friction ``mu`` for both geoms (MuJoCo takes the larger)."""
        m, h, g = self.model, self.hfield, self.terrain
        top = max(float(heights.max()), 1e-3)
        adr = m.hfield_adr[h]
        m.hfield_data[adr:adr + heights.size] = (heights / top).ravel()
        m.hfield_size[h][2] = top
        # The collision bounds were compiled for the tier's height range: widen them.
        half, base, z = float(m.hfield_size[h][0]), float(m.hfield_size[h][3]), float(m.geom_pos[g][2])
        m.geom_aabb[g] = [0, 0, (top - base) / 2, half, half, (top + base) / 2]
        m.geom_rbound[g] = math.sqrt(2 * half * half + max(top, base) ** 2)
        world = range(m.body_bvhadr[0], m.body_bvhadr[0] + m.body_bvhnum[0])
        leaf = [i for i in world if m.bvh_nodeid[i] == g]
        assert len(leaf) == 1
        m.bvh_aabb[leaf[0]] = [m.geom_pos[g][0], m.geom_pos[g][1], z + (top - base) / 2, half, half,
                               (top + base) / 2]
        self.ground = z
        m.geom_friction[g, 0] = mu
        m.geom_friction[self.wheels, 0] = mu

    def place(self, axle, quat) -> None:
        """Put the robot at rest, axle centre at ``axle`` (m, above the base plane)."""
        mujoco.mj_resetData(self.model, self.data)
        a = self.qpos_adr
        self.data.qpos[a:a + 3] = [axle[0], axle[1], axle[2] + self.ground]
        self.data.qpos[a + 3:a + 7] = quat
        mujoco.mj_forward(self.model, self.data)

    def run(self, seconds: float, forward: bool):
        """Step with the wheels commanded to the forward action (or held still);
        return the chassis positions (relative to the base plane) and z axes."""
        if forward:
            self.data.ctrl[:] = twist_to_wheel_speeds(self.spec.actions.forward_speed, 0.0, self.spec.robot)
        else:
            self.data.ctrl[:] = 0.0
        pos, up = [], []
        for _ in range(round(seconds / self.model.opt.timestep)):
            mujoco.mj_step(self.model, self.data)
            pos.append(self.data.xpos[self.chassis] - [0.0, 0.0, self.ground])
            up.append(self.data.xmat[self.chassis].reshape(3, 3)[:, 2].copy())
        return np.array(pos), np.array(up)

    @property
    def wheel_radius(self) -> float:
        return self.spec.robot.wheel_radius


@pytest.fixture(scope="module")
def scene() -> Scene:
    return Scene()


def _pitched(angle: float) -> list[float]:
    """Quaternion of a nose-up pitch by ``angle`` (heading +x)."""
    return [math.cos(angle / 2), 0.0, -math.sin(angle / 2), 0.0]


def _rolled(angle: float) -> list[float]:
    """Quaternion of a roll raising the left (+y) side by ``angle`` (heading +x)."""
    return [math.cos(angle / 2), math.sin(angle / 2), 0.0, 0.0]


# ---- ramps ---------------------------------------------------------------------

RAMP_FOOT, RAMP_LENGTH, RAMP_START = -2.0, 1.2, 0.5
"""Ramp along +x: foot (m), length along x (m, then a plateau), and where the wheels
start on it (m along x from the foot)."""


def _drive_up_ramp(scene: Scene, grade: float, mu: float, seconds: float):
    x = scene.axis
    heights = np.clip(x - RAMP_FOOT, 0.0, RAMP_LENGTH) * math.tan(grade)
    scene.set_terrain(np.tile(heights, (len(x), 1)), mu)
    contact = np.array([RAMP_FOOT + RAMP_START, 0.03, RAMP_START * math.tan(grade)])
    normal = np.array([-math.sin(grade), 0.0, math.cos(grade)])
    scene.place(contact + (scene.wheel_radius + GROUND_CLEARANCE) * normal, _pitched(grade))
    start = scene.data.xpos[scene.chassis][2] - scene.ground
    pos, _ = scene.run(seconds, forward=True)
    return start, RAMP_LENGTH * math.tan(grade), pos


@pytest.mark.parametrize("mu", [1.2, 0.5])
def test_ramp_under_the_climbable_grade_is_climbed(scene, mu):
    grade = limits.climbable_grade(mu) - SLOPE_MARGIN
    _, top, pos = _drive_up_ramp(scene, grade, mu, seconds=5.0)
    # On the plateau: past the ramp's crest, the axle a wheel radius above it.
    assert pos[-1, 0] > RAMP_FOOT + RAMP_LENGTH + 0.1, pos[-1]
    assert pos[-1, 2] == pytest.approx(top + scene.wheel_radius, abs=0.03)


@pytest.mark.parametrize("mu", [1.2, 0.5])
def test_ramp_over_the_climbable_grade_is_not_climbed(scene, mu):
    grade = limits.climbable_grade(mu) + SLOPE_MARGIN
    start, _, pos = _drive_up_ramp(scene, grade, mu, seconds=3.0)
    assert pos[:, 2].max() < start + 0.02, "gained height on a grade over the limit"
    assert pos[-1, 2] < start - 0.05, "did not slide back"


# ---- steps ---------------------------------------------------------------------

STEP_AT = 0.0
"""x (m) of the step's foot; the heightfield raises it over one cell."""


def _drive_at_step(scene: Scene, height: float, mu: float):
    x = scene.axis
    heights = np.clip((x - STEP_AT) / scene.cell, 0.0, 1.0) * height
    scene.set_terrain(np.tile(heights, (len(x), 1)), mu)
    # From rest on the level ground 0.6 m short of the step (the front caster 0.4 m),
    # off the grid lines; the robot is at the forward speed well before the step.
    scene.place([STEP_AT - 0.6, 0.03, scene.wheel_radius + GROUND_CLEARANCE], [1.0, 0.0, 0.0, 0.0])
    pos, _ = scene.run(3.0, forward=True)
    return pos


# (mu, how far under the limit, how far over it), m. At mu 2 the chassis clearance binds.
STEP_CASES = [(1.2, 0.01, 0.02), (0.5, 0.01, 0.03), (2.0, 0.01, 0.02)]


@pytest.mark.parametrize("mu,under,over", STEP_CASES)
def test_step_under_the_limit_is_driven_over(scene, mu, under, over):
    height = float(limits.step_limit(mu, scene.cell)) - under
    pos = _drive_at_step(scene, height, mu)
    assert pos[-1, 0] > STEP_AT + 0.5, pos[-1]
    assert pos[-1, 2] == pytest.approx(height + scene.wheel_radius, abs=0.02)


@pytest.mark.parametrize("mu,under,over", STEP_CASES)
def test_step_over_the_limit_stops_the_robot(scene, mu, under, over):
    height = float(limits.step_limit(mu, scene.cell)) + over
    pos = _drive_at_step(scene, height, mu)
    assert pos[:, 0].max() < STEP_AT + scene.cell, "the wheels got onto the step"
    assert pos[-1, 2] < scene.wheel_radius + height / 2, "ended up on the step"


def test_step_limit_is_capped_by_the_chassis_clearance():
    cap = RobotSpec().wheel_radius + limits.robot_body().underside_height
    assert float(limits.step_limit(5.0, 0.1)) == pytest.approx(cap)
    assert float(limits.step_limit(0.5, 0.1)) < cap
    assert np.asarray(limits.step_limit(np.array([0.5, 5.0]), 0.1)).shape == (2,)


# ---- side slopes ---------------------------------------------------------------


def _rest_on_side_slope(scene: Scene, angle: float, mu: float, seconds: float = 2.0):
    """The robot at rest across a slope rising towards +y, heading along the contour
    (+x), wheels held; returns the chassis' tilt off the slope normal (deg, over time)
    and its displacement down the slope (m, over time)."""
    y = scene.axis
    heights = np.clip(y + 2.0, 0.0, 4.0) * math.tan(angle)
    scene.set_terrain(np.tile(heights[:, None], (1, len(y))), mu)
    normal = np.array([0.0, -math.sin(angle), math.cos(angle)])
    contact = np.array([0.03, 0.03, 2.03 * math.tan(angle)])
    scene.place(contact + (scene.wheel_radius + GROUND_CLEARANCE) * normal, _rolled(angle))
    start = scene.data.xpos[scene.chassis] - [0.0, 0.0, scene.ground]
    pos, up = scene.run(seconds, forward=False)
    tilt = np.degrees(np.arccos(np.clip(up @ normal, -1.0, 1.0)))
    downhill = np.array([0.0, -math.cos(angle), -math.sin(angle)])
    return tilt, (pos - start) @ downhill


def test_roll_limit_is_tip_at_high_friction_and_slide_at_ordinary():
    assert limits.roll_limit(3.0) == limits.tip_angle() < limits.slide_angle(3.0) - SLOPE_MARGIN
    assert limits.roll_limit(1.2) == limits.slide_angle(1.2) < limits.tip_angle() - SLOPE_MARGIN


def test_side_slope_under_the_tip_angle_holds(scene):
    tilt, slid = _rest_on_side_slope(scene, limits.tip_angle() - SLOPE_MARGIN, mu=3.0)
    assert tilt.max() < 5.0
    assert abs(slid[-1]) < 0.02


def test_side_slope_over_the_tip_angle_rolls_the_robot_over(scene):
    # mu 3 holds the wheels up to 71.6 deg, beyond this slope: it tips, not slides.
    tilt, _ = _rest_on_side_slope(scene, limits.tip_angle() + SLOPE_MARGIN, mu=3.0)
    assert tilt.max() > 60.0


def test_side_slope_under_the_slide_angle_holds(scene):
    tilt, slid = _rest_on_side_slope(scene, limits.slide_angle(1.2) - SLOPE_MARGIN, mu=1.2)
    assert tilt.max() < 5.0
    assert abs(slid[-1]) < 0.02


def test_side_slope_over_the_slide_angle_slides(scene):
    tilt, slid = _rest_on_side_slope(scene, limits.slide_angle(1.2) + SLOPE_MARGIN, mu=1.2, seconds=1.0)
    # Slides down the slope, upright (it is far from the tip angle).
    assert slid[-1] > 0.15
    assert tilt.max() < 10.0
