"""The differential-drive robot entity and its LiDAR rangefinders."""

from __future__ import annotations

import math

import numpy as np

from mjnav.resources import mjcf_path
from mjnav.sim.dm_control_quiet import composer, mjcf
from mjnav.sim.geometry import beam_angles
from mjnav.sim.tiers import LidarSpec, RobotSpec


def twist_to_wheel_speeds(v: float, w: float, robot: RobotSpec) -> tuple[float, float]:
    """Differential-drive inverse kinematics: body twist (v m/s, w rad/s) to
    (left, right) wheel angular speeds in rad/s, after clipping to the robot's limits."""
    v = float(np.clip(v, -robot.max_linear_speed, robot.max_linear_speed))
    w = float(np.clip(w, -robot.max_angular_speed, robot.max_angular_speed))
    half = robot.wheelbase / 2.0
    return (v - w * half) / robot.wheel_radius, (v + w * half) / robot.wheel_radius


class DiffDriveRobot(composer.Entity):
    """Loads ``assets/mjcf/diffdrive.xml`` and adds one rangefinder per LiDAR beam.

    The beams are site rangefinders on the chassis: real MuJoCo rays, cut off at the
    LiDAR range. Sensors stay disabled during physics substeps and the task evaluates
    them once per control step (see ``mjnav.tasks.navigation``).
    """

    def _build(self, robot: RobotSpec, lidar: LidarSpec, name: str = "robot"):
        self._mjcf_root = mjcf.from_path(str(mjcf_path("diffdrive.xml")))
        self._mjcf_root.model = name
        chassis = self._mjcf_root.find("body", "chassis")
        self._chassis = chassis
        self._rangefinders = []
        for i, angle in enumerate(beam_angles(lidar.beams)):
            site = chassis.add("site", name=f"beam_{i:03d}", pos=[0, 0, lidar.mount_height],
                               zaxis=[math.cos(angle), math.sin(angle), 0.0], size=[0.005], group=5)
            self._rangefinders.append(
                self._mjcf_root.sensor.add("rangefinder", name=f"beam_{i:03d}", site=site,
                                           cutoff=lidar.max_range))
        self._wheel_joints = [self._mjcf_root.find("joint", "left_wheel"),
                              self._mjcf_root.find("joint", "right_wheel")]
        self._actuators = [self._mjcf_root.find("actuator", "left_wheel"),
                           self._mjcf_root.find("actuator", "right_wheel")]
        self._wheel_geoms = [self._mjcf_root.find("geom", "left_wheel"),
                             self._mjcf_root.find("geom", "right_wheel")]

    @property
    def mjcf_model(self):
        """The robot's MJCF root."""
        return self._mjcf_root

    @property
    def chassis(self):
        """The chassis body element."""
        return self._chassis

    @property
    def rangefinders(self):
        """One rangefinder sensor element per beam, in beam order."""
        return self._rangefinders

    @property
    def wheel_joints(self):
        """(left, right) wheel hinge joints."""
        return self._wheel_joints

    @property
    def wheel_geoms(self):
        """(left, right) wheel collision geoms (their friction is the tyre's)."""
        return self._wheel_geoms

    @property
    def actuators(self):
        """(left, right) wheel velocity actuators."""
        return self._actuators
