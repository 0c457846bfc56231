"""The bench's HTML report (``mjnav bench --report DIR``): mjnav.tools.report_html and report_failures.

The fast tests read a committed results file cut to a few records; one replays a
real failed episode and renders it (EGL, as set by conftest.py). The slow test runs
the bench end to end through the CLI and opens the page in Debian's chromium through
Playwright (no browser download): no console or page error, sorting works, the
numbers in the DOM are the JSON's, and a full-page screenshot is saved under
``$MJNAV_TEST_ARTIFACTS`` (default: the test's tmp_path).
"""

from __future__ import annotations

import copy
import json
import os
import pathlib
import re
import shutil
import subprocess
import sys
from html.parser import HTMLParser

import pytest

from mjnav.errors import MjnavError
from mjnav.tools.report_failures import render_failures, select_failures
from mjnav.tools.report_html import episode_key, report_for_bench, video_map, write_html_report

ROOT = pathlib.Path(__file__).resolve().parents[1]
BENCH_FILE = ROOT / "results" / "issue20" / "bench-high-v2.json"  # five agents, one privileged
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def small_document(per_agent: int = 3) -> dict:
    """The committed high-v2 bench, its records cut to the first ``per_agent`` of each agent."""
    doc = json.loads(BENCH_FILE.read_text())
    kept, seen = [], {}
    for r in doc["records"]:
        seen[r["agent"]] = seen.get(r["agent"], 0) + 1
        if seen[r["agent"]] <= per_agent:
            kept.append(r)
    doc["records"] = kept
    return doc


class Page(HTMLParser):
    """What the tests read from the page: tier-table cells, episode rows, sources and links."""

    def __init__(self, text: str):
        super().__init__()
        self.tier_cells: dict = {}  # (tier, agent) -> {data-key: attrs}
        self.row_classes: dict = {}
        self.episode_rows: list = []
        self.episode_cells: list = []  # per row: {data-key: attrs}
        self.urls: list = []
        self.tags: list = []
        self._row = None
        self.feed(text)

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        self.tags.append(tag)
        for name in ("src", "href", "action", "poster", "data"):
            if name in a and not (tag == "meta"):
                self.urls.append(a[name])
        if tag == "tr" and "data-tier" in a:
            self._row = ("tier", (a["data-tier"], a["data-agent"]))
            self.tier_cells[self._row[1]] = {}
            self.row_classes[self._row[1]] = a.get("class", "")
        elif tag == "tr" and "data-episode" in a:
            self._row = ("episode", a["data-episode"])
            self.episode_rows.append(a["data-episode"])
            self.episode_cells.append({})
        elif tag == "td" and self._row is not None and "data-key" in a:
            if self._row[0] == "tier":
                self.tier_cells[self._row[1]][a["data-key"]] = a
            else:
                self.episode_cells[-1][a["data-key"]] = a

    def handle_endtag(self, tag):
        if tag == "tr":
            self._row = None


def _write(tmp_path, doc, **kwargs) -> tuple[str, Page]:
    path = write_html_report(doc, tmp_path / "report", **kwargs)
    assert path.name == "index.html" and path.parent.name == "report"
    text = path.read_text(encoding="utf-8")
    return text, Page(text)


def test_page_is_one_self_contained_file(tmp_path):
    text, page = _write(tmp_path, small_document())
    assert sorted(p.name for p in (tmp_path / "report").iterdir()) == ["index.html"]
    assert not re.search(r"https?://", text), "the page must not reference anything on the network"
    assert "<style>" in text and "<script>" in text
    for url in page.urls:  # images inline; links within the page
        assert url.startswith(("data:", "#")), url
    assert "link" not in page.tags  # no external style sheet
    assert text.count('<img class="plot"') == 1  # the bench plot, embedded


def test_every_tier_and_agent_number_is_in_the_page(tmp_path):
    doc = small_document()
    _text, page = _write(tmp_path, doc)
    for tier, t in doc["tiers"].items():
        for agent, m in t["agents"].items():
            cells = page.tier_cells[(tier, agent)]
            for key in ("success_rate", "spl", "collisions", "tipovers", "stuck", "timeouts", "navigation_time_s"):
                assert json.loads(cells[key]["data-value"]) == m[key], (tier, agent, key)
            for key in ("success_rate_ci95", "spl_ci95"):
                lo, hi = m[key]
                assert json.loads(cells[key]["data-lo"]) == lo and json.loads(cells[key]["data-hi"]) == hi
    # Privileged rows are marked as in the terminal table, and their note is there.
    assert "privileged" in page.row_classes[("high", "astar-oracle")]
    assert "privileged" not in page.row_classes[("high", "astar")]
    assert "sees every mover&#x27;s future position" in _text or "sees every mover's future position" in _text


