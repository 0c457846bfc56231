#!/usr/bin/env python
"""Outsider sweep: use mjnav the way a stranger would, and check that it fails well.

The reliability contract (README, "Agent contract, enforced", and the issue "Nothing
crashes, hangs, lies or loses work") says that every bad input ends a command with
ONE line on stderr (``mjnav <cmd>: error: ...``) and exit status 2: never a Python
traceback, never a hang, never exit 0 while doing something wrong, and no hidden
temporary file (``.NAME.XXXX.partial.mp4``, ``.last.pt.XXXX``) left behind.

This script runs a catalog of such outsider cases, each as its own subprocess in its
own temporary directory (the working directory of the case, also on ``PYTHONPATH`` so
that plug-in agents written there import), and classifies every result:

* ``error`` cases must exit 2 (137 for an agent that SIGKILLs itself, as README says)
  with exactly one non-empty stderr line and no traceback (a stderr line without the
  expected fragment is only a warning);
* ``ok`` cases must exit 0 (and leave the files they name);
* a case that runs past its timeout is a HANG; hidden files left in the case's
  directory are ``leftover-temp``; processes of the case still alive after it exited
  are ``orphan-process``.

CLI cases run ``python -m mjnav.cli ...``; Python API cases run ``python -c CODE``,
where a ``MjnavError`` (the one error type for bad input) becomes one stderr line and
exit 2, and any other exception is left to print its traceback. Cases are cheap:
``--tier low-v1``, one episode, 50 perf steps, 160x120 top-view videos, two-episode
training runs of 20 steps. Read-only-directory cases are skipped when running as root,
which ignores permissions. Nothing is written outside the sweep's temporary folder
but Ray's own session files (the episode-set cases always pass ``--dir``; no case can
publish weights).

Run from the repository root with the project's environment active::

    python scripts/outsider_sweep.py --jobs 2              # everything (about 23 min on 2 cores)
    python scripts/outsider_sweep.py --only render-plugin  # the cases whose id contains the text
    python scripts/outsider_sweep.py --only train-out,perf-json  # several, comma-separated
    python scripts/outsider_sweep.py --list                # ids and expectations, nothing run
    python scripts/outsider_sweep.py --json sweep.json     # also write every result as JSON

It prints a progress line per case, then a markdown table of the failures and the
counts per category. Exit status: 1 if any case failed, else 0.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import shutil
import signal
import subprocess
import sys
import tempfile
import textwrap
import threading
import time
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Optional

REPO = Path(__file__).resolve().parent.parent
IS_ROOT = hasattr(os, "geteuid") and os.geteuid() == 0
PLUGIN = "sweep_agent:make"
"""The plug-in spec of the agent module a case's setup writes into its directory."""

CATEGORIES = ("traceback", "wrong-exit", "multi-line", "hang", "leftover-temp", "exit-0-but-should-fail",
              "missing-output", "orphan-process", "setup-error")
"""Failure categories, in the order the summary lists them."""


# --------------------------------------------------------------------------- cases

@dataclass
class Case:
    """One outsider case: what to run, in what directory, and what must come of it."""

    id: str
    argv: Optional[list] = None  # arguments of ``mjnav`` (a CLI case)
    code: Optional[str] = None  # a ``python -c`` program (a Python API case)
    expect: str = "error"  # "error": exit 2, one stderr line, no traceback; "ok": exit 0
    status: int = 2  # the exit status an "error" case must end with
    fragment: Optional[str] = None  # text the error line should contain (a warning when missing)
    env: dict = field(default_factory=dict)  # environment overrides; None removes a variable
    setup: Optional[Callable[[Path], None]] = None  # prepares the case's directory
    timeout: float = 120.0
    check_temp: bool = True  # no hidden files may be left in the case's directory
    needs_non_root: bool = False  # permission cases mean nothing to root
    outputs: tuple = ()  # glob patterns an "ok" case must leave in its directory
    unsure: str = ""  # why the expected kind is a judgement call


def slug(value: str) -> str:
    """A case-id piece for a flag value: ``-1`` -> ``neg1``, ``1.5`` -> ``1p5``, ``''`` -> ``empty``."""
    return value.replace("-", "neg").replace(".", "p").replace("*", "") or "empty"


def cli(case_id: str, *args: str, **kw) -> Case:
    """A case that runs ``mjnav ARGS``."""
    return Case(case_id, argv=[str(a) for a in args], **kw)


API_TEMPLATE = """\
import sys
import numpy as np
import torch
import mjnav
from mjnav.errors import MjnavError
try:
{body}
except {catch} as e:
    print("api: error: " + " ".join(f"{{type(e).__name__}}: {{e}}".split()), file=sys.stderr)
    sys.exit(2)
print("accepted")
"""


def api(case_id: str, body: str, catch: str = "MjnavError", **kw) -> Case:
    """A case that runs ``body`` (Python) and turns the exception ``catch`` into one line and exit 2."""
    code = API_TEMPLATE.format(body=textwrap.indent(textwrap.dedent(body).strip(), "    "), catch=catch)
    kw.setdefault("timeout", 90.0)
    env = {"MUJOCO_GL": "egl", **kw.pop("env", {})}  # as the CLI sets it: no glfw warnings on stderr
    return Case(case_id, code=code, env=env, **kw)


# --------------------------------------------------------------------------- setups

def setups(*fns: Callable[[Path], None]) -> Callable[[Path], None]:
    """Run several setups in order."""
    def run(tmp: Path) -> None:
        for fn in fns:
            fn(tmp)
    return run


def mkfile(name: str, text: str = "not what mjnav expects\n") -> Callable[[Path], None]:
    def run(tmp: Path) -> None:
        (tmp / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp / name).write_text(text)
    return run


def mkdir(name: str) -> Callable[[Path], None]:
    return lambda tmp: (tmp / name).mkdir(parents=True, exist_ok=True)


def mkfifo(name: str) -> Callable[[Path], None]:
    return lambda tmp: os.mkfifo(tmp / name)


def devnull_link(name: str) -> Callable[[Path], None]:
    """``name`` -> /dev/null: a special file, without risking /dev/null itself if a rename replaced it."""
    return lambda tmp: os.symlink(os.devnull, tmp / name)


def readonly_dir(name: str) -> Callable[[Path], None]:
    def run(tmp: Path) -> None:
        (tmp / name).mkdir()
        os.chmod(tmp / name, 0o555)
    return run


