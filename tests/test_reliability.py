"""Issue 14, outside training: nothing crashes, hangs, lies or loses work.

Every bad input and every misbehaving agent ends in one line on stderr and a
non-zero exit, never a traceback; outputs are checked before the work starts and
written atomically; spec overrides are checked before MuJoCo sees them.
"""

from __future__ import annotations

import errno
import json
import os
import pathlib
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import torch
from tensordict import TensorDict

import mjnav
import mjnav.commands.bench_impl
import mjnav.commands.perf_impl
import mjnav.commands.render_impl
import mjnav.envs.dm
from mjnav.cli import main
from mjnav.errors import MjnavError
from mjnav.eval import bench as bench_module
from mjnav.eval.rollout import action_from_tensordict, run_episode
from mjnav.io import check_output_path, default_file_mode, write_bytes_atomic, write_json_atomic
from mjnav.sim import spec_checks, tiers, world
from mjnav.tools.video import record_episode_video
from tests.helpers import plugin

ROOT = Path(__file__).resolve().parent.parent
W, H = 160, 120


def run_cli(capsys, *args):
    rc = main(list(args))
    out = capsys.readouterr()
    return rc, out.out, out.err


def one_line_error(rc, err, *fragments):
    assert rc == 2, err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    for fragment in fragments:
        assert fragment in err, err


@pytest.fixture
def no_bench(monkeypatch):
    """Fail the test if the bench starts: checks must come before any episode."""
    def refuse(*args, **kwargs):
        raise AssertionError("the bench ran before its arguments were checked")
    monkeypatch.setattr(mjnav.commands.bench_impl.bench, "run_bench", refuse)
    monkeypatch.setattr(mjnav.commands.bench_impl.bench, "load_agent_guarded", refuse)


BENCH = ("bench", "--tier", "low-v1", "--agents", "reactive", "--episodes", "1", "--no-progress")


# ---- 1. one error path for output files ------------------------------------------------

def test_json_that_is_a_directory_fails_before_any_episode(tmp_path, capsys, no_bench):
    one_line_error(*run_cli(capsys, *BENCH, "--json", str(tmp_path))[::2], "--json", "is a directory")


def test_plot_with_an_unsupported_extension_fails_before_any_episode(tmp_path, capsys, no_bench):
    rc, _, err = run_cli(capsys, *BENCH, "--plot", str(tmp_path / "out.xyz"))
    one_line_error(rc, err, "--plot", ".png", ".pdf", ".svg", "out.xyz")


@pytest.mark.skipif(shutil.which("xelatex") is not None, reason="xelatex is installed here")
def test_plot_as_pgf_without_tex_fails_before_any_episode(tmp_path, capsys, no_bench):
    one_line_error(*run_cli(capsys, *BENCH, "--plot", str(tmp_path / "p.pgf"))[::2], "xelatex")


def test_plot_without_a_parent_directory_fails_before_any_episode(tmp_path, capsys, no_bench):
    rc, _, err = run_cli(capsys, *BENCH, "--plot", str(tmp_path / "missing" / "out.png"))
    one_line_error(rc, err, "--plot", "does not exist")


def test_output_whose_parent_is_a_file(tmp_path, capsys, no_bench):
    (tmp_path / "file").write_text("x")
    rc, _, err = run_cli(capsys, *BENCH, "--json", str(tmp_path / "file" / "sub" / "r.json"))
    one_line_error(rc, err, "--json", "is a file, not a directory")


def test_output_that_is_a_special_file_is_refused():
    # os.replace would swap /dev/null for a regular file.
    with pytest.raises(MjnavError, match="not a regular file"):
        check_output_path("/dev/null", "--json")


