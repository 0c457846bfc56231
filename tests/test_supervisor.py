"""Issue 14: the ``mjnav`` command runs in a supervised child (``mjnav.supervisor``).

An agent that calls ``os._exit`` or crashes the interpreter, in any command and with
one process, ends in one line on stderr and exit status 2; signals sent to the
command behave as before; a child killed from outside leaves no temp file. Each test
runs the real command line (``python -m mjnav.cli``, the console script's path).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from mjnav import supervisor
from tests.helpers import plugin

ROOT = Path(__file__).resolve().parent.parent
RENDER = ("--view", "top", "--width", "160", "--height", "120", "--no-progress")


def agent(tmp_path: Path, body: str = "", on_load: str = "") -> str:
    """A plug-in that touches ``stepping`` as each step begins, runs ``body`` and drives straight on."""
    marker = str(tmp_path / "stepping")
    return plugin(tmp_path, "agent", f"open({marker!r}, 'a').close()\n{textwrap.dedent(body)}\n"
                                     "td.set('action', torch.tensor(3))", on_load=on_load)


def start(*args, env=None, session=False) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "mjnav.cli", *args], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=session,
                            env={**os.environ, "MUJOCO_GL": "egl", **(env or {})})


def finish(proc: subprocess.Popen, timeout: float = 120):
    out, err = proc.communicate(timeout=timeout)
    return proc.returncode, out, err


def cli(*args, env=None):
    return finish(start(*args, env=env))


def one_line_error(rc, err, *fragments):
    assert rc == 2, (rc, err)
    assert err.count("\n") == 1 and "Traceback" not in err, err
    for fragment in fragments:
        assert fragment in err, err


def wait_for(path: Path, proc: subprocess.Popen, timeout: float = 90) -> None:
    deadline = time.time() + timeout
    while not path.exists():
        assert proc.poll() is None, finish(proc)
        assert time.time() < deadline, "the agent never started stepping"
        time.sleep(0.05)


def hidden_files(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith("."))


def test_os_exit_in_a_single_process_bench_is_one_line(tmp_path):
    name = agent(tmp_path, "if self.steps > 3:\n    os._exit(0)")
    rc, out, err = cli("bench", "--tier", "low-v1", "--agents", name, "--episodes", "1", "--workers", "1",
                       "--no-progress")
    one_line_error(rc, err, "mjnav bench: error:", "os._exit(0)", f"agent {name!r} on low-v1 world seed")
    assert "Tier low-v1" not in out


def test_os_exit_while_an_agent_loads_is_one_line(tmp_path):
    name = agent(tmp_path, "", on_load="os._exit(3)")
    rc, _, err = cli("bench", "--tier", "low-v1", "--agents", name, "--episodes", "1", "--no-progress")
    one_line_error(rc, err, "os._exit(3)", f"loading agent {name!r} for tier 'low-v1'")


def test_os_exit_in_render_is_one_line_and_leaves_no_partial_video(tmp_path):
    name = agent(tmp_path, "if self.steps > 3:\n    os._exit(0)")
    rc, _, err = cli("render", "--tier", "low-v1", "--agent", name, "--out", str(tmp_path / "x.mp4"), *RENDER)
    one_line_error(rc, err, "mjnav render: error:", "os._exit(0)")
    assert hidden_files(tmp_path) == [] and not (tmp_path / "x.mp4").exists()


def test_an_agent_that_crashes_the_interpreter_is_one_line(tmp_path):
    name = agent(tmp_path, "ctypes.string_at(0)")  # reads address 0: SIGSEGV
    rc, _, err = cli("bench", "--tier", "low-v1", "--agents", name, "--episodes", "1", "--no-progress")
    one_line_error(rc, err, "crashed (SIGSEGV) in the agent's call", "low-v1 world seed")


@pytest.mark.parametrize("sender", ["self", "outside", "terminal"])
def test_ctrl_c_during_an_agent_call_interrupts_in_one_line(tmp_path, sender):
    """A real SIGINT, sent by the agent to its own process, by ``kill -INT`` to the
    command, or by a terminal to the whole process group (both processes get it)."""
    body = "if self.steps == 3:\n    os.kill(os.getpid(), signal.SIGINT)\ntime.sleep(0.02)" if sender == "self" \
        else "time.sleep(0.02)"
    proc = start("bench", "--tier", "low-v1", "--agents", agent(tmp_path, body), "--episodes", "1",
                 "--no-progress", session=True)
    if sender != "self":
        wait_for(tmp_path / "stepping", proc)
        time.sleep(0.3)
        if sender == "outside":
            os.kill(proc.pid, signal.SIGINT)
        else:
            os.killpg(proc.pid, signal.SIGINT)
    rc, out, err = finish(proc)
    assert (rc, err) == (130, "mjnav bench: interrupted\n")


def test_sigterm_ends_the_command_and_removes_its_partial_video(tmp_path):
    proc = start("render", "--tier", "low-v1", "--agent", agent(tmp_path, "time.sleep(0.02)"),
                 "--out", str(tmp_path / "x.mp4"), *RENDER)
    wait_for(tmp_path / "stepping", proc)
    time.sleep(0.3)
    assert any(name.endswith(".partial.mp4") for name in hidden_files(tmp_path))
    os.kill(proc.pid, signal.SIGTERM)
    rc, _, err = finish(proc)
    assert rc == -signal.SIGTERM and "Traceback" not in err
    assert hidden_files(tmp_path) == [] and not (tmp_path / "x.mp4").exists()


def test_a_child_killed_from_outside_is_reported_and_its_temp_file_removed(tmp_path):
    proc = start("render", "--tier", "low-v1", "--agent", agent(tmp_path, "time.sleep(0.02)"),
                 "--out", str(tmp_path / "x.mp4"), *RENDER)
    wait_for(tmp_path / "stepping", proc)
    time.sleep(0.3)
    child = int(Path(f"/proc/{proc.pid}/task/{proc.pid}/children").read_text().split()[0])
    os.kill(child, signal.SIGKILL)  # what the out-of-memory killer does
    rc, _, err = finish(proc)
    assert rc == 128 + signal.SIGKILL and err.count("\n") == 1 and "killed (SIGKILL)" in err, (rc, err)
    assert hidden_files(tmp_path) == []


def test_exit_statuses_and_output_pass_through():
    rc, out, err = cli("bench", "--tier", "low-v1", "--agents", "reactive", "--episodes", "1", "--no-progress")
    assert rc == 0 and "Tier low-v1" in out and err == "", (rc, err)
    assert cli("--help")[0] == 0
    rc, _, err = cli("bench", "--tier", "nope")
    one_line_error(rc, err, "unknown tier 'nope'")
    rc, _, err = cli("bench", "--no-such-flag")
    assert rc == 2 and "unrecognized arguments" in err


def test_mjnav_supervise_0_runs_the_command_in_one_process(tmp_path):
    name = agent(tmp_path, "if self.steps > 3:\n    os._exit(0)")
    rc, _, err = cli("bench", "--tier", "low-v1", "--agents", name, "--episodes", "1", "--no-progress",
                     env={"MJNAV_SUPERVISE": "0"})
    assert (rc, err) == (0, "")  # os._exit(0) ends the one process: nothing can report it


def test_the_board_outside_a_supervised_child_is_a_no_op(tmp_path):
    supervisor.doing("anything")
    supervisor.temp_file(tmp_path / "x")
    with supervisor.agent_call():
        pass
    assert supervisor._board is None


@pytest.mark.parametrize("code, status", [(None, 0), (0, 0), (3, 3), (256 + 4, 4), ("a message", 1), (True, 1)])
def test_exit_status_of_sys_exit(code, status):
    assert supervisor._exit_status(code) == status


def test_a_reader_that_goes_away_ends_the_command_quietly():
    """``mjnav bench | head -1``: stdout's pipe closes early; no traceback, SIGPIPE's status."""
    proc = start("bench", "--tier", "low-v1", "--agents", "reactive", "--episodes", "1", "--no-progress")
    proc.stdout.close()
    err = proc.stderr.read()
    assert (proc.wait(timeout=120), err) == (128 + signal.SIGPIPE, "")


def test_threads_an_agent_leaves_running_do_not_keep_the_command_alive(tmp_path):
    spinner = "import threading\nthreading.Thread(target=lambda: [time.sleep(0.1) for _ in iter(int, 1)]).start()"
    rc, out, err = cli("bench", "--tier", "low-v1", "--agents", agent(tmp_path, on_load=spinner), "--episodes", "1",
                       "--no-progress")
    assert rc == 0 and "Tier low-v1" in out, (rc, err)
    assert err.count("\n") == 1 and "did not wait for" in err, err


def test_a_failed_pool_bench_is_one_line_and_does_not_wait_on_its_pool(tmp_path):
    """The process pool's own threads end in Python's exit as usual: no note about them."""
    rc, _, err = cli("bench", "--tier", "low-v1", "--agents", agent(tmp_path, "raise ValueError('boom')"),
                     "--episodes", "2", "--workers", "2", "--no-progress")
    one_line_error(rc, err, "ValueError: boom")
