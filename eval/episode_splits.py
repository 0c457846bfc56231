"""Where the episode sets live and their splits, with nothing heavy loaded.

``mjnav episodes --help`` shows these defaults without generating a world (no numpy,
no simulator); :mod:`mjnav.eval.episodes` re-exports them.
"""

from __future__ import annotations

import pathlib

from mjnav.seeds import BENCHMARK_SEED_BASE, VALIDATION_SEED_BASE

EPISODES_DIR = pathlib.Path(__file__).resolve().parent / "episode_sets"
"""Where the published sets live."""
DEFAULT_EPISODES = 100
"""Episodes per held-out set (issue: 'default 100')."""
SPLITS = {"test": (BENCHMARK_SEED_BASE, DEFAULT_EPISODES, ""),
          "validation": (VALIDATION_SEED_BASE, 50, ".validation")}
"""Split name -> (seed base, default episodes, file-name suffix)."""