def test_video_dir_that_is_a_file_fails_before_any_episode(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(mjnav.commands.bench_impl.bench, "run_bench", lambda *a, **k: pytest.fail("the bench ran"))
    (tmp_path / "file").write_text("x")
    one_line_error(*run_cli(capsys, *BENCH, "--video-dir", str(tmp_path / "file"))[::2], "--video-dir")


def test_perf_json_is_checked_before_measuring(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(mjnav.commands.perf_impl, "measure_env_speed",
                        lambda *a, **k: pytest.fail("perf measured before --json was checked"))
    one_line_error(*run_cli(capsys, "perf", "--tier", "low-v1", "--json", str(tmp_path))[::2], "--json")


def test_render_out_is_checked_before_the_agent_loads(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(mjnav.commands.render_impl, "load_agent_guarded",
                        lambda *a: pytest.fail("the agent loaded before --out was checked"))
    (tmp_path / "file").write_text("x")
    rc, _, err = run_cli(capsys, "render", "--agent", "reactive", "--out", str(tmp_path / "file" / "x.mp4"))
    one_line_error(rc, err, "--out", "is a file")


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only directories")
def test_read_only_directory_fails_before_any_episode(tmp_path, capsys, no_bench):
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o500)
    try:
        one_line_error(*run_cli(capsys, *BENCH, "--json", str(folder / "r.json"))[::2], "not writable")
    finally:
        folder.chmod(0o700)


def test_permission_error_while_writing_is_one_line_and_leaves_no_temp_file(tmp_path, capsys, monkeypatch):
    """Simulated, since root can write anywhere: the rename is refused after the bench ran."""
    def refuse(src, dst):
        raise PermissionError(errno.EACCES, "Permission denied")
    monkeypatch.setattr(os, "replace", refuse)
    out = tmp_path / "r.json"
    rc, stdout, err = run_cli(capsys, *BENCH, "--json", str(out))
    one_line_error(rc, err, "cannot write --json", "Permission denied")
    assert "Tier low-v1" in stdout  # the table was printed before the write failed
    assert list(tmp_path.iterdir()) == []


def test_full_disk_is_one_line_and_leaves_no_temp_file(tmp_path, monkeypatch):
    def full(fd):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
    monkeypatch.setattr(os, "fsync", full)
    with pytest.raises(MjnavError, match="cannot write --json .*No space left on device") as error:
        write_json_atomic(tmp_path / "r.json", {"a": 1}, "--json")
    assert "\n" not in str(error.value)
    assert list(tmp_path.iterdir()) == []


def test_written_files_get_the_umask_permissions(tmp_path):
    old = os.umask(0o027)
    try:
        assert default_file_mode() == 0o640
        path = write_bytes_atomic(tmp_path / "r.json", b"{}")
    finally:
        os.umask(old)
    assert path.stat().st_mode & 0o777 == 0o640
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.json"]


def _forward(td):
    td["action"] = torch.tensor(0)
    return td


def test_videos_get_the_umask_permissions(tmp_path):
    env = mjnav.make_env("low-v1", world_seeds=[1], max_steps=2)
    old = os.umask(0o022)
    try:
        summary = record_episode_video(env, _forward, tmp_path / "v.mp4", view="top", width=W, height=H,
                                       progress=False)
    finally:
        os.umask(old)
    assert Path(summary["path"]).stat().st_mode & 0o777 == 0o644
    assert sorted(p.name for p in tmp_path.iterdir()) == ["v.mp4"]


def test_video_write_failure_is_one_line_and_leaves_no_partial_file(tmp_path, monkeypatch):
    def full(src, dst):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
    monkeypatch.setattr(os, "replace", full)
    env = mjnav.make_env("low-v1", world_seeds=[1], max_steps=2)
    with pytest.raises(MjnavError, match="cannot write video .*No space left on device"):
        record_episode_video(env, _forward, tmp_path / "v.mp4", view="top", width=W, height=H, progress=False)
    assert list(tmp_path.iterdir()) == []


# ---- 2. MUJOCO_GL ------------------------------------------------------------------------

def _cli_subprocess(mujoco_gl, *args, timeout=120):
    env = {**os.environ, "MUJOCO_GL": mujoco_gl}
    return subprocess.run([sys.executable, "-m", "mjnav.cli", *args], cwd=ROOT, env=env, capture_output=True,
                          text=True, timeout=timeout)


@pytest.mark.parametrize("value", ["bogus", "EGL", "glx"])
def test_invalid_mujoco_gl_is_one_line(value):
    done = _cli_subprocess(value, "bench", "--tier", "low-v1", "--agents", "reactive", "--episodes", "1")
    assert done.returncode == 2, done.stderr
    assert done.stderr.count("\n") == 1 and "Traceback" not in done.stderr, done.stderr
    assert f"MUJOCO_GL={value!r} is not a rendering backend" in done.stderr
    assert "egl (headless), osmesa or glfw" in done.stderr


def test_backend_that_fails_to_load_is_one_line():
    done = _cli_subprocess("osmesa", "perf", "--tier", "low-v1", "--steps", "1")
    if done.returncode == 0:
        pytest.skip("OSMesa is installed here")
    assert done.returncode == 2, done.stderr
    assert done.stderr.count("\n") == 1 and "Traceback" not in done.stderr, done.stderr
    assert "MUJOCO_GL='osmesa' failed to load" in done.stderr and "libosmesa6" in done.stderr


def test_glfw_without_a_display_is_one_line(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    done = subprocess.run([sys.executable, "-m", "mjnav.cli", "render", "--tier", "low-v1", "--agent", "astar",
                           "--out", str(tmp_path / "x.mp4"), "--view", "top", "--width", str(W), "--height", str(H),
                           "--no-progress"], cwd=ROOT, env={**env, "MUJOCO_GL": "glfw"}, capture_output=True,
                          text=True, timeout=120)
    if done.returncode == 0:
        pytest.skip("glfw found a display here")
    assert done.returncode == 2 and done.stderr.count("\n") == 1, done.stderr  # no glfw warnings before it
    assert "MUJOCO_GL=glfw" in done.stderr and "MUJOCO_GL=egl" in done.stderr


def test_render_with_rendering_off_fails_before_the_agent_loads(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("MUJOCO_GL", "off")
    monkeypatch.setattr(mjnav.commands.render_impl, "load_agent_guarded",
                        lambda *a: pytest.fail("the agent loaded although nothing can render"))
    rc, _, err = run_cli(capsys, "render", "--agent", "reactive", "--out", str(tmp_path / "x.mp4"))
    one_line_error(rc, err, "MUJOCO_GL='off' cannot render offscreen")


# ---- 3. the agent boundary ---------------------------------------------------------------

@pytest.fixture(scope="module")
def low_env():
    env = mjnav.make_env("low-v1", seed=0)
    env.reset()
    return env


@pytest.mark.parametrize("action", [2.0, True, np.float64(2.0), np.bool_(True), float("nan"), np.array([2]),
                                    torch.tensor(2.0), torch.tensor(True), np.array(2.0), "2"],
                         ids=repr)
def test_env_step_takes_only_integers(low_env, action):
    with pytest.raises(MjnavError, match="action must be an integer in 0..3"):
        low_env.step(action)


@pytest.mark.parametrize("action", [2, np.int32(2), np.uint8(2), np.array(2), torch.tensor(2),
                                    torch.tensor(2, dtype=torch.uint8)], ids=repr)
def test_env_step_takes_integer_kinds(low_env, action):
    low_env.step(action)
    assert low_env.task._action == 2


@pytest.mark.parametrize("action", [
    torch.tensor(True), torch.tensor(2.0), torch.tensor(float("nan")), torch.tensor([1, 1, 0, 0]),
    torch.full((4,), float("nan")), torch.tensor([0.1, 0.9, 0.0, 0.0]), torch.zeros(4), torch.zeros(2, 2),
    torch.tensor([[2]]), torch.tensor([0, 0, 1, 0, 0]), torch.tensor(4), torch.tensor(-1),
    torch.tensor([True, True, False, False])], ids=repr)
def test_policy_actions_that_are_not_an_index_or_one_hot(action):
    with pytest.raises(MjnavError, match="agent 'my-agent'"):
        action_from_tensordict(TensorDict({"action": action}, []), "my-agent")


@pytest.mark.parametrize("action, index", [
    (torch.tensor(2), 2), (torch.tensor([3]), 3), (torch.tensor(1, dtype=torch.uint8), 1),
    (torch.tensor([0.0, 0.0, 1.0, 0.0]), 2), (torch.tensor([0, 1, 0, 0]), 1),
    (torch.tensor([False, False, False, True]), 3)], ids=repr)
def test_policy_actions_that_are_valid(action, index):
    assert action_from_tensordict(TensorDict({"action": action}, []), "a") == index


def test_bad_action_in_the_bench_names_agent_tier_and_seed(tmp_path, capsys):
    agent = plugin(tmp_path, "floaty", 'td.set("action", torch.tensor(2.0))')
    rc, _, err = run_cli(capsys, "bench", "--tier", "low-v1", "--agents", agent, "--episodes", "1", "--no-progress")
    one_line_error(rc, err, f"agent {agent!r}", "2.0", "low-v1 world seed", "at step 0")


# ---- 4. an agent that raises or exits -----------------------------------------------------

def test_agent_exception_in_render_is_one_line(tmp_path, capsys):
    agent = plugin(tmp_path, "raiser", """\
        if self.steps > 2:
            raise ValueError("boom")
        td.set("action", torch.tensor(3))""")
    out = tmp_path / "x.mp4"
    rc, _, err = run_cli(capsys, "render", "--tier", "low-v1", "--agent", agent, "--out", str(out), "--view", "top",
                         "--width", str(W), "--height", str(H), "--no-progress")
    one_line_error(rc, err, f"agent {agent!r} failed on low-v1 world seed", "at step 2", "ValueError: boom")
    assert list(tmp_path.glob("*.mp4")) == []  # no partial video left either


def test_agent_sys_exit_0_in_bench_is_an_error(tmp_path, capsys):
    agent = plugin(tmp_path, "quitter", "sys.exit(0)")
    rc, out, err = run_cli(capsys, "bench", "--tier", "low-v1", "--agents", agent, "--episodes", "1", "--no-progress")
    one_line_error(rc, err, f"agent {agent!r} exited (sys.exit(0)) on low-v1 world seed")
    assert "Tier low-v1" not in out


def test_agent_base_exception_in_bench_is_an_error(tmp_path, capsys):
    agent = plugin(tmp_path, "odd", """\
        class Odd(BaseException):
            pass
        raise Odd("not an Exception")""")
    rc, _, err = run_cli(capsys, "bench", "--tier", "low-v1", "--agents", agent, "--episodes", "1", "--no-progress")
    one_line_error(rc, err, "Odd: not an Exception")


def test_agent_raising_keyboard_interrupt_itself_is_an_error(tmp_path, capsys):
    agent = plugin(tmp_path, "fake_ctrl_c", "raise KeyboardInterrupt")
    rc, _, err = run_cli(capsys, "bench", "--tier", "low-v1", "--agents", agent, "--episodes", "1", "--no-progress")
    one_line_error(rc, err, "KeyboardInterrupt")


# A real Ctrl-C, os._exit and crashes: tests/test_supervisor.py, through the real command line.


def test_plugin_that_exits_while_loading(tmp_path, capsys):
    path = tmp_path / "exit_on_load.py"
    path.write_text("import sys\n\ndef make_policy():\n    sys.exit(3)\n")
    rc, _, err = run_cli(capsys, "bench", "--tier", "low-v1", "--agents", f"{path}:make_policy", "--episodes", "1")
    one_line_error(rc, err, "exited (sys.exit(3)) while loading")


@pytest.mark.slow
def test_worker_processes_report_an_agent_exception(tmp_path, capsys):
    agent = plugin(tmp_path, "raiser", 'raise ValueError("boom")')
    rc, _, err = run_cli(capsys, "bench", "--tier", "low-v1", "--agents", agent, "--episodes", "2", "--workers", "2",
                         "--no-progress")
    one_line_error(rc, err, f"agent {agent!r} failed on low-v1 world seed", "ValueError: boom")


@pytest.mark.slow
def test_worker_processes_report_an_agent_exit(tmp_path, capsys):
    agent = plugin(tmp_path, "quitter", "sys.exit(0)")
    rc, _, err = run_cli(capsys, "bench", "--tier", "low-v1", "--agents", agent, "--episodes", "2", "--workers", "2",
                         "--no-progress")
    one_line_error(rc, err, "exited (sys.exit(0))")


# ---- 5. a per-step time limit --------------------------------------------------------------

def _sleeper(tmp_path):
    marker = tmp_path / "slept"
    return plugin(tmp_path, "sleeper", f"""\
        time.sleep(3)
        open({str(marker)!r}, "w").close()  # reached only if the sleep was not cut short
        td.set("action", torch.tensor(3))"""), marker


def test_hung_agent_in_bench_times_out(tmp_path, capsys):
    agent, marker = _sleeper(tmp_path)
    before, timer = signal.getsignal(signal.SIGALRM), signal.getitimer(signal.ITIMER_REAL)
    rc, _, err = run_cli(capsys, "bench", "--tier", "low-v1", "--agents", agent, "--episodes", "1", "--no-progress",
                         "--agent-step-timeout", "0.5")
    one_line_error(rc, err, f"agent {agent!r} took longer than 0.5 s on one call", "low-v1 world seed",
                   "--agent-step-timeout")
    assert not marker.exists()
    # Put back as it was (under pytest-timeout's signal method, its timer runs on).
    remaining = signal.getitimer(signal.ITIMER_REAL)[0]
    assert signal.getsignal(signal.SIGALRM) is before and (remaining > 0) == (timer[0] > 0) and remaining <= timer[0]


def test_hung_agent_in_render_times_out(tmp_path, capsys):
    agent, marker = _sleeper(tmp_path)
    rc, _, err = run_cli(capsys, "render", "--tier", "low-v1", "--agent", agent, "--out", str(tmp_path / "x.mp4"),
                         "--view", "top", "--width", str(W), "--height", str(H), "--no-progress",
                         "--agent-step-timeout", "0.5")
    one_line_error(rc, err, "took longer than 0.5 s on one call")
    assert not marker.exists() and list(tmp_path.glob("*.mp4")) == []


@pytest.mark.parametrize("value", ["abc", "-1", "nan", "inf"])
def test_agent_step_timeout_must_be_seconds(capsys, no_bench, value):
    one_line_error(*run_cli(capsys, *BENCH, "--agent-step-timeout", value)[::2], "--agent-step-timeout")


def _slow_policy(seconds, inside=None):
    def policy(td):
        if inside is not None:
            inside.append(True)
        time.sleep(seconds)
        if inside is not None:
            inside.pop()
        td["action"] = torch.tensor(3)
        return td
    return policy


def test_a_timer_armed_before_the_episode_still_fires():
    """Someone else's ITIMER_REAL (pytest-timeout's, say) fires on time, into its own handler."""
    env = mjnav.make_env("low-v1", world_seeds=[1], max_steps=8)
    env.reset()  # built once, so the next reset is quick
    inside, fired = [], []
    previous = signal.signal(signal.SIGALRM, lambda signum, frame: fired.append(bool(inside)))
    try:
        signal.setitimer(signal.ITIMER_REAL, 0.4)
        record = run_episode(env, _slow_policy(0.1, inside), "slow", step_timeout=5)
        assert record.steps == 8 and fired == [True]  # once, while the agent ran
        assert signal.getitimer(signal.ITIMER_REAL)[0] == 0  # it was a one-shot timer
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def test_time_limit_off_the_main_thread_fails_after_the_call():
    env = mjnav.make_env("low-v1", world_seeds=[1], max_steps=3)
    errors = []

    def episode():
        try:
            run_episode(env, _slow_policy(0.3), "slow", step_timeout=0.1)
        except MjnavError as e:
            errors.append(str(e))

    thread = threading.Thread(target=episode)
    thread.start()
    thread.join()
    assert len(errors) == 1 and "took longer than 0.1 s" in errors[0]


# ---- 6. duplicate agent names --------------------------------------------------------------

def test_duplicate_agents_are_rejected(capsys, no_bench):
    rc, _, err = run_cli(capsys, "bench", "--tier", "low-v1", "--agents", "astar, reactive,astar", "--no-progress")
    one_line_error(rc, err, "'astar' is listed more than once", "rejected")
    with pytest.raises(MjnavError, match="more than once"):
        bench_module.check_agent_names(["reactive", "reactive"])


# ---- 7. spec overrides ---------------------------------------------------------------------

@pytest.mark.parametrize("overrides, field", [
    ({"arena_size": -1}, "arena_size"), ({"physics_dt": 0.0}, "physics_dt"), ({"n_static": 5000}, "n_static"),
    ({"n_moving": 300}, "n_moving"), ({"lidar": {"beams": 100000}}, "lidar.beams"), ({"map_cell": 0}, "map_cell"),
    ({"map_cell": 0.3}, "map_cell"), ({"max_steps": 10**9}, "max_steps"), ({"control_dt": float("nan")}, "control_dt"),
    ({"terrain_amplitude": float("inf")}, "terrain_amplitude"), ({"terrain_amplitude": 0.8}, "terrain_amplitude"),
    ({"static_size": (0.5, 0.2)}, "static_size"), ({"static_size": (1, 2, 3)}, "static_size"),
    ({"moving_speed": (0.0, 1.0)}, "moving_speed"), ({"robot": {"wheel_radius": 0}}, "robot.wheel_radius"),
    ({"robot": 5}, "robot"), ({"lidar": {"max_range": float("nan")}}, "lidar.max_range"),
    ({"lidar": {"dropout": 1.0}}, "lidar.dropout"), ({"terrain_bumps": -1}, "terrain_bumps"),
    ({"physics_dt": 0.03}, "physics_dt"), ({"goal_radius": 9.0}, "goal_radius"),
    ({"goal_distance": (30.0, 40.0)}, "goal_distance"), ({"tip_limit_deg": 0}, "tip_limit_deg"),
    ({"rocks_per_patch": 10_000}, "rocks_per_patch"), ({"actions": {"forward_speed": 5.0}}, "actions.forward_speed"),
    ({"reward": {"goal": float("nan")}}, "reward.goal"), ({"n_static": 10**400}, "n_static"),
    ({"arena_size": 10**400}, "arena_size"), ({"max_steps": 100_000, "n_moving": 100}, "n_moving"),
])
def test_bad_spec_override_names_the_field(overrides, field):
    with pytest.raises(MjnavError, match=field.replace(".", r"\.")) as error:
        mjnav.get_tier("low-v1", **overrides)
    assert "\n" not in str(error.value)


def test_bad_spec_fails_before_mujoco_builds_anything(monkeypatch):
    monkeypatch.setattr(mjnav.envs.dm, "Navigate", lambda *a, **k: pytest.fail("the task was built"))
    with pytest.raises(MjnavError, match="n_static"):
        mjnav.make_env("low-v1", n_static=5000)


def test_published_tiers_are_valid_and_obstacle_height_matches_the_world():
    for spec in tiers.TIERS.values():
        assert spec.validate() is spec
    assert spec_checks.OBSTACLE_TOP == 2 * world.OBSTACLE_HALF_HEIGHT


def test_perf_with_too_many_beams_fails_fast(capsys, monkeypatch):
    monkeypatch.setattr(mjnav.envs.dm, "Navigate", lambda *a, **k: pytest.fail("the task was built"))
    rc, _, err = run_cli(capsys, "perf", "--tier", "low-v1", "--beams", "100000")
    one_line_error(rc, err, "lidar.beams must be in [8, 3600], got 100000")


def test_a_json_write_that_fails_after_the_bench_saves_the_results_elsewhere(tmp_path, capsys, monkeypatch):
    real_write = mjnav.commands.bench_impl.bench.write_json_atomic
    target = tmp_path / "out.json"

    def disk_full(path, document, flag="--json"):
        if pathlib.Path(path) == target:
            raise MjnavError(f"{flag} {path}: [Errno 28] No space left on device")
        return real_write(path, document, flag)

    monkeypatch.setattr(mjnav.commands.bench_impl.bench, "write_json_atomic", disk_full)
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path / "rescue"))
    (tmp_path / "rescue").mkdir()
    rc, out, err = run_cli(capsys, "bench", "--tier", "low-v1", "--agents", "astar", "--episodes", "1",
                           "--json", str(target), "--no-progress")
    one_line_error(rc, err, "No space left on device", "the results were saved to")
    (rescued,) = (tmp_path / "rescue").glob("mjnav-bench-*.json")
    assert json.loads(rescued.read_text())["agents"] == ["astar"]


def test_when_the_rescue_write_fails_too_no_empty_file_is_left(tmp_path, capsys, monkeypatch):
    def disk_full(path, document, flag="--json"):
        raise MjnavError(f"cannot write {path}: No space left on device")

    monkeypatch.setattr(mjnav.commands.bench_impl.bench, "write_json_atomic", disk_full)
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path / "rescue"))
    (tmp_path / "rescue").mkdir()
    rc, _, err = run_cli(capsys, "bench", "--tier", "low-v1", "--agents", "astar", "--episodes", "1",
                         "--json", str(tmp_path / "out.json"), "--no-progress")
    one_line_error(rc, err, "No space left on device", "the results are only in the tables printed above")
    assert list((tmp_path / "rescue").iterdir()) == []


