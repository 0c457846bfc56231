"""dm_control's modules, imported without GLFW's warning on a headless machine.

On its first import dm_control picks a rendering backend; with ``MUJOCO_GL`` unset and
no display it tries GLFW, which warns that DISPLAY is missing. Building and stepping an
environment renders nothing, so the Python API stays quiet (the CLI sets
``MUJOCO_GL=egl`` itself, and rendering code checks its backend when it renders).
Every mjnav module that uses dm_control imports it from here.
"""

from __future__ import annotations

import warnings

with warnings.catch_warnings():
    warnings.filterwarnings("ignore", module="glfw")
    from dm_control import composer, mjcf
    from dm_control.composer.observation import observable
    from dm_control.rl import control

__all__ = ["composer", "mjcf", "observable", "control"]
