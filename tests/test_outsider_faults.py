"""Issue 23: the fault classes an outsider found after issue 14, one test per class.

Every case ends with one stderr line naming the problem and exit status 2 (or works,
where it should), with no leftover files or processes. Cases that need the real
command line (streams, signals, a deleted directory) run ``python -m mjnav.cli`` or the
console script; the rest call ``mjnav.cli.main`` in this process.
"""

from __future__ import annotations

import json
import os
import pathlib
import shutil
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
import torch

import mjnav
from mjnav.cli import main
from mjnav.errors import MjnavError
from mjnav.io import write_bytes_atomic
from tests.helpers import plugin

ROOT = pathlib.Path(__file__).resolve().parent.parent
LONG = "x" * 300
BENCH = ["bench", "--tier", "low", "--episodes", "1", "--agent", "reactive", "--no-progress"]


def one_line(capsys, *fragments) -> str:
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "Traceback" not in err and ": error: " in err, err
    for fragment in fragments:
        assert fragment in err, err
    return err


def run_cli(*args, env=None, cwd=ROOT, timeout=180, **kwargs):
    proc = subprocess.run([sys.executable, "-m", "mjnav.cli", *args], cwd=cwd, capture_output=True, text=True,
                          timeout=timeout, env={**os.environ, "MUJOCO_GL": "egl", **(env or {})}, **kwargs)
    return proc.returncode, proc.stdout, proc.stderr


# ---- paths too long: every path-taking flag -----------------------------------------

