"""The ``mjnav`` command runs in a child process watched by a small parent.

Nothing a command runs can then end mjnav silently. An agent (or a library) that
calls ``os._exit``, or crashes the interpreter (SIGSEGV, SIGABRT, ...), takes only
the child with it; the parent, which imported nothing but this module and the
CLI's argument code, reports it in one line and exits 2. A child killed from
outside (SIGKILL from the out-of-memory killer) is reported too. In every such
case the parent removes the temporary files the child had open for atomic writes
(a video's ``.partial.mp4``, a checkpoint's temp file), which the child could not.

How the two talk: one shared anonymous page (``mmap``), written only by the child.
It holds a done flag with the child's exit status (set once the command returned),
what the child is doing (``doing``: "agent 'x' on low-v2 world seed 7", set by the
rollout per episode), whether it is inside an agent call at this moment (one byte,
set around each call), and the temporary files it has open. The parent reads it
after the child has ended.

Signals: the parent forwards SIGINT, SIGTERM, SIGHUP and SIGQUIT to the child, so
``kill -INT <pid>`` behaves as before. A Ctrl-C at a terminal reaches both
processes (the terminal signals the whole process group), so the child takes the
second SIGINT of a pair that arrives within half a second as the same Ctrl-C. If
the parent dies, the kernel sends the child SIGKILL (Linux), so ``kill -9 <pid>``
ends the whole command, as it did before.

``MJNAV_SUPERVISE=0`` runs the command in this process instead (for a debugger);
so does a platform without ``os.fork``. In-process callers of ``mjnav.cli.main``
(the tests) are not supervised.
"""

from __future__ import annotations

import atexit
import contextlib
import mmap
import os
import signal
import struct
import sys
import threading
import time
from typing import Callable, Iterator, Optional

PAGE = 8192
_HEAD = struct.Struct("<BBiII")  # done, in_agent_call, exit status, len(doing), len(temp files)
_DOING_MAX = 1024
_TEMPS_AT = _HEAD.size + _DOING_MAX
FORWARDED = tuple(getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGHUP", "SIGQUIT") if hasattr(signal, name))
CRASHES = tuple(getattr(signal, name) for name in ("SIGSEGV", "SIGABRT", "SIGBUS", "SIGFPE", "SIGILL", "SIGSYS")
                if hasattr(signal, name))
"""Signals by which a process crashes on its own, as against being killed from outside."""
SAME_CTRL_C_S = 0.5
THREAD_GRACE_S = 5.0
"""How long a finished command's exit waits for threads that are not daemons before it ends without them."""

_board: Optional[mmap.mmap] = None  # in the supervised child only
_owner = 0  # the child's pid: a process it forks does not write the page
_temps: list[str] = []
_last_sigint = -1.0
_command = "mjnav"  # what error lines start with


def enabled() -> bool:
    """Whether ``run`` will supervise: ``os.fork`` exists and ``MJNAV_SUPERVISE`` is not 0."""
    return hasattr(os, "fork") and os.environ.get("MJNAV_SUPERVISE", "1").strip().lower() not in ("0", "off", "false")


def _writable() -> bool:
    return _board is not None and os.getpid() == _owner


def doing(text: Optional[str]) -> None:
    """Note what the command is doing now (shown if the process ends abruptly); None: nothing in particular."""
    if not _writable():
        return
    data = (text or "").encode("utf-8", "replace")[:_DOING_MAX]
    _board[_HEAD.size:_HEAD.size + len(data)] = data
    _set_head(doing_len=len(data), in_agent=0)


@contextlib.contextmanager
def agent_call() -> Iterator[None]:
    """Mark the lines inside as an agent's call (one byte written on entry and on exit)."""
    if not _writable():
        yield
        return
    _board[1] = 1
    try:
        yield
    finally:
        _board[1] = 0


def temp_file(path, open_: bool = True) -> None:
    """Register (``open_``) or unregister a temporary file the parent must remove if the child dies."""
    if not _writable():
        return
    path = os.path.abspath(os.fspath(path))
    if open_:
        _temps.append(path)
    elif path in _temps:
        _temps.remove(path)
    data = "\0".join(_temps).encode("utf-8", "surrogateescape")
    if _TEMPS_AT + len(data) > PAGE:  # too many at once to list: keep the first ones
        data = data[:PAGE - _TEMPS_AT].rsplit(b"\0", 1)[0]
    _board[_TEMPS_AT:_TEMPS_AT + len(data)] = data
    _set_head(temps_len=len(data))


_FIELDS = ("done", "in_agent", "status", "doing_len", "temps_len")


def _set_head(**changes) -> None:
    fields = dict(zip(_FIELDS, _HEAD.unpack_from(_board, 0)), **changes)
    _HEAD.pack_into(_board, 0, *(fields[name] for name in _FIELDS))


def _exit_status(code) -> int:
    """The status ``sys.exit(code)`` ends the process with."""
    if code is None:
        return 0
    if isinstance(code, int) and not isinstance(code, bool):
        return code & 0xFF
    return 1


def repeated_sigint() -> bool:
    """Whether the SIGINT being handled is a copy of one taken less than SAME_CTRL_C_S ago
    (a terminal's Ctrl-C reaches both of mjnav's processes, and the parent forwards its
    copy); otherwise notes this one's time. For SIGINT handlers of the command's own."""
    global _last_sigint
    now = time.monotonic()
    if _last_sigint >= 0 and now - _last_sigint < SAME_CTRL_C_S:
        return True
    _last_sigint = now
    return False


class Terminated(BaseException):
    """Raised in the command when SIGTERM or SIGHUP arrives, so that it ends its worker
    processes and removes its temp files on the way out; the command then exits with the
    signal's status (128 + signal number), as if the signal had ended it."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


def _terminate(signum, frame) -> None:
    raise Terminated(signum)


def _interrupt_once(signum, frame) -> None:
    """SIGINT: KeyboardInterrupt, except for the terminal's copy of a Ctrl-C already taken."""
    if not repeated_sigint():
        raise KeyboardInterrupt


def die_with_parent() -> None:
    """Ask the kernel to SIGKILL this process when its parent ends (Linux; elsewhere a
    no-op). For worker processes, so that none outlives the command that started it."""
    _die_with_parent(os.getppid())


def _die_with_parent(parent: int) -> None:
    if sys.platform.startswith("linux"):
        with contextlib.suppress(Exception):
            import ctypes
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)  # PR_SET_PDEATHSIG
    if os.getppid() != parent:  # it died before the request took effect
        os._exit(1)


