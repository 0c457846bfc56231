"""Generated sections of markdown files: ``mjnav report --update`` and ``--check``.

A block is the lines between ``<!-- mjnav report: ARGS -->`` and
``<!-- /mjnav report -->`` (the format is described in :mod:`mjnav.eval.report`).
Markers inside fenced code (``` or ~~~) are examples, not blocks. :func:`update`
rewrites every block of the files from its ARGS, writing a file (atomically) only
when a block changed; :func:`check` names each block whose text differs from what
``--update`` would write. A marker that cannot be read, a block left open, or a
block whose files cannot be reported is one MjnavError naming file:line.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

from mjnav.errors import MjnavError
from mjnav.eval.report_args import parse_marker
from mjnav.eval.report_markdown import report
from mjnav.io import read_text, write_bytes_atomic

OPEN = re.compile(r"^\s*<!--\s*mjnav report:(?P<args>.*?)-->\s*$")
"""The line that opens a block; ``args`` are the words of ``mjnav report``."""
CLOSE = re.compile(r"^\s*<!--\s*/mjnav report\s*-->\s*$")
"""The line that closes a block."""
MARKER_LIKE = re.compile(r"^\s*<!--\s*/?\s*mjnav report")
"""A line meant as a marker (malformed unless it matches OPEN or CLOSE)."""
FENCE = re.compile(r"^ {0,3}(?P<fence>`{3,}|~{3,})")


@dataclass(frozen=True)
class Block:
    """One generated section of a markdown file."""

    line: int
    """1-based line of the opening marker."""
    args: str
    start: int
    """Index of the block's first generated line (the one after the opening marker)."""
    end: int
    """Index of the closing marker's line."""


def _lines(text: str) -> list[str]:
    # Split on "\n" only (str.splitlines would also split on form feeds and U+2028 and so
    # change the file's other lines when it is written back); each line keeps its end.
    return [part for part in re.split(r"(?<=\n)", text) if part]


def find_blocks(lines: list[str], shown: str) -> list[Block]:
    """The blocks of a markdown file's lines; MjnavError for a malformed or unclosed marker."""
    blocks, opened, fence = [], None, None
    for i, raw in enumerate(lines):
        line = raw.rstrip("\r\n")
        if opened is None:
            m = FENCE.match(line)
            if fence is not None:
                if m and m["fence"][0] == fence[0] and len(m["fence"]) >= len(fence) and not line.strip(fence[0]):
                    fence = None
                continue
            if m:
                fence = m["fence"]
                continue
        if OPEN.match(line):
            if opened is not None:
                raise MjnavError(f"{shown}:{i + 1}: a mjnav report block opens inside the block of line "
                                 f"{opened[0] + 1}; close that one first with <!-- /mjnav report -->")
            opened = (i, OPEN.match(line)["args"].strip())
        elif CLOSE.match(line):
            if opened is None:
                raise MjnavError(f"{shown}:{i + 1}: <!-- /mjnav report --> closes no block")
            blocks.append(Block(opened[0] + 1, opened[1], opened[0] + 1, i))
            opened = None
        elif MARKER_LIKE.match(line):
            raise MjnavError(f"{shown}:{i + 1}: malformed marker {line.strip()[:80]!r}; a block opens with "
                             "<!-- mjnav report: FILES [--table ...] --> and closes with <!-- /mjnav report -->")
    if opened is not None:
        raise MjnavError(f"{shown}:{opened[0] + 1}: the mjnav report block is never closed "
                         "(add a line <!-- /mjnav report -->)")
    return blocks


def repo_root(markdown: Path) -> Path:
    """The folder that a marker's file paths are relative to: the nearest one above
    ``markdown`` with a ``.git``, else the markdown file's own folder."""
    folder = markdown.resolve().parent
    return next((p for p in (folder, *folder.parents) if (p / ".git").exists()), folder)


def generate(block: Block, base: Path, shown: str) -> str:
    """The markdown that belongs in ``block`` now."""
    try:
        files, table, groups, upto = parse_marker(block.args)
        return report(files, table, groups, base, upto)[1]
    except MjnavError as e:
        raise MjnavError(f"{shown}:{block.line}: {e}") from None


def _normal(text: str) -> str:
    return "\n".join(line.rstrip() for line in text.splitlines()).strip("\n")


def _scan(path, shown: "str | None" = None):
    """(text, lines, [(block, generated text, stale?)]) of one markdown file."""
    path = Path(path)
    shown = str(path) if shown is None else shown
    text = read_text(path, shown, "markdown")
    lines = _lines(text)
    base = repo_root(path)
    out = []
    for b in find_blocks(lines, shown):
        fresh = generate(b, base, shown)
        out.append((b, fresh, _normal("".join(lines[b.start:b.end])) != _normal(fresh)))
    return text, lines, out


def check(paths) -> tuple[list[str], list[str]]:
    """(one line per stale block, one summary line per file) for the markdown ``paths``."""
    stale, summary = [], []
    for path in paths:
        shown = str(path)
        _text, _lines_, blocks = _scan(path, shown)
        bad = [b for b, _fresh, is_stale in blocks if is_stale]
        stale += [f"{shown}:{b.line}: block <!-- mjnav report: {b.args} --> differs from its files; "
                  f"run mjnav report --update {shown}" for b in bad]
        summary.append(f"{shown}: {len(blocks)} mjnav report block{'s' if len(blocks) != 1 else ''}"
                       + (f", {len(bad)} out of date" if bad else ", up to date" if blocks else ""))
    return stale, summary


def update(paths) -> list[str]:
    """Regenerate every block of the markdown ``paths``; one summary line per file."""
    summary = []
    for path in paths:
        shown = str(path)
        text, lines, blocks = _scan(path, shown)
        newline = "\r\n" if "\r\n" in text else "\n"
        changed = 0
        for b, fresh, is_stale in reversed(blocks):
            if is_stale:
                # Blank lines around the tables: markdown then never reads a marker as part of them.
                lines[b.start:b.end] = [line + newline for line in ["", *fresh.strip("\n").split("\n"), ""]]
                changed += 1
        if changed:
            write_bytes_atomic(Path(path), "".join(lines).encode("utf-8"), "--update")
        summary.append(f"{shown}: {len(blocks)} mjnav report block{'s' if len(blocks) != 1 else ''}, "
                       f"{changed} regenerated")
    return summary
