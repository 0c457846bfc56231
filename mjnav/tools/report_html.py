"""An HTML report of a bench: one self-contained page (``DIR/index.html``).

:func:`write_html_report` turns the results document of ``mjnav bench --json`` into
one page with no network and no outside file: style and script inline, images as
``data:`` URIs (videos under ``DIR`` by relative path, others embedded). It holds the
run's provenance, a table per tier like the terminal's (privileged rows marked), the
bench plot (:func:`mjnav.eval.bench.plot_results`), the outcomes per tier and agent
as stacked bars (inline SVG), a sortable, filterable table of every episode, and the
failed episodes with a top view of their end (:mod:`mjnav.tools.report_failures`).

Every number shown sits in an element whose ``data-value`` holds the JSON's value
exactly (``json.dumps``; ``null`` where the JSON has none), so a test can compare the
page with the document. :func:`report_for_bench` is what ``mjnav bench --report DIR``
calls: the failure renders (with a progress bar), then the page.
"""

from __future__ import annotations

import base64
import collections
import html
import json
import os
import tempfile
from pathlib import Path
from typing import Iterable, Mapping, Optional

from mjnav.agents.registry import display_name
from mjnav.errors import MjnavError
from mjnav.eval.bench import plot_results
from mjnav.io import check_output_dir, write_bytes_atomic
from mjnav.tools import report_failures
from mjnav.tools.report_data import (data_value, episode_indices, episode_key, failed_records,  # noqa: F401
                                     shown, tier_id)
from mjnav.tools.report_static import CSS, JS

OUTCOME_ORDER = ("success", "collision", "tipped", "stuck", "timeout", "diverged")
"""Outcomes in the order the breakdown stacks them (unknown ones follow, as "other")."""
OUTCOME_COLOURS = {"success": "#2e9d5b", "collision": "#d64545", "tipped": "#8e44ad", "stuck": "#e08a00",
                   "timeout": "#6c7a89", "diverged": "#222222"}
EMBED_VIDEO_LIMIT = 16 * 2**20
"""A video outside the report folder at most this large is embedded; a larger one is copied in."""
TIER_COLUMNS = (  # (metric key, header, format); a CI column is (key, header, None)
    ("success_rate", "SR (%)", "{:.1f}"), ("success_rate_ci95", "SR 95% CI", "{:.0f}"),
    ("spl", "SPL", "{:.2f}"), ("spl_ci95", "SPL 95% CI", "{:.2f}"),
    ("collisions", "Collisions", "{:d}"), ("tipovers", "Tip-overs", "{:d}"), ("stuck", "Stuck", "{:d}"),
    ("timeouts", "Timeouts", "{:d}"), ("navigation_time_s", "Nav. time (s)", "{:.1f}"),
    ("mean_path_length_m", "Path (m)", "{:.2f}"), ("mean_max_roll_deg", "Max roll (deg)", "{:.1f}"),
    ("mean_max_pitch_deg", "Max pitch (deg)", "{:.1f}"), ("mean_wheel_slip_m_s", "Slip (m/s)", "{:.3f}"),
    ("mean_energy_j", "Energy (J)", "{:.0f}"))
"""Columns of the per-tier tables: the terminal table's (same formats), and the mean path."""
EPISODE_COLUMNS = (
    ("steps", "Steps", "{:d}"), ("time_s", "Time (s)", "{:.1f}"), ("path_length", "Path (m)", "{:.2f}"),
    ("shortest_path_length", "Shortest (m)", "{:.2f}"), ("straight_line", "Straight (m)", "{:.2f}"),
    ("episode_return", "Return", "{:.1f}"), ("max_roll_deg", "Max roll (deg)", "{:.1f}"),
    ("max_pitch_deg", "Max pitch (deg)", "{:.1f}"), ("wheel_slip", "Slip (m/s)", "{:.3f}"),
    ("energy_j", "Energy (J)", "{:.0f}"))
"""Numeric columns of the per-episode table, after tier, agent, episode, world seed and outcome."""

esc = html.escape


def _num_cell(key: str, value, pattern: str) -> str:
    return (f'<td class="num" data-key="{esc(key)}" data-value="{esc(data_value(value))}">'
            f'{esc(shown(value, pattern))}</td>')


def _ci_cell(key: str, pair, pattern: str) -> str:
    lo, hi = (pair if isinstance(pair, (list, tuple)) and len(pair) == 2 else (None, None))
    return (f'<td class="num" data-key="{esc(key)}" data-value="{esc(data_value(lo))}" '
            f'data-lo="{esc(data_value(lo))}" data-hi="{esc(data_value(hi))}">'
            f'[{esc(shown(lo, pattern))}, {esc(shown(hi, pattern))}]</td>')


