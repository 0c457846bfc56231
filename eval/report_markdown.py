"""``mjnav report`` as markdown: load the files, build one ``--table``'s model
(:mod:`mjnav.eval.report`, :mod:`mjnav.eval.report_seeds`) and write it as tables.

Numbers are printed as SR % with one decimal and SPL with two, intervals in
brackets; the same inputs always give the same text (no dates, no absolute paths
unless the user gave them)."""

from __future__ import annotations

import math
from pathlib import Path

from mjnav.errors import MjnavError
from mjnav.eval.report import PRIVILEGED_MARK, TIER_COLUMNS, build_leaderboard, build_tiers, load_results
from mjnav.eval.report_args import check_table
from mjnav.eval.report_seeds import build_seeds
from mjnav.eval.report_validation import build_validation, render_validation


def resolve(shown: str, base: "Path | None") -> Path:
    """Where the file named ``shown`` is: relative to ``base`` (a marker's repository) when given."""
    path = Path(shown).expanduser()
    return path if base is None or path.is_absolute() else Path(base) / path


def load_inputs(files, groups: "dict | None" = None, base: "Path | None" = None):
    """(sources, {group: [source index]}): the ``files``, then the files of ``groups``
    that are not among them, each loaded and checked (a file given twice is refused)."""
    groups = groups or {}
    shown = [*files, *(f for paths in groups.values() for f in paths if f not in files)]  # twice: refused
    sources = load_results([resolve(s, base) for s in shown], shown)
    index = {s: i for i, s in enumerate(shown)}
    return sources, {name: [index[f] for f in paths] for name, paths in groups.items()}


def build(sources, table: str = "tiers", groups: "dict | None" = None) -> dict:
    """The model of one ``--table`` over loaded ``sources`` (a plain-JSON dict: what ``--json`` writes)."""
    check_table(table, groups or {})
    if table == "tiers":
        return build_tiers(sources)
    if table == "leaderboard":
        return build_leaderboard(sources)
    return build_seeds(sources, groups or {})


def report(files, table: str = "tiers", groups: "dict | None" = None, base: "Path | None" = None,
           upto: "int | None" = None):
    """(model, markdown) of ``mjnav report FILES --table TABLE --group ... --upto ...``."""
    check_table(table, groups or {}, upto)
    if table == "validation":  # training exports, not bench results: their own loader
        if not files:
            raise MjnavError("--table validation needs the runs' validation exports as FILES")
        model = build_validation([resolve(f, base) for f in files], list(files), upto)
        return model, render_validation(model)
    sources, indices = load_inputs(files, groups, base)
    model = build(sources, table, indices)
    return model, render(model)


def _num(value, digits: int) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    text = f"{value:.{digits}f}"
    return text[1:] if text.startswith("-") and float(text) == 0 else text  # no "-0.0"


def _ci(value, interval, digits: int) -> str:
    if not interval or interval[0] is None:
        return _num(value, digits)
    return f"{_num(value, digits)} [{_num(interval[0], digits)}, {_num(interval[1], digits)}]"


def _cell(value) -> str:
    return str(value).replace("|", "\\|").replace("\n", " ")


def _table(header, rows) -> list[str]:
    lines = ["| " + " | ".join(_cell(c) for c in header) + " |", "|" + "---|" * len(header)]
    return lines + ["| " + " | ".join(_cell(c) for c in row) + " |" for row in rows]


def _agent(row) -> str:
    return row["agent"] + (f" {PRIVILEGED_MARK}" if row["privileged"] else "")


def _refs(indices) -> str:
    return ", ".join(f"[{i}]" for i in indices)


def _footnote(rows, notes: dict) -> list[str]:
    marked = [r["agent"] for r in rows if r["privileged"]]
    # After a blank line: a line right below a table would be read as one more row.
    return ["", f"{PRIVILEGED_MARK} Privileged: " + "; ".join(f"{a} {notes[a]}" for a in marked) + "."] \
        if marked else []


def _episodes(tiers) -> str:
    counts = {t["episodes"] for t in tiers}
    if len(counts) == 1:
        return f"{counts.pop()} episodes each"
    return "episodes: " + ", ".join(f"{t['episode_set']} {t['episodes']}" for t in tiers)


