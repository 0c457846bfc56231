"""``mjnav --help``, ``--version`` and usage errors answer without the heavy libraries.

Each case runs the console script's :func:`mjnav.cli.entry` in a fresh interpreter under
``python -X importtime``, which names every module it imports (in the supervising parent
and in the child that runs the command), and checks that none of :data:`HEAVY` is among
them. Nothing here is timed: ``scripts/bench_startup.py`` measures the start-up.
"""

from __future__ import annotations

import argparse
import importlib.metadata
import os
import subprocess
import sys
from pathlib import Path

import pytest

import mjnav
from mjnav.cli import COMMANDS, build_parser

ROOT = Path(__file__).resolve().parent.parent
HEAVY = ("torch", "torchrl", "tensordict", "mujoco", "dm_control", "matplotlib", "scipy", "numpy", "trimesh",
         "imageio", "ray")
"""Top-level packages that ``--help``, ``--version`` and a usage error must not import."""
ENTRY = "import sys; from mjnav.cli import entry; sys.exit(entry(sys.argv[1:]))"


def run_python(code: str, *argv: str):
    """(exit status, stdout, stderr without the import-time lines, top-level packages imported)."""
    proc = subprocess.run([sys.executable, "-X", "importtime", "-c", code, *argv], cwd=ROOT,
                          env={**os.environ, "MUJOCO_GL": "egl"}, capture_output=True, text=True, timeout=300)
    packages, other = set(), []
    for line in proc.stderr.splitlines():
        if line.startswith("import time:"):
            packages.add(line.rsplit("|", 1)[-1].strip().split(".")[0])
        else:
            other.append(line)
    return proc.returncode, proc.stdout, "".join(f"{line}\n" for line in other), packages


def run_cli(*argv: str):
    rc, out, err, packages = run_python(ENTRY, *argv)
    heavy = sorted(packages & set(HEAVY))
    assert not heavy, f"mjnav {' '.join(argv)} imported {', '.join(heavy)}"
    return rc, out, err


def test_the_import_log_names_what_was_imported():
    """The check sees a heavy import when there is one (else the tests below would prove nothing)."""
    rc, _out, _err, packages = run_python("import numpy")
    assert rc == 0 and "numpy" in packages and "encodings" in packages


def test_top_level_help_lists_every_command():
    rc, out, err = run_cli("--help")
    assert rc == 0, err
    assert out.startswith("usage: mjnav ") and "--version" in out
    for name in COMMANDS:
        assert f"\n    {name} " in out, f"{name} is missing from mjnav --help:\n{out}"


@pytest.mark.parametrize("command", COMMANDS)
def test_command_help(command):
    rc, out, err = run_cli(command, "--help")
    assert rc == 0, err
    assert out.startswith(f"usage: mjnav {command} "), out


@pytest.mark.parametrize("argv", [*([name, "--no-such-flag"] for name in COMMANDS), [], ["no-such-command"],
                                  ["train", "--lr", "fast"], ["bench", "--videos", "many"]],
                         ids=lambda argv: " ".join(argv) or "no-arguments")
def test_usage_errors_are_one_line(argv):
    rc, out, err = run_cli(*argv)
    assert rc == 2, err
    assert err.count("\n") == 1 and ": error: " in err and "Traceback" not in err, err
    assert err.startswith("mjnav") and "--help" in err, err
    assert out == ""


def test_version_names_mjnav_and_the_simulator():
    rc, out, err = run_cli("--version")
    assert rc == 0, err
    assert out.count("\n") == 1, out
    assert out.startswith(f"mjnav {mjnav.__version__} (")
    assert f"mujoco {importlib.metadata.version('mujoco')}" in out
    assert f"dm-control {importlib.metadata.version('dm-control')}" in out


def test_build_parser_knows_every_command():
    subparsers = [a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction)]
    assert len(subparsers) == 1
    assert list(subparsers[0].choices) == list(COMMANDS)
    args = build_parser().parse_args(["train", "--utd-ratio", "0.5"])  # the flags generated from DQNConfig
    assert args.command == "train" and args.cfg_utd_ratio == 0.5


def test_a_gl_backend_that_fails_to_load_in_run_is_still_one_line(tmp_path):
    """mujoco now loads inside the command's run: a GL backend whose library is missing
    (here a PyOpenGL that cannot load EGL) is still the one ``mjnav: error:`` line, and
    ``--help`` does not need it at all."""
    fake = tmp_path / "OpenGL"
    fake.mkdir()
    (fake / "__init__.py").write_text('raise ImportError("Unable to load EGL library (a stand-in)")\n')
    env = {**os.environ, "MUJOCO_GL": "egl", "PYTHONPATH": os.pathsep.join([str(tmp_path), str(ROOT)])}
    command = [sys.executable, "-c", ENTRY]
    helped = subprocess.run([*command, "perf", "--help"], cwd=ROOT, env=env, capture_output=True, text=True,
                            timeout=300)
    assert helped.returncode == 0 and helped.stdout.startswith("usage: mjnav perf"), helped.stderr
    done = subprocess.run([*command, "perf", "--tier", "low-v1", "--steps", "1"], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 2 and done.stderr.count("\n") == 1 and "Traceback" not in done.stderr, done.stderr
    assert done.stderr.startswith("mjnav: error: MUJOCO_GL='egl' failed to load (ImportError: Unable to load EGL")
    assert "apt-get install libegl1" in done.stderr


def test_build_parser_is_light():
    """The documentation's CLI reference calls build_parser(): it loads no heavy library either."""
    code = ("import sys; from mjnav.cli import COMMANDS, build_parser; p = build_parser(); "
            "p.parse_args(['bench', '--tier', 'low']); print(len(COMMANDS))")
    rc, out, err, packages = run_python(code)
    assert rc == 0, err
    assert out.strip() == str(len(COMMANDS))
    assert not packages & set(HEAVY), sorted(packages & set(HEAVY))