def _child(board: mmap.mmap, parent: int, main: Callable, argv, command: str) -> None:
    global _board, _owner, _command
    _board, _owner, _command = board, os.getpid(), command
    _die_with_parent(parent)
    for signum in FORWARDED:
        handler = {signal.SIGINT: _interrupt_once, getattr(signal, "SIGTERM", None): _terminate,
                   getattr(signal, "SIGHUP", None): _terminate}.get(signum, signal.SIG_DFL)
        signal.signal(signum, handler)
    try:
        rc = main(argv)
    except SystemExit as e:
        _set_head(done=1, status=_exit_status(e.code))
        raise
    except BaseException:
        _set_head(done=1, status=1)
        raise
    _set_head(done=1, status=_exit_status(rc))
    _watch_for_stray_threads(_exit_status(rc), command)
    sys.exit(rc)


def remove_temp_files() -> None:
    """Remove the temporary files of unfinished atomic writes (a command ending on a signal)."""
    for path in list(_temps):
        with contextlib.suppress(OSError):
            os.unlink(path)
        temp_file(path, open_=False)


def fail_now(message: str, status: int = 2) -> None:
    """End the command at once from any thread: ``message`` as its one error line, the
    temporary files of unfinished writes removed, exit ``status``. For a watchdog whose
    main thread cannot be interrupted (an agent that blocks every signal)."""
    print(f"{_command}: error: {' '.join(message.split())}", file=sys.stderr, flush=True)
    for path in list(_temps):
        with contextlib.suppress(OSError):
            os.unlink(path)
    if _writable():
        _set_head(done=1, status=status)
    with contextlib.suppress(Exception):
        sys.stdout.flush()
    os._exit(status)


def _stray_threads() -> list[str]:
    return [t.name for t in threading.enumerate()
            if t is not threading.main_thread() and not t.daemon and t.is_alive()]


