"""Results from data: tables of ``mjnav bench --json`` files (``mjnav report``).

:func:`load_result` reads and checks one result file (a missing, unreadable or
malformed file, or JSON that is not a bench result, is one MjnavError naming it);
:func:`build_tiers` merges several into the model of ``--table tiers`` (per tier,
every agent's SR % and SPL with their 95 % bootstrap intervals and its failure
counts) and :func:`build_leaderboard` that of ``--table leaderboard`` (one table per
tier version, SR / SPL per tier), both refusing files whose episode sets differ for a
tier; ``--table seeds`` is :mod:`mjnav.eval.report_seeds`. :mod:`mjnav.eval.report_markdown`
writes the models as markdown, with a numbered list of the files (mjnav version,
machine) every row came from. Nothing in the output depends on the time or the
machine that renders it.

Generated sections in markdown files (:mod:`mjnav.eval.report_blocks`): a block
starts with a line ``<!-- mjnav report: ARGS -->`` and ends with a line
``<!-- /mjnav report -->``, each alone on its line and outside fenced code. ARGS are
the words of a ``mjnav report`` command line after the command itself, shell-quoted
where needed: result files, relative to the root of the repository that holds the
markdown file (the nearest folder above it with a ``.git``; the file's own folder
if there is none), then ``--table tiers|leaderboard|seeds`` and ``--group
NAME=FILE,FILE,...``, e.g. ``<!-- mjnav report: results/bench/v2.json
results/bench/v1.json --table leaderboard -->``. Everything between the two lines
is generated: ``mjnav report --update FILE.md`` rewrites it (atomically) from the
files as they are now, and ``mjnav report --check FILE.md`` exits 1 naming each
block (file:line) whose text differs from what ``--update`` would write, so that a
table that disagrees with its JSON fails CI. Trailing spaces and blank lines at a
block's edges are not compared; an edit of anything else inside a block is undone
by the next ``--update``.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

from mjnav.errors import MjnavError
from mjnav.io import read_text
from mjnav.sim.tiers import TIER_VERSIONS

TIER_COLUMNS = ("Agent", "SR % [95 % CI]", "SPL [95 % CI]", "Collisions", "Tip-overs", "Stuck", "Timeouts",
                "Source")
"""Columns of a ``--table tiers`` table."""
METRIC_KEYS = ("episodes", "success_rate", "success_rate_ci95", "spl", "spl_ci95", "collisions", "tipovers",
               "stuck", "timeouts")
"""The aggregates of a bench result that the tables carry (``--json`` too)."""
COUNT_KEYS = ("collisions", "tipovers", "timeouts")
"""Failure counts every result has (``stuck`` came with the v2 tiers; older files may lack it)."""
PRIVILEGED_MARK = "†"


@dataclass(frozen=True)
class Source:
    """One checked result file."""

    shown: str
    """The path as the user (or the marker) wrote it: what the tables print."""
    doc: dict = field(repr=False)

    @property
    def mjnav_version(self) -> str:  # noqa: D102
        return str(self.doc["mjnav_version"])

    @property
    def machine(self) -> str:
        """CPU and architecture of the machine that ran the bench ("unknown machine" if not recorded)."""
        env = self.doc.get("environment") if isinstance(self.doc.get("environment"), dict) else {}
        parts = [str(env[k]) for k in ("cpu", "machine") if env.get(k)]
        return ", ".join(dict.fromkeys(parts)) or "unknown machine"

    def describe(self) -> dict:
        """The row-provenance entry of this file."""
        return {"file": self.shown, "mjnav_version": self.mjnav_version, "machine": self.machine}


def _number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _count(x) -> bool:
    return isinstance(x, int) and not isinstance(x, bool) and x >= 0


def _interval(x, top: float) -> bool:
    return isinstance(x, list) and len(x) == 2 and all(_number(v) and 0 <= v <= top + 1e-9 for v in x)


def load_result(path, shown: "str | None" = None) -> Source:
    """The bench result at ``path``; MjnavError (one line, naming ``shown`` or the
    path) when it is missing, not JSON, or not an mjnav bench result."""
    shown = str(path) if shown is None else shown
    text = read_text(path, shown, "result", "; give a `mjnav bench --json` file")
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as e:
        raise MjnavError(f"result file {shown!r} is not JSON ({e.msg} at line {e.lineno}, column {e.colno})") from None
    except RecursionError:
        raise MjnavError(f"result file {shown!r} is not a bench result (nested too deeply)") from None
    validate(doc, shown)
    return Source(shown, doc)


def validate(doc, shown: str) -> None:
    """MjnavError unless ``doc`` has the shape of a ``mjnav bench --json`` result."""
    def need(ok, what):
        if not ok:
            raise MjnavError(f"{shown} is not an mjnav bench result ({what}); give files of `mjnav bench --json`")
    need(isinstance(doc, dict), f"its JSON is a {type(doc).__name__}, not an object")
    if "validation_checks" in doc or doc.get("split") == "validation":
        raise MjnavError(f"{shown} is a training validation export (validation split), not a bench result on the "
                         "held-out sets; score the run with `mjnav bench --agents dqn@RUN/checkpoint/best.pt --json`")
    need(isinstance(doc.get("mjnav_version"), str), "no mjnav_version")
    need(isinstance(doc.get("agents"), list) and doc["agents"] and all(isinstance(a, str) for a in doc["agents"]),
         "no agents list")
    need(isinstance(doc.get("privileged_agents", {}), dict), "privileged_agents is not an object")
    need(isinstance(doc.get("tiers"), dict) and doc["tiers"], "no tiers")
    for key, t in doc["tiers"].items():
        need(isinstance(t, dict) and isinstance(t.get("tier_version"), str)
             and re.fullmatch(r"v\d+", t["tier_version"]) is not None, f"tier {key!r} has no tier_version such as v2")
        need(isinstance(t.get("episode_set"), str) and t["episode_set"], f"tier {key!r} has no episode_set")
        need(_count(t.get("episodes")) and t["episodes"] > 0, f"tier {key!r} has no episode count")
        need(isinstance(t.get("agents"), dict) and t["agents"], f"tier {key!r} has no agents")
        for agent, m in t["agents"].items():
            where = f"tier {key!r}, agent {agent!r}"
            need(isinstance(m, dict), f"{where} has no metrics")
            need(_number(m.get("success_rate")) and 0 <= m["success_rate"] <= 100,
                 f"{where}: success_rate is not a percentage")
            need(_number(m.get("spl")) and 0 <= m["spl"] <= 1, f"{where}: spl is not in [0, 1]")
            need(_interval(m.get("success_rate_ci95"), 100), f"{where}: success_rate_ci95 is not [low, high]")
            need(_interval(m.get("spl_ci95"), 1), f"{where}: spl_ci95 is not [low, high]")
            for k in COUNT_KEYS:
                need(_count(m.get(k)), f"{where}: {k} is not a count")
            need(m.get("stuck") is None or _count(m["stuck"]), f"{where}: stuck is not a count")
            need(m.get("episodes") is None or _count(m["episodes"]), f"{where}: episodes is not a count")
    records = doc.get("records", [])
    need(isinstance(records, list) and all(isinstance(r, dict) for r in records), "records is not a list of objects")


def load_results(paths, shown=None) -> list[Source]:
    """:func:`load_result` of each path (``shown``: how to name each), refusing a file given twice."""
    shown = [str(p) for p in paths] if shown is None else list(shown)
    if not paths:
        raise MjnavError("no result file given; pass files of `mjnav bench --json`")
    seen = {}
    for path, name in zip(paths, shown):
        key = Path(path).resolve()
        if key in seen:
            raise MjnavError(f"result file {name!r} is given twice (also as {seen[key]!r})")
        seen[key] = name
    return [load_result(p, s) for p, s in zip(paths, shown)]


@dataclass
class TierResult:
    """One tier of one file: what must agree before files are merged."""

    name: str
    version: str
    episode_set: str
    episodes: int
    seeds: "tuple | None"
    agents: dict
    source: int
    """Index of the file in the list of sources."""

    @property
    def key(self) -> tuple:  # noqa: D102
        return self.name, self.version

    def describe(self) -> str:  # noqa: D102
        return f"{self.episode_set} ({self.version}, {self.episodes} episodes)"


def tier_results(source: Source, index: int) -> list[TierResult]:
    """The tiers of one file; the tier's name is its key less a ``-<version>`` suffix."""
    out = []
    records = source.doc.get("records") or []
    for key, t in source.doc["tiers"].items():
        version = t["tier_version"]
        name = key[:-len(version) - 1] if key.endswith("-" + version) else key
        first = next(iter(t["agents"]))
        seeds = tuple(r.get("world_seed") for r in records if r.get("tier") == name
                      and r.get("tier_version") == version and r.get("agent") == first) or None
        out.append(TierResult(name, version, t["episode_set"], t["episodes"], seeds, t["agents"], index))
    return out


