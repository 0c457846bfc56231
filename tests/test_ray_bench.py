"""`mjnav bench --backend ray`: the records of Ray tasks equal those of one process,
plug-ins load inside Ray workers, and a missing extra, a dead cluster or a stray
``--address`` are one-line errors.

One Ray runtime (2 CPUs, no dashboard) serves the whole module; the bench uses a
runtime already started in its process as it is. The Ray tests skip when Ray is not
installed (``pip install "mjnav[ray]"``; scripts/install.sh installs it).
"""

import json
import os
import pathlib
import socket
import subprocess
import sys

import pytest

from mjnav.cli import main
from mjnav.eval import ray_backend

ROOT = pathlib.Path(__file__).resolve().parent.parent
AGENTS = "astar,reactive"
VARYING = ("wall_time_s", "workers", "command")
"""Keys of the results document that depend on how the bench ran, not on what it measured."""


@pytest.fixture(scope="module")
def ray_runtime():
    ray = pytest.importorskip("ray")
    # Workers' output stays in Ray's logs: printed here, it could land in a later test's captured stderr.
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray
    ray.shutdown()


def bench(capsys, *args, progress=False):
    rc = main(["bench", *([] if progress else ["--no-progress"]), *args])
    out = capsys.readouterr()
    return rc, out.out, out.err


def one_line_error(rc, err, *needles):
    assert rc == 2, err
    assert err.count("\n") == 1, err  # one line, no traceback
    for needle in needles:
        assert needle in err, err


def results(capsys, path, *args, progress=False):
    rc, out, err = bench(capsys, *args, "--json", str(path), progress=progress)
    assert rc == 0, err
    return json.loads(path.read_text()), out, err


def without_run_details(document):
    return {k: v for k, v in document.items() if k not in VARYING}


@pytest.mark.parametrize("tier, tiers", [("all-v1", ["low-v1", "medium-v1", "high-v1"]),
                                         ("all", ["low", "medium", "high"])])
def test_ray_records_equal_one_process(ray_runtime, tmp_path, capsys, tier, tiers):
    common = ("--tier", tier, "--agents", AGENTS, "--episodes", "2")
    one, _, _ = results(capsys, tmp_path / "one.json", *common, "--workers", "1")
    on_ray, out, err = results(capsys, tmp_path / "ray.json", *common, "--backend", "ray", progress=True)
    assert list(one["tiers"]) == tiers
    assert len(on_ray["records"]) == 2 * 2 * len(tiers)
    assert on_ray["records"] == one["records"]  # record for record, in set order
    assert without_run_details(on_ray) == without_run_details(one)
    assert on_ray["workers"] == 2 and "--backend ray" in on_ray["command"]  # the module's 2-CPU runtime
    assert "with 2 worker(s) (Ray)" in out
    assert "12/12" in err  # the progress bar ran to the end


def test_plugin_files_and_modules_load_inside_ray_workers(ray_runtime, tmp_path, capsys, monkeypatch):
    # A relative file path resolves in the driver's working directory, inside the workers too.
    (tmp_path / "straight_agent.py").write_text(
        (ROOT / "examples" / "my_agent.py").read_text())
    (tmp_path / "examples").symlink_to(ROOT / "examples", target_is_directory=True)
    monkeypatch.chdir(tmp_path)
    common = ("--tier", "low-v1", "--agents", "straight_agent.py:make_policy,examples.my_agent:make_policy",
              "--episodes", "2")
    one, _, _ = results(capsys, tmp_path / "one.json", *common, "--workers", "1")
    on_ray, _, _ = results(capsys, tmp_path / "ray.json", *common, "--backend", "ray")
    assert on_ray["records"] == one["records"]
    assert {r["agent"] for r in on_ray["records"]} == {"straight_agent.py:make_policy",
                                                       "examples.my_agent:make_policy"}


def _plugin(tmp_path, name, body):
    path = tmp_path / f"{name}.py"
    path.write_text("import os, sys\n\ndef make_policy():\n    def act(td):\n"
                    f"        {body}\n        return td\n    return act\n")
    return f"{path}:make_policy"