def truncated_weights(name: str) -> Callable[[Path], None]:
    def run(tmp: Path) -> None:
        data = (REPO / "agents" / "weights" / "dqn_medium.pt").read_bytes()
        (tmp / name).write_bytes(data[: len(data) // 3])
    return run


def episode_set_copy(dirname: str, tier_file: str = "low-v1.json", how: str = "copy") -> Callable[[Path], None]:
    """A copy of a published episode set in ``dirname``: as it is, with one fingerprint changed, or cut short."""
    def run(tmp: Path) -> None:
        (tmp / dirname).mkdir(exist_ok=True)
        text = (REPO / "eval" / "episode_sets" / tier_file).read_text()
        if how == "tamper":
            document = json.loads(text)
            document["episodes"][0]["fingerprint"] = "0" * 64
            text = json.dumps(document, indent=1)
        elif how == "corrupt":
            text = text[: len(text) // 2]
        (tmp / dirname / tier_file).write_text(text)
    return run


TINY_DQN = ("--agent", "dqn", "--tier", "low-v1", "--episodes", "2", "--max-steps", "20", "--no-progress",
            "--learning-starts", "16", "--compile", "false", "--collector", "sync", "--num-envs", "1",
            "--frames-per-batch", "16", "--eval-episodes", "1")
"""A DQN run of a few seconds: two 20-step episodes, one world, no compiling."""


class TemplateRun:
    """A finished tiny DQN run, trained once on first use and copied into the cases that need one."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.path: Optional[Path] = None
        self.root: Optional[Path] = None
        self.error: Optional[str] = None

    def get(self) -> Path:
        with self.lock:
            if self.path is None and self.error is None:
                path = self.root / "_template-run"
                cmd = [sys.executable, "-m", "mjnav.cli", "train", *TINY_DQN, "--out", str(path)]
                try:
                    done = subprocess.run(cmd, cwd=self.root, capture_output=True, text=True, timeout=300)
                    ok = done.returncode == 0 and (path / "checkpoint" / "last.pt").is_file()
                    self.path = path if ok else None
                    self.error = None if ok else f"template run failed (rc {done.returncode}): {done.stderr[-300:]}"
                except subprocess.TimeoutExpired:
                    self.error = "template run timed out"
            if self.path is None:
                raise RuntimeError(self.error)
            return self.path


TEMPLATE_RUN = TemplateRun()


def run_copy(name: str = "run") -> Callable[[Path], None]:
    return lambda tmp: shutil.copytree(TEMPLATE_RUN.get(), tmp / name)


def corrupt_run(name: str = "run") -> Callable[[Path], None]:
    return mkfile(f"{name}/checkpoint/last.pt", "this is not a checkpoint\n")


# --------------------------------------------------------------------------- plug-in agents

PLUGIN_TEMPLATE = '''\
"""A plug-in agent written by scripts/outsider_sweep.py."""
import os
import signal
import sys
import threading
import time

import numpy as np
import torch

AT_STEP = {at_step}
{prelude}


class Policy:
    def __init__(self):
        self.steps = 0

    def reset_episode(self, info):
        self.steps = 0
{reset}

    def __call__(self, td):
        self.steps += 1
        if self.steps <= AT_STEP:
            td.set("action", torch.tensor(3))
            return td
{act}


{factory}
'''

ACTS = {
    "stop": 'td.set("action", torch.tensor(3))\nreturn td',
    "raise": 'raise RuntimeError("sweep agent failed on purpose")',
    "sys-exit-0": "sys.exit(0)",
    "sys-exit-1": "sys.exit(1)",
    "sys-exit-msg": 'sys.exit("sweep agent gave up")',
    "os-exit-0": "os._exit(0)",
    "os-exit-3": "os._exit(3)",
    "sigkill-self": "os.kill(os.getpid(), signal.SIGKILL)",
    "keyboard-interrupt": "raise KeyboardInterrupt",
    "hang-sleep": "time.sleep(3600)",
    "hang-busy": "while True:\n    pass",
    "float": 'td.set("action", torch.tensor(2.0))\nreturn td',
    "nan": 'td.set("action", torch.tensor(float("nan")))\nreturn td',
    "bool": 'td.set("action", torch.tensor(True))\nreturn td',
    "two-hot": 'td.set("action", torch.tensor([1, 1, 0, 0]))\nreturn td',
    "zero-hot": 'td.set("action", torch.tensor([0, 0, 0, 0]))\nreturn td',
    "nan-hot": 'td.set("action", torch.tensor([float("nan"), 1.0, 0.0, 0.0]))\nreturn td',
    "wrong-shape": 'td.set("action", torch.zeros(2, 2, dtype=torch.long))\nreturn td',
    "shape-1x1": 'td.set("action", torch.tensor([[2]]))\nreturn td',
    "shape-5": 'td.set("action", torch.tensor([0, 0, 1, 0, 0]))\nreturn td',
    "out-of-range": 'td.set("action", torch.tensor(7))\nreturn td',
    "negative": 'td.set("action", torch.tensor(-1))\nreturn td',
    "complex": 'td.set("action", torch.tensor(1 + 0j))\nreturn td',
    "no-action-key": "return td",
    "return-none": "return None",
    "return-int": "return 2",
    # Valid actions (the contract accepts them):
    "numpy-int": 'td.set("action", torch.as_tensor(np.int64(1)))\nreturn td',
    "shape-1": 'td.set("action", torch.tensor([3]))\nreturn td',
    "onehot-long": 'td.set("action", torch.tensor([0, 0, 0, 1]))\nreturn td',
    "onehot-bool": 'td.set("action", torch.tensor([False, False, False, True]))\nreturn td',
    "onehot-float": 'td.set("action", torch.tensor([0.0, 0.0, 0.0, 1.0]))\nreturn td',
    "file-over-json-dir": 'import shutil\nif os.path.isdir("outdir"):\n    shutil.rmtree("outdir")\n'
                          '    open("outdir", "w").close()\ntd.set("action", torch.tensor(3))\nreturn td',
}
"""What the agent does on its acting step (its first call after AT_STEP stop actions)."""

RESETS = {
    "": "",
    "raise": 'raise RuntimeError("sweep agent failed in reset_episode")',
    "hang": "time.sleep(3600)",
    "sys-exit-0": "sys.exit(0)",
}

FACTORIES = {
    "ok": "def make(tier=None):\n    return Policy()",
    "not-callable": "make = 42",
    "raises": 'def make(tier=None):\n    raise RuntimeError("sweep factory failed on purpose")',
    "returns-none": "def make(tier=None):\n    return None",
    "returns-int": "def make(tier=None):\n    return 42",
    "sys-exit-0": "def make(tier=None):\n    sys.exit(0)",
    "hang": "def make(tier=None):\n    time.sleep(3600)",
    "thread": "def make(tier=None):\n    threading.Thread(target=time.sleep, args=(3600,)).start()\n"
              "    return Policy()",
    "no-tier": "def make():\n    return Policy()",
}

PRELUDES = {
    "": "",
    "raise": 'raise RuntimeError("sweep module failed to import on purpose")',
    "sys-exit-0": "sys.exit(0)",
    "syntax-error": "def broken(:",
}


def agent(act: str = "stop", at_step: int = 0, reset: str = "", factory: str = "ok",
          prelude: str = "") -> Callable[[Path], None]:
    """A setup writing ``sweep_agent.py``, the plug-in ``sweep_agent:make``."""
    text = PLUGIN_TEMPLATE.format(at_step=at_step, prelude=PRELUDES[prelude],
                                  reset=textwrap.indent(RESETS[reset], " " * 8) if reset else "",
                                  act=textwrap.indent(ACTS[act], " " * 8), factory=FACTORIES[factory])
    return mkfile("sweep_agent.py", text)


# --------------------------------------------------------------------------- the catalog

BENCH = ("bench", "--tier", "low-v1", "--agents", "astar", "--episodes", "1", "--no-progress")
BENCH_PLUGIN = ("bench", "--tier", "low-v1", "--agents", PLUGIN, "--episodes", "1", "--no-progress")
BENCH_PLUGIN_2W = ("bench", "--tier", "low-v1", "--agents", PLUGIN, "--episodes", "2", "--workers", "2",
                   "--no-progress")
RENDER = ("render", "--tier", "low-v1", "--agent", "astar", "--out", "out.mp4", "--view", "top",
          "--width", "160", "--height", "120", "--no-progress")
RENDER_PLUGIN = ("render", "--tier", "low", "--agent", PLUGIN, "--out", "out.mp4", "--view", "top",
                 "--width", "160", "--height", "120", "--no-progress")
PERF = ("perf", "--tier", "low-v1", "--steps", "50")
TRAIN = ("train", *TINY_DQN, "--out", "run")
QTRAIN = ("train", "--agent", "qlearning", "--tier", "low-v1", "--episodes", "2", "--no-progress", "--out", "qrun")
EPISODES = ("episodes", "--tier", "low-v1", "--dir", "sets")


def cli_cases() -> list[Case]:
    """The top-level parser."""
    return [
        cli("cli-help", "--help", expect="ok"),
        cli("cli-no-command", fragment="command"),
        cli("cli-unknown-command", "bogus", fragment="bogus"),
        cli("cli-unknown-flag", "bench", "--bogus", fragment="--bogus"),
        cli("cli-bench-help", "bench", "--help", expect="ok"),
    ]


def bench_cases() -> list[Case]:
    cases = [
        cli("bench-ok-astar-json-plot", *BENCH, "--json", "out.json", "--plot", "out.png", expect="ok",
            outputs=("out.json", "out.png")),
        cli("bench-ok-json-overwrites-file", *BENCH, "--json", "out.json", expect="ok", outputs=("out.json",),
            setup=mkfile("out.json", "old\n")),
        cli("bench-ok-plot-svg", *BENCH, "--plot", "out.svg", expect="ok", outputs=("out.svg",)),
        cli("bench-ok-step-timeout-0", *BENCH, "--agent-step-timeout", "0", expect="ok"),
        cli("bench-ok-mujoco-gl-off", *BENCH, env={"MUJOCO_GL": "off"}, expect="ok"),
        cli("bench-ok-tier-all-plugin", "bench", "--tier", "all", "--agents", PLUGIN, "--episodes", "1",
            "--no-progress", setup=agent(), expect="ok"),
        cli("bench-ok-workers-huge", *BENCH, "--workers", "1000", expect="ok",
            unsure="a --workers far above the work could also be refused; capping it is fine"),
        # tiers
        cli("bench-tier-unknown", *BENCH, "--tier", "bogus", fragment="bogus"),
        cli("bench-tier-empty", *BENCH, "--tier", "", fragment="tier"),
        cli("bench-tier-bad-version", *BENCH, "--tier", "low-v9", fragment="low-v9"),
        cli("bench-tier-uppercase", *BENCH, "--tier", "LOW", fragment="LOW"),
        cli("bench-tier-comma-list", *BENCH, "--tier", "low,medium", fragment="low,medium"),
        # agents
        cli("bench-agent-unknown", *BENCH, "--agents", "bogus", fragment="bogus"),
        cli("bench-agents-empty", *BENCH, "--agents", "", fragment="agent"),
        cli("bench-agents-only-commas", *BENCH, "--agents", ",,", fragment="agent"),
        cli("bench-agents-duplicate", *BENCH, "--agents", "astar,astar", fragment="astar"),
        cli("bench-agents-duplicate-spaced", *BENCH, "--agents", "astar, astar", fragment="astar"),
        cli("bench-agent-and-agents", *BENCH, "--agent", "reactive", fragment="--agent",
            unsure="README does not say; giving both --agent and --agents silently keeps one"),
        cli("bench-dqn-weights-missing", *BENCH, "--agents", "dqn@missing.pt", fragment="missing.pt"),
        cli("bench-dqn-weights-empty-path", *BENCH, "--agents", "dqn@", fragment="dqn@"),
        cli("bench-dqn-weights-not-torch", *BENCH, "--agents", "dqn@bad.pt", setup=mkfile("bad.pt"),
            fragment="bad.pt"),
        cli("bench-dqn-weights-truncated", *BENCH, "--agents", "dqn@cut.pt", setup=truncated_weights("cut.pt"),
            fragment="cut.pt"),
        cli("bench-dqn-weights-dir", *BENCH, "--agents", "dqn@wdir", setup=mkdir("wdir"), fragment="wdir"),
        # plug-in loading
        cli("bench-plugin-spec-no-factory", *BENCH, "--agents", "sweep_agent:", setup=agent(), fragment="factory"),
        cli("bench-plugin-spec-no-module", *BENCH, "--agents", ":make", setup=agent(), fragment="factory"),
        cli("bench-plugin-module-missing", *BENCH, "--agents", "no_such_module_xyz:make",
            fragment="no_such_module_xyz"),
        cli("bench-plugin-factory-missing", *BENCH, "--agents", "sweep_agent:nope", setup=agent(),
            fragment="nope"),
        cli("bench-plugin-factory-not-callable", *BENCH, "--agents", PLUGIN, setup=agent(factory="not-callable"),
            fragment="make"),
        cli("bench-plugin-factory-raises", *BENCH, "--agents", PLUGIN, setup=agent(factory="raises"),
            fragment="raised"),
        cli("bench-plugin-factory-returns-none", *BENCH, "--agents", PLUGIN, setup=agent(factory="returns-none"),
            fragment="NoneType"),
        cli("bench-plugin-factory-returns-int", *BENCH, "--agents", PLUGIN, setup=agent(factory="returns-int"),
            fragment="int"),
        cli("bench-plugin-factory-sys-exit-0", *BENCH, "--agents", PLUGIN, setup=agent(factory="sys-exit-0"),
            fragment="exit"),
        cli("bench-plugin-factory-hang", *BENCH, "--agents", PLUGIN, "--agent-step-timeout", "2",
            setup=agent(factory="hang"), timeout=30,
            unsure="--agent-step-timeout speaks of steps; a factory that hangs may be out of its scope"),
        cli("bench-plugin-import-raises", *BENCH, "--agents", PLUGIN, setup=agent(prelude="raise"),
            fragment="import"),
        cli("bench-plugin-import-sys-exit-0", *BENCH, "--agents", PLUGIN, setup=agent(prelude="sys-exit-0"),
            fragment="sweep_agent"),
        cli("bench-plugin-syntax-error", *BENCH, "--agents", PLUGIN, setup=agent(prelude="syntax-error"),
            fragment="SyntaxError"),
        cli("bench-plugin-factory-without-tier", *BENCH, "--agents", PLUGIN, setup=agent(factory="no-tier"),
            expect="ok"),
        cli("bench-plugin-thread-left-running", *BENCH, "--agents", PLUGIN, setup=agent(factory="thread"),
            expect="ok", timeout=30,
            unsure="a plug-in's non-daemon thread keeps a plain Python process alive; should mjnav exit anyway?"),
    ]
    # A plug-in that misbehaves while it drives, in a single-process bench (--episodes 1).
    misbehaviours = {
        "raise": "raise", "sys-exit-0": "exit", "sys-exit-1": "exit", "sys-exit-msg": "exit",
        "os-exit-0": None, "os-exit-3": None, "sigkill-self": None, "keyboard-interrupt": None,
        "float": "float", "nan": "nan", "bool": "bool", "two-hot": "one-hot", "zero-hot": "one-hot",
        "nan-hot": "one-hot", "wrong-shape": "shape", "shape-1x1": "shape", "shape-5": "shape",
        "out-of-range": "7", "negative": "-1", "complex": "action", "no-action-key": "action",
        "return-none": "action", "return-int": "action",
    }
    for act, fragment in misbehaviours.items():
        unsure = ""
        if act in ("os-exit-0", "os-exit-3"):
            unsure = "os._exit in a single-process bench was a known gap; the new supervisor should make it one line"
        if act == "sigkill-self":
            unsure = "README: a child killed by SIGKILL is one line and status 137, even when the agent sent it"
        if act == "keyboard-interrupt":
            unsure = "an agent raising KeyboardInterrupt may be reported as an interruption (exit 130)"
        cases.append(cli(f"bench-plugin-{act}", *BENCH_PLUGIN, setup=agent(act, at_step=2), fragment=fragment,
                         unsure=unsure, status=137 if act == "sigkill-self" else 2))
    cases += [
        cli("bench-plugin-raise-in-reset", *BENCH_PLUGIN, setup=agent(reset="raise"), fragment="reset"),
        cli("bench-plugin-sys-exit-in-reset", *BENCH_PLUGIN, setup=agent(reset="sys-exit-0"), fragment="exit"),
        cli("bench-plugin-hang-in-reset", *BENCH_PLUGIN, "--agent-step-timeout", "1", setup=agent(reset="hang"),
            fragment="reset", timeout=60),
        cli("bench-plugin-hang-sleep", *BENCH_PLUGIN, "--agent-step-timeout", "1",
            setup=agent("hang-sleep", at_step=3), fragment="1", timeout=60),
        cli("bench-plugin-hang-busy", *BENCH_PLUGIN, "--agent-step-timeout", "1",
            setup=agent("hang-busy", at_step=3), fragment="1", timeout=60),
        cli("bench-plugin-ok-stop", *BENCH_PLUGIN, setup=agent(), expect="ok"),
    ]
    for act in ("numpy-int", "shape-1", "onehot-long", "onehot-bool", "onehot-float"):
        cases.append(cli(f"bench-plugin-valid-{act}", *BENCH_PLUGIN, setup=agent(act), expect="ok",
                         unsure="README: 'an exact one-hot of 4'; a float one-hot may count as a float"
                         if act == "onehot-float" else ""))
    # The same with two worker processes, where a dead worker must be reported.
    for act in ("raise", "os-exit-0", "sigkill-self"):
        cases.append(cli(f"bench-workers2-plugin-{act}", *BENCH_PLUGIN_2W, setup=agent(act, at_step=2)))
    cases.append(cli("bench-workers2-plugin-hang", *BENCH_PLUGIN_2W, "--agent-step-timeout", "1",
                     setup=agent("hang-sleep", at_step=2), timeout=60))
    cases.append(cli("bench-ray-plugin-os-exit-0", *BENCH_PLUGIN_2W, "--backend", "ray",
                     setup=agent("os-exit-0", at_step=2), timeout=240))
    # Numbers.
    for flag, values in {"--episodes": ("0", "-1", "abc", "inf", "101"), "--workers": ("0", "abc", "2.5"),
                         "--agent-step-timeout": ("-1", "nan", "inf")}.items():
        for value in values:
            name = slug(value)
            unsure = "101 is past the 100-episode set: refuse, or run 100 and say so?" if value == "101" else ""
            cases.append(cli(f"bench{flag[1:]}-{name}", *BENCH, flag, value, fragment=flag, unsure=unsure,
                             timeout=180 if value == "101" else 120))
    cases += [
        cli("bench-backend-unknown", *BENCH, "--backend", "bogus", fragment="--backend"),
        cli("bench-backend-empty", *BENCH, "--backend", "", fragment="--backend"),
        cli("bench-address-without-ray", *BENCH, "--address", "127.0.0.1:6379", fragment="--address"),
        cli("bench-ray-dead-address", *BENCH, "--backend", "ray", "--address", "127.0.0.1:1", fragment="127.0.0.1",
            timeout=150),
        cli("bench-ray-bad-address", *BENCH, "--backend", "ray", "--address", "not a host", fragment="address",
            timeout=150),
    ]
    # Output paths.
    cases += [
        cli("bench-json-is-dir", *BENCH, "--json", "adir", setup=mkdir("adir"), fragment="directory"),
        cli("bench-json-missing-parent", *BENCH, "--json", "nope/out.json", fragment="nope"),
        cli("bench-json-parent-is-file", *BENCH, "--json", "afile/out.json", setup=mkfile("afile"),
            fragment="afile"),
        cli("bench-json-grandparent-is-file", *BENCH, "--json", "afile/sub/out.json", setup=mkfile("afile"),
            fragment="afile"),
        cli("bench-json-fifo", *BENCH, "--json", "fifo.json", setup=mkfifo("fifo.json"), fragment="fifo.json",
            timeout=60),
        cli("bench-json-devnull-link", *BENCH, "--json", "null.json", setup=devnull_link("null.json"),
            fragment="null.json"),
        cli("bench-json-empty", *BENCH, "--json", "", fragment="--json"),
        cli("bench-json-readonly-dir", *BENCH, "--json", "ro/out.json", setup=readonly_dir("ro"),
            fragment="ro", needs_non_root=True),
        cli("bench-json-dir-replaced-by-file-meanwhile", *BENCH_PLUGIN, "--json", "outdir/out.json",
            setup=setups(mkdir("outdir"), agent("file-over-json-dir")), env={"TMPDIR": "{tmp}"},
            fragment="saved to"),
        cli("bench-plot-unknown-ext", *BENCH, "--plot", "out.xyz", fragment=".xyz"),
        cli("bench-plot-no-ext", *BENCH, "--plot", "out", fragment="--plot"),
        cli("bench-plot-is-dir", *BENCH, "--plot", "pdir.png", setup=mkdir("pdir.png"), fragment="directory"),
        cli("bench-plot-missing-parent", *BENCH, "--plot", "nope/out.png", fragment="nope"),
        cli("bench-plot-parent-is-file", *BENCH, "--plot", "afile/out.png", setup=mkfile("afile"),
            fragment="afile"),
        cli("bench-plot-readonly-dir", *BENCH, "--plot", "ro/out.png", setup=readonly_dir("ro"), fragment="ro",
            needs_non_root=True),
        cli("bench-plot-empty", *BENCH, "--plot", "", fragment="--plot"),
        # videos
        cli("bench-video-dir-is-file", *BENCH, "--video-dir", "afile", setup=mkfile("afile"), fragment="afile"),
        cli("bench-video-dir-parent-is-file", *BENCH, "--video-dir", "afile/v", setup=mkfile("afile"),
            fragment="afile"),
        cli("bench-videos-negative", *BENCH, "--video-dir", "v", "--videos", "-1", fragment="--videos"),
        cli("bench-videos-without-dir", *BENCH, "--videos", "2", fragment="--video-dir"),
        cli("bench-videos-not-int", *BENCH, "--video-dir", "v", "--videos", "abc", fragment="--videos"),
        cli("bench-video-view-unknown", *BENCH, "--video-dir", "v", "--video-view", "bogus",
            fragment="--video-view"),
        cli("bench-video-gl-off", *BENCH, "--video-dir", "v", env={"MUJOCO_GL": "off"}, fragment="MUJOCO_GL"),
        cli("bench-video-dir-readonly", *BENCH, "--video-dir", "ro/v", setup=readonly_dir("ro"), fragment="ro",
            needs_non_root=True),
        cli("bench-ok-video", "bench", "--tier", "low", "--agents", PLUGIN, "--episodes", "1", "--no-progress",
            "--video-dir", "v", "--video-view", "top", setup=agent(), expect="ok", outputs=("v/*.mp4",),
            timeout=180),
        # MUJOCO_GL
        cli("bench-gl-bogus", *BENCH, env={"MUJOCO_GL": "bogus"}, fragment="MUJOCO_GL"),
        cli("bench-gl-uppercase", *BENCH, env={"MUJOCO_GL": "EGL"}, fragment="MUJOCO_GL"),
        cli("bench-gl-osmesa-missing", *BENCH, env={"MUJOCO_GL": "osmesa"}, fragment="osmesa",
            unsure="OSMesa is not installed here; a bench does not render, so it might also be allowed to run"),
    ]
    return cases


def render_cases() -> list[Case]:
    cases = [
        cli("render-ok-plugin-stop", *RENDER_PLUGIN, setup=agent(), expect="ok", outputs=("out.mp4",),
            timeout=180),
        cli("render-ok-plugin-seed", *RENDER_PLUGIN, "--seed", "5", setup=agent(), expect="ok",
            outputs=("out.mp4",), timeout=180),
        cli("render-missing-out", "render", "--tier", "low-v1", "--agent", "astar", fragment="--out"),
        cli("render-out-avi", *RENDER, "--out", "out.avi", fragment=".mp4"),
        cli("render-out-no-ext", *RENDER, "--out", "out", fragment=".mp4"),
        cli("render-out-is-dir", *RENDER, "--out", "d.mp4", setup=mkdir("d.mp4"), fragment="directory"),
        cli("render-out-missing-parent", *RENDER, "--out", "nope/out.mp4", fragment="nope"),
        cli("render-out-parent-is-file", *RENDER, "--out", "afile/out.mp4", setup=mkfile("afile"),
            fragment="afile"),
        cli("render-out-empty", *RENDER, "--out", "", fragment="--out"),
        cli("render-out-fifo", *RENDER, "--out", "f.mp4", setup=mkfifo("f.mp4"), fragment="f.mp4", timeout=60),
        cli("render-out-devnull-link", *RENDER, "--out", "n.mp4", setup=devnull_link("n.mp4"), fragment="n.mp4"),
        cli("render-out-readonly-dir", *RENDER, "--out", "ro/out.mp4", setup=readonly_dir("ro"), fragment="ro",
            needs_non_root=True),
        cli("render-tier-all", *RENDER, "--tier", "all", fragment="all"),
        cli("render-tier-unknown", *RENDER, "--tier", "bogus", fragment="bogus"),
        cli("render-agent-unknown", *RENDER, "--agent", "bogus", fragment="bogus"),
        cli("render-view-unknown", *RENDER, "--view", "bogus", fragment="--view"),
        cli("render-gl-off", *RENDER, env={"MUJOCO_GL": "off"}, fragment="MUJOCO_GL"),
        cli("render-gl-bogus", *RENDER, env={"MUJOCO_GL": "bogus"}, fragment="MUJOCO_GL"),
        cli("render-gl-osmesa-missing", *RENDER, env={"MUJOCO_GL": "osmesa"}, fragment="osmesa"),
        cli("render-gl-glfw-no-display", *RENDER, env={"MUJOCO_GL": "glfw", "DISPLAY": None}, fragment="glfw"),
    ]
    for flag, values in {"--width": ("0", "161", "100000", "abc"), "--height": ("0",),
                         "--fps": ("0", "nan"), "--episode": ("-1", "100"), "--seed": (str(2**40),),
                         "--agent-step-timeout": ("nan",)}.items():
        for value in values:
            name = slug(value)
            cases.append(cli(f"render{flag[1:]}-{name}", *RENDER, flag, value, fragment=flag))
    # A plug-in that misbehaves mid-video: one line, exit 2, and no .out.XXXX.partial.mp4 left.
    for act, at_step in (("raise", 3), ("sys-exit-0", 3), ("os-exit-0", 3), ("sigkill-self", 3), ("nan", 3),
                         ("bool", 0), ("wrong-shape", 3), ("no-action-key", 3)):
        cases.append(cli(f"render-plugin-{act}", *RENDER_PLUGIN, setup=agent(act, at_step=at_step),
                         status=137 if act == "sigkill-self" else 2,
                         unsure="README: a child killed by SIGKILL is one line and status 137, even when the agent "
                                "sent it" if act == "sigkill-self" else ""))
    cases += [
        cli("render-plugin-hang", *RENDER_PLUGIN, "--agent-step-timeout", "1", setup=agent("hang-sleep", 3),
            timeout=60),
        cli("render-plugin-raise-in-reset", *RENDER_PLUGIN, setup=agent(reset="raise"), fragment="reset"),
        cli("render-plugin-factory-raises", *RENDER_PLUGIN, setup=agent(factory="raises"), fragment="raised"),
        cli("render-plugin-module-missing", *RENDER, "--agent", "no_such_module_xyz:make",
            fragment="no_such_module_xyz"),
    ]
    return cases


def perf_cases() -> list[Case]:
    cases = [
        cli("perf-ok-json", *PERF, "--json", "perf.json", expect="ok", outputs=("perf.json",)),
        cli("perf-ok-gl-off", *PERF, env={"MUJOCO_GL": "off"}, expect="ok"),
        cli("perf-tier-unknown", *PERF, "--tier", "bogus", fragment="bogus"),
        cli("perf-json-is-dir", *PERF, "--json", "adir", setup=mkdir("adir"), fragment="directory"),
        cli("perf-json-missing-parent", *PERF, "--json", "nope/p.json", fragment="nope"),
        cli("perf-json-parent-is-file", *PERF, "--json", "afile/p.json", setup=mkfile("afile"), fragment="afile"),
        cli("perf-json-fifo", *PERF, "--json", "fifo.json", setup=mkfifo("fifo.json"), fragment="fifo.json",
            timeout=60),
        cli("perf-json-devnull-link", *PERF, "--json", "null.json", setup=devnull_link("null.json"),
            fragment="null.json"),
        cli("perf-json-empty", *PERF, "--json", "", fragment="--json"),
        cli("perf-json-readonly-dir", *PERF, "--json", "ro/p.json", setup=readonly_dir("ro"), fragment="ro",
            needs_non_root=True),
        cli("perf-train-frames-zero", *PERF, "--train", "--frames", "0", fragment="--frames"),
        cli("perf-gl-bogus", *PERF, env={"MUJOCO_GL": "bogus"}, fragment="MUJOCO_GL"),
    ]
    for flag, values in {"--steps": ("0", "abc"), "--beams": ("0", "-1", "100000"), "--seed": ("-1",),
                         }.items():
        for value in values:
            name = slug(value)
            cases.append(cli(f"perf{flag[1:]}-{name}", *PERF, flag, value, fragment=flag))
    return cases


def train_cases() -> list[Case]:
    cases = [
        cli("train-ok-dqn-tiny", *TRAIN, expect="ok", outputs=("run/checkpoint/last.pt",), timeout=180),
        cli("train-ok-dqn-time-limit", *TRAIN, "--episodes", "2000", "--time-limit", "1", expect="ok",
            outputs=("run/checkpoint/last.pt",), timeout=180),
        cli("train-ok-qlearning", *QTRAIN, expect="ok", outputs=("qrun/*.npz",)),
        cli("train-ok-eval-episodes-0", *TRAIN, "--eval-episodes", "0", expect="ok",
            unsure="0 turns validation off (the trainer checks >= 0); --help does not say so"),
        cli("train-ok-resume-more-episodes", "train", "--resume", "run", "--episodes", "3", "--no-progress",
            setup=run_copy(), expect="ok", timeout=180),
        cli("train-agent-unknown", *TRAIN, "--agent", "bogus", fragment="bogus"),
        cli("train-tier-unknown", *TRAIN, "--tier", "bogus", fragment="bogus"),
        cli("train-preset-unknown", *TRAIN, "--preset", "bogus", fragment="bogus"),
        cli("train-out-is-file", *TRAIN, setup=mkfile("run"), fragment="run"),
        cli("train-out-parent-is-file", *TRAIN, "--out", "afile/run", setup=mkfile("afile"), fragment="afile"),
        cli("train-out-existing-run", *TRAIN, setup=run_copy(), fragment="run"),
        cli("train-out-nonempty-dir", *TRAIN, setup=mkfile("run/notes.txt", "mine\n"), fragment="run",
            unsure="a non-empty directory that is not a run: refusing protects the user's files"),
        cli("train-out-readonly", *TRAIN, "--out", "ro/run", setup=readonly_dir("ro"), fragment="ro",
            needs_non_root=True),
        cli("train-resume-missing", "train", "--resume", "nope", "--no-progress", fragment="nope"),
        cli("train-resume-is-file", "train", "--resume", "afile", "--no-progress", setup=mkfile("afile"),
            fragment="afile"),
        cli("train-resume-no-checkpoint", "train", "--resume", "empty", "--no-progress", setup=mkdir("empty"),
            fragment="empty"),
        cli("train-resume-corrupt-checkpoint", "train", "--resume", "run", "--no-progress", setup=corrupt_run(),
            fragment="run"),
        cli("train-resume-other-tier", "train", "--resume", "run", "--tier", "medium-v1", "--no-progress",
            setup=run_copy(), fragment="tier"),
        cli("train-resume-same-tier-bare-name", "train", "--resume", "run", "--tier", "low", "--no-progress",
            setup=run_copy(), fragment="tier",
            unsure="the run trains low-v1; bare 'low' means low-v2, so this is a contradiction too"),
        cli("train-resume-other-seed", "train", "--resume", "run", "--seed", "3", "--no-progress",
            setup=run_copy(), fragment="seed"),
        cli("train-resume-with-lr", "train", "--resume", "run", "--lr", "0.01", "--no-progress", setup=run_copy(),
            fragment="--lr"),
        cli("train-resume-with-out", "train", "--resume", "run", "--out", "other", "--no-progress",
            setup=run_copy(), fragment="--out"),
        cli("train-resume-qlearning", "train", "--agent", "qlearning", "--resume", "run", "--no-progress",
            setup=run_copy(), fragment="dqn"),
        cli("train-resume-fewer-episodes", "train", "--resume", "run", "--episodes", "1", "--no-progress",
            setup=run_copy(), fragment="episodes",
            unsure="asking a 2-episode run for 1 episode: an error, or a no-op that says so?"),
        cli("train-publish-resume-missing", "train", "--publish", "--resume", "nope", "--no-progress",
            fragment="nope"),
        cli("train-logger-tensorboard-missing", *TRAIN, "--logger", "tensorboard", fragment="tensorboard"),
        cli("train-collector-ray-zero-collectors", *TRAIN, "--collector", "ray", "--collectors", "0",
            fragment="collectors", timeout=150),
        cli("train-frames-per-batch-not-multiple", *TRAIN, "--num-envs", "8", "--frames-per-batch", "10",
            fragment="frames"),
        cli("train-batch-larger-than-buffer", *TRAIN, "--batch-size", "64", "--buffer-size", "10",
            fragment="buffer", unsure="a replay buffer smaller than one mini-batch: refused or sampled with repeats?"),
        cli("train-eps-end-above-init", *TRAIN, "--eps-init", "0.1", "--eps-end", "0.5", fragment="eps",
            unsure="a floor above the start value: refused, or epsilon stays at 0.5?"),
        cli("train-gl-bogus", *TRAIN, env={"MUJOCO_GL": "bogus"}, fragment="MUJOCO_GL"),
        cli("train-qlearning-with-lr", *QTRAIN, "--lr", "0.01", fragment="dqn"),
        cli("train-qlearning-publish", *QTRAIN, "--publish", fragment="dqn"),
        cli("train-qlearning-episodes-zero", *QTRAIN, "--episodes", "0", fragment="--episodes"),
        cli("train-qlearning-out-is-file", *QTRAIN, setup=mkfile("qrun"), fragment="qrun"),
        cli("train-qlearning-tier-unknown", *QTRAIN, "--tier", "bogus", fragment="bogus"),
    ]
    bad = {
        "--episodes": ("0", "-1"), "--seed": ("-1", str(2**40)), "--time-limit": ("-1", "nan", "inf"),
        "--max-steps": ("0",), "--lr": ("0", "inf", "nan"), "--gamma": ("1.5", "nan"), "--batch-size": ("0",),
        "--buffer-size": ("0",), "--hidden": ("0", "abc"), "--eps-init": ("1.5",), "--eps-end": ("-0.1",),
        "--eps-decay": ("0", "1.5"), "--target-update-interval": ("0",), "--utd-ratio": ("inf", "nan", "-1"),
        "--double-dqn": ("maybe",), "--loss-function": ("bogus",), "--grad-clip": ("-1",), "--n-steps": ("0",),
        "--target-update": ("bogus",), "--tau": ("1.5",), "--per-alpha": ("-1",), "--per-beta": ("2",),
        "--reward-scale": ("0", "nan"), "--frame-stack": ("0",), "--learning-starts": ("-1",), "--num-envs": ("0",),
        "--frames-per-batch": ("0",), "--checkpoint-every": ("0",), "--eval-every": ("0",),
        "--eval-episodes": ("1000",), "--eval-tiers": ("bogus",), "--logger": ("bogus",),
        "--collector": ("bogus",),
    }
    for flag, values in bad.items():
        for value in values:
            name = slug(value)
            cases.append(cli(f"train{flag[1:]}-{name}", *TRAIN, flag, value, fragment=flag.lstrip("-").split("-")[0],
                             timeout=150))
    return cases


def episodes_cases() -> list[Case]:
    return [
        cli("episodes-ok-write", *EPISODES, "--episodes", "3", expect="ok", outputs=("sets/low-v1.json",)),
        cli("episodes-ok-check-installed", "episodes", "--check", "--tier", "low-v1", expect="ok"),
        cli("episodes-ok-check-copy", "episodes", "--check", "--tier", "low-v1", "--dir", "sets",
            setup=episode_set_copy("sets"), expect="ok"),
        cli("episodes-split-unknown", *EPISODES, "--split", "bogus", fragment="bogus"),
        cli("episodes-tier-unknown", *EPISODES, "--tier", "bogus", fragment="bogus"),
        cli("episodes-episodes-zero", *EPISODES, "--episodes", "0", fragment="--episodes"),
        cli("episodes-episodes-negative", *EPISODES, "--episodes", "-1", fragment="--episodes"),
        cli("episodes-episodes-abc", *EPISODES, "--episodes", "abc", fragment="--episodes"),
        cli("episodes-dir-is-file", *EPISODES, "--episodes", "3", "--dir", "afile", setup=mkfile("afile"),
            fragment="afile"),
        cli("episodes-dir-parent-is-file", *EPISODES, "--episodes", "3", "--dir", "afile/sets",
            setup=mkfile("afile"), fragment="afile"),
        cli("episodes-dir-empty-string", *EPISODES, "--episodes", "3", "--dir", "", fragment="--dir",
            unsure="'' could mean the current directory; an empty path is more likely a mistake"),
        cli("episodes-dir-readonly", *EPISODES, "--episodes", "3", "--dir", "ro", setup=readonly_dir("ro"),
            fragment="ro", needs_non_root=True),
        cli("episodes-write-existing", *EPISODES, "--episodes", "3", setup=episode_set_copy("sets"),
            fragment="low-v1"),
        cli("episodes-overwrite-published", *EPISODES, "--episodes", "3", "--overwrite",
            setup=episode_set_copy("sets"), fragment="publish",
            unsure="--help: --overwrite is 'only for a version that was never published'; low-v1 is published, "
                   "but this copy is outside the installed folder"),
        cli("episodes-check-dir-missing", "episodes", "--check", "--tier", "low-v1", "--dir", "nope",
            fragment="nope"),
        cli("episodes-check-dir-empty", "episodes", "--check", "--tier", "low-v1", "--dir", "empty",
            setup=mkdir("empty"), fragment="low-v1"),
        cli("episodes-check-dir-is-file", "episodes", "--check", "--tier", "low-v1", "--dir", "afile",
            setup=mkfile("afile"), fragment="afile"),
        cli("episodes-check-corrupt-json", "episodes", "--check", "--tier", "low-v1", "--dir", "sets",
            setup=episode_set_copy("sets", how="corrupt"), fragment="low-v1"),
        cli("episodes-check-tampered-fingerprint", "episodes", "--check", "--tier", "low-v1", "--dir", "sets",
            setup=episode_set_copy("sets", how="tamper"), fragment="fingerprint"),
        cli("episodes-check-split-unknown", "episodes", "--check", "--tier", "low-v1", "--split", "train",
            fragment="train"),
        cli("episodes-gl-bogus", *EPISODES, env={"MUJOCO_GL": "bogus"}, fragment="MUJOCO_GL"),
    ]


def api_cases() -> list[Case]:
    bad_overrides = {
        "arena-size-negative": "arena_size=-1", "arena-size-nan": "arena_size=float('nan')",
        "physics-dt-zero": "physics_dt=0.0", "control-dt-not-multiple": "control_dt=0.015",
        "n-static-huge": "n_static=5000", "n-static-negative": "n_static=-1", "n-static-float": "n_static=2.5",
        "n-moving-negative": "n_moving=-1", "max-steps-zero": "max_steps=0",
        "goal-distance-reversed": "goal_distance=(18.0, 8.0)", "goal-distance-beyond-arena":
        "goal_distance=(50.0, 60.0)", "moving-speed-negative": "moving_speed=(-1.0, 1.0)",
        "unknown-field": "bogus_field=1", "lidar-beams-zero": "lidar={'beams': 0}",
        "lidar-beams-huge": "lidar={'beams': 100000}", "lidar-unknown-key": "lidar={'bogus': 1}",
        "robot-wheel-radius-zero": "robot={'wheel_radius': 0.0}", "reward-goal-nan": "reward={'goal': float('nan')}",
        "tip-limit-zero": "tip_limit_deg=0.0",
    }
    cases = [
        api(f"api-make-env-{name}", f"env = mjnav.make_env('low', seed=0, {override})\nenv.reset()\nenv.step(0)",
            fragment=override.split("=")[0])
        for name, override in bad_overrides.items()
    ]
    bad_calls = {
        "tier-unknown": "'bogus'", "tier-none": "None", "seed-negative": "'low', seed=-1",
        "seed-huge": "'low', seed=2**40", "seed-str": "'low', seed='abc'",
        "world-seeds-negative": "'low', world_seeds=[-1]", "world-seeds-empty": "'low', world_seeds=[]",
        "perception-unknown": "'low', perception=('bogus',)",
    }
    for name, args in bad_calls.items():
        cases.append(api(f"api-make-env-{name}", f"env = mjnav.make_env({args})\nenv.reset()\nenv.step(0)",
                         unsure="world_seeds=[] might mean 'no fixed worlds' (the default), not a mistake"
                         if name == "world-seeds-empty" else ""))
    cases += [
        api("api-make-env-ok-override", "env = mjnav.make_env('low', seed=0, n_moving=0, lidar={'beams': 36})\n"
            "env.reset()\nenv.step(0)", expect="ok"),
        api("api-make-env-ok-perception-str", "env = mjnav.make_env('low', perception='proprio')\nenv.reset()",
            expect="ok"),
    ]
    bad_actions = {"float": "2.0", "nan": "float('nan')", "bool": "True", "two-hot": "[1, 1, 0, 0]",
                   "out-of-range": "4", "negative": "-1", "str": "'0'", "none": "None",
                   "matrix": "np.zeros((2, 2), dtype=int)"}
    for name, action in bad_actions.items():
        cases.append(api(f"api-env-step-{name}", f"env = mjnav.make_env('low', seed=0)\nenv.reset()\n"
                                                 f"env.step({action})", fragment="action"))
    cases.append(api("api-env-step-ok-numpy-int", "env = mjnav.make_env('low', seed=0)\nenv.reset()\n"
                     "env.step(np.int64(2))", expect="ok"))
    # README, Actions: "Anything but an integer 0..3 raises MjnavError" (one-hots are for agents' TensorDicts).
    for name, action in {"onehot-tensor": "torch.tensor([0, 0, 1, 0])",
                         "onehot-bool": "np.array([False, True, False, False])",
                         "tensor-shape-1": "torch.tensor([2])"}.items():
        cases.append(api(f"api-env-step-{name}", f"env = mjnav.make_env('low', seed=0)\nenv.reset()\n"
                                                 f"env.step({action})", fragment="action",
                         unsure="README's Actions section: env.step takes 'an integer 0..3'; the agent contract "
                                "accepts one-hots and shape-(1,) tensors in a policy's TensorDict"))
    torchrl_calls = {"num-envs-zero": "'low', num_envs=0", "num-envs-negative": "'low', num_envs=-1",
                     "num-envs-float": "'low', num_envs=1.5", "tier-list-wrong-length": "['low', 'high'], num_envs=3",
                     "tier-unknown": "'bogus'", "override-bad": "'low', arena_size=-1"}
    for name, args in torchrl_calls.items():
        cases.append(api(f"api-torchrl-{name}", f"env = mjnav.make_torchrl_env({args})\nenv.reset()"))
    cases += [
        api("api-torchrl-ok-two-envs", "env = mjnav.make_torchrl_env('low', num_envs=2)\nenv.rand_step(env.reset())",
            expect="ok"),
        api("api-torchrl-step-two-hot-action", "env = mjnav.make_torchrl_env('low')\ntd = env.reset()\n"
            "td['action'] = torch.tensor([1, 1, 0, 0])\nenv.step(td)", fragment="action"),
        api("api-torchrl-step-float-action", "env = mjnav.make_torchrl_env('low')\ntd = env.reset()\n"
            "td['action'] = torch.tensor(2.5)\nenv.step(td)", fragment="action"),
    ]
    gym_catch = "(MjnavError, gymnasium.error.Error)"
    gym = "import gymnasium\nimport mjnav.envs.gym_env\n"
    cases += [
        api("api-gym-ok", gym + "env = gymnasium.make('mjnav/Navigate-low-v2')\nenv.reset(seed=0)\nenv.step(0)",
            expect="ok"),
        api("api-gym-unknown-tier", gym + "gymnasium.make('mjnav/Navigate-bogus-v1')", catch=gym_catch),
        api("api-gym-unknown-version", gym + "gymnasium.make('mjnav/Navigate-high-v9')", catch=gym_catch),
        api("api-gym-bad-override", gym + "env = gymnasium.make('mjnav/Navigate-low-v2', arena_size=-1)\n"
            "env.reset(seed=0)", catch=gym_catch, fragment="arena_size"),
        api("api-gym-step-out-of-range", gym + "env = gymnasium.make('mjnav/Navigate-low-v2')\nenv.reset(seed=0)\n"
            "env.step(7)", catch=gym_catch),
        api("api-gym-step-float", gym + "env = gymnasium.make('mjnav/Navigate-low-v2')\nenv.reset(seed=0)\n"
            "env.step(2.0)", catch=gym_catch),
        api("api-gym-reset-bad-seed", gym + "env = gymnasium.make('mjnav/Navigate-low-v2')\nenv.reset(seed=-1)",
            catch=gym_catch, unsure="gymnasium itself may refuse the seed with its own error type"),
        api("api-generate-world-bad-seed", "from mjnav.sim.world import generate_world\n"
            "from mjnav.sim.tiers import resolve_tier\ngenerate_world(resolve_tier('low'), -1)"),
    ]
    return cases


def catalog() -> list[Case]:
    cases = cli_cases() + bench_cases() + render_cases() + perf_cases() + train_cases() + episodes_cases() \
        + api_cases()
    ids = [c.id for c in cases]
    duplicates = sorted({i for i in ids if ids.count(i) > 1})
    if duplicates:
        raise SystemExit(f"outsider_sweep: duplicate case ids: {', '.join(duplicates)}")
    return cases


# --------------------------------------------------------------------------- running and judging

def hidden_files(root: Path) -> set:
    """Paths (relative to ``root``) of files and folders whose name starts with a dot."""
    found = set()
    for dirpath, dirnames, filenames in os.walk(root):
        for name in dirnames + filenames:
            if name.startswith("."):
                found.add(os.path.relpath(os.path.join(dirpath, name), root))
    return found


def alive_in_group(pgid: int) -> bool:
    """Whether a live (not zombie) process of process group ``pgid`` remains."""
    proc = Path("/proc")
    if not proc.is_dir():
        try:
            os.killpg(pgid, 0)
            return True
        except (ProcessLookupError, PermissionError):
            return False
    for entry in proc.iterdir():
        if not entry.name.isdigit():
            continue
        try:
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
        except (OSError, IndexError):
            continue
        if len(fields) > 2 and fields[2] == str(pgid) and fields[0] not in ("Z", "X"):
            return True
    return False


def kill_group(pgid: int) -> None:
    try:
        os.killpg(pgid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass


def make_unwritable_writable(root: Path) -> None:
    for dirpath, dirnames, _ in os.walk(root):
        for name in dirnames:
            try:
                os.chmod(os.path.join(dirpath, name), 0o755)
            except OSError:
                pass


def run_case(case: Case, root: Path) -> dict:
    """Run one case in its own directory and return its result (see :func:`judge`)."""
    result = {"id": case.id, "expect": case.expect, "unsure": case.unsure, "rc": None, "wall_s": 0.0,
              "stdout_tail": "", "stderr": "", "status": "", "category": "", "detail": "", "warning": ""}
    if case.needs_non_root and IS_ROOT:
        result.update(status="SKIP", detail="root ignores permissions")
        return result
    tmp = root / case.id
    tmp.mkdir()
    try:
        if case.setup is not None:
            case.setup(tmp)
    except Exception as e:  # a broken setup is reported, not raised
        result.update(status="FAIL", category="setup-error", detail=f"{type(e).__name__}: {e}"[:200])
        return result
    before = hidden_files(tmp)
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(tmp), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    for key, value in case.env.items():
        if value is None:
            env.pop(key, None)
        else:
            env[key] = value.replace("{tmp}", str(tmp))
    if case.code is not None:
        cmd = [sys.executable, "-c", case.code]
    else:
        cmd = [sys.executable, "-m", "mjnav.cli", *[a.replace("{tmp}", str(tmp)) for a in case.argv]]
    result["command"] = cmd if case.code is None else [sys.executable, "-c", "<api case>"]
    started = time.monotonic()
    proc = subprocess.Popen(cmd, cwd=tmp, env=env, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, errors="replace", start_new_session=True)
    timed_out = False
    try:
        stdout, stderr = proc.communicate(timeout=case.timeout)
    except subprocess.TimeoutExpired:
        timed_out = True
        kill_group(proc.pid)
        stdout, stderr = proc.communicate()
    result["wall_s"] = round(time.monotonic() - started, 1)
    orphans = False
    if not timed_out:
        for _ in range(4):  # workers may take a moment to follow their parent
            orphans = alive_in_group(proc.pid)
            if not orphans:
                break
            time.sleep(0.5)
        if orphans:
            kill_group(proc.pid)
    leftovers = sorted(hidden_files(tmp) - before) if case.check_temp else []
    missing = [p for p in case.outputs if not list(tmp.glob(p))]
    result.update(rc=None if timed_out else proc.returncode, stdout_tail=stdout[-2000:], stderr=stderr[-4000:],
                  leftovers=leftovers, missing_outputs=missing, orphans=orphans)
    result.update(judge(case, result["rc"], stderr, timed_out, leftovers, missing, orphans))
    return result


def stderr_lines(stderr: str) -> list:
    return [line for line in stderr.splitlines() if line.strip()]


def judge(case: Case, rc, stderr: str, timed_out: bool, leftovers: list, missing: list, orphans: bool) -> dict:
    """PASS or FAIL with a category and a one-line detail."""
    lines = stderr_lines(stderr)
    first = lines[0] if lines else "(no stderr)"
    traceback = "Traceback" in stderr
    detail = f"Traceback... {lines[-1]}" if traceback and lines else first
    if len(lines) > 1 and not traceback:
        detail = f"{len(lines)} lines: {first} ... {lines[-1]}"
    category = ""
    if timed_out:
        category, detail = "hang", f"no exit after {case.timeout:g} s; last stderr: {lines[-1] if lines else '-'}"
    elif traceback:
        category = "traceback"
    elif case.expect == "ok":
        if rc != 0:
            category = "wrong-exit"
        elif missing:
            category, detail = "missing-output", f"exit 0 but no {', '.join(missing)}"
    elif rc == 0:
        category = "exit-0-but-should-fail"
        detail = f"exit 0; {first}" if lines else "exit 0, nothing on stderr"
    elif rc != case.status:
        category = "wrong-exit"
    elif len(lines) != 1:
        category = "multi-line"
    if leftovers:
        if category:
            detail += f" (and left {', '.join(leftovers)})"
        else:
            category, detail = "leftover-temp", f"left {', '.join(leftovers)}"
    if not category and orphans:
        category, detail = "orphan-process", "processes of the case outlived it"
    warning = ""
    if (not category and case.expect == "error" and case.fragment and lines
            and case.fragment.lower() not in lines[0].lower()):
        warning = f"error line lacks {case.fragment!r}"
    usage = bool(lines) and lines[0].startswith("usage:")
    return {"status": "FAIL" if category else "PASS", "category": category, "detail": detail[:300],
            "warning": warning, "argparse_usage": usage and category == "multi-line"}


def shell_line(case: Case) -> str:
    """How to reproduce a CLI case by hand (from a directory prepared like the case's)."""
    if case.code is not None:
        return f"python scripts/outsider_sweep.py --only {case.id}"
    env = " ".join(f"-u {k}" if v is None else f'{k}="$PWD"' if v == "{tmp}" else f"{k}={shlex.quote(v)}"
                   for k, v in case.env.items())
    return (f"env {env} " if env else "") + "mjnav " + " ".join(shlex.quote(a) for a in case.argv)


def md(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def summarize(results: list, cases: dict) -> str:
    failures = [r for r in results if r["status"] == "FAIL"]
    passed = sum(r["status"] == "PASS" for r in results)
    skipped = sum(r["status"] == "SKIP" for r in results)
    out = [""]
    if failures:
        out += ["## Failures", "", "| id | expected | rc | stderr (first line, or Traceback's last) | wall s |",
                "|---|---|---|---|---|"]
        for r in sorted(failures, key=lambda r: (CATEGORIES.index(r["category"]), r["id"])):
            rc = "hang" if r["category"] == "hang" else r["rc"]
            out.append(f"| {r['id']} | {r['expect']} | {rc} | {r['category']}: {md(r['detail'][:160])} | "
                       f"{r['wall_s']} |")
        out.append("")
    warned = [r for r in results if r["warning"]]
    if warned:
        out += ["## Passed with a warning", ""] + [f"- {r['id']}: {r['warning']}: {md(r['detail'][:120])}"
                                                  for r in warned] + [""]
    unsure = [r for r in results if r["unsure"]]
    if unsure:
        out += ["## Expectations that are a judgement call", ""]
        out += [f"- {r['id']} ({r['expect']}, {r['status']}): {r['unsure']}" for r in unsure] + [""]
    out += ["## Counts", "", f"- cases: {len(results)}, passed: {passed}, failed: {len(failures)}, "
                             f"skipped: {skipped}"]
    for category in CATEGORIES:
        n = sum(r["category"] == category for r in failures)
        if n:
            usage = sum(r.get("argparse_usage", False) for r in failures if r["category"] == category)
            note = f" ({usage} of them argparse usage messages)" if usage else ""
            out.append(f"- {category}: {n}{note}")
    return "\n".join(out)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description="Run mjnav's outsider cases and report the failures.")
    parser.add_argument("--jobs", type=int, default=2, help="cases run at once (default 2)")
    parser.add_argument("--only", default=None, metavar="SUBSTR",
                        help="run the cases whose id contains SUBSTR (or one of several, comma-separated)")
    parser.add_argument("--json", default=None, metavar="PATH", help="write every result to this JSON file")
    parser.add_argument("--list", action="store_true", help="list the cases and exit")
    parser.add_argument("--keep", action="store_true", help="keep the cases' directories (their path is printed)")
    args = parser.parse_args(argv)
    if args.jobs < 1:
        parser.error("--jobs must be >= 1")
    cases = catalog()
    if args.only:
        wanted = [w for w in args.only.split(",") if w]
        cases = [c for c in cases if any(w in c.id for w in wanted)]
    if args.list:
        for c in cases:
            print(f"{c.id:<50} {c.expect:<5} {shell_line(c) if c.code is None else '(python -c)'}")
        print(f"{len(cases)} cases")
        return 0
    if not cases:
        print(f"outsider_sweep: no case id contains {args.only!r}", file=sys.stderr)
        return 2
    root = Path(tempfile.mkdtemp(prefix="mjnav-sweep-"))
    TEMPLATE_RUN.root = root
    by_id = {c.id: c for c in cases}
    print(f"outsider_sweep: {len(cases)} cases, {args.jobs} at a time, in {root}"
          + (" (as root: read-only cases skipped)" if IS_ROOT else ""), flush=True)
    results = []
    started = time.monotonic()
    try:
        with ThreadPoolExecutor(max_workers=args.jobs) as pool:
            futures = {pool.submit(run_case, c, root): c for c in cases}
            for done, future in enumerate(as_completed(futures), 1):
                r = future.result()
                results.append(r)
                extra = f"{r['category']}: {r['detail'][:90]}" if r["status"] == "FAIL" else (
                    r["detail"] or r["warning"])
                print(f"[{done:3d}/{len(cases)}] {r['status']:4s} {r['id']:<48} rc={str(r['rc']):>4} "
                      f"{r['wall_s']:6.1f}s  {extra}", flush=True)
    finally:
        if not args.keep:
            make_unwritable_writable(root)
            shutil.rmtree(root, ignore_errors=True)
    results.sort(key=lambda r: list(by_id).index(r["id"]))
    for r in results:
        r["reproduce"] = shell_line(by_id[r["id"]])
    print(summarize(results, by_id))
    print(f"\nwall time {time.monotonic() - started:.0f} s" + (f"; directories kept in {root}" if args.keep else ""))
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=1) + "\n")
        print(f"results: {args.json}")
    return 1 if any(r["status"] == "FAIL" for r in results) else 0


if __name__ == "__main__":
    sys.exit(main())
