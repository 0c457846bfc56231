"""The bench runner: agents x held-out episodes -> records, metrics, tables, plots.

Episodes are independent: each one regenerates its world from its seed and every
agent resets per episode, so the results do not depend on which process ran
which episode. With ``workers > 1`` the episodes of each tier are dealt out
round-robin in chunks to worker processes, or to Ray tasks (each builds one
environment per tier); records are put back in set order, so the output equals
that of ``workers=1``."""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import pathlib
import shutil
import sys
import time
from typing import Optional, Sequence

import matplotlib
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator
from tqdm import tqdm

from mjnav import __version__, provenance
from mjnav.agents.registry import PRIVILEGED_NOTES, display_name, is_privileged
from mjnav.errors import MjnavError
from mjnav.eval import ray_backend
from mjnav.eval.bench_pool import run_chunk, run_pool
from mjnav.eval.episodes import load_episode_set
from mjnav.eval.metrics import aggregate
from mjnav.eval.records import EpisodeRecord
from mjnav.eval.rollout import DEFAULT_AGENT_STEP_TIMEOUT_S, check_step_timeout, load_agent_guarded  # noqa: F401
from mjnav.io import check_output_path, write_bytes_atomic

PLOT_FORMATS = tuple(sorted(FigureCanvasAgg.get_supported_filetypes()))
"""File extensions ``--plot`` accepts: the formats matplotlib can save (png, pdf, svg, ...)."""
TABLE_COLUMNS = ("Algorithm", "Success Rate (%)", "SPL", "Collision Count", "Navigation Time (s)",
                 "Timeouts", "Tip-overs", "Stuck", "Max Roll (deg)", "Max Pitch (deg)", "Wheel Slip (m/s)",
                 "Energy (J)")
"""Columns of the results table: the paper's Table 2, plus the other failure counts
(episodes) and the means over episodes of each episode's max |roll|, max |pitch|,
mean wheel slip and motor energy."""
PHYSICS_COLUMNS = (("mean_max_roll_deg", "{:.1f}"), ("mean_max_pitch_deg", "{:.1f}"),
                   ("mean_wheel_slip_m_s", "{:.3f}"), ("mean_energy_j", "{:.0f}"))
"""Aggregate keys and formats of the table's physics columns, in column order."""
BACKENDS = ("process", "ray")
"""Where the bench's chunks run: a local process pool, or Ray tasks (the ``ray`` extra)."""


def check_agent_names(agents: Sequence[str]) -> list[str]:
    """The agent names as a list; MjnavError when one is listed twice (each agent is
    evaluated once, and its results are keyed by its name)."""
    agents = list(agents)
    repeated = sorted({a for a in agents if agents.count(a) > 1})
    if repeated:
        raise MjnavError(f"agent {', '.join(map(repr, repeated))} is listed more than once; "
                         "list each agent once (duplicates are rejected, not merged)")
    return agents