def check_same_episodes(a: TierResult, b: TierResult, sources) -> None:
    """MjnavError when two files' results for one tier are not on the same episodes."""
    same = a.episode_set == b.episode_set and a.episodes == b.episodes
    if same and a.seeds is not None and b.seeds is not None:
        same = a.seeds == b.seeds
    if not same:
        detail = "different world seeds" if a.describe() == b.describe() else f"{a.describe()} vs {b.describe()}"
        raise MjnavError(f"{sources[a.source].shown} and {sources[b.source].shown} give different episode sets "
                         f"for tier {a.name}-{a.version} ({detail}); only results on the same episodes compare")


def tier_order(key: tuple) -> tuple:
    """Sort key of a (name, version) tier: the newest version first, then the published tier order."""
    name, version = key
    names = list(TIER_VERSIONS)
    return (-int(version[1:]), names.index(name) if name in names else len(names), name)


def merged_tiers(sources: list[Source]) -> dict:
    """{(name, version): (first TierResult, {agent: (metrics, source index)})}, newest
    version first, tiers in their published order; MjnavError on mismatched episode
    sets or an agent that two files give for the same tier."""
    merged: dict = {}
    for index, source in enumerate(sources):
        for t in tier_results(source, index):
            first, rows = merged.setdefault(t.key, (t, {}))
            check_same_episodes(first, t, sources)
            for agent, metrics in t.agents.items():
                if agent in rows:
                    raise MjnavError(f"agent {agent!r} on tier {t.name}-{t.version} is in both "
                                     f"{sources[rows[agent][1]].shown} and {source.shown}; give one of them "
                                     "(or report them one at a time)")
                rows[agent] = (metrics, index)
    return {k: merged[k] for k in sorted(merged, key=tier_order)}


