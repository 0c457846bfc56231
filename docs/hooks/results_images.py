"""MkDocs hook: the committed result images (``results/**/*.png``) in the site.

The figures the results and training pages show (validation curves, bench plots) are
committed once, under ``results/`` beside the JSON they were drawn from, not copied into
``docs/``. This hook adds each of them to the site at the same relative path, so a page
embeds ``results/issue21/curves-v1.png`` (relative to ``docs/``) and ``mkdocs build
--strict`` checks the link like any other.
"""

from __future__ import annotations

import pathlib

from mkdocs.structure.files import File

ROOT = pathlib.Path(__file__).resolve().parents[2]


def on_files(files, config):
    for path in sorted((ROOT / "results").rglob("*.png")):
        files.append(File(path.relative_to(ROOT).as_posix(), src_dir=str(ROOT), dest_dir=config["site_dir"],
                          use_directory_urls=config["use_directory_urls"]))
    return files