@pytest.mark.parametrize("argv", [
    [*BENCH, "--json", f"{LONG}.json"], [*BENCH, "--plot", f"{LONG}.png"], [*BENCH, "--video-dir", LONG],
    [*BENCH, "--json", "/".join(["d" * 200] * 25) + "/r.json"],
    ["render", "--tier", "low", "--agent", "reactive", "--out", f"{LONG}.mp4"],
    ["train", "--agent", "dqn", "--tier", "low", "--out", LONG],
    ["episodes", "--tier", "low-v1", "--episodes", "1", "--dir", LONG],
    ["episodes", "--tier", "low-v1", "--check", "--dir", LONG],
    ["perf", "--tier", "low", "--steps", "10", "--json", f"{LONG}.json"],
])
def test_a_path_too_long_is_one_line(argv, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    one_line(capsys, "too long")


# ---- standard streams, the working directory -----------------------------------------

def test_closed_stdout_is_one_line_and_status_2():
    proc = subprocess.run(f"{sys.executable} -m mjnav.cli episodes --tier low-v1 --check >&-", shell=True,
                          cwd=ROOT, capture_output=False, stderr=subprocess.PIPE, text=True, timeout=120)
    assert proc.returncode == 2 and "standard output is closed" in proc.stderr
    assert proc.stderr.count("\n") == 1


def test_closed_stderr_keeps_the_exit_status():
    proc = subprocess.run(f"{sys.executable} -m mjnav.cli bench --tier bogus 2>&-", shell=True, cwd=ROOT,
                          capture_output=False, stdout=subprocess.PIPE, timeout=120)
    assert proc.returncode == 2


def test_stdout_on_a_full_disk_is_one_line_and_the_json_is_written(tmp_path):
    result = tmp_path / "r.json"
    with open("/dev/full", "w") as full:
        proc = subprocess.run([sys.executable, "-m", "mjnav.cli", *BENCH, "--json", str(result)], cwd=ROOT,
                              stdout=full, stderr=subprocess.PIPE, text=True, timeout=300,
                              env={**os.environ, "MUJOCO_GL": "egl"})
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.count("\n") == 1 and "cannot write to standard output" in proc.stderr, proc.stderr
    assert json.loads(result.read_text())["agents"] == ["reactive"]


def test_a_deleted_working_directory_is_one_line(tmp_path):
    script = shutil.which("mjnav", path=os.path.dirname(sys.executable))
    if script is None:
        pytest.skip("the mjnav console script is not installed beside this Python")
    gone = tmp_path / "gone"
    gone.mkdir()
    proc = subprocess.run(f"cd {gone} && rmdir {gone} && {script} bench --tier low", shell=True,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1, proc.stderr
    assert "current directory no longer exists" in proc.stderr


# ---- plug-in agents returning what the contract does not allow ---------------------

@pytest.mark.parametrize("body, fragment", [
    ("td.set('action', torch.empty((), dtype=torch.long, device='meta'))", "meta tensor"),
    ("td.set('action', torch.tensor([0, 0, 1, 0]).to_sparse())", "sparse"),
    ("td.set('action', __import__('numpy').array(1, dtype=object))", "dtype object"),
    ("td.set('action', __import__('numpy').array('1'))", "dtype <U1"),
    ("td.set('action', __import__('numpy').array([1], dtype=complex))", "complex128"),
])
def test_unusual_agent_outputs_are_one_line(tmp_path, capsys, body, fragment):
    agent = plugin(tmp_path, "odd", body)
    assert main(["bench", "--tier", "low", "--episodes", "1", "--agent", agent, "--no-progress"]) == 2
    one_line(capsys, fragment)


def test_an_exception_whose_str_raises_is_one_line(tmp_path, capsys):
    agent = plugin(tmp_path, "nasty", """
        class Nasty(Exception):
            def __str__(self):
                raise RuntimeError("no message for you")
        raise Nasty()""")
    assert main(["bench", "--tier", "low", "--episodes", "1", "--agent", agent, "--no-progress"]) == 2
    one_line(capsys, "Nasty: <its message could not be read>")


def test_an_agent_that_forks_does_not_run_the_command_twice(tmp_path):
    agent = plugin(tmp_path, "forker", """
        if self.steps == 1:
            os.fork()
        td.set('action', torch.tensor(3))""")
    out = tmp_path / "r.json"
    rc, stdout, err = run_cli("bench", "--tier", "low", "--episodes", "1", "--agent", agent, "--no-progress",
                              "--json", str(out))
    assert rc == 0, err
    assert stdout.count("results: ") == 1 and stdout.count("Tier low-v2") == 1


def test_an_agent_that_changes_directory_does_not_move_the_outputs(tmp_path, monkeypatch):
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    agent = plugin(tmp_path, "mover", f"os.chdir({str(elsewhere)!r})\ntd.set('action', torch.tensor(3))")
    monkeypatch.chdir(tmp_path)
    assert main(["bench", "--tier", "low", "--episodes", "1", "--agent", agent, "--no-progress",
                 "--json", "r.json"]) == 0
    os.chdir(tmp_path)
    assert (tmp_path / "r.json").is_file() and not (elsewhere / "r.json").exists()


def test_a_read_only_json_target_is_refused(tmp_path, capsys):
    target = tmp_path / "r.json"
    target.write_text("{}")
    target.chmod(0o444)
    if os.access(target, os.W_OK):
        pytest.skip("root may write a read-only file")
    assert main([*BENCH, "--json", str(target)]) == 2
    one_line(capsys, "read-only")


# ---- numbers out of range -----------------------------------------------------------

@pytest.mark.parametrize("argv, fragment", [
    (["perf", "--tier", "low", "--steps", "99999999999999999999"], "--steps must be at most"),
    (["perf", "--tier", "low", "--train", "--frames", "99999999999999999999"], "--frames must be at most"),
    ([*BENCH, "--agent-step-timeout", "1e30"], "must be at most 86400"),
    (["render", "--tier", "low", "--agent", "reactive", "--out", "v.mp4", "--fps", "1e30"], "fps must be between"),
    (["train", "--agent", "dqn", "--tier", "low", "--buffer-size", "100000000000"], "GiB"),
    (["train", "--agent", "dqn", "--tier", "low", "--hidden", "200000", "200000"], "GiB"),
])
def test_numbers_out_of_range_are_one_line(argv, fragment, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = one_line(capsys, fragment)
    assert "failed to load" not in err


def test_the_pool_is_capped_at_the_work_and_the_cores(capsys):
    assert main([*BENCH, "--workers", "99999999999999999999"]) == 0
    assert "with 1 worker(s)" in capsys.readouterr().out


# ---- tampered files -----------------------------------------------------------------

def _checkpoint(tmp_path, counters) -> pathlib.Path:
    from mjnav.training.dqn.checkpoint import CHECKPOINT_FORMAT

    path = tmp_path / "run" / "checkpoint" / "last.pt"
    path.parent.mkdir(parents=True)
    torch.save({"format": CHECKPOINT_FORMAT, "config": {"tier": "low"}, "counters": counters}, path)
    return path.parent.parent


@pytest.mark.parametrize("counters", [{}, {"episodes": "many", "frames": 1, "updates": 1, "update_credit": 0.0,
                                           "best_spl": 0.0}, None])
def test_a_tampered_checkpoint_is_one_line(tmp_path, capsys, counters):
    run = _checkpoint(tmp_path, counters)
    assert main(["train", "--resume", str(run), "--no-progress"]) == 2
    one_line(capsys, "checkpoint")


@pytest.mark.parametrize("content", ["[" * 100000 + "]" * 100000, None])
def test_a_tampered_episode_set_is_one_line(tmp_path, capsys, content):
    if content is None:
        doc = json.loads((ROOT / "eval" / "episode_sets" / "low-v1.json").read_text())
        doc["episodes"][0]["world_seed"] = 1e308
        content = json.dumps(doc)
    (tmp_path / "low-v1.json").write_text(content)
    assert main(["episodes", "--tier", "low-v1", "--check", "--dir", str(tmp_path)]) == 2
    one_line(capsys, "is not a readable episode set")


# ---- training: divergence, locks, runs that never checkpointed, leftovers ----------

TRAIN = ["train", "--agent", "dqn", "--tier", "low", "--episodes", "3", "--max-steps", "10", "--num-envs", "2",
         "--frames-per-batch", "4", "--batch-size", "4", "--learning-starts", "0", "--eval-episodes", "0",
         "--collector", "sync", "--compile", "false", "--no-progress"]


def test_a_diverging_training_stops_in_one_line_and_keeps_no_nan_checkpoint(tmp_path):
    run = tmp_path / "run"
    rc, _out, err = run_cli(*TRAIN, "--lr", "1e30", "--out", str(run))
    assert rc == 2 and err.strip().count("\n") == 0 and "training diverged" in err, err
    last = run / "checkpoint" / "last.pt"
    if last.exists():
        from mjnav.training.dqn import load_checkpoint

        params = load_checkpoint(last)["loss"]
        assert all(bool(torch.isfinite(v).all()) for v in params.values() if v.is_floating_point())


def test_a_run_in_use_is_refused(tmp_path, monkeypatch):
    from mjnav.training.dqn import checkpoint
    from mjnav.training.dqn.checkpoint import lock_run

    monkeypatch.setattr(checkpoint, "LOCK_WAIT_S", 0.5)

    run = tmp_path / "run"
    holder = subprocess.Popen([sys.executable, "-c", "import sys, time; from mjnav.training.dqn.checkpoint import "
                               f"lock_run; lock_run({str(run)!r}); print('held', flush=True); time.sleep(60)"],
                              cwd=ROOT, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(MjnavError, match="is being trained by another mjnav train"):
            lock_run(run)
    finally:
        holder.kill()
        holder.wait()


def test_a_run_that_never_checkpointed_resumes_from_its_config(tmp_path, capsys):
    from mjnav.training.dqn.checkpoint import open_run
    from mjnav.training.dqn.config import DQNConfig

    run = tmp_path / "run"
    run.mkdir()
    (run / "config.json").write_text(json.dumps(DQNConfig(tier="low", episodes=7).to_dict()))
    (run / "log").mkdir()
    run_dir, cfg, ckpt = open_run(None, None, run, None)
    assert ckpt is None and cfg.episodes == 7 and not (run / "log").exists()


def test_resume_removes_a_temp_file_left_in_the_checkpoint_folder(tmp_path):
    from mjnav.training.dqn.checkpoint import open_run
    from mjnav.training.dqn.config import DQNConfig

    run = tmp_path / "run"
    (run / "checkpoint").mkdir(parents=True)
    (run / "config.json").write_text(json.dumps(DQNConfig(tier="low").to_dict()))
    leftover = run / "checkpoint" / ".last.pt.4242.abcdefgh"
    leftover.write_bytes(b"partial")
    open_run(None, None, run, None)
    assert not leftover.exists()


def test_a_later_write_removes_a_dead_writers_temp_file(tmp_path):
    dead = tmp_path / ".r.json.999999999.abcdefgh"  # no such pid
    live = tmp_path / f".r.json.{os.getpid()}.zzzzzzzz"
    dead.write_text("{")
    live.write_text("{")
    write_bytes_atomic(tmp_path / "r.json", b"{}")
    assert not dead.exists() and live.exists()


# ---- the Python API used wrongly -------------------------------------------------------

def test_a_closed_dm_env_is_not_stepped():
    env = mjnav.make_env("low")
    env.reset()
    env.close()
    env.close()
    with pytest.raises(MjnavError, match="closed environment"):
        env.step(0)


def test_a_gymnasium_env_stepped_after_close():
    import gymnasium as gym

    from mjnav.envs.gym_env import register_envs

    register_envs()
    env = gym.make("mjnav/Navigate-low-v2")
    env.reset(seed=0)
    env.close()
    with pytest.raises(MjnavError, match="closed"):
        env.unwrapped.step(0)


def test_two_threads_stepping_one_env_get_an_error_not_a_crash():
    env = mjnav.make_env("low", n_moving=0)
    env.reset()
    errors, barrier = [], threading.Barrier(2)

    def drive():
        barrier.wait()
        for _ in range(200):
            try:
                env.step(0)
            except MjnavError as e:
                errors.append(str(e))

    threads = [threading.Thread(target=drive) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors and all("another thread" in e for e in errors)
    assert np.isfinite(env.physics.data.qpos).all()


@pytest.mark.parametrize("seed", [1.5, "x", -1, True])
def test_torchrl_set_seed_takes_integers_only(seed):
    env = mjnav.make_torchrl_env("low")
    with pytest.raises(MjnavError, match="seed must be"):
        env.set_seed(seed)


def test_torchrl_step_before_reset():
    env = mjnav.make_torchrl_env("low")
    with pytest.raises(MjnavError, match="before reset"):
        env.rand_step()


def test_a_torchrl_batch_that_cannot_fit_is_refused(monkeypatch):
    from mjnav.envs import torchrl_env

    monkeypatch.setattr(torchrl_env, "WORLD_MEMORY_BYTES", 2**50)
    with pytest.raises(MjnavError, match="worlds need about .* GiB"):
        mjnav.make_torchrl_env("low", num_envs=2)


def test_the_python_api_is_quiet_on_a_headless_machine():
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "MUJOCO_GL", "WAYLAND_DISPLAY")}
    proc = subprocess.run([sys.executable, "-W", "default", "-c",
                           "import mjnav; e = mjnav.make_env('medium'); e.reset(); e.step(0)"],
                          cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and "GLFW" not in proc.stderr and "DISPLAY" not in proc.stderr, proc.stderr


# ---- signals and signal-proof agents ----------------------------------------------------

def test_an_agent_that_ignores_the_time_limit_signal_is_still_stopped(tmp_path):
    agent = plugin(tmp_path, "stubborn", "signal.signal(signal.SIGALRM, signal.SIG_IGN)\ntime.sleep(600)")
    started = time.monotonic()
    rc, _out, err = run_cli("bench", "--tier", "low", "--episodes", "1", "--agent", agent, "--no-progress",
                            "--agent-step-timeout", "1", timeout=120)
    assert rc == 2 and err.count("\n") == 1, err
    assert "did not stop at the time limit's signal" in err and time.monotonic() - started < 60


def _children_with(marker: str) -> list[int]:
    found = []
    for entry in pathlib.Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                if marker.encode() in (entry / "environ").read_bytes():
                    found.append(int(entry.name))
            except OSError:
                continue
    return found


@pytest.mark.slow
@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGHUP, signal.SIGINT])
def test_a_signal_to_a_two_worker_bench_leaves_no_process_and_no_traceback(tmp_path, signum):
    marker = f"MJNAV_TEST_MARKER={os.getpid()}-{signum}"
    stepping = tmp_path / "stepping"
    agent = plugin(tmp_path, "slow", f"open({str(stepping) + '-'!r} + str(os.getpid()), 'a').close()\n"
                                     "time.sleep(0.05)\ntd.set('action', torch.tensor(3))")
    proc = subprocess.Popen([sys.executable, "-m", "mjnav.cli", "bench", "--tier", "low", "--agent", agent,
                             "--episodes", "40", "--workers", "2", "--no-progress"], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "MUJOCO_GL": "egl", marker.split("=")[0]: marker.split("=")[1]})
    deadline = time.monotonic() + 120
    while len(list(tmp_path.glob("stepping-*"))) < 2 and time.monotonic() < deadline:  # both workers stepping
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.2)
    time.sleep(1)
    proc.send_signal(signum)
    _out, err = proc.communicate(timeout=60)
    assert "Traceback" not in err, err
    deadline = time.monotonic() + 15
    while _children_with(marker) and time.monotonic() < deadline:
        time.sleep(0.5)
    assert _children_with(marker) == []


def test_a_world_that_does_not_fit_the_physics_memory_is_refused():
    env = mjnav.make_env("low-v1", arena_size=200, n_static=2000, n_moving=100)
    with pytest.raises(MjnavError, match="does not fit MuJoCo's memory"):
        env.reset()


def test_an_unfinished_video_is_not_kept(tmp_path):
    from mjnav.tools.video import _check_complete_mp4

    partial = tmp_path / "v.mp4"
    partial.write_bytes(b"\x00\x00\x00\x20ftypisom" + b"\x00" * 16000)
    with pytest.raises(OSError, match="did not finish"):
        _check_complete_mp4(partial)
