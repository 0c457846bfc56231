"""The documentation: README stays short and keeps its two commands; the site builds
with ``mkdocs build --strict`` and its CLI reference holds every command's help."""

import argparse
import html
import os
import pathlib
import re
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent
README_MAX_LINES = 160
TWO_COMMANDS = (
    "bash scripts/install.sh && . .venv/bin/activate && mjnav bench --tier high",
    "bash scripts/install.sh && . .venv/bin/activate && MUJOCO_GL=egl python -m pytest -q --slow",
)


def _words(text: str) -> str:
    """Text with every run of whitespace made one space, and none after a hyphen: argparse
    wraps to the terminal's width, at spaces and after the hyphens of hyphenated words."""
    return re.sub(r"- ", "-", " ".join(text.split()))


def test_readme_is_short_and_has_the_two_commands():
    lines = (ROOT / "README.md").read_text(encoding="utf-8").splitlines()
    assert len(lines) <= README_MAX_LINES, f"README.md has {len(lines)} lines; the reference belongs in docs/"
    for command in TWO_COMMANDS:
        assert command in lines, f"README.md lacks the command line {command!r}"


@pytest.mark.slow
def test_docs_build_strict_with_every_command_in_the_cli_reference(tmp_path):
    site = tmp_path / "site"
    proc = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(site)],
                          cwd=ROOT, capture_output=True, text=True, timeout=600,
                          env={**os.environ, "NO_MKDOCS_2_WARNING": "1"})
    assert proc.returncode == 0, proc.stdout + proc.stderr

    import mjnav.cli

    parser = mjnav.cli.build_parser()
    subparsers = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    page = (site / "cli" / "index.html").read_text(encoding="utf-8")
    text = _words(html.unescape(re.sub(r"<[^>]+>", "", page)))
    assert _words(parser.format_help()) in text, "the CLI reference lacks `mjnav --help`"
    for name in mjnav.cli.COMMANDS:
        assert name in subparsers.choices, f"mjnav.cli.COMMANDS names {name!r} but the parser has no such command"
        assert _words(subparsers.choices[name].format_help()) in text, \
            f"the CLI reference lacks `mjnav {name} --help`"