def _display_name(agent: str) -> str:
    return display_name(agent).replace(" (privileged)", "")


def _agent_cell(agent: str, privileged: bool) -> str:
    name = _display_name(agent)
    ident = "" if name == agent else f'<span class="id">{esc(agent)}</span>'
    badge = '<span class="badge">privileged</span>' if privileged else ""
    return f'<td data-value="{esc(json.dumps(agent))}">{esc(name)}{badge}{ident}</td>'


def _data_uri(data: bytes, mime: str) -> str:
    return f"data:{mime};base64,{base64.b64encode(data).decode()}"


# ---- sections ----------------------------------------------------------------------
def _header(document: Mapping) -> str:
    tiers = ", ".join(t.get("episode_set", k) for k, t in document.get("tiers", {}).items())
    return (f'<header class="top"><h1>mjnav bench report</h1><p>{esc(tiers)} &middot; '
            f'{len(document.get("agents", []))} agent(s) &middot; {len(document.get("records", []))} episodes</p>'
            '<nav><a href="#run">Run</a><a href="#results">Results</a><a href="#plot">Plot</a>'
            '<a href="#outcomes">Outcomes</a><a href="#episodes-section">Episodes</a>'
            '<a href="#failures">Failed episodes</a></nav></header>')


def _meta(document: Mapping) -> str:
    env = document.get("environment") or {}
    simd = env.get("numpy_simd") or {}
    rows = [("mjnav version", f'<span data-key="mjnav_version">{esc(str(document.get("mjnav_version")))}</span>'),
            ("command", f'<code data-key="command">{esc(str(document.get("command", "(not recorded)")))}</code>'),
            ("workers", f'<span data-key="workers" data-value="{esc(data_value(document.get("workers")))}">'
                        f'{esc(shown(document.get("workers"), "{}"))}</span>'),
            ("wall time", f'<span data-key="wall_time_s" data-value="{esc(data_value(document.get("wall_time_s")))}">'
                          f'{esc(shown(document.get("wall_time_s"), "{:.1f}"))}</span> s'),
            ("python", esc(str(env.get("python", "-")))),
            ("machine", esc(f'{env.get("machine", "-")}, {env.get("cpu", "-")}')),
            ("numpy SIMD", esc(", ".join(f"{k}: {' '.join(map(str, v))}" for k, v in simd.items()) or "-")),
            ("kernel settings", esc(", ".join(f"{k}={v}" for k, v in (env.get("kernel_settings") or {}).items())
                                    or "none")),
            ("world generator", f'<code>{esc(str(env.get("world_generator", "-")))}</code>'),
            ("packages", esc(", ".join(f"{k} {v}" for k, v in (env.get("packages") or {}).items()) or "-"))]
    items = "".join(f"<dt>{k}</dt><dd>{v}</dd>" for k, v in rows)
    return f'<h2 id="run">Run</h2><div class="card"><dl class="meta">{items}</dl></div>'


def _tier_tables(document: Mapping) -> str:
    privileged = document.get("privileged_agents") or {}
    parts = ['<h2 id="results">Results</h2>']
    for key, t in document.get("tiers", {}).items():
        head = "".join(f'<th class="num">{esc(h)}</th>' for _k, h, _p in TIER_COLUMNS)
        rows = []
        for agent, m in t.get("agents", {}).items():
            cells = [_agent_cell(agent, agent in privileged)]
            for k, _h, pattern in TIER_COLUMNS:
                cells.append(_ci_cell(k, m.get(k), pattern) if k.endswith("_ci95") else _num_cell(k, m.get(k), pattern))
            rows.append(f'<tr data-tier="{esc(key)}" data-agent="{esc(agent)}"'
                        f'{" class=privileged" if agent in privileged else ""}>{"".join(cells)}</tr>')
        notes = "".join(f'<p class="note">Note: {esc(_display_name(a))} {esc(str(n))}.</p>'
                        for a, n in privileged.items() if a in t.get("agents", {}))
        parts.append(f'<h3 data-tier="{esc(key)}">Tier {esc(str(t.get("episode_set", key)))} '
                     f'(version {esc(str(t.get("tier_version", "?")))}), '
                     f'<span data-key="episodes" data-value="{esc(data_value(t.get("episodes")))}">'
                     f'{esc(shown(t.get("episodes"), "{}"))}</span> held-out episodes</h3>'
                     f'<div class="scroll"><table class="sortable tier-table" data-tier="{esc(key)}"><thead><tr>'
                     f'<th>Agent</th>{head}</tr></thead><tbody>{"".join(rows)}</tbody></table></div>'
                     f'<p class="note">[95% bootstrap CI]; roll, pitch, slip, energy: mean over episodes of each '
                     f'episode\'s value.</p>{notes}')
    return "".join(parts)


