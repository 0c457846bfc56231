"""``mjnav report --plot``: SR and SPL per tier and agent (or seed family) as bars
with their interval whiskers (95 % bootstrap over episodes; for ``--table seeds``
the 95 % t interval across seeds), drawn on matplotlib's Agg canvas (no global
backend is changed) in the format of the file's extension.

The path rules are the bench's (:func:`mjnav.eval.bench.check_plot_path`), so this
module loads the bench and what it imports: the command imports it only for
``--plot``."""

from __future__ import annotations

import io

import matplotlib
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from mjnav.errors import MjnavError
from mjnav.eval.bench import check_plot_path
from mjnav.io import write_bytes_atomic

PANELS = (("success_rate", "Success Rate (%)"), ("spl", "SPL"))
"""The two panels, (metric, title)."""


def _triple(value, interval) -> tuple:
    low, high = (None, None) if not interval else interval
    return (value, value if low is None else low, value if high is None else high)


def series(model: dict) -> tuple[list, list]:
    """(episode sets, [(label, privileged, {set: {metric: (value, low, high)}})]) of a
    model of :func:`mjnav.eval.report_markdown.build`."""
    sets, rows = [], {}

    def add(label, flag, episode_set, cell):
        if episode_set not in sets:
            sets.append(episode_set)
        rows.setdefault(label, (label, flag, {}))[2][episode_set] = cell

    if model["table"] == "tiers":
        for t in model["tiers"]:
            for r in t["rows"]:
                add(r["agent"], r["privileged"], t["episode_set"],
                    {k: _triple(r[k], r[f"{k}_ci95"]) for k, _ in PANELS})
    elif model["table"] == "leaderboard":
        for v in model["versions"]:
            for r in v["rows"]:
                for s, c in r["cells"].items():
                    add(r["agent"], r["privileged"], s, {k: _triple(c[k], c[f"{k}_ci95"]) for k, _ in PANELS})
    else:
        for v in model["versions"]:
            for f in v["families"]:
                for s, c in f["cells"].items():
                    add(f["family"], False, s, {k: _triple(c[k]["mean"], [c[k]["low"], c[k]["high"]])
                                                for k, _ in PANELS})
    ordered = [r for r in rows.values() if not r[1]] + [r for r in rows.values() if r[1]]
    return sets, ordered


def plot(model: dict, path, flag: str = "--plot"):
    """Write the bar chart of ``model`` to ``path``; returns the path written."""
    path = check_plot_path(path, flag)
    sets, rows = series(model)
    fig = Figure(figsize=(max(6.0, 1.2 * len(sets) * max(1, len(rows)) / 2), 7.5), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(2, 1, squeeze=False)[:, 0]
    x = np.arange(len(sets))
    width = 0.8 / max(1, len(rows))
    for ax, (key, title) in zip(axes, PANELS):
        for k, (label, flagged, cells) in enumerate(rows):
            values = np.array([cells[s][key] if s in cells else (np.nan,) * 3 for s in sets], float)
            err = np.vstack([values[:, 0] - values[:, 1], values[:, 2] - values[:, 0]])
            bars = ax.bar(x + (k - (len(rows) - 1) / 2) * width, values[:, 0], width, label=label,
                          yerr=np.nan_to_num(np.abs(err)), capsize=3, error_kw={"elinewidth": 1})
            if flagged:
                for bar in bars:
                    bar.set_hatch("//")  # a privileged reference ceiling, not a competitor
        ax.set_title(title)
        ax.set_xticks(x, sets)
        ax.set_ylim(0, 100 if key == "success_rate" else 1)
        ax.grid(axis="y", alpha=0.3)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", fontsize=8, ncols=min(6, max(1, len(rows))))
    whiskers = "95 % t interval across seeds" if model["table"] == "seeds" else "95 % bootstrap interval"
    fig.suptitle(f"mjnav report ({whiskers}; hatched: privileged)" if any(r[1] for r in rows)
                 else f"mjnav report ({whiskers})")
    buffer = io.BytesIO()
    fmt = path.suffix.lstrip(".").lower()
    try:  # the same model gives the same file: no date, fixed SVG ids
        with matplotlib.rc_context({"svg.hashsalt": "mjnav"}):
            fig.savefig(buffer, dpi=110, format=fmt, metadata={"Date": None} if fmt in ("svg", "pdf") else None)
    except Exception as e:  # e.g. a format whose writer is not installed
        raise MjnavError(f"cannot draw {flag} {str(path)!r}: {type(e).__name__}: {e}") from None
    return write_bytes_atomic(path, buffer.getvalue(), flag)
