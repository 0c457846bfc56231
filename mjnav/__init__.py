"""mjnav: a MuJoCo benchmark for learning-based navigation of wheeled robots.

``mjnav.TIERS`` holds the frozen tier specs; ``mjnav.make_env`` builds a dm_env
composer environment for one tier; ``mjnav.make_torchrl_env`` a TorchRL one
(imported on first use, so ``import mjnav`` does not load torchrl).
"""

from mjnav.envs.dm import make_env
from mjnav.errors import MjnavError
from mjnav.sim.tiers import TIERS, TierSpec, get_tier

__version__ = "0.1.0"
__all__ = ["TIERS", "TierSpec", "MjnavError", "get_tier", "make_env", "make_torchrl_env", "__version__"]


def __getattr__(name):
    if name == "make_torchrl_env":
        from mjnav.envs.torchrl_env import make_torchrl_env
        return make_torchrl_env
    raise AttributeError(f"module 'mjnav' has no attribute {name!r}")