def _plot(document: Mapping) -> str:
    try:
        with tempfile.TemporaryDirectory(prefix="mjnav-report-") as tmp:
            png = plot_results(document, Path(tmp) / "bench.png", "--report").read_bytes()
    except (MjnavError, KeyError, TypeError, ValueError) as e:
        return f'<h2 id="plot">Plot</h2><p class="note">The bench plot could not be drawn: {esc(str(e))}</p>'
    return (f'<h2 id="plot">Plot</h2><div class="card"><img class="plot" alt="bench plot" '
            f'src="{_data_uri(png, "image/png")}"></div>')


def _outcomes(document: Mapping) -> str:
    counts: dict = collections.defaultdict(collections.Counter)
    for r in document.get("records", []):
        counts[(tier_id(r), r["agent"])][r.get("outcome")] += 1
    legend = "".join(f'<span><i style="background:{c}"></i>{o}</span>' for o, c in OUTCOME_COLOURS.items())
    parts = [f'<h2 id="outcomes">Outcomes</h2><p class="legend">{legend}</p>']
    label_w, bar_w, row_h = 230, 640, 26
    for key, t in document.get("tiers", {}).items():
        agents = list(t.get("agents", {}))
        tid = t.get("episode_set", key)
        svg = [f'<svg class="outcomes" data-tier="{esc(key)}" role="img" width="{label_w + bar_w + 10}" '
               f'height="{row_h * len(agents) + 4}" viewBox="0 0 {label_w + bar_w + 10} {row_h * len(agents) + 4}">'
               f'<title>Outcomes on {esc(str(tid))}</title>']
        for i, agent in enumerate(agents):
            c = counts.get((tid, agent), collections.Counter())
            total = sum(c.values())
            y = i * row_h + 2
            mark = " (privileged)" if agent in (document.get("privileged_agents") or {}) else ""
            svg.append(f'<text x="0" y="{y + 17}">{esc(_display_name(agent) + mark)}</text>')
            if not total:
                svg.append(f'<text x="{label_w}" y="{y + 17}">no records</text>')
                continue
            x = float(label_w)
            ordered = [o for o in OUTCOME_ORDER if c[o]] + sorted(o for o in c if o not in OUTCOME_ORDER)
            for outcome in ordered:
                w = bar_w * c[outcome] / total
                colour = OUTCOME_COLOURS.get(outcome, "#999999")
                svg.append(f'<rect x="{x:.1f}" y="{y}" width="{w:.1f}" height="{row_h - 6}" fill="{colour}" '
                           f'data-agent="{esc(agent)}" data-outcome="{esc(str(outcome))}" data-count="{c[outcome]}">'
                           f'<title>{esc(str(outcome))}: {c[outcome]} of {total} '
                           f'({100 * c[outcome] / total:.1f} %)</title></rect>')
                if w >= 26:
                    svg.append(f'<text x="{x + w / 2:.1f}" y="{y + 15}" text-anchor="middle" '
                               f'style="fill:#fff">{c[outcome]}</text>')
                x += w
        svg.append("</svg>")
        parts.append(f'<h3>{esc(str(tid))}</h3><div class="card">{"".join(svg)}</div>')
    return "".join(parts)


def _outcome_badge(outcome) -> str:
    cls = outcome if outcome in OUTCOME_COLOURS else "other"
    return f'<span class="outcome o-{cls}">{esc(str(outcome))}</span>'


