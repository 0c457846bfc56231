"""The task's interface in one place: action indices, the 12-value state layout,
reward term and outcome names.

Everything that reads an action, the state vector or a reward term (the composer
task, the TorchRL and Gymnasium front-ends, the agents, the episode records)
takes these names from here.
"""

from __future__ import annotations

import numpy as np

from mjnav.errors import MjnavError
from mjnav.sim.lidar import N_SECTORS

FORWARD, LEFT, RIGHT, STOP = 0, 1, 2, 3
"""The paper's four discrete actions (Sec. 3); their twists live in ``ActionSpec``."""
ACTION_NAMES = ("forward", "left", "right", "stop")
"""Action names by index."""
N_ACTIONS = len(ACTION_NAMES)
"""Size of the discrete action space."""

STATE_SIZE = N_SECTORS + 4
"""The paper's state (Sec. 3): 8 LiDAR sector minima, goal distance, heading error,
forward speed, yaw rate."""
STATE_SECTORS = slice(0, N_SECTORS)
"""``state[STATE_SECTORS]``: LiDAR sector minima / max range (sector k at 45k deg CCW from ahead)."""
STATE_GOAL_DISTANCE = N_SECTORS
"""``state[8]``: goal distance / arena diagonal, clipped to 1."""
STATE_HEADING_ERROR = N_SECTORS + 1
"""``state[9]``: heading error to the goal / pi, in [-1, 1] (+ = goal to the left)."""
STATE_FORWARD_SPEED = N_SECTORS + 2
"""``state[10]``: forward speed / the robot's maximum linear speed."""
STATE_YAW_RATE = N_SECTORS + 3
"""``state[11]``: yaw rate / the robot's maximum angular speed."""

REWARD_TERMS = ("goal", "collision", "tipover", "stuck", "time", "progress", "turn_reversal")
"""Names of the reward terms (paper Eq. 1); they sum to the step's reward."""
OUTCOMES = ("success", "collision", "tipped", "stuck", "timeout")
"""How an episode ends (``diverged`` is added when MuJoCo reports an invalid state).
``stuck`` (no progress for the tier's ``stuck_time_s``) occurs on the v2 tiers only."""
OUTCOME_FLAGS = ("success", "collision", "tipped", "stuck")
"""Outcomes that terminate an episode (discount 0); a timeout truncates it."""


def parse_action(action) -> int:
    """The action index of a Python or numpy integer, or an integer array/tensor of shape
    (); booleans, floats (even 2.0), NaN, other shapes and types raise MjnavError."""
    a = None
    if isinstance(action, (int, np.integer)) and not isinstance(action, bool):
        a = int(action)
    elif getattr(action, "shape", None) == () and not isinstance(action, np.bool_):
        try:
            array = np.asarray(action)
        except (TypeError, ValueError, RuntimeError):  # e.g. a tensor on a GPU
            array = None
        if array is not None and array.dtype.kind in "iu":
            a = int(array)
    if a is None or not 0 <= a < N_ACTIONS:
        raise MjnavError(f"action must be an integer in 0..{N_ACTIONS - 1} "
                         f"({', '.join(ACTION_NAMES)}), got {action!r} ({type(action).__name__})")
    return a
