"""The robot's analytic mobility limits, from its MJCF and its spec.

World generation (the traversability map of the v2 tiers) and the physics tests
read these numbers, so the ground truth a planner sees and the behaviour MuJoCo
produces come from one derivation. The slope limits are quasi-static: the robot
is driven slowly on a plane, wheels rolling, casters frictionless. The step limit
adds the chassis' ground clearance and relies on the forward action's momentum to
get the frictionless front caster onto the step (see ``step_limit``).

``tests/test_terrain_physics.py`` checks each limit against MuJoCo on heightfield
ramps, steps and side slopes. The simulated thresholds quoted below were measured
with that setup (MuJoCo 4.0.1, the tiers' 0.01 s physics step).

Notation: m g the robot's weight; ``r`` the wheel radius; ``h`` the height of
the centre of mass above the axle; ``d`` the casters' distance ahead of and behind
the axle; ``b`` the wheelbase; ``mu`` the wheel/ground friction coefficient.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import mujoco
import numpy as np

from mjnav.resources import mjcf_path
from mjnav.sim import portable_math as pmath
from mjnav.sim.tiers import RobotSpec


@dataclass(frozen=True)
class RobotBody:
    """Mass properties read from ``assets/mjcf/diffdrive.xml``."""

    mass: float
    """Total mass, kg."""
    com_height: float
    """Height of the centre of mass above the wheel axle, m."""
    caster_distance: float
    """Distance of the casters ahead of and behind the axle, m."""
    wheel_torque: float
    """Torque limit of each wheel motor, N m."""
    underside_height: float = 0.0
    """Height of the chassis box's underside above the wheel axle, m (its front edge
    is the lowest part of the body ahead of the wheels, casters aside)."""


@functools.lru_cache(maxsize=1)
def robot_body() -> RobotBody:
    """The robot's mass properties, from its compiled MJCF (cached)."""
    model = mujoco.MjModel.from_xml_path(str(mjcf_path("diffdrive.xml")))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    chassis = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "chassis")
    caster = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "caster_front")
    actuator = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, "left_wheel")
    box = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "chassis")
    return RobotBody(
        mass=float(model.body_subtreemass[chassis]),
        com_height=float(data.subtree_com[chassis][2] - data.xpos[chassis][2]),
        caster_distance=float(abs(model.geom_pos[caster][0])),
        wheel_torque=float(model.actuator_forcerange[actuator][1]),
        underside_height=float(model.geom_pos[box][2] - model.geom_size[box][2]),
    )


def climbable_grade(mu: float, robot: RobotSpec = RobotSpec()) -> float:
    """Steepest slope (rad) the robot drives straight up at friction ``mu``.

    Up a slope of angle t the weight's downhill part m g sin t acts at height
    r + h above the contact and pitches the robot back onto its rear caster, which
    takes N_c = m g sin t (r + h) / d and leaves N_w = m g (cos t - k sin t) on the
    wheels, k = (r + h) / d. The wheels must push m g sin t <= mu N_w, so
    tan t <= mu / (1 + mu k); the motors (2 tau / r against m g sin t) are the
    tighter limit only when that force is smaller.

    Measured from rest on a heightfield ramp at the 1 m/s forward action, the
    grade where the robot stops gaining height: 22.2 deg at mu 0.5 (formula 22.0),
    36.0 at mu 1.2 (37.3), 44.0 at mu 2 (45.6). The wheel/caster load split matches
    the formula; the simulated wheels, slipping near the limit, chatter on the
    heightfield and deliver about 0.93 mu of traction, hence the 1-2 deg shortfall
    at high friction.
    """
    body = robot_body()
    k = (robot.wheel_radius + body.com_height) / body.caster_distance
    grade = pmath.arctan(mu / (1.0 + mu * k))
    motor = 2.0 * body.wheel_torque / robot.wheel_radius / (body.mass * 9.81)
    if motor < 1.0:
        grade = min(grade, pmath.arctan(motor / math.sqrt(1.0 - motor * motor)))  # asin, without libm
    return grade


