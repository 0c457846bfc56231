"""The inline style sheet and script of the bench's HTML report (:mod:`mjnav.tools.report_html`).

Kept apart from the page builder so each stays short. The script is plain ES5-ish
JavaScript with no library: click a header of a ``table.sortable`` to sort it by that
column (numbers by their ``data-value``, missing values last), and type in
``#episode-filter`` to show only the episode rows holding every word typed.
"""

CSS = """
:root { --fg: #1d2330; --muted: #5b6475; --line: #dde2ea; --bg: #f6f8fb; --card: #fff; --accent: #2f6fdf; }
* { box-sizing: border-box; }
body { margin: 0; font: 14px/1.45 system-ui, -apple-system, "Segoe UI", Roboto, sans-serif; color: var(--fg);
       background: var(--bg); }
main { max-width: 1280px; margin: 0 auto; padding: 0 20px 40px; }
header.top { background: #1d2330; color: #fff; padding: 18px 20px; }
header.top h1 { margin: 0 auto; max-width: 1240px; font-size: 22px; font-weight: 600; }
header.top p { margin: 4px auto 0; max-width: 1240px; color: #c6cede; }
nav { max-width: 1240px; margin: 8px auto 0; }
nav a { color: #9cc0ff; margin-right: 16px; text-decoration: none; }
h2 { font-size: 18px; margin: 28px 0 10px; padding-bottom: 4px; border-bottom: 2px solid var(--line); }
h3 { font-size: 15px; margin: 18px 0 6px; }
code { font: 12.5px/1.4 ui-monospace, SFMono-Regular, Menlo, Consolas, monospace; background: #eef1f6;
       padding: 1px 4px; border-radius: 3px; word-break: break-all; }
.card { background: var(--card); border: 1px solid var(--line); border-radius: 8px; padding: 12px 14px; }
dl.meta { display: grid; grid-template-columns: max-content 1fr; gap: 4px 16px; margin: 0; }
dl.meta dt { color: var(--muted); }
dl.meta dd { margin: 0; }
.scroll { overflow: auto; border: 1px solid var(--line); border-radius: 8px; background: var(--card); }
.scroll.tall { max-height: 70vh; }
table { border-collapse: collapse; width: 100%; font-variant-numeric: tabular-nums; }
th, td { padding: 5px 9px; border-bottom: 1px solid var(--line); text-align: left; white-space: nowrap; }
th { background: #eef1f6; font-weight: 600; position: sticky; top: 0; z-index: 1; }
td.num, th.num { text-align: right; }
tbody tr:nth-child(even) { background: #fafbfd; }
tbody tr:hover { background: #eef4ff; }
table.sortable th { cursor: pointer; user-select: none; }
table.tier-table th { white-space: normal; vertical-align: bottom; }
table.sortable th:hover { background: #e2e8f2; }
th[aria-sort="ascending"]::after { content: " \\25B2"; font-size: 10px; }
th[aria-sort="descending"]::after { content: " \\25BC"; font-size: 10px; }
tr.privileged td { color: #5b4a00; background: #fff9e0; }
.badge { display: inline-block; font-size: 11px; padding: 0 6px; border-radius: 9px; margin-left: 6px;
         background: #f0d98c; color: #4a3b00; }
.id { color: var(--muted); font-size: 12px; margin-left: 6px; }
.note { color: var(--muted); font-size: 13px; margin: 6px 0; }
.outcome { display: inline-block; padding: 0 7px; border-radius: 9px; color: #fff; font-size: 12px; }
.o-success { background: #2e9d5b; } .o-collision { background: #d64545; } .o-tipped { background: #8e44ad; }
.o-stuck { background: #e08a00; } .o-timeout { background: #6c7a89; } .o-diverged { background: #222; }
.o-other { background: #999; }
.legend span { margin-right: 14px; font-size: 13px; }
.legend i { display: inline-block; width: 11px; height: 11px; border-radius: 2px; margin-right: 4px;
            vertical-align: -1px; }
.filter { display: flex; gap: 12px; align-items: center; margin: 8px 0; }
.filter input { font: inherit; padding: 6px 10px; width: 420px; max-width: 100%; border: 1px solid #b9c2d0;
                border-radius: 6px; }
img.plot { max-width: 100%; height: auto; display: block; margin: 0 auto; }
.grid { display: grid; grid-template-columns: repeat(auto-fill, minmax(300px, 1fr)); gap: 14px; }
figure { margin: 0; }
figure img, figure video { width: 100%; height: auto; display: block; border-radius: 4px; background: #000; }
figure video { margin-top: 6px; }
figcaption { font-size: 13px; margin-top: 6px; }
figcaption .warn { color: #b03030; }
svg.outcomes { max-width: 100%; height: auto; }
svg text { font: 12px system-ui, sans-serif; fill: var(--fg); }
a { color: var(--accent); }
"""

JS = """
(function () {
  "use strict";
  function key(cell) {
    var v = cell.getAttribute("data-value");
    if (v === null) { return cell.textContent.trim().toLowerCase(); }
    if (v === "null" || v === "") { return null; }
    var n = Number(v);
    return isNaN(n) ? v.toLowerCase() : n;
  }
  function sortBy(table, th, col) {
    var body = table.tBodies[0];
    var rows = Array.prototype.slice.call(body.rows);
    var asc = th.getAttribute("aria-sort") !== "ascending";
    Array.prototype.forEach.call(table.tHead.rows[0].cells, function (h) { h.removeAttribute("aria-sort"); });
    th.setAttribute("aria-sort", asc ? "ascending" : "descending");
    rows.sort(function (a, b) {
      var x = key(a.cells[col]), y = key(b.cells[col]);
      if (x === y) { return 0; }
      if (x === null) { return 1; }
      if (y === null) { return -1; }
      return (x < y ? -1 : 1) * (asc ? 1 : -1);
    });
    rows.forEach(function (r) { body.appendChild(r); });
  }
  Array.prototype.forEach.call(document.querySelectorAll("table.sortable"), function (table) {
    Array.prototype.forEach.call(table.tHead.rows[0].cells, function (th, col) {
      th.title = "click to sort";
      th.tabIndex = 0;
      th.addEventListener("click", function () { sortBy(table, th, col); });
      th.addEventListener("keydown", function (e) { if (e.key === "Enter") { sortBy(table, th, col); } });
    });
  });
  var box = document.getElementById("episode-filter");
  var table = document.getElementById("episodes");
  var shown = document.getElementById("episode-count");
  if (box && table && shown) {
    box.addEventListener("input", function () {
      var words = box.value.toLowerCase().split(/\\s+/).filter(Boolean);
      var n = 0;
      Array.prototype.forEach.call(table.tBodies[0].rows, function (r) {
        var text = r.textContent.toLowerCase();
        var ok = words.every(function (w) { return text.indexOf(w) >= 0; });
        r.hidden = !ok;
        if (ok) { n += 1; }
      });
      shown.textContent = String(n);
    });
  }
})();
"""
