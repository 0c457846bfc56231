"""mjnav: a MuJoCo benchmark for learning-based navigation of wheeled robots.

``mjnav.TIERS`` holds the frozen tier specs; ``mjnav.make_env`` builds a dm_env
composer environment for one tier.
"""

from mjnav.env import make_env
from mjnav.errors import MjnavError
from mjnav.tiers import TIERS, TierSpec, get_tier

__version__ = "0.1.0"
__all__ = ["TIERS", "TierSpec", "MjnavError", "get_tier", "make_env", "__version__"]