def tip_angle(robot: RobotSpec = RobotSpec()) -> float:
    """Side-slope angle (rad) at which the robot, held from sliding, rolls over: the
    centre of mass passes above the downhill wheel's contact, tan t = (b / 2) / (r + h).

    65.4 deg for this robot; measured at rest on a side slope with mu 3, it holds
    at 65 deg and rolls over at 66."""
    body = robot_body()
    return pmath.arctan((robot.wheelbase / 2.0) / (robot.wheel_radius + body.com_height))


def slide_angle(mu: float) -> float:
    """Side-slope angle (rad) at which the robot slides sideways: tan t = mu (the
    casters, on the centre line, carry no load across the slope; the wheels carry
    it all). Measured at rest with mu 1.2: holds at 50 deg, slides at 51 (formula
    50.2)."""
    return pmath.arctan(float(mu))


def roll_limit(mu: float, robot: RobotSpec = RobotSpec()) -> float:
    """Steepest side slope (rad) the robot holds on: it slides or tips beyond it."""
    return min(tip_angle(robot), slide_angle(mu))


def traversable_slope(mu, robot: RobotSpec = RobotSpec()) -> np.ndarray:
    """Steepest slope (rad) the robot can drive in any direction at friction ``mu``
    (scalar or array): the lower of the climbing and the side-slope limits."""
    mu = np.asarray(mu, float)
    body = robot_body()
    k = (robot.wheel_radius + body.com_height) / body.caster_distance
    climb = pmath.arctan(mu / (1.0 + mu * k))
    return np.minimum(climb, np.minimum(pmath.arctan(mu), tip_angle(robot)))


def step_limit(mu, cell: float, robot: RobotSpec = RobotSpec()) -> np.ndarray:
    """Tallest height jump (m) between neighbouring heightfield points, ``cell`` apart,
    that the robot drives over at friction ``mu`` (scalar or array), approaching it
    at the forward action's speed.

    On the heightfield a step of height s is a one-cell ramp of angle a,
    tan a = s / cell. Three parts of the robot meet it:

    * The front caster, frictionless, comes first. Quasi-statically the wheels
      cannot push it up the face (lifting the nose past the casters' 2 mm clearance
      unloads the wheels), so it gets onto the step on the robot's momentum; at the
      1 m/s forward action it does so on every step the two bounds below allow
      (driven slowly, at 0.2 m/s, the robot stops at 2 cm steps).
    * The chassis box, whose underside is level with the axle (``underside_height``
      above it), r above the ground: a taller step meets the box's front face,
      which has friction and stops the robot. s <= r + underside_height.
    * The wheels then climb the face with the rear caster on the level ground and
      the front caster on the step. Quasi-statically only tan a <= mu is needed
      (the casters push only vertically), but the wheels strike the face at speed
      and bounce, and in MuJoCo that bound is crossed unreliably (at mu 0.8, 7 cm
      steps stop the robot on some approaches; cell mu is 8 cm). The climbing
      grade's tan t = mu / (1 + mu k), which also charges the rear caster with
      the pitch-back load, is used instead: s <= cell tan t.

    Measured with a 0.1 m cell, approaching square at 1 m/s from six offsets: every
    approach crosses 0.04 m at mu 0.3 (this formula: 0.026), 0.055 at mu 0.5 (0.040),
    0.065 at mu 0.8 (0.058), 0.075 at mu 1.2 (0.076), 0.08 at mu 2 (0.080); none
    crosses 0.07 at mu 0.5, 0.09 at mu 0.8 and 1.2, 0.095 at mu 2.
    """
    mu = np.asarray(mu, float)
    body = robot_body()
    k = (robot.wheel_radius + body.com_height) / body.caster_distance
    traction = cell * (mu / (1.0 + mu * k))
    return np.minimum(traction, robot.wheel_radius + body.underside_height)
