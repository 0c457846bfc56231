"""The views and frame sizes of mjnav's videos, with nothing loaded.

``mjnav render --help`` and ``mjnav bench --help`` show them without loading mujoco;
:mod:`mjnav.tools.scene`, which draws the views, re-exports them.
"""

VIEWS = ("chase", "top", "both")
"""``chase``: behind the robot; ``top``: the whole arena from above; ``both``: side by side."""
DEFAULT_WIDTH = 320
"""Default width of one view in pixels; ``both`` puts two views side by side."""
DEFAULT_HEIGHT = 240
"""Default height of a view in pixels."""