def render_tiers(model: dict) -> list[list[str]]:
    """One block of lines per tier."""
    blocks = []
    for t in model["tiers"]:
        rows = [(_agent(r), _ci(r["success_rate"], r["success_rate_ci95"], 1), _ci(r["spl"], r["spl_ci95"], 2),
                 r["collisions"], r["tipovers"], "-" if r["stuck"] is None else r["stuck"], r["timeouts"],
                 _refs([r["source"]])) for r in t["rows"]]
        head = (f"**{t['episode_set']}** (tier {t['tier']}, version {t['tier_version']}): {t['episodes']} held-out "
                "episodes; [95 % bootstrap interval over episodes]; failures: episodes that ended so")
        blocks.append([head, "", *_table(TIER_COLUMNS, rows), *_footnote(t["rows"], model["privileged"])])
    return blocks


def render_leaderboard(model: dict) -> list[list[str]]:
    """One block of lines per tier version."""
    blocks = []
    for v in model["versions"]:
        sets = [t["episode_set"] for t in v["tiers"]]
        rows = []
        for r in v["rows"]:
            cells = [f"{_num(r['cells'][s]['success_rate'], 1)} / {_num(r['cells'][s]['spl'], 2)}"
                     if s in r["cells"] else "-" for s in sets]
            rows.append((_agent(r), *cells, _refs(r["sources"])))
        head = f"**Tier version {v['tier_version']}**: SR % / SPL on the held-out sets ({_episodes(v['tiers'])})"
        blocks.append([head, "", *_table(("Agent", *sets, "Source"), rows),
                       *_footnote(v["rows"], model["privileged"])])
    return blocks


def _seed_cell(cell) -> str:
    if cell is None:
        return "-"
    sr, spl = cell["success_rate"], cell["spl"]
    text = f"{_ci(sr['mean'], [sr['low'], sr['high']], 1)} / {_ci(spl['mean'], [spl['low'], spl['high']], 2)}"
    return text if cell["seeds"] > 1 else f"{text} (1 seed)"


def _family(f) -> str:
    seeds = [r["seed"] for r in f["runs"]]
    if all(s is not None for s in seeds):
        return f"{f['family']} (seeds {', '.join(str(s) for s in seeds)})"
    return f"{f['family']} ({len(seeds)} run{'s' if len(seeds) > 1 else ''})"


def render_seeds(model: dict) -> list[list[str]]:
    """Per tier version: the families' means over seeds, then each run's own values."""
    blocks = []
    for v in model["versions"]:
        sets = [t["episode_set"] for t in v["tiers"]]
        means = [(_family(f), *[_seed_cell(f["cells"].get(s)) for s in sets]) for f in v["families"]]
        runs = [(r["run"], *[f"{_num(r['cells'][s]['success_rate'], 1)} / {_num(r['cells'][s]['spl'], 2)}"
                             if s in r["cells"] else "-" for s in sets], _refs([r["source"]]))
                for f in v["families"] for r in f["runs"]]
        head = (f"**Tier version {v['tier_version']}**: SR % / SPL on the held-out sets ({_episodes(v['tiers'])}), "
                "mean over training seeds [95 % t interval across seeds]")
        blocks.append([head, "", *_table(("Family", *sets), means), "", "Per seed:", "",
                       *_table(("Run", *sets, "Source"), runs)])
    return blocks


def render(model: dict) -> str:
    """The markdown of a model of :func:`build`: its tables, then where the rows came from."""
    renderer = {"tiers": render_tiers, "leaderboard": render_leaderboard, "seeds": render_seeds}.get(model["table"])
    if renderer is None:
        raise MjnavError(f"unknown table {model['table']!r}")
    blocks = renderer(model)
    sources = ["Sources:", ""] + [f"- [{i}] `{s['file']}`: mjnav {s['mjnav_version']}, {s['machine']}"
                                  for i, s in enumerate(model["sources"], 1)]
    return "\n\n".join("\n".join(b) for b in [*blocks, sources]) + "\n"