def default_workers() -> int:
    """One worker per core this process may run on (its CPU affinity, where the OS has one)."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def run_bench(tiers: Sequence[str], agents: Sequence[str], episodes: int | None = None, workers: int | None = 1,
              progress: bool = True, agent_step_timeout: Optional[float] = DEFAULT_AGENT_STEP_TIMEOUT_S,
              backend: str = "process", address: Optional[str] = None) -> dict:
    """Evaluate ``agents`` (shipped names or ``module:factory`` plug-ins) on the held-out
    sets of ``tiers``: ``episodes`` of each (default all), a tqdm bar on stderr if
    ``progress``, an agent call failing past ``agent_step_timeout`` s (None: no limit).

    ``backend``: ``process``, a pool of ``workers`` local processes (at most one per core
    and per episode of the largest set; one chunk per tier runs in this process), or
    ``ray``, Ray tasks (:mod:`mjnav.eval.ray_backend`) on a local runtime of ``workers``
    CPUs or on the cluster at ``address``. ``workers`` None: one per core
    (:func:`default_workers`), or per CPU of the cluster.

    Returns :func:`results_document`'s, the same for any backend and worker count but its
    ``workers`` and ``wall_time_s``. A failing, exiting or hanging agent: one MjnavError."""
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise MjnavError(f"workers must be a positive integer, got {workers!r}")
    if backend not in BACKENDS:
        raise MjnavError(f"unknown bench backend {backend!r}; use one of {', '.join(BACKENDS)}")
    if address is not None and backend != "ray":
        raise MjnavError("--address (a Ray cluster) needs --backend ray")
    if not agents:
        raise MjnavError("no agents to evaluate")
    agents = check_agent_names(agents)
    agent_step_timeout = check_step_timeout(agent_step_timeout)
    sets = {tier: load_episode_set(tier, episodes, verify=False) for tier in tiers}
    total = sum(len(s) for s in sets.values()) * len(agents)
    started = time.time()
    with (ray_backend.runtime(None if address else workers or default_workers(), address)
          if backend == "ray" else contextlib.nullcontext(default_workers())) as cpus:
        workers = workers or cpus
        # More processes than cores or than episodes in a set only cost start-up: the pool
        # is capped at both (the document says what it ran with).
        workers = min(workers, max(len(s) for s in sets.values()), cpus if backend == "process" else workers)
        chunks = [(tier, list(range(k, len(s), min(workers, len(s)))))
                  for tier, s in sets.items() for k in range(min(workers, len(s)))]
        jobs = [dict(tier=tier, episode_set=sets[tier].subset(idx), agents=agents,
                    agent_step_timeout=agent_step_timeout)
                for tier, idx in chunks]
        bar = tqdm(total=total, desc="mjnav bench", unit="ep", file=sys.stderr) if progress else None
        try:
            if backend == "ray":  # the bar advances as each task ends
                results = ray_backend.run_tasks(run_chunk, jobs, None if bar is None else lambda r: bar.update(len(r)))
            elif len(chunks) == len(sets):  # one chunk per tier: no process to start
                results = [run_chunk(**job, on_episode=None if bar is None else bar.update) for job in jobs]
            else:
                results = run_pool(jobs, workers, bar)
        finally:
            if bar is not None:
                bar.close()
    records = _reorder(chunks, results, sets, agents)
    return results_document(records, sets, agents, workers=workers, wall_time_s=time.time() - started)


def _reorder(chunks, results, sets, agents) -> list[dict]:
    """Records in (tier, agent, set index) order, whatever chunk ran them."""
    by_key = {(tier, agent, i): chunk_records[a * len(idx) + j]  # a chunk's records are in (agent, episode) order
              for (tier, idx), chunk_records in zip(chunks, results)
              for a, agent in enumerate(agents) for j, i in enumerate(idx)}
    return [by_key[(tier, agent, i)] for tier in sets for agent in agents for i in range(len(sets[tier]))]


def _json_safe(value):
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    return value


def results_document(records: list[dict], sets: dict, agents: Sequence[str], workers: int = 1,
                     wall_time_s: float | None = None) -> dict:
    """Aggregates per tier and agent, the per-episode records and the versions."""
    tiers = {}
    for tier, episode_set in sets.items():
        per_agent = {}
        for agent in agents:
            recs = [EpisodeRecord(**r) for r in records if r["tier"] == episode_set.tier
                    and r["tier_version"] == episode_set.version and r["agent"] == agent]
            per_agent[agent] = aggregate(recs)
        tiers[tier] = {"tier_version": episode_set.version, "episode_set": episode_set.id,
                       "episodes": len(episode_set), "agents": per_agent}
    return {
        "mjnav_version": __version__,
        # Package versions, CPU, SIMD level and world-generator digest (issue 20).
        "environment": provenance.environment(),
        "agents": list(agents),
        # Reference ceilings that read the privileged info["world"]: not competitors.
        "privileged_agents": {a: PRIVILEGED_NOTES[a] for a in agents if is_privileged(a)},
        "tiers": tiers,
        "workers": workers,
        "wall_time_s": None if wall_time_s is None else round(wall_time_s, 2),
        "records": records,
    }


def write_json_atomic(path, document: dict, flag: Optional[str] = "--json") -> pathlib.Path:
    """Write the results as JSON via a temporary file and ``os.replace``: never half-written.
    A failed write raises one MjnavError naming ``flag`` and the path."""
    text = json.dumps(_json_safe(document), indent=1, allow_nan=False) + "\n"
    return write_bytes_atomic(path, text.encode(), flag)


def _fmt(value, pattern):
    return "-" if value is None or (isinstance(value, float) and not math.isfinite(value)) else pattern.format(value)


def format_table(document: dict, tier: str) -> str:
    """The paper's Table 2 for one tier, as aligned text."""
    t = document["tiers"][tier]
    rows = [TABLE_COLUMNS]
    for agent, m in t["agents"].items():
        lo, hi = m["success_rate_ci95"]
        slo, shi = m["spl_ci95"]
        rows.append((display_name(agent),
                     f"{m['success_rate']:.1f} [{lo:.0f}, {hi:.0f}]",
                     f"{m['spl']:.2f} [{slo:.2f}, {shi:.2f}]",
                     str(m["collisions"]),
                     _fmt(m["navigation_time_s"], "{:.1f}"),
                     str(m["timeouts"]), str(m["tipovers"]), str(m.get("stuck", 0)),
                     *[_fmt(m.get(key), pattern) for key, pattern in PHYSICS_COLUMNS]))
    name = str(t["episode_set"]).rsplit("-", 1)[0]  # the tier's name, whether ``tier`` is a name or an id
    header = (f"Tier {t['episode_set']} ({name} version {t['tier_version']}), {t['episodes']} held-out episodes; "
              f"[95% bootstrap CI]; roll, pitch, slip, energy: mean over episodes of each episode's value")
    return header + "\n" + _align(rows) + privileged_footnote(list(t["agents"]))


