"""The ``mjnav`` command line.

Each subcommand lives in its own module under ``mjnav/commands/`` exposing
``add_parser(subparsers)`` and ``run(args) -> int`` (see :mod:`mjnav.commands`);
:func:`build_parser` builds the whole parser without importing torch, mujoco,
dm_control or matplotlib, so ``--help``, ``--version`` and usage errors answer at
once, and the heavy modules load inside the command's ``run``. The CLI sets
rendering defaults (``MUJOCO_GL=egl`` unless the user set it) before that, and
turns every ``MjnavError`` into one line on stderr and exit code 2. A ``MUJOCO_GL``
that mujoco or dm_control would reject, or whose backend fails to load while they
are imported, is one such line too, for every command.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import signal
import sys
import warnings

import mjnav.supervisor as supervisor
from mjnav import __version__
from mjnav.errors import MjnavError
from mjnav.provenance import package_version

COMMANDS = ("bench", "train", "render", "perf", "episodes", "report")
"""Subcommands, one module each under ``mjnav/commands/``, in ``--help`` order."""
MUJOCO_GL_VALUES = ("egl", "osmesa", "glfw", "", "1", "on", "true", "enable", "enabled",
                    "0", "off", "false", "disable", "disabled")
"""``MUJOCO_GL`` values both mujoco and dm_control accept (dm_control compares them
exactly, in lower case): egl, osmesa, glfw and its synonyms, and the values that turn
rendering off (commands that do not render work with those)."""
_GL_MODULES = ("OpenGL", os.path.join("mujoco", "egl"), os.path.join("mujoco", "osmesa"),
               os.path.join("mujoco", "glfw"), os.path.join("mujoco", "rendering"),
               os.path.join("dm_control", "_render"))
"""Where an import error of a GL backend comes from (PyOpenGL, mujoco's and dm_control's GL code)."""
VERSION_PACKAGES = ("mujoco", "dm-control", "torch", "torchrl")
"""Distributions whose versions ``mjnav --version`` shows (read from their metadata, not imported)."""


def check_mujoco_gl(value: str) -> None:
    """Raise MjnavError unless ``value`` is a ``MUJOCO_GL`` that mujoco and dm_control accept."""
    if value not in MUJOCO_GL_VALUES:
        raise MjnavError(f"MUJOCO_GL={value!r} is not a rendering backend; use egl (headless), osmesa or "
                         "glfw, in lower case, or off to turn rendering off")


def _caused_by_gl(error: BaseException) -> bool:
    """Whether ``error`` (or one it arose from) was raised inside GL backend code."""
    seen = set()
    while error is not None and id(error) not in seen:
        seen.add(id(error))
        tb = error.__traceback__
        while tb is not None:
            filename = tb.tb_frame.f_code.co_filename
            if any(os.sep + part + os.sep in filename for part in _GL_MODULES):
                return True
            tb = tb.tb_next
        error = error.__cause__ or error.__context__
    return False


def _raised_while_importing(error: BaseException) -> bool:
    """Whether ``error`` (or one it arose from) went through a module's top-level code,
    i.e. was raised while a module was being imported, not by a call after it loaded."""
    seen = set()
    while error is not None and id(error) not in seen:
        seen.add(id(error))
        tb = error.__traceback__
        while tb is not None:
            if tb.tb_frame.f_code.co_name == "<module>":
                return True
            tb = tb.tb_next
        error = error.__cause__ or error.__context__
    return False


def _gl_load_error(value: str, error: BaseException, default: bool) -> str:
    reason = " ".join(str(error).split()) or type(error).__name__
    whose = " (mjnav's default)" if default else ""
    need = {"egl": "install libEGL (apt-get install libegl1 libegl-mesa0)",
            "osmesa": "install OSMesa (apt-get install libosmesa6)"}.get(value, "glfw needs a display")
    return (f"MUJOCO_GL={value!r}{whose} failed to load ({type(error).__name__}: {reason}); {need}, "
            "or use another of egl (headless), osmesa, glfw, or off for commands that do not render")


def _error(command: str, message: str) -> int:
    # One line, always: a wrapped library message may span several.
    print(f"{command}: error: {' '.join(message.split())}", file=sys.stderr)
    return 2


class Parser(argparse.ArgumentParser):
    """argparse, with a usage error in one line like every other error (and a pointer to
    ``--help``, which shows the usage argparse would have printed)."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {' '.join(message.split())} (see {self.prog} --help)\n")


def version_line() -> str:
    """``mjnav 0.1.0 (mujoco 4.0.1, dm-control 1.0.52, torch ..., torchrl ...)``, from the
    installed distributions' metadata: nothing of them is imported."""
    found = ", ".join(f"{name} {package_version(name) or 'not installed'}" for name in VERSION_PACKAGES)
    return f"mjnav {__version__} ({found})"


class _VersionAction(argparse.Action):
    """``--version``: print :func:`version_line` and exit 0 (the line is read only when asked for)."""

    def __init__(self, option_strings, dest=argparse.SUPPRESS, default=argparse.SUPPRESS, help=None):
        super().__init__(option_strings, dest=dest, default=default, nargs=0, help=help)

    def __call__(self, parser, namespace, values, option_string=None):
        print(version_line())
        parser.exit(0)


def build_parser() -> argparse.ArgumentParser:
    """The complete ``mjnav`` parser, every command of :data:`COMMANDS` in it, built without
    importing torch, mujoco, dm_control or matplotlib (the command modules are light)."""
    parser = Parser(prog="mjnav", description="MuJoCo navigation benchmark")
    parser.add_argument("--version", action=_VersionAction,
                        help="print the versions of mjnav and of the simulator and learning libraries, and exit")
    sub = parser.add_subparsers(dest="command", required=True)
    for name in COMMANDS:
        importlib.import_module(f"mjnav.commands.{name}").add_parser(sub)
    return parser


