"""The bench's Ray backend: chunks of episodes run as Ray tasks, locally or on a cluster.

:func:`mjnav.eval.bench.run_bench` deals each tier's episodes out round-robin into
chunks, as for its process pool, and hands them here: each chunk is one Ray task
that loads the agents and builds the world inside the worker, so the records are
those of ``workers=1``. Ray is an optional extra (``pip install "mjnav[ray]"``),
imported only when this backend is used.

Without an address a local Ray runtime is started for the bench (sized to the
CPUs asked for) and shut down after it; with one, the bench joins that cluster
(``ray start --head`` there) and leaves it running. A runtime the caller already
started (``ray.init`` in a script or a test) is used as it is.
"""

from __future__ import annotations

import contextlib
import logging
import os
import socket
from typing import Callable, Iterator, Optional, Sequence

from mjnav.errors import MjnavError

INSTALL_HINT = 'pip install "mjnav[ray]"'
"""How to install the extra, as the error for a missing Ray says it."""
CONNECT_TIMEOUT_S = 5.0
"""Seconds to wait for a cluster address's port to answer before giving up."""
DEFAULT_PORTS = {"": 6379, "ray://": 10001}
"""Port of an address without one: the head's GCS port (``ray start --head``), or Ray Client's."""
FORWARDED_ENV = ("MUJOCO_GL", "PYOPENGL_PLATFORM")
"""The driver's rendering settings, passed to every task (``runtime_env``): a cluster's
workers do not inherit the driver's environment. Ray sets ``OMP_NUM_THREADS`` itself."""
WAIT_S = 0.5
"""How often the driver looks for finished tasks."""


def import_ray():
    """The ``ray`` module, or one MjnavError saying how to install it."""
    try:
        import ray
    except ImportError as e:
        raise MjnavError(f"--backend ray needs Ray, which is not installed ({e}); "
                         f"install the extra with: {INSTALL_HINT}") from None
    return ray


def parse_address(address: str) -> tuple[str, int] | None:
    """(host, port) of ``HOST[:PORT]`` or ``ray://HOST[:PORT]``; None for ``auto`` (the
    cluster running on this machine, which Ray finds itself). MjnavError if malformed."""
    text = str(address).strip()
    if text == "auto":
        return None
    scheme = "ray://" if text.startswith("ray://") else ""
    rest = text[len(scheme):]
    if rest.startswith("["):  # [::1]:6379
        host, _, tail = rest[1:].partition("]")
        port_text = tail[1:] if tail.startswith(":") else ("x" if tail else "")
    elif rest.count(":") == 1:
        host, port_text = rest.split(":")
        port_text = port_text or "x"  # HOST: with no port
    else:  # no port, or a bare IPv6 address
        host, port_text = rest, ""
    port = int(port_text) if port_text.isdigit() else DEFAULT_PORTS[scheme] if not port_text else 0
    if not host or not 0 < port < 65536 or "/" in host:
        raise MjnavError(f"--address {address!r} is not a Ray cluster address; use HOST:PORT "
                         "(e.g. the head node's 10.0.0.1:6379), ray://HOST:PORT or auto")
    return host, port


def check_address(address: str, timeout: float | None = None) -> None:
    """MjnavError, within seconds, unless a gRPC server (a Ray head's GCS) answers on the
    address's port, at the address given and at the one Ray dials (``ray.init`` maps
    this machine's loopback to its node address): otherwise ``ray.init`` retries for
    many minutes. ``timeout`` per probe, default :data:`CONNECT_TIMEOUT_S`."""
    target = parse_address(address)
    if target is None:
        return
    timeout = CONNECT_TIMEOUT_S if timeout is None else timeout
    targets = [target]
    if not str(address).strip().startswith("ray://"):
        targets.append((_dialled_host(target[0]), target[1]))
    for host, port in dict.fromkeys(targets):
        where = f"{host}:{port}" if (host, port) == target else f"{host}:{port}, where Ray dials it"
        try:
            with socket.create_connection((host, port), timeout=timeout) as sock:
                grpc = _speaks_grpc(sock)
        except OSError as e:
            reason = "timed out" if isinstance(e, socket.timeout) else (e.strerror or type(e).__name__)
            raise MjnavError(f"--address {address!r}: no Ray cluster answers at {where} ({reason}); start one "
                             "with `ray start --head` on that node, or check the address") from None
        if not grpc:
            raise MjnavError(f"--address {address!r}: {where} answers but is no Ray head (no gRPC there); "
                             "give the head's port (6379 unless `ray start --head --port` chose another)")


_HTTP2_HELLO = b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n" + bytes([0, 0, 0, 4, 0, 0, 0, 0, 0])
"""HTTP/2's client preface and an empty SETTINGS frame: a gRPC server answers with its SETTINGS."""


def _speaks_grpc(sock: socket.socket) -> bool:
    if os.environ.get("RAY_USE_TLS", "0").lower() in ("1", "true"):
        return True  # a TLS handshake comes first: the port answering must do
    try:
        sock.sendall(_HTTP2_HELLO)
        head = b""
        while len(head) < 9:
            chunk = sock.recv(9 - len(head))
            if not chunk:
                return False
            head += chunk
    except OSError:  # timed out or reset: not a gRPC server
        return False
    return head[3] == 4  # the frame type: SETTINGS


