"""A composer Environment whose physics checks for divergence once per control step.

dm_control's ``Physics.step`` wraps every ``mj_step`` in a context manager that
compares MuJoCo's warning counters before and after (about 10 us per substep on
these machines, ~40% of a 23 us physics step). ``NavPhysics`` runs plain
``mj_step`` and makes the same comparison across each control step's substeps,
raising the same ``PhysicsError`` inside composer's error handling.
"""

from __future__ import annotations

import mujoco
import numpy as np
from dm_control import composer, mjcf
from dm_control.rl import control


class NavPhysics(mjcf.Physics):
    """``mjcf.Physics`` with the invalid-state check batched over ``check_every`` steps."""

    check_every = 1

    def _reset_check(self):
        self._steps_since_check = 0
        self._raw = (self.model.ptr, self.data.ptr)

    def reset(self, *args, **kwargs):
        super().reset(*args, **kwargs)
        self._reset_check()

    def step(self, nstep: int = 1) -> None:
        if self._steps_since_check == 0:
            np.copyto(self._warnings_before, self._warnings)
        mujoco.mj_step(*self._raw, nstep)
        self._steps_since_check += 1
        if self._steps_since_check >= self.check_every:
            self._steps_since_check = 0
            np.greater(self._warnings, self._warnings_before, out=self._new_warnings)
            if self._new_warnings.any():
                names = np.compress(self._new_warnings, list(mujoco.mjtWarning.__members__))
                raise control.PhysicsError(f"physics state is invalid: {', '.join(names)}")


class NavEnvironment(composer.Environment):
    """composer.Environment that builds :class:`NavPhysics` for its task."""

    def _recompile_physics(self):
        physics = getattr(self, "_physics", None)
        if physics:
            physics.free()
        self._physics = NavPhysics.from_mjcf_model(self._task.root_entity.mjcf_model)
        self._physics.check_every = self._task.physics_steps_per_control_step
        self._physics._reset_check()