class _GLLoadError(MjnavError):
    """A ``MUJOCO_GL`` backend failed to load (reported as ``mjnav: error: ...``, whichever
    command loaded it)."""


def _run_command(name: str, args, gl: str, default_gl: bool) -> int:
    """The command's ``run(args)``. It imports the heavy modules, mujoco and dm_control
    among them, which read ``MUJOCO_GL`` then: a GL backend that fails to load while they
    are imported is one line, as is every other error."""
    try:
        with warnings.catch_warnings():  # dm_control starts glfw on import: without a display it warns
            warnings.filterwarnings("ignore", module="glfw")  # (a command that renders then fails in one line)
            return int(importlib.import_module(f"mjnav.commands.{name}").run(args) or 0)
    except Exception as e:
        if isinstance(e, MjnavError) or not (_caused_by_gl(e) and _raised_while_importing(e)):
            raise
        raise _GLLoadError(_gl_load_error(gl, e, default_gl)) from None


def main(argv=None) -> int:
    """Entry point of the ``mjnav`` console script."""
    default_gl = "MUJOCO_GL" not in os.environ
    os.environ.setdefault("MUJOCO_GL", "egl")
    gl = os.environ["MUJOCO_GL"]
    try:
        check_mujoco_gl(gl)
    except MjnavError as e:
        return _error("mjnav", str(e))
    # MUJOCO_GL is set before the command runs: importing mujoco and dm_control reads it
    # once, and only a command's run imports them (``import mjnav`` and the parser load neither).
    args = build_parser().parse_args(argv)
    try:
        rc = _run_command(args.command, args, gl, default_gl)
        sys.stdout.flush()  # here, so that a full disk behind stdout is one line too
        return rc
    except MjnavError as e:
        if isinstance(e, StreamError):
            _silence_stdout()
        return _error("mjnav" if isinstance(e, _GLLoadError) else f"mjnav {args.command}", str(e))
    except BrokenPipeError:  # the reader of stdout went away (``mjnav bench | head``): stop quietly, as Unix tools do
        _silence_stdout()
        return 128 + 13  # as if ended by SIGPIPE
    except supervisor.Terminated as e:  # SIGTERM or SIGHUP: workers are ended; end as the signal would
        supervisor.remove_temp_files()
        with contextlib.suppress(Exception):
            sys.stdout.flush()
        signal.signal(e.signum, signal.SIG_DFL)
        os.kill(os.getpid(), e.signum)
        return 128 + e.signum
    except KeyboardInterrupt as e:  # a real Ctrl-C (an agent's own KeyboardInterrupt is an MjnavError)
        detail = f"; {' '.join(str(e).split())}" if str(e) else ""
        print(f"mjnav {args.command}: interrupted{detail}", file=sys.stderr)
        return 130


class StreamError(MjnavError):
    """Standard output could not be written (a full disk behind it, an I/O error)."""


class _GuardedStdout:
    """sys.stdout, but a failed write is one MjnavError (a reader that went away is still
    BrokenPipeError: it ends the command quietly)."""

    def __init__(self, stream):
        self._stream = stream

    def _guard(self, call, *args):
        try:
            return call(*args)
        except BrokenPipeError:
            raise
        except OSError as e:
            raise StreamError(f"cannot write to standard output ({e.strerror or e}); results given with "
                              f"--json are written before the tables") from None

    def write(self, text):  # noqa: D102
        return self._guard(self._stream.write, text)

    def flush(self):  # noqa: D102
        return self._guard(self._stream.flush)

    def __getattr__(self, name):
        return getattr(self._stream, name)


def _silence_stdout() -> None:
    # Whatever is still buffered for stdout cannot be written: drop it, so that the
    # interpreter's exit does not fail on it again.
    try:
        os.dup2(os.open(os.devnull, os.O_WRONLY), 1)
    except OSError:
        pass


def _fd_open(fd: int) -> bool:
    try:
        os.fstat(fd)
    except OSError:
        return False
    return True


def _startup_problem() -> "str | None":
    """Why the command cannot start at all (None when it can): checked before any import."""
    try:
        os.getcwd()
    except OSError:
        return "the current directory no longer exists (it was deleted or moved); cd to an existing one"
    if sys.stdout is None or not _fd_open(1):
        return "standard output is closed; redirect it to a file or to /dev/null instead"
    return None


def entry(argv=None) -> int:
    """The ``mjnav`` console script: :func:`main` in a child process that
    :mod:`mjnav.supervisor` watches, so that an agent's ``os._exit`` or a crash is one
    line too (``MJNAV_SUPERVISE=0``: in this process)."""
    argv = sys.argv[1:] if argv is None else list(argv)
    command = f"mjnav {argv[0]}" if argv and argv[0] in COMMANDS else "mjnav"
    if sys.stderr is None or not _fd_open(2):  # errors go nowhere, but the exit status still tells them
        fd = os.open(os.devnull, os.O_WRONLY)
        if fd != 2:
            os.dup2(fd, 2)
        sys.stderr = open(2, "w", closefd=False)
    problem = _startup_problem()
    if problem is not None:
        return _error(command, problem)
    sys.stdout = _GuardedStdout(sys.stdout)
    return supervisor.run(main, argv, command)


if __name__ == "__main__":
    sys.exit(entry())