def privileged_footnote(agents: Sequence[str]) -> str:
    """Lines under a table naming its privileged reference rows ("" when it has none)."""
    return "".join(f"\nNote: {display_name(a)} {PRIVILEGED_NOTES[a]}." for a in agents if is_privileged(a))


def format_tier_success_table(document: dict) -> str:
    """Success Rate (%) per agent and tier, like the paper's Section 5."""
    tiers = list(document["tiers"])
    sets = {t: document["tiers"][t]["episode_set"] for t in tiers}
    rows = [("Algorithm", *[t if sets[t] == t else f"{t} ({sets[t]})" for t in tiers])]
    for agent in document["agents"]:
        rows.append((display_name(agent),
                     *[f"{document['tiers'][t]['agents'][agent]['success_rate']:.1f}" for t in tiers]))
    return "Success Rate (%) by tier\n" + _align(rows) + privileged_footnote(document["agents"])


def _align(rows) -> str:
    widths = [max(len(str(r[i])) for r in rows) for i in range(len(rows[0]))]
    lines = []
    for k, r in enumerate(rows):
        lines.append("  ".join(str(c).ljust(w) if i == 0 else str(c).rjust(w)
                               for i, (c, w) in enumerate(zip(r, widths))))
        if k == 0:
            lines.append("  ".join("-" * w for w in widths))
    return "\n".join(lines)


def check_plot_path(path, flag: str = "--plot") -> pathlib.Path:
    """``path`` if :func:`plot_results` can write it (a format in :data:`PLOT_FORMATS`,
    a writable directory), else MjnavError; see :func:`mjnav.io.check_output_path`."""
    path = check_output_path(path, flag, suffixes=PLOT_FORMATS)
    tex = matplotlib.rcParams["pgf.texsystem"]
    if path.suffix.lower() == ".pgf" and shutil.which(tex) is None:
        raise MjnavError(f"{flag} {str(path)!r}: matplotlib writes .pgf through {tex}, which is not installed; "
                         "use .pdf or .svg")
    return path


