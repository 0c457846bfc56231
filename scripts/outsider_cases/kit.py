"""The outsider cases' toolkit: the Case record, builders for CLI and Python API cases,
setups that prepare a case's directory, and the plug-in agent every misbehaving case writes."""

from __future__ import annotations


import json
import os
import shutil
import subprocess
import sys
import textwrap
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Optional


REPO = Path(__file__).resolve().parents[2]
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
    """A copy of a published episode set in ``dirname``: as it is, with one world's
    obstacle moved by 1 mm in its signature (``tamper``; a bit-level fingerprint changed
    alone is not a changed world since issue 20), or cut short."""
    def run(tmp: Path) -> None:
        (tmp / dirname).mkdir(exist_ok=True)
        text = (REPO / "eval" / "episode_sets" / tier_file).read_text()
        if how == "tamper":
            document = json.loads(text)
            document["episodes"][0]["fingerprint"] = "0" * 64
            document["episodes"][0]["signature"]["obstacles"][0] += 1e-3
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
