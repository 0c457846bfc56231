"""A composer Environment whose physics checks for divergence once per control step.

dm_control's ``Physics.step`` wraps every ``mj_step`` in a context manager that
compares MuJoCo's warning counters before and after (about 10 us per substep on
these machines, ~40% of a 23 us physics step). ``NavPhysics`` runs plain
``mj_step`` and makes the same comparison across each control step's substeps,
raising the same ``PhysicsError`` inside composer's error handling.
"""

from __future__ import annotations

import threading

import mujoco
import numpy as np

from mjnav.errors import MjnavError
from mjnav.sim.dm_control_quiet import composer, control, mjcf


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
    """composer.Environment that builds :class:`NavPhysics` for its task, refuses to be
    stepped after ``close()``, and refuses two threads stepping it at once (MuJoCo's
    data is not thread-safe: concurrent ``mj_step`` calls corrupt it or crash the
    interpreter)."""

    _closed = False

    def _guarded(self, what: str, call, *args):
        if self._closed:
            raise MjnavError(f"cannot {what} a closed environment; make a new one")
        lock = self.__dict__.setdefault("_in_use", threading.RLock())  # the same thread may nest (step resets)
        if not lock.acquire(blocking=False):
            raise MjnavError(f"cannot {what} the environment: another thread is stepping or resetting it right now; "
                             "MuJoCo's data is not thread-safe, so give each thread its own environment")
        try:
            return call(*args)
        finally:
            lock.release()

    def reset(self):  # noqa: D102
        timestep = self._guarded("reset", super().reset)
        warnings = self.physics.data.warning
        full = [name for name in ("mjWARN_CONTACTFULL", "mjWARN_CNSTRFULL")
                if warnings[int(getattr(mujoco.mjtWarning, name))].number > 0]
        if full:  # the physics state is invalid from the first step: refuse the world
            raise MjnavError(f"this world does not fit MuJoCo's memory ({', '.join(full)}: "
                             f"{self.physics.data.ncon} contacts at the start); use fewer obstacles or a smaller arena")
        return timestep

    def step(self, action):  # noqa: D102
        return self._guarded("step", super().step, action)

    def close(self):
        """Release the simulator; closing twice is harmless, stepping afterwards an MjnavError."""
        if not self._closed:
            self._guarded("close", super().close)
            self._closed = True

    def _recompile_physics(self):
        physics = getattr(self, "_physics", None)
        if physics:
            physics.free()
        self._physics = NavPhysics.from_mjcf_model(self._task.root_entity.mjcf_model)
        self._physics.check_every = self._task.physics_steps_per_control_step
        self._physics._reset_check()
