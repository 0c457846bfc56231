#!/usr/bin/env bash
# Install mjnav from nothing: system packages for headless EGL rendering (and chromium, for the
# HTML report's browser test: tests/test_report_html.py), then a
# virtual environment in .venv with the CPU build of torch and mjnav itself.
set -euo pipefail
cd "$(dirname "$0")/.."
if command -v apt-get >/dev/null 2>&1; then
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update -qq
  $SUDO env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libegl1 libegl-mesa0 libgl1-mesa-dri libgles2 chromium >/dev/null
fi
PY="${PYTHON:-python3}"
[ -x .venv/bin/python ] || "$PY" -m venv .venv
. .venv/bin/activate
python -m pip install -q --upgrade pip
# Pinned first: an unpinned torch resolves to a multi-GB CUDA build.
python -m pip install -q "torch==2.13.0"
# Every package at the exact version of the lock file (the same physics on every install;
# README, "Reproducibility", says how to move it forward), then mjnav itself without
# resolving again.
python -m pip install -q -r requirements.lock
# setuptools prints an information notice ("Editable installation ... folders with the
# same name as your package") for every editable install of a package-dir layout like
# ours; it is expected and not a problem, so it is filtered here (and only here).
# The ray extra is installed too, so that the Ray bench tests run for real (CI runs this script),
# and the docs extra, so that CI builds the documentation site (mkdocs.yml).
PYTHONWARNINGS="ignore:Editable installation" python -m pip install -q --no-deps -e ".[test,ray,docs]"
python -m pip check >/dev/null || { python -m pip check; exit 1; }
echo "mjnav installed in .venv"