def privileged(sources: list[Source]) -> dict:
    """{agent: note} of the privileged reference agents any file names."""
    notes: dict = {}
    for s in sources:
        for agent, note in (s.doc.get("privileged_agents") or {}).items():
            notes.setdefault(agent, str(note))
    return notes


def _agent_order(agents, notes) -> list:
    # First appearance, the privileged references last (below the agents they are a ceiling for).
    return [a for a in agents if a not in notes] + [a for a in agents if a in notes]


def _metrics(m: dict) -> dict:
    return {k: m.get(k) for k in METRIC_KEYS}


def build_tiers(sources: list[Source]) -> dict:
    """The ``--table tiers`` model: per tier, one row per agent with its metrics and source."""
    notes = privileged(sources)
    tiers = []
    for (name, version), (first, rows) in merged_tiers(sources).items():
        agents = _agent_order(list(rows), notes)
        tiers.append({"tier": name, "tier_version": version, "episode_set": first.episode_set,
                      "episodes": first.episodes,
                      "rows": [{"agent": a, "privileged": a in notes, "source": rows[a][1] + 1,
                                **_metrics(rows[a][0])} for a in agents]})
    return {"table": "tiers", "tiers": tiers, "privileged": notes, "sources": [s.describe() for s in sources]}


def build_leaderboard(sources: list[Source]) -> dict:
    """The ``--table leaderboard`` model: per tier version, one row per agent, one cell per tier."""
    notes = privileged(sources)
    versions: dict = {}
    for (name, version), (first, rows) in merged_tiers(sources).items():
        v = versions.setdefault(version, {"tier_version": version, "tiers": [], "rows": {}})
        v["tiers"].append({"tier": name, "episode_set": first.episode_set, "episodes": first.episodes})
        for agent, (m, index) in rows.items():
            row = v["rows"].setdefault(agent, {"agent": agent, "privileged": agent in notes, "sources": [],
                                               "cells": {}})
            row["cells"][first.episode_set] = {"source": index + 1, **_metrics(m)}
            if index + 1 not in row["sources"]:
                row["sources"].append(index + 1)
    out = []
    for v in versions.values():
        order = _agent_order(list(v["rows"]), notes)
        rows = [v["rows"][a] for a in order]
        for row in rows:
            row["sources"].sort()
        out.append({**v, "rows": rows})
    return {"table": "leaderboard", "versions": out, "privileged": notes,
            "sources": [s.describe() for s in sources]}

