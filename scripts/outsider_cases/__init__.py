"""The catalog of ``scripts/outsider_sweep.py``: one module per group of commands."""

from __future__ import annotations

from outsider_cases.commands import bench_cases, cli_cases, render_cases
from outsider_cases.kit import Case
from outsider_cases.others import api_cases, episodes_cases, perf_cases, train_cases


def catalog() -> list[Case]:
    cases = cli_cases() + bench_cases() + render_cases() + perf_cases() + train_cases() + episodes_cases() \
        + api_cases()
    ids = [c.id for c in cases]
    duplicates = sorted({i for i in ids if ids.count(i) > 1})
    if duplicates:
        raise SystemExit(f"outsider_sweep: duplicate case ids: {', '.join(duplicates)}")
    return cases