def test_numbers_are_shown_as_the_terminal_table_shows_them(tmp_path):
    doc = small_document()
    text, _page = _write(tmp_path, doc)
    m = doc["tiers"]["high"]["agents"]["astar"]
    lo, hi = m["success_rate_ci95"]
    assert f'data-value="{json.dumps(m["success_rate"])}">{m["success_rate"]:.1f}</td>' in text
    assert f'data-value="{json.dumps(m["spl"])}">{m["spl"]:.2f}</td>' in text
    assert f">[{lo:.0f}, {hi:.0f}]</td>" in text


def test_episode_table_has_one_row_per_record(tmp_path):
    doc = small_document()
    _text, page = _write(tmp_path, doc)
    assert page.episode_rows == [episode_key(r) for r in doc["records"]]
    for r, cells in zip(doc["records"], page.episode_cells):
        for key in ("world_seed", "steps", "time_s", "path_length", "energy_j"):
            assert json.loads(cells[key]["data-value"]) == r[key]
        assert json.loads(cells["outcome"]["data-value"]) == r["outcome"]
    assert json.loads(page.episode_cells[1]["episode"]["data-value"]) == 1  # the held-out index


def test_missing_values_show_a_dash(tmp_path):
    doc = small_document(1)
    doc["tiers"]["high"]["agents"]["astar"]["navigation_time_s"] = None
    doc["records"][0]["energy_j"] = None
    text, page = _write(tmp_path, doc)
    assert page.tier_cells[("high", "astar")]["navigation_time_s"]["data-value"] == "null"
    assert page.episode_cells[0]["energy_j"]["data-value"] == "null"
    assert 'data-key="energy_j" data-value="null">-</td>' in text


def test_failures_and_videos_on_the_page(tmp_path):
    doc = small_document()
    failed = [r for r in doc["records"] if r["outcome"] != "success"]
    assert len(failed) >= 2
    png = PNG_SIGNATURE + b"not really an image"
    images = {episode_key(failed[0]): {"png": png, "outcome": failed[0]["outcome"], "steps": failed[0]["steps"]},
              episode_key(failed[1]): {"error": "agent 'x' failed to load"}}
    inside = tmp_path / "report" / "videos" / "a.mp4"
    inside.parent.mkdir(parents=True)
    inside.write_bytes(b"\0\0\0\x18ftypmp42")
    outside = tmp_path / "b.mp4"
    outside.write_bytes(b"\0\0\0\x18ftypisom")
    videos = {episode_key(failed[0]): inside, episode_key(doc["records"][0]): outside}
    text, page = _write(tmp_path, doc, failure_images=images, videos=videos)
    assert text.count('<figure class="failure card"') == 2
    assert "not rendered: agent &#x27;x&#x27; failed to load" in text
    assert 'src="videos/a.mp4"' in text  # under the report folder: by relative path
    assert "data:video/mp4;base64," in text  # elsewhere and small: embedded
    assert f'{len(failed) - 2} more not rendered' in text
    assert all(u.startswith(("data:", "#")) or u == "videos/a.mp4" for u in page.urls)