def _episodes(document: Mapping, anchors: Mapping[str, str]) -> str:
    records = document.get("records", [])
    index = episode_indices(document)
    head = ("<th>Tier</th><th>Agent</th><th class=num>Ep</th><th class=num>World seed</th><th>Outcome</th>"
            + "".join(f'<th class="num">{esc(h)}</th>' for _k, h, _p in EPISODE_COLUMNS))
    rows = []
    for r in records:
        key = episode_key(r)
        outcome = _outcome_badge(r.get("outcome"))
        if key in anchors:
            outcome = f'<a href="#{anchors[key]}">{outcome}</a>'
        cells = [f'<td data-key="tier">{esc(tier_id(r))}</td>', f'<td data-key="agent">{esc(str(r["agent"]))}</td>',
                 _num_cell("episode", index[key], "{:d}"), _num_cell("world_seed", r["world_seed"], "{}"),
                 f'<td data-key="outcome" data-value="{esc(json.dumps(r.get("outcome")))}">{outcome}</td>']
        cells += [_num_cell(k, r.get(k), p) for k, p in ((k, p) for k, _h, p in EPISODE_COLUMNS)]
        rows.append(f'<tr data-episode="{esc(key)}">{"".join(cells)}</tr>')
    return (f'<h2 id="episodes-section">Episodes</h2><div class="filter"><input id="episode-filter" type="search" '
            f'placeholder="filter: words that must all appear, e.g. high stuck astar" aria-label="filter episodes">'
            f'<span class="note">showing <b id="episode-count">{len(rows)}</b> of {len(rows)}; '
            f'click a column header to sort</span></div><div class="scroll tall"><table id="episodes" '
            f'class="sortable"><thead><tr>{head}</tr></thead><tbody>{"".join(rows)}</tbody></table></div>')


def _video_tag(path, out_dir: Path) -> str:
    path = Path(path)
    try:
        rel = os.path.relpath(path.resolve(), out_dir.resolve())
    except (OSError, ValueError):
        rel = None
    if rel is not None and not rel.startswith(".."):
        src = "/".join(Path(rel).parts)
    else:
        data = path.read_bytes()
        if len(data) <= EMBED_VIDEO_LIMIT:
            src = _data_uri(data, "video/mp4")
        else:
            src = "videos/" + path.name
            write_bytes_atomic(out_dir / "videos" / path.name, data, "--report")
    return f'<video controls preload="metadata" src="{esc(src, quote=True)}"></video>'


def _caption(document: Mapping, r: Mapping, episode: int) -> str:
    badge = '<span class="badge">privileged</span>' if r["agent"] in (document.get("privileged_agents") or {}) else ""
    return (f'<b>{esc(_display_name(str(r["agent"])))}</b>{badge} on {esc(tier_id(r))}, episode {episode} (world '
            f'seed {r["world_seed"]}): {_outcome_badge(r["outcome"])} after {r["steps"]} steps, '
            f'{esc(shown(r.get("time_s"), "{:.1f}"))} s')


def _failures(document: Mapping, images: Mapping, videos: Mapping, out_dir: Path, anchors: Mapping) -> str:
    failed = failed_records(document)
    index = episode_indices(document)
    cards = []
    for r in failed:
        key = episode_key(r)
        if key not in anchors:
            continue
        item = images.get(key)
        item = {"png": item} if isinstance(item, (bytes, bytearray)) else dict(item or {})
        img = (f'<img alt="top view of the end of {esc(key)}" src="{_data_uri(bytes(item["png"]), "image/png")}">'
               if item.get("png") else "")
        note = ""
        if item.get("error"):
            note = f'<br><span class="warn">not rendered: {esc(str(item["error"]))}</span>'
        elif item.get("outcome") is not None and (item.get("outcome"), item.get("steps")) != (r["outcome"], r["steps"]):
            note = (f'<br><span class="warn">the replay ended {esc(str(item["outcome"]))} after {item.get("steps")} '
                    f'steps: the agent is not deterministic</span>')
        elif item.get("outcome") is not None:
            note = '<br><span class="note">replayed: same outcome and step count</span>'
        video = _video_tag(videos[key], out_dir) if key in videos else ""
        cards.append(f'<figure class="failure card" id="{anchors[key]}" data-episode="{esc(key)}">{img}{video}'
                     f'<figcaption>{_caption(document, r, index[key])}{note}</figcaption></figure>')
    rest = len(failed) - len(cards)
    intro = (f'<p class="note">{len(failed)} failed episode(s); the top view of the end of each, with the path '
             f'driven (yellow), the LiDAR scan (red) and the goal (green).'
             + (f' {rest} more not rendered (the render limit); filter the episode table by outcome to see them.'
                if rest else "") + "</p>")
    by_key = {episode_key(r): r for r in document.get("records", [])}
    others = [(k, p) for k, p in videos.items() if k not in anchors]
    extra = ""
    if others:
        extra = '<h2 id="videos">Recorded videos</h2><div class="grid">' + "".join(
            f'<figure class="card" data-episode="{esc(k)}">{_video_tag(p, out_dir)}<figcaption>'
            f'{_caption(document, by_key[k], index[k]) if k in by_key else esc(k)}</figcaption></figure>'
            for k, p in others) + "</div>"
    return f'<h2 id="failures">Failed episodes</h2>{intro}<div class="grid">{"".join(cards)}</div>{extra}'