def _dialled_host(host: str) -> str:
    try:  # Ray's own mapping (private; the extra pins Ray's version)
        from ray._private.services import resolve_ip_for_localhost
        return resolve_ip_for_localhost(host)
    except Exception:
        return host


@contextlib.contextmanager
def runtime(num_cpus: Optional[int] = None, address: Optional[str] = None) -> Iterator[int]:
    """A Ray runtime for the bench; yields the CPUs its cluster has.

    ``address``: join that cluster. Otherwise start a local runtime with ``num_cpus``
    CPUs (Ray's default, every core, if None), and shut it down on exit. A runtime
    already initialised in this process is used as it is, whatever the arguments
    (the address is still checked first).
    """
    ray = import_ray()
    if address is not None:
        check_address(address)
    owned = not ray.is_initialized()
    if owned:
        options = {"logging_level": logging.ERROR, "log_to_driver": False}  # tasks report through their results
        try:
            if address is not None:
                ray.init(address=address, **options)
            else:
                # "local": a new runtime, even where RAY_ADDRESS is set or `ray start` ran on this machine.
                ray.init(address="local", num_cpus=num_cpus, include_dashboard=False, **options)
        except Exception as e:  # ConnectionError, version mismatch, authentication, ...
            with contextlib.suppress(Exception):
                ray.shutdown()
            where = f"join the Ray cluster at {address!r}" if address is not None else "start a local Ray runtime"
            hint = ""
            if address is not None and os.environ.get("RAY_AUTH_MODE", "").lower() != "token":
                # Ray sends a token to an address given explicitly only when told to.
                hint = ("; if the cluster uses token authentication (`ray start --head` turns it on where "
                        "~/.ray/auth_token exists), run with RAY_AUTH_MODE=token and the cluster's token "
                        "in RAY_AUTH_TOKEN or ~/.ray/auth_token")
            raise MjnavError(f"cannot {where}: {type(e).__name__}: {_first_line(e)}{hint}") from None
    try:
        yield int(ray.cluster_resources().get("CPU", 0)) or 1
    finally:
        if owned:
            ray.shutdown()


def _first_line(error: BaseException) -> str:
    lines = [line.strip() for line in str(error).splitlines() if line.strip()]
    return lines[0] if lines else type(error).__name__


def _task_env() -> dict:
    env_vars = {name: os.environ[name] for name in FORWARDED_ENV if name in os.environ}
    return {"runtime_env": {"env_vars": env_vars}} if env_vars else {}


def _run_in_worker(fn: Callable, cwd: str, kwargs: dict):
    """A task's body: ``fn(**kwargs)`` with one torch thread, in the driver's working
    directory where this node has it (so relative plug-in paths, ``dqn@`` weights and
    modules under it resolve as they do in the driver)."""
    import torch  # here, not at the top: the bench's parser reads INSTALL_HINT, and --help loads no torch

    torch.set_num_threads(1)
    previous = os.getcwd()
    moved = os.path.isdir(cwd) and os.path.realpath(cwd) != os.path.realpath(previous)
    if moved:
        os.chdir(cwd)
    try:
        return fn(**kwargs)
    finally:
        if moved:
            os.chdir(previous)


def run_tasks(fn: Callable, jobs: Sequence[dict], on_done: Optional[Callable[[object], None]] = None) -> list:
    """``[fn(**job) for job in jobs]``, each call one Ray task (one CPU, never retried),
    in job order whatever order they finish in; ``on_done(result)`` as each finishes.

    Needs a runtime (:func:`runtime`). The first failed task ends the run: the others
    are cancelled, and an MjnavError raised in a task is raised here as it was; a
    worker that died is one MjnavError too. Any other error is Ray's, traceback included.
    """
    ray = import_ray()
    task = ray.remote(num_cpus=1, max_retries=0)(_run_in_worker).options(**_task_env())
    cwd = os.getcwd()
    refs = [task.remote(fn, cwd, dict(job)) for job in jobs]
    position = {ref: k for k, ref in enumerate(refs)}
    results: list = [None] * len(refs)
    pending = list(refs)
    try:
        while pending:
            done, pending = ray.wait(pending, num_returns=1, timeout=WAIT_S)
            for ref in done:
                results[position[ref]] = ray.get(ref)
                if on_done is not None:
                    on_done(results[position[ref]])
    except ray.exceptions.RayTaskError as e:
        _cancel(ray, pending)
        if isinstance(e.cause, MjnavError):
            raise MjnavError(str(e.cause)) from None
        raise
    except ray.exceptions.WorkerCrashedError:
        _cancel(ray, pending)
        raise MjnavError("a bench worker died in a Ray task; an agent may have called os._exit or crashed the "
                         "interpreter; run with --backend process --workers 1 to see which") from None
    except ray.exceptions.RayError as e:
        _cancel(ray, pending)
        raise MjnavError(f"a bench Ray task failed: {type(e).__name__}: {_first_line(e)}") from None
    except BaseException:
        _cancel(ray, pending)
        raise
    return results


def _cancel(ray, refs) -> None:
    for ref in refs:
        with contextlib.suppress(Exception):
            ray.cancel(ref, force=True)