def test_an_agent_error_in_a_ray_task_is_one_line(ray_runtime, tmp_path, capsys):
    agent = _plugin(tmp_path, "raiser", 'raise ValueError("boom")')
    rc, _, err = bench(capsys, "--tier", "low-v1", "--agents", agent, "--episodes", "2", "--backend", "ray")
    one_line_error(rc, err, f"agent {agent!r} failed on low-v1 world seed", "ValueError: boom")


def test_a_worker_that_dies_in_a_ray_task_is_one_line(ray_runtime, tmp_path, capsys):
    agent = _plugin(tmp_path, "crasher", "os._exit(3)")
    rc, _, err = bench(capsys, "--tier", "low-v1", "--agents", agent, "--episodes", "2", "--backend", "ray")
    one_line_error(rc, err, "a bench worker died in a Ray task")


def test_the_bench_joins_a_running_cluster(ray_runtime, tmp_path, capsys):
    """A new driver (another process) joins the module's runtime through --address."""
    address = ray_runtime.get_runtime_context().gcs_address
    common = ("--tier", "low-v1", "--agents", "reactive", "--episodes", "2")
    joined = tmp_path / "joined.json"
    done = subprocess.run([sys.executable, "-m", "mjnav.cli", "bench", "--no-progress", *common,
                           "--backend", "ray", "--address", address, "--json", str(joined)],
                          capture_output=True, text=True, timeout=240, cwd=ROOT, env={**os.environ, "MUJOCO_GL": "egl"})
    assert done.returncode == 0, done.stderr
    document = json.loads(joined.read_text())
    assert document["workers"] == 2 and f"--address {address}" in document["command"]
    one, _, _ = results(capsys, tmp_path / "one.json", *common, "--workers", "1")
    assert without_run_details(document) == without_run_details(one)


def test_missing_extra_is_one_line(capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` now raises ImportError
    rc, _, err = bench(capsys, "--tier", "low-v1", "--agents", "reactive", "--episodes", "1", "--backend", "ray")
    one_line_error(rc, err, 'pip install "mjnav[ray]"')


def test_unreachable_address_is_one_line(capsys):
    pytest.importorskip("ray")
    rc, _, err = bench(capsys, "--tier", "low-v1", "--agents", "reactive", "--episodes", "1",
                       "--backend", "ray", "--address", "127.0.0.1:1")
    one_line_error(rc, err, "--address '127.0.0.1:1'", "no Ray cluster answers at 127.0.0.1:1")


def test_an_address_that_is_no_ray_head_is_one_line(capsys, monkeypatch):
    """A port that accepts but does not speak gRPC: refused at once, not after ray.init's retries."""
    pytest.importorskip("ray")
    monkeypatch.setattr(ray_backend, "CONNECT_TIMEOUT_S", 1.0)
    with socket.socket() as server:
        server.bind(("127.0.0.1", 0))
        server.listen(4)  # connections wait in the backlog, unanswered
        address = f"127.0.0.1:{server.getsockname()[1]}"
        rc, _, err = bench(capsys, "--tier", "low-v1", "--agents", "reactive", "--episodes", "1",
                           "--backend", "ray", "--address", address)
    one_line_error(rc, err, f"--address {address!r}: {address} answers but is no Ray head")


@pytest.mark.parametrize("args, message", [
    (["--address", "127.0.0.1:6379"], "--address (a Ray cluster) needs --backend ray"),
    (["--backend", "dask"], "--backend must be one of process, ray, got 'dask'"),
])
def test_backend_flags_are_checked(capsys, args, message):
    rc, _, err = bench(capsys, "--tier", "low-v1", "--agents", "reactive", "--episodes", "1", *args)
    one_line_error(rc, err, message)


@pytest.mark.parametrize("address", ["127.0.0.1:http", "127.0.0.1:0", "127.0.0.1:", ":6379", "host/x:1"])
def test_malformed_addresses(address):
    with pytest.raises(ray_backend.MjnavError, match="is not a Ray cluster address"):
        ray_backend.parse_address(address)


def test_address_forms():
    assert ray_backend.parse_address("10.1.2.3") == ("10.1.2.3", 6379)
    assert ray_backend.parse_address("head:6380") == ("head", 6380)
    assert ray_backend.parse_address("[::1]:6379") == ("::1", 6379)
    assert ray_backend.parse_address("ray://head") == ("head", 10001)
    assert ray_backend.parse_address("auto") is None