def test_report_folder_is_checked(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(MjnavError, match="--report"):
        write_html_report(small_document(1), blocker / "report")


def test_select_failures_takes_every_agent_in_turn():
    doc = small_document(20)
    picked = select_failures(doc, 5)
    assert len(picked) == 5
    assert len({r["agent"] for r in picked}) == 5  # one of each of the five agents first
    assert picked == [r for r in doc["records"] if r in picked]  # document order
    assert select_failures(doc, 0) == []
    with pytest.raises(MjnavError):
        select_failures(doc, -1)


def test_video_map_from_bench_summaries():
    rec = small_document(1)["records"][0]
    assert video_map([{"path": "/v/x.mp4", "record": rec}]) == {episode_key(rec): pathlib.Path("/v/x.mp4")}
    assert video_map(None) == {}


def test_failed_episode_is_replayed_and_rendered(tmp_path):
    """A real bench episode that fails (the reactive agent gets stuck on low-v2's first
    episode), replayed from the document alone and drawn from above."""
    from mjnav.eval.bench import run_bench
    doc = run_bench(["low"], ["reactive"], episodes=1, workers=1, progress=False)
    record = doc["records"][0]
    assert record["outcome"] != "success", "the test needs a failed episode"
    images = render_failures(doc, tmp_path, width=96, height=96)
    item = images[episode_key(record)]
    assert item["matches"] and (item["outcome"], item["steps"]) == (record["outcome"], record["steps"])
    assert item["png"].startswith(PNG_SIGNATURE)
    assert pathlib.Path(item["file"]).read_bytes() == item["png"]
    page = report_for_bench(json.loads(json.dumps(doc)), tmp_path / "rep", progress=False)
    assert page.read_text().count('<figure class="failure card"') == 1


def test_unloadable_agent_is_noted_not_raised(tmp_path):
    doc = copy.deepcopy(small_document(3))
    record = next(r for r in doc["records"] if r["outcome"] != "success")
    doc["records"] = [dict(record, agent="no_such_pkg.mod:make_policy")]
    images = render_failures(doc, None)
    item = images[episode_key(doc["records"][0])]
    assert "does not import" in item["error"] and "png" not in item


# ---- in a real browser --------------------------------------------------------------
def _browser():
    chromium = shutil.which("chromium")
    if chromium is None:
        pytest.skip("Debian's chromium is not installed (apt-get install chromium)")
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        pytest.skip("playwright is not installed (pip install playwright; no `playwright install` needed)")
    return chromium, sync_playwright


@pytest.mark.slow
def test_report_in_a_real_browser(tmp_path):
    chromium, sync_playwright = _browser()
    report, results = tmp_path / "report", tmp_path / "bench.json"
    cmd = [sys.executable, "-m", "mjnav.cli", "bench", "--tier", "high", "--episodes", "5",
           "--agents", "reactive,astar-oracle", "--workers", "1", "--no-progress", "--json", str(results),
           "--report", str(report), "--video-dir", str(report / "videos"), "--videos", "1", "--video-view", "top"]
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=1500,
                          env={**os.environ, "MUJOCO_GL": "egl"})
    assert proc.returncode == 0, proc.stderr[-3000:]
    doc = json.loads(results.read_text())
    index = report / "index.html"
    assert index.is_file()
    artifacts = pathlib.Path(os.environ.get("MJNAV_TEST_ARTIFACTS") or tmp_path)
    artifacts.mkdir(parents=True, exist_ok=True)
    problems = []
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=chromium)
        try:
            page = browser.new_page(viewport={"width": 1366, "height": 900})
            page.on("console", lambda m: problems.append(f"console {m.type}: {m.text}")
                    if m.type == "error" else None)
            page.on("pageerror", lambda e: problems.append(f"page error: {e}"))
            page.on("request", lambda r: problems.append(f"request: {r.url[:80]}")
                    if not r.url.startswith(("file:", "data:")) else None)
            page.goto(index.as_uri())
            page.wait_for_load_state("load")

            # The numbers in the DOM are the JSON's.
            for tier, t in doc["tiers"].items():
                for agent, m in t["agents"].items():
                    row = page.locator(f'table.tier-table tr[data-tier="{tier}"][data-agent="{agent}"]')
                    for key, shown in (("success_rate", f"{m['success_rate']:.1f}"), ("spl", f"{m['spl']:.2f}"),
                                       ("collisions", str(m["collisions"])), ("stuck", str(m["stuck"]))):
                        cell = row.locator(f'td[data-key="{key}"]')
                        assert json.loads(cell.get_attribute("data-value")) == m[key]
                        assert cell.inner_text().strip() == shown
            rows = page.locator("#episodes tbody tr")
            assert rows.count() == len(doc["records"])
            dom_steps = page.eval_on_selector_all(
                '#episodes tbody td[data-key="steps"]', "cells => cells.map(c => Number(c.dataset.value))")
            assert dom_steps == [r["steps"] for r in doc["records"]]

            # Clicking a header sorts; clicking again reverses.
            steps_header = page.locator("#episodes thead th", has_text="Steps")
            steps_header.click()
            ascending = page.eval_on_selector_all(
                '#episodes tbody td[data-key="steps"]', "cells => cells.map(c => Number(c.dataset.value))")
            assert ascending == sorted(r["steps"] for r in doc["records"])
            assert steps_header.get_attribute("aria-sort") == "ascending"
            steps_header.click()
            descending = page.eval_on_selector_all(
                '#episodes tbody td[data-key="steps"]', "cells => cells.map(c => Number(c.dataset.value))")
            assert descending == sorted(ascending, reverse=True)

            # The filter keeps the rows holding every word.
            page.fill("#episode-filter", "astar-oracle success")
            expected = sum(r["agent"] == "astar-oracle" and r["outcome"] == "success" for r in doc["records"])
            assert page.locator("#episodes tbody tr:visible").count() == expected
            assert page.inner_text("#episode-count") == str(expected)
            page.fill("#episode-filter", "")

            # Failed episodes: a top view each (up to the cap), and the recorded videos play.
            failed = [r for r in doc["records"] if r["outcome"] != "success"]
            assert page.locator("figure.failure img").count() == min(len(failed), 24)
            page.wait_for_function("Array.from(document.querySelectorAll('video')).every(v => v.readyState >= 1 "
                                   "|| v.error)", timeout=15000)
            videos = page.eval_on_selector_all("video", "vs => vs.map(v => [v.readyState, v.error && v.error.code])")
            assert len(videos) == len(doc["agents"]) and all(err is None for _state, err in videos), videos

            shot = artifacts / "report_full_page.png"
            page.screenshot(path=str(shot), full_page=True)
        finally:
            browser.close()
    assert shot.is_file() and shot.stat().st_size > 0
    assert not problems, problems
