"""MkDocs hook: lay out the installed package tree for griffe's static analysis.

pyproject.toml installs the top-level folders ``tasks/``, ``agents/``, ``eval/`` and
``assets/`` as ``mjnav.tasks``, ``mjnav.agents``, ``mjnav.eval`` and ``mjnav.assets``
(``[tool.setuptools.package-dir]``), a layout griffe cannot see from the source tree.
Before mkdocstrings loads anything, this hook writes ``build/docs-api/mjnav/``: one
symbolic link per entry of ``mjnav/`` plus one per mapped subpackage, read from
pyproject.toml. mkdocs.yml points the python handler's ``paths`` at ``build/docs-api``.
"""

from __future__ import annotations

import os
import pathlib
import shutil
try:
    import tomllib
except ImportError:  # Python 3.10
    from pip._vendor import tomli as tomllib

from mkdocs.plugins import event_priority

ROOT = pathlib.Path(__file__).resolve().parents[2]
LAYOUT = ROOT / "build" / "docs-api"


def build_layout(root: pathlib.Path = ROOT, layout: pathlib.Path = LAYOUT) -> pathlib.Path:
    """Write the symlinked ``mjnav`` package under ``layout`` and return ``layout``."""
    package_dir = tomllib.loads((root / "pyproject.toml").read_text())["tool"]["setuptools"]["package-dir"]
    package = layout / "mjnav"
    if layout.exists():
        shutil.rmtree(layout)
    package.mkdir(parents=True)
    for entry in (root / package_dir["mjnav"]).iterdir():
        if entry.name != "__pycache__":
            os.symlink(entry, package / entry.name)
    for name, folder in package_dir.items():
        if name != "mjnav":
            os.symlink(root / folder, package / name.split(".", 1)[1])
    return layout


@event_priority(100)  # before mkdocstrings reads its handler paths
def on_config(config):
    build_layout()
    return config
