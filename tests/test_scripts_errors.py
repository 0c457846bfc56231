"""The measurement scripts keep the reliability contract: a bad input is one stderr line and exit 2.

Each case runs the script as a user would (its own subprocess, from the repository root)
with an input it must refuse, and checks the exit status, that stderr is exactly one line
naming the script, and that no Python traceback reaches the user.
"""
from __future__ import annotations

import pathlib
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]

CASES = [
    ("block_cost", ["--tier", "nosuch"], "unknown tier"),
    ("block_cost", ["--block", "nosuch"], "unknown block"),
    ("block_cost", ["--steps", "5"], "at least 10"),
    ("ray_culling_ab", ["--tier", "nosuch"], "unknown tier"),
    ("world_generation_ab", ["--tiers", "nosuch", "--seeds", "1", "--repeats", "1"], "unknown tier"),
    ("world_generation_ab", ["--baseline", "no-such-revision", "--seeds", "1", "--repeats", "1"], "--baseline"),
    ("compare_kernels", ["--tier", "nosuch", "--out", "{tmp}"], "unknown tier"),
    ("terrain_vs_flat", ["--tier", "nosuch"], "unknown tier"),
    ("stuck_causes", ["--agent", "nosuch", "--tiers", "low-v2", "--episodes", "1"], "unknown agent"),
    ("stuck_causes", ["--agent", "astar", "--tiers", "low-v2", "--episodes", "1", "--no-stop"], "action_value"),
    ("stuck_causes", ["--no-stop", "--stop-gate"], "exclude each other"),
    ("stuck_causes", ["--tiers", "high-v1"], "v2 tier ids"),
]


@pytest.mark.parametrize("script,args,fragment", CASES, ids=[f"{c[0]}-{i}" for i, c in enumerate(CASES)])
def test_bad_input_is_one_line_and_exit_2(script, args, fragment, tmp_path):
    args = [a.replace("{tmp}", str(tmp_path)) for a in args]
    done = subprocess.run([sys.executable, str(ROOT / "scripts" / f"{script}.py"), *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=300)
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 2, done.stderr
    assert "Traceback" not in done.stderr
    assert len(lines) == 1, done.stderr
    assert lines[0].startswith(f"{script}: error: ") and fragment in lines[0], lines[0]