@pytest.mark.parametrize("argv", [[], ["bogus"], ["bench", "--bogus"], ["train", "--hidden", "abc"],
                                  ["render", "--agent", "astar", "--view", "side"], ["episodes", "--episodes", "x"]])
def test_usage_errors_are_one_line_too(capsys, argv):
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    err = capsys.readouterr().err
    assert exit_info.value.code == 2 and err.count("\n") == 1 and err.endswith("--help)\n"), err


def test_agent_and_agents_together_are_refused(capsys, no_bench):
    rc, _, err = run_cli(capsys, "bench", "--tier", "low-v1", "--agents", "astar", "--agent", "reactive")
    one_line_error(rc, err, "not both")


def test_an_empty_episodes_dir_is_refused(capsys):
    rc, _, err = run_cli(capsys, "episodes", "--tier", "low-v1", "--dir", "")
    one_line_error(rc, err, "--dir needs a folder")


@pytest.mark.parametrize("seeds, fragment", [([], "world_seeds is empty"), (5, "a sequence of seeds"),
                                             ("12", "a sequence of seeds"), ([1, -2], "world seed")])
def test_bad_world_seeds_are_refused(seeds, fragment):
    with pytest.raises(MjnavError, match=fragment):
        mjnav.make_env("low-v1", world_seeds=seeds)


def test_a_factory_that_hangs_while_loading_times_out(tmp_path, capsys):
    agent = plugin(tmp_path, "slow_loader", "", on_load="time.sleep(30)")
    started = time.monotonic()
    rc, _, err = run_cli(capsys, "bench", "--tier", "low-v1", "--agents", agent, "--episodes", "1", "--no-progress",
                         "--agent-step-timeout", "0.5")
    one_line_error(rc, err, "took longer than 0.5 s to load for tier 'low-v1'", "--agent-step-timeout")
    assert time.monotonic() - started < 20
