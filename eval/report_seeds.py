"""``mjnav report --table seeds``: one agent family over several training seeds.

Each file holds one agent, scored on the held-out sets (e.g. the ``heldout.json`` of
runs named ``<family>-s<seed>``). A file's family and seed come from ``--group
NAME=FILE,...`` or, without one, from the last ``<family>-s<seed>`` part of its agent
name (``dqn@runs/x/planner-demo-s1/checkpoint/best.pt``) or else of its path. Per
family and tier the cell is the mean over seeds with the 95 % Student's t interval of
:func:`mjnav.eval.metrics.across_seeds` (a single seed: its value, no interval).
"""

from __future__ import annotations

import re
from pathlib import PurePath

from mjnav.errors import MjnavError
from mjnav.eval.metrics import across_seeds
from mjnav.eval.report import Source, check_same_episodes, tier_order, tier_results

RUN_NAME = re.compile(r"(?P<family>.+)-s(?P<seed>\d+)")
"""A training run's name: its family, ``-s``, its seed."""


def infer_run(source: Source) -> "tuple[str, str, int] | None":
    """(family, run name, seed) read from the file's agent name, else from its path; None if neither tells."""
    agent = source.doc["agents"][0]
    parts = [p for p in re.split(r"[@/\\:]", agent) if p]
    path = PurePath(source.shown)
    parts_path = [*path.parent.parts, path.stem]
    for part in [*reversed(parts), *reversed(parts_path)]:
        m = RUN_NAME.fullmatch(part)
        if m:
            return m["family"], part, int(m["seed"])
    return None


def _one_agent(source: Source) -> str:
    agents = source.doc["agents"]
    if len(agents) != 1:
        raise MjnavError(f"{source.shown} holds {len(agents)} agents ({', '.join(agents)}); a seeds table needs "
                         "one agent per file (one training seed each)")
    return agents[0]


def families(sources: list[Source], groups: dict) -> dict:
    """{family: [(run name, seed or None, source index)]}: the ``groups`` ({name: [source
    index]}) first, then the other files by the family their names tell."""
    grouped = {i for indices in groups.values() for i in indices}
    out: dict = {}
    for name, indices in groups.items():
        runs = []
        for i in indices:
            _one_agent(sources[i])
            inferred = infer_run(sources[i])
            # A grouped run is shown under its group's name, so one run read at two budgets
            # (two groups, or a group beside its inferred family) gives two distinct rows.
            runs.append((f"{name}-s{inferred[2]}", inferred[2]) if inferred else (sources[i].shown, None))
        out[name] = [(run, seed, i) for (run, seed), i in zip(runs, indices)]
    inferred_families: dict = {}
    for i, source in enumerate(sources):
        if i in grouped:
            continue
        _one_agent(source)
        inferred = infer_run(source)
        if inferred is None:
            raise MjnavError(f"cannot tell the training seed of {source.shown} (agent {source.doc['agents'][0]!r}; "
                             "no '<family>-s<seed>' in its agent name or path); name its family with "
                             "--group NAME=FILE,FILE,...")
        family, run, seed = inferred
        if family in out:
            raise MjnavError(f"{source.shown} is of family {family!r}, which --group names too; list it there")
        runs = inferred_families.setdefault(family, [])
        twin = next((sources[j].shown for _r, s, j in runs if s == seed), None)
        if twin is not None:
            raise MjnavError(f"{twin} and {source.shown} are both seed {seed} of {family!r}; give one of them")
        runs.append((run, seed, i))
    for family, runs in inferred_families.items():
        out[family] = sorted(runs, key=lambda r: r[1])
    return out


def _interval(values: list) -> dict:
    if len(values) < 2:
        return {"mean": values[0], "low": None, "high": None, "values": values}
    mean, low, high = across_seeds(values)
    return {"mean": mean, "low": low, "high": high, "values": values}


def build_seeds(sources: list[Source], groups: dict) -> dict:
    """The ``--table seeds`` model: per tier version, per family, the mean over seeds
    and its t interval for SR and SPL per tier, and each run's own values."""
    fams = families(sources, groups)
    tiers: dict = {}  # (name, version) -> first TierResult
    per_source = {}
    for i, source in enumerate(sources):
        per_source[i] = {t.key: t for t in tier_results(source, i)}
        for key, t in per_source[i].items():
            check_same_episodes(tiers.setdefault(key, t), t, sources)
    keys = sorted(tiers, key=tier_order)
    versions: dict = {}
    for key in keys:
        v = versions.setdefault(key[1], {"tier_version": key[1], "tiers": [], "families": []})
        v["tiers"].append({"tier": key[0], "episode_set": tiers[key].episode_set, "episodes": tiers[key].episodes})
    for version, v in versions.items():
        for family, runs in fams.items():
            run_rows, cells = [], {}
            for run, seed, i in runs:
                row = {"run": run, "seed": seed, "agent": sources[i].doc["agents"][0], "source": i + 1, "cells": {}}
                for key, t in per_source[i].items():
                    if key[1] == version:
                        (m,) = t.agents.values()
                        row["cells"][t.episode_set] = {"success_rate": m["success_rate"], "spl": m["spl"]}
                if row["cells"]:
                    run_rows.append(row)
            if not run_rows:
                continue
            for tier in v["tiers"]:
                given = [r["cells"][tier["episode_set"]] for r in run_rows if tier["episode_set"] in r["cells"]]
                if given:
                    cells[tier["episode_set"]] = {"seeds": len(given),
                                                  "success_rate": _interval([c["success_rate"] for c in given]),
                                                  "spl": _interval([c["spl"] for c in given])}
            v["families"].append({"family": family, "runs": run_rows, "cells": cells})
    return {"table": "seeds", "versions": list(versions.values()), "sources": [s.describe() for s in sources]}