def _watch_for_stray_threads(status: int, command: str) -> None:
    """Once the command is done, Python's exit waits for every thread that is not a
    daemon, forever if one never ends (an agent's, say). A daemon watchdog lets the exit
    run as usual (the standard library's own threads end in it), and if threads are
    still running THREAD_GRACE_S later, says so, runs the exit handlers and ends the
    process without them."""
    def watch():
        time.sleep(THREAD_GRACE_S)
        while not _stray_threads():  # the exit is past the threads (its handlers may take a while)
            time.sleep(1.0)
        stray = _stray_threads()
        _say(command, f"note: did not wait for {len(stray)} thread(s) still running when the command was done "
                      f"({', '.join(stray[:3])}); an agent or a library left them", error=False)
        atexit._run_exitfuncs()
        for stream in (sys.stdout, sys.stderr):
            with contextlib.suppress(Exception):
                stream.flush()
        os._exit(status)

    threading.Thread(target=watch, name="mjnav-exit-watchdog", daemon=True).start()


def run(main: Callable, argv=None, command: str = "mjnav") -> int:
    """``main(argv)`` in a supervised child; its exit status, or 2 with one line on stderr
    if it ended without finishing (see the module docstring). Without :func:`enabled`,
    ``main(argv)`` here."""
    global _command
    _command = command
    if not enabled():
        return main(argv)
    board = mmap.mmap(-1, PAGE)
    sys.stdout.flush()
    sys.stderr.flush()
    parent = os.getpid()
    try:
        pid = os.fork()
    except OSError:  # no process to spare (a process limit): run it here, unguarded
        return main(argv)
    if pid == 0:
        _child(board, parent, main, argv, command)  # never returns: it ends in sys.exit or an exception

    def forward(signum, frame):
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signum)

    previous = {signum: signal.signal(signum, forward) for signum in FORWARDED}
    try:
        _, status = os.waitpid(pid, 0)  # retried after each forwarded signal (PEP 475)
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
    return _verdict(board, status, command)


def _read(board: mmap.mmap):
    done, in_agent, code, doing_len, temps_len = _HEAD.unpack_from(board, 0)
    text = bytes(board[_HEAD.size:_HEAD.size + doing_len]).decode("utf-8", "replace")
    temps = [p for p in bytes(board[_TEMPS_AT:_TEMPS_AT + temps_len]).decode("utf-8", "surrogateescape").split("\0")
             if p]
    return bool(done), bool(in_agent), code, text, temps


def _verdict(board: mmap.mmap, status: int, command: str) -> int:
    done, in_agent, code, text, temps = _read(board)
    if done:  # the command returned; whatever happened in the interpreter's teardown after it does not count
        return code
    for path in temps:
        with contextlib.suppress(OSError):
            os.unlink(path)
    where = f" while {text}" if text else ""
    culprit = "the agent's call" if in_agent else "mjnav"
    if os.WIFSIGNALED(status):
        signum = os.WTERMSIG(status)
        try:
            name = signal.Signals(signum).name
        except ValueError:
            name = str(signum)
        if signum in CRASHES:
            _say(command, f"the process crashed ({name}) in {culprit}{where}; an agent or a library it calls "
                          "failed in native code")
            return 2
        if signum == getattr(signal, "SIGKILL", None):
            _say(command, f"the process was killed (SIGKILL) in {culprit}{where}; out of memory, or killed "
                          "from outside")
            return 128 + signum
        # Killed from outside by a signal we forwarded (or another one): end the same way.
        signal.signal(signum, signal.SIG_DFL)
        os.kill(os.getpid(), signum)
        return 128 + signum
    exit_code = os.WEXITSTATUS(status) if os.WIFEXITED(status) else 1
    if in_agent:
        _say(command, f"the agent's call ended the process (os._exit({exit_code}) or an exit from native "
                      f"code){where}; an agent must return an action")
    else:
        _say(command, f"the process ended with status {exit_code} before the command finished{where} "
                      "(os._exit, or an exit from native code)")
    return 2


def _say(command: str, message: str, error: bool = True) -> None:
    print(f"{command}: {'error: ' if error else ''}{' '.join(message.split())}", file=sys.stderr)
