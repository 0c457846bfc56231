"""MkDocs hook: the CLI reference, generated from the argparse parsers.

A page holding the marker below gets, in its place, ``mjnav --help`` and the help of
every subcommand (the choices of the parser's subparsers action, in their order), each
as a section of its own, from ``mjnav.cli.build_parser()``: the reference cannot drift
from the command line it documents.
"""

from __future__ import annotations

import argparse
import contextlib
import os

MARKER = "<!-- mjnav cli reference -->"
WIDTH = 80
"""Columns argparse wraps the help to (it reads ``COLUMNS``)."""


@contextlib.contextmanager
def _columns(width: int):
    saved = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = str(width)
    try:
        yield
    finally:
        if saved is None:
            os.environ.pop("COLUMNS", None)
        else:
            os.environ["COLUMNS"] = saved


def _subcommands(parser: argparse.ArgumentParser):
    """(name, one-line help, parser) of every subcommand, in the parser's order."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            summaries = {choice.dest: choice.help for choice in action._choices_actions}
            for name, sub in action.choices.items():
                yield name, summaries.get(name), sub


def _block(text: str) -> str:
    return "```text\n" + text.rstrip() + "\n```\n"


def render(parser: argparse.ArgumentParser, width: int = WIDTH) -> str:
    """Markdown: the parser's help, then one section per subcommand."""
    with _columns(width):
        parts = [f"## `{parser.prog}`\n", _block(parser.format_help())]
        for name, summary, sub in _subcommands(parser):
            parts.append(f"## `{sub.prog}`\n")
            if summary:
                parts.append(f"{summary[:1].upper()}{summary[1:]}.\n")
            parts.append(_block(sub.format_help()))
    return "\n".join(parts)


def _build_parser() -> argparse.ArgumentParser:
    import mjnav.cli

    return mjnav.cli.build_parser()


def on_page_markdown(markdown, page, config, files):
    if MARKER not in markdown:
        return markdown
    return markdown.replace(MARKER, render(_build_parser()))
