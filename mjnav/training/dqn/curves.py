"""The training curve ``curve.png``: episode returns with their moving average
(paper Fig. 3) and validation SR/SPL per tier underneath.

Drawn on matplotlib's Agg canvas directly (as :func:`mjnav.eval.bench.plot_results`
does), so no global backend is changed.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from mjnav.io import write_bytes_atomic

TIER_COLORS = {"low": "tab:green", "medium": "tab:orange", "high": "tab:red"}
"""Line colour of each tier's validation results."""


def moving_average(values, window: int = 100) -> np.ndarray:
    """Trailing mean over up to ``window`` values at each index."""
    values = np.asarray(values, dtype=float)
    if values.size == 0:
        return values
    csum = np.concatenate([[0.0], np.cumsum(values)])
    idx = np.arange(1, values.size + 1)
    lo = np.maximum(0, idx - window)
    return (csum[idx] - csum[lo]) / (idx - lo)


def plot_curve(history: dict, path: "str | Path", title: str = "") -> Path:
    """Plot a run's ``history`` (``returns``, ``validation``) to the PNG ``path``, atomically."""
    returns = history["returns"]
    fig = Figure(figsize=(9, 7))
    FigureCanvasAgg(fig)
    top, bottom = fig.subplots(2, 1, sharex=True, gridspec_kw={"height_ratios": [2, 1]})
    episodes = np.arange(1, len(returns) + 1)
    top.plot(episodes, returns, lw=0.5, alpha=0.4, color="tab:blue", label="episode return")
    top.plot(episodes, moving_average(returns), lw=2, color="tab:blue", label="moving average (100)")
    top.set_ylabel("return")
    top.legend(loc="lower right")
    top.set_title(title or "DQN training")
    top.grid(alpha=0.3)
    validation = history.get("validation", [])
    tiers = sorted({t for v in validation for t in v["tiers"]})
    for tier in tiers:
        rounds = [v for v in validation if tier in v["tiers"]]
        xs = [v["episode"] for v in rounds]
        color = TIER_COLORS.get(tier)
        bottom.plot(xs, [v["tiers"][tier][0] for v in rounds], "-o", ms=3, color=color, label=f"{tier} SR")
        bottom.plot(xs, [v["tiers"][tier][1] for v in rounds], "--s", ms=3, color=color, label=f"{tier} SPL")
    bottom.set_ylim(-0.05, 1.05)
    bottom.set_xlabel("episode")
    bottom.set_ylabel("validation")
    bottom.grid(alpha=0.3)
    if tiers:
        bottom.legend(loc="upper left", ncol=3, fontsize=8)
    fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, dpi=100, format="png")
    return write_bytes_atomic(path, buffer.getvalue())
