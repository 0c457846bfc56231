"""Per-episode physics statistics and the no-progress (stuck) check of the navigation task.

Kept apart from the task so that each quantity's definition sits in one small class:

* ``max_roll_deg``, ``max_pitch_deg``: the largest |roll| and |pitch| at a control step;
* ``wheel_slip``: the mean, over control steps and both wheels, of |tyre rim speed -
  ground speed of the wheel centre along the heading| (v -/+ w b / 2 from the chassis
  twist), m/s;
* ``energy_j``: the sum over physics steps of |torque x wheel speed| dt for both motors, J;
* stuck: the robot has stayed within ``stuck_distance`` of one point for the whole
  window (wedged, high-centred, spinning its wheels or dithering on the spot).
"""

from __future__ import annotations

import math

from mjnav.sim.tiers import TierSpec


class EpisodeStats:
    """Accumulates one episode's physics statistics; the task feeds it every step."""

    def __init__(self, spec: TierSpec):
        self._radius = spec.robot.wheel_radius
        self._half_track = spec.robot.wheelbase / 2
        self._dt = spec.physics_dt
        self._stuck_distance = spec.stuck_distance
        # Window in control steps; 0 turns the check off (v1 tiers).
        self._stuck_steps = int(round(spec.stuck_time_s / spec.control_dt)) if spec.stuck_time_s > 0 else 0
        self.reset(0.0, 0.0)

    def reset(self, x: float, y: float) -> None:
        """Start an episode with the robot at (x, y)."""
        self._max_roll = self._max_pitch = 0.0
        self._slip_sum = 0.0
        self._energy = 0.0
        self._steps = 0
        # Where the robot last left a disc of stuck_distance, and at which step.
        self._anchor = (float(x), float(y))
        self._anchor_step = 0

    def substep(self, motor_force, wheel_speed) -> None:
        """Add one physics step's motor energy (both wheels' torque and speed)."""
        f0, f1 = motor_force.tolist()
        w0, w1 = wheel_speed.tolist()
        self._energy += (abs(f0 * w0) + abs(f1 * w1)) * self._dt

    def step(self, x: float, y: float, roll: float, pitch: float, forward_speed: float, yaw_rate: float,
             wheel_speed) -> bool:
        """Add one control step; returns whether the robot is now stuck."""
        self._steps += 1
        self._max_roll = max(self._max_roll, abs(roll))
        self._max_pitch = max(self._max_pitch, abs(pitch))
        wl, wr = wheel_speed.tolist()
        r, half, v, w = self._radius, self._half_track, forward_speed, yaw_rate
        self._slip_sum += 0.5 * (abs(wl * r - (v - w * half)) + abs(wr * r - (v + w * half)))
        if not self._stuck_steps:
            return False
        x0, y0 = self._anchor
        if math.hypot(x - x0, y - y0) >= self._stuck_distance:
            self._anchor = (float(x), float(y))
            self._anchor_step = self._steps
        return self._steps - self._anchor_step >= self._stuck_steps

    @property
    def still_steps(self) -> int:
        """Control steps since the robot last left a disc of ``stuck_distance`` (the clock of
        the stuck check: the episode ends stuck when it reaches the window); 0 where the
        check is off (v1 tiers)."""
        return self._steps - self._anchor_step if self._stuck_steps else 0

    def as_dict(self) -> dict:
        """The statistics so far (see the module docstring)."""
        return {"max_roll_deg": math.degrees(self._max_roll), "max_pitch_deg": math.degrees(self._max_pitch),
                "wheel_slip": self._slip_sum / max(self._steps, 1), "energy_j": self._energy}
