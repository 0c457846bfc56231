"""mjnav: a MuJoCo benchmark for learning-based navigation of wheeled robots.

``mjnav.TIERS`` holds the frozen tier specs; ``mjnav.make_env`` builds a dm_env
composer environment for one tier (:mod:`mjnav.envs.dm`); ``mjnav.make_torchrl_env``
a TorchRL one (:mod:`mjnav.envs.torchrl_env`).

The two factories are imported on first use, for two measured reasons: importing
mujoco and dm_control reads ``MUJOCO_GL`` once, so the ``mjnav`` command must be
able to set it after ``import mjnav`` and before the simulation loads; and torchrl
costs about 2.3 s to import on the 2-core dev machine, which a dm_env user should
not pay.
"""

import importlib

from mjnav.errors import MjnavError
from mjnav.sim.tiers import TIERS, TierSpec, get_tier

__version__ = "0.1.0"
__all__ = ["TIERS", "TierSpec", "MjnavError", "get_tier", "make_env", "make_torchrl_env", "__version__"]

_LAZY = {"make_env": "mjnav.envs.dm", "make_torchrl_env": "mjnav.envs.torchrl_env"}


def __getattr__(name):
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'mjnav' has no attribute {name!r}")