# ---- the page ----------------------------------------------------------------------
def render_html(document: Mapping, out_dir, failure_images: Optional[Mapping] = None,
                videos: Optional[Mapping] = None) -> str:
    """The page's HTML text (see :func:`write_html_report`)."""
    out_dir = Path(out_dir)
    images = dict(failure_images or {})
    videos = {k: Path(v) for k, v in (videos or {}).items()}
    failed_keys = [episode_key(r) for r in failed_records(document)]
    shown_keys = [k for k in failed_keys if k in images or k in videos]
    anchors = {k: f"fail-{i}" for i, k in enumerate(shown_keys)}
    body = "".join((_meta(document), _tier_tables(document), _plot(document), _outcomes(document),
                    _episodes(document, anchors), _failures(document, images, videos, out_dir, anchors)))
    title = "mjnav bench report: " + ", ".join(t.get("episode_set", k) for k, t in document.get("tiers", {}).items())
    csp = ("default-src 'none'; img-src data:; media-src data: 'self'; style-src 'unsafe-inline'; "
           "script-src 'unsafe-inline'")
    return (f'<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
            f'<meta http-equiv="Content-Security-Policy" content="{csp}">'
            f'<meta name="viewport" content="width=device-width, initial-scale=1">'
            f'<title>{esc(title)}</title><style>{CSS}</style></head><body>{_header(document)}<main>{body}</main>'
            f'<script>{JS}</script></body></html>\n')


def write_html_report(document: dict, out_dir, *, failure_images: Optional[dict] = None,
                      videos: Optional[dict] = None) -> Path:
    """Write ``out_dir/index.html`` (the folder is created) and return its path.

    ``document``: the bench's results (:func:`mjnav.eval.bench.results_document`, or
    its JSON read back). ``failure_images``: by :func:`episode_key`, a PNG (bytes) or a
    dict from :func:`mjnav.tools.report_failures.render_failures` (``png``, the
    replay's ``outcome`` and ``steps``, or ``error``). ``videos``: MP4 paths by
    :func:`episode_key`; one under ``out_dir`` is linked by relative path, another
    embedded (copied into ``out_dir/videos`` when over :data:`EMBED_VIDEO_LIMIT`).
    Written atomically; a failed write raises one MjnavError naming ``--report``.
    """
    out_dir = check_output_dir(out_dir, "--report")
    text = render_html(document, out_dir, failure_images, videos)
    return write_bytes_atomic(out_dir / "index.html", text.encode("utf-8"), "--report")


def video_map(video_paths) -> dict[str, Path]:
    """``videos`` for :func:`write_html_report` from what the bench recorded: a mapping
    already keyed by :func:`episode_key`, or summaries of
    :func:`mjnav.tools.video.record_episode_video` (``path`` and ``record``)."""
    if not video_paths:
        return {}
    if isinstance(video_paths, Mapping):
        return {str(k): Path(v) for k, v in video_paths.items()}
    return {episode_key(s["record"]): Path(s["path"]) for s in video_paths}


def report_for_bench(document: dict, out_dir, video_paths: "Mapping | Iterable[dict] | None" = None, *,
                     progress: bool = True, limit: int = report_failures.DEFAULT_LIMIT,
                     step_timeout: Optional[float] = report_failures.DEFAULT_AGENT_STEP_TIMEOUT_S) -> Path:
    """What ``mjnav bench --report DIR`` does after the bench: replay and render its
    failed episodes (:func:`~mjnav.tools.report_failures.render_failures`, a tqdm bar
    on stderr if ``progress``; PNGs also in ``DIR/failures``), then write the page.
    ``limit``: failures rendered at most; ``step_timeout``: seconds an agent call may take
    (the bench's ``--agent-step-timeout``; None: no limit). Returns the page's path. An
    agent or GL failure during the renders is noted on the page, not raised: the results
    are already known."""
    out_dir = check_output_dir(out_dir, "--report")
    images = report_failures.render_failures(document, out_dir, limit=limit, progress=progress,
                                             step_timeout=step_timeout)
    return write_html_report(document, out_dir, failure_images=images, videos=video_map(video_paths))