PLOT_PANELS = (
    (("success_rate", "Success Rate (%)"), ("spl", "SPL"), ("collisions", "Collision Count"),
     ("navigation_time_s", "Navigation Time (s)")),
    (("tipovers", "Tip-overs"), ("stuck", "Stuck"), ("timeouts", "Timeouts")),
    (("mean_max_roll_deg", "Max Roll (deg), mean"), ("mean_max_pitch_deg", "Max Pitch (deg), mean"),
     ("mean_wheel_slip_m_s", "Wheel Slip (m/s), mean"), ("mean_energy_j", "Energy (J), mean")),
)
"""Rows of :func:`plot_results`' panels, (aggregate key, title): the paper's four, the
other failure counts, the physics statistics."""
COUNT_KEYS = ("collisions", "tipovers", "stuck", "timeouts")
"""Aggregates that count episodes (plotted on whole-number axes from 0)."""


def plot_results(document: dict, path, flag: str = "--plot") -> pathlib.Path:
    """Bar charts per agent and tier (see :data:`PLOT_PANELS`): SR, SPL, collisions and
    navigation time (paper Figs 4-6), tip-overs, stuck episodes and timeouts, and the
    mean max roll, max pitch, wheel slip and energy; in the format of the file's
    extension (one of :data:`PLOT_FORMATS`).

    Uses matplotlib's Agg canvas directly, so no global backend is changed.
    """
    path = check_plot_path(path, flag)
    tiers = list(document["tiers"])
    agents = document["agents"]
    n_cols = max(len(row) for row in PLOT_PANELS)
    fig = Figure(figsize=(4.4 * n_cols, 3.6 * len(PLOT_PANELS)), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(len(PLOT_PANELS), n_cols, squeeze=False)
    panels = []
    for r, row in enumerate(PLOT_PANELS):
        panels += [(axes[r, c], key, title) for c, (key, title) in enumerate(row)]
        for c in range(len(row), n_cols):
            axes[r, c].set_visible(False)
    x = np.arange(len(agents))
    width = 0.8 / len(tiers)
    for ax, key, title in panels:
        for k, tier in enumerate(tiers):
            values = [document["tiers"][tier]["agents"][a].get(key) for a in agents]
            values = [np.nan if v is None else v for v in values]
            bars = ax.bar(x + (k - (len(tiers) - 1) / 2) * width, values, width,
                          label=document["tiers"][tier]["episode_set"])
            for bar, agent in zip(bars, agents):
                if is_privileged(agent):
                    bar.set_hatch("//")  # a reference ceiling, not a competitor
        ax.set_title(title)
        if key in COUNT_KEYS:  # episodes: whole numbers from 0
            ax.yaxis.set_major_locator(MaxNLocator(integer=True))
            ax.set_ylim(0, max(1, ax.get_ylim()[1]))
        ax.set_xticks(x, [display_name(a).replace(" (privileged)", "\n(privileged)") for a in agents], rotation=15)
        ax.grid(axis="y", alpha=0.3)
    axes[0, 0].legend()
    episodes = ", ".join(f"{document['tiers'][t]['episode_set']}: {document['tiers'][t]['episodes']} ep"
                         for t in tiers)
    fig.suptitle(f"mjnav bench ({episodes})")
    note = privileged_footnote(agents).strip()
    if note:
        fig.supxlabel(note.replace("\nNote: ", "; "), fontsize=8)
    buffer = io.BytesIO()
    try:
        fig.savefig(buffer, dpi=110, format=path.suffix.lstrip(".").lower())
    except Exception as e:  # e.g. pgf without LaTeX, avif without its Pillow plug-in
        raise MjnavError(f"cannot draw {flag} {str(path)!r}: {type(e).__name__}: {e}") from None
    return write_bytes_atomic(path, buffer.getvalue(), flag)
