"""A bench results document's episodes, as the HTML report names and formats them.

Plain functions of the document (the dict of :func:`mjnav.eval.bench.results_document`
or its JSON read back), shared by :mod:`mjnav.tools.report_html` and
:mod:`mjnav.tools.report_failures`; no rendering, no simulation.
"""

from __future__ import annotations

import collections
import json
import math
from typing import Mapping


# ---- the document's episodes -------------------------------------------------------
def tier_id(record: Mapping) -> str:
    """A record's versioned tier id, e.g. ``high-v2``."""
    return f"{record['tier']}-{record['tier_version']}"


def episode_key(record: Mapping) -> str:
    """``<tier id>/<agent>/<world seed>``: how ``failure_images`` and ``videos`` name an episode."""
    return f"{tier_id(record)}/{record['agent']}/{record['world_seed']}"


def episode_indices(document: Mapping) -> dict[str, int]:
    """Each record's held-out episode index (its place in its tier and agent's records,
    which the bench writes in set order), by :func:`episode_key`."""
    seen: collections.Counter = collections.Counter()
    out = {}
    for r in document.get("records", []):
        group = (tier_id(r), r["agent"])
        out[episode_key(r)] = seen[group]
        seen[group] += 1
    return out


def failed_records(document: Mapping) -> list[dict]:
    """The records whose outcome is not ``success``, in document order."""
    return [r for r in document.get("records", []) if r.get("outcome") != "success"]


def bench_tier_of(document: Mapping, record: Mapping) -> str:
    """The tier as the bench was given it (a key of ``document["tiers"]``) for a record."""
    tid = tier_id(record)
    return next((k for k, t in document.get("tiers", {}).items() if t.get("episode_set") == tid), tid)


def data_value(value) -> str:
    """The exact JSON text of a value (``null`` for a missing or non-finite number)."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "null"
    return json.dumps(value)


def shown(value, pattern: str) -> str:
    """A number as the page shows it (``-`` for none)."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    if pattern == "{:d}" and isinstance(value, float) and value.is_integer():
        value = int(value)
    return pattern.format(value)
