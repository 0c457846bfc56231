"""Output files: one check before the work starts, and atomic writes after it.

:func:`check_output_path` is the one validation of an output file path (every
``--json``, ``--plot`` and ``--out`` of the CLI goes through it before any work
starts): not an existing directory or special file, the parent must already exist
and be a writable directory, and the extension must be one the writer supports.
:func:`write_bytes_atomic` writes through a temporary file in the same directory and
renames it over the target, so a crash never leaves a half-written results file; a
failed write removes the temporary file and raises a one-line MjnavError.
"""

from __future__ import annotations

import json
import os
import re
import tempfile
from pathlib import Path
from typing import Iterable, Optional

import mjnav.supervisor as supervisor
from mjnav.errors import MjnavError


def _describe(flag: Optional[str], path) -> str:
    return f"{flag} {str(path)!r}" if flag else repr(str(path))


def _check_name_lengths(p: Path, flag: str, what: str = "file") -> None:
    # ENAMETOOLONG, told before any system call meets it: a component over the file
    # system's NAME_MAX, or a whole path over PATH_MAX.
    try:
        name_max = os.pathconf(next((a for a in (p, *p.parents) if a.exists()), Path(".")), "PC_NAME_MAX")
    except (OSError, ValueError, AttributeError):
        name_max = 255
    longest = max((len(os.fsencode(part)) for part in p.parts), default=0)
    if longest > name_max or len(os.fsencode(str(p.absolute()))) >= 4096:
        raise MjnavError(f"{flag} {str(p)[:60]!r}... is too long a {what} name (at most {name_max} bytes a "
                         f"component, 4095 in all)")


def _absolute(p: Path) -> Path:
    # Fixed when the command starts: an agent that calls os.chdir later does not move it.
    try:
        return Path(os.path.abspath(p))
    except OSError:  # the working directory was deleted
        return p


def check_output_path(path, flag: str, suffixes: Optional[Iterable[str]] = None) -> Path:
    """Return ``path`` (``~`` expanded, made absolute) if a file can be written there,
    else raise MjnavError.

    Args:
      path: the output file.
      flag: how the message names it, e.g. ``--json``.
      suffixes: allowed extensions without the dot (``("png", "pdf")``), compared in
        lower case; None allows any name.

    The parent directory must exist (it is not created), be a directory and be
    writable; the path must not be an existing directory or a special file (which the
    rename would replace), nor an existing file this process may not write (a
    read-only file is not silently replaced), nor too long a name.
    """
    if not isinstance(path, (str, os.PathLike)) or not str(path).strip():
        raise MjnavError(f"{flag} needs a file name, got {path!r}")
    if "\0" in str(path):
        raise MjnavError(f"{flag} {str(path)!r} holds a NUL character")
    p = Path(path).expanduser()
    _check_name_lengths(p, flag)
    try:
        return _absolute(_check_output_path(p, flag, suffixes))
    except OSError as e:  # whatever the checks could still meet (ELOOP, EACCES on a parent, ...)
        raise MjnavError(f"cannot write {flag} {str(p)!r}: {e.strerror or e}") from None


def _check_output_path(p: Path, flag: str, suffixes) -> Path:
    if suffixes is not None:
        allowed = tuple(s.lower().lstrip(".") for s in suffixes)
        if p.suffix.lower().lstrip(".") not in allowed:
            raise MjnavError(f"{flag} must be a file ending in {', '.join('.' + s for s in allowed)}, "
                             f"got {str(p)!r}")
    if p.is_dir():
        raise MjnavError(f"{flag} {str(p)!r} is a directory; give a file name")
    if p.exists() and not p.is_file():
        raise MjnavError(f"{flag} {str(p)!r} is not a regular file; give a file name")
    parent = p.parent
    if not parent.is_dir():
        # The nearest ancestor that exists tells a missing folder from a file in the way.
        ancestor = next((a for a in parent.parents if a.exists()), None) if not parent.exists() else parent
        if ancestor is not None and not ancestor.is_dir():
            raise MjnavError(f"cannot write {flag} {str(p)!r}: {str(ancestor)!r} is a file, not a directory")
        raise MjnavError(f"cannot write {flag} {str(p)!r}: directory {str(parent)!r} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise MjnavError(f"cannot write {flag} {str(p)!r}: directory {str(parent)!r} is not writable")
    if p.is_file() and not os.access(p, os.W_OK):
        raise MjnavError(f"{flag} {str(p)!r} is a read-only file; remove it or give another name")
    return p


def check_output_dir(path, flag: str) -> Path:
    """Return ``path`` (``~`` expanded) if it is a directory, or can be created as one,
    that this process can write in; else raise MjnavError naming ``flag``.

    Missing folders are allowed (they are created later); a file anywhere in the way,
    or a nearest existing folder that is not writable, is refused."""
    if not isinstance(path, (str, os.PathLike)) or not str(path).strip():
        raise MjnavError(f"{flag} needs a directory name, got {path!r}")
    if "\0" in str(path):
        raise MjnavError(f"{flag} {str(path)!r} holds a NUL character")
    p = Path(path).expanduser()
    _check_name_lengths(p, flag, "directory")
    try:
        return _absolute(_check_output_dir(p, flag))
    except OSError as e:
        raise MjnavError(f"{flag} {str(p)!r}: {e.strerror or e}") from None


def _check_output_dir(p: Path, flag: str) -> Path:
    existing = next((a for a in (p, *p.parents) if a.exists()), None)
    if existing is not None and not existing.is_dir():
        where = "is a file" if existing == p else f"is under {str(existing)!r}, a file"
        raise MjnavError(f"{flag} {str(p)!r} {where}; give a directory")
    if existing is not None and not os.access(existing, os.W_OK | os.X_OK):
        raise MjnavError(f"{flag} {str(p)!r}: directory {str(existing)!r} is not writable")
    return p


def default_file_mode() -> int:
    """The permission bits ``open(path, "w")`` gives a new file: ``0o666`` less the umask."""
    return 0o666 & ~_umask()


def _umask() -> int:
    try:  # Linux: read it without changing it (os.umask sets it process-wide, for every thread)
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def write_bytes_atomic(path, data: bytes, flag: Optional[str] = None) -> Path:
    """Write ``data`` to a temp file beside ``path``, fsync, then rename over it.

    Missing parent directories are created. The file gets the permissions a plain
    ``open(path, "w")`` would give it (``0o666`` less the umask), not mkstemp's
    ``0o600``. Any OS error (read-only or full disk, a file in the way) removes the
    temp file and raises a one-line MjnavError naming ``flag`` (e.g. ``--json``) and
    the path.
    """
    path = Path(path)
    tmp = tmp_name = None
    try:
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            in_the_way = "; a file is in the way" if isinstance(e, (FileExistsError, NotADirectoryError)) else ""
            raise MjnavError(f"cannot write {_describe(flag, path)}: cannot create directory "
                             f"{str(path.parent)!r} ({e.strerror or e}{in_the_way})") from None
        # The pid in the name tells a later write which leftovers are a dead writer's.
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.{os.getpid()}.", dir=path.parent)
        tmp_name = tmp
        supervisor.temp_file(tmp)  # removed by the supervisor if this process dies
        with os.fdopen(fd, "wb") as f:
            try:
                os.fchmod(f.fileno(), default_file_mode())
            except OSError:  # a file system without Unix permissions: keep what it gives
                pass
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
        tmp = None
        _remove_dead_writers_temp_files(path)
    except OSError as e:
        raise MjnavError(f"cannot write {_describe(flag, path)}: {e.strerror or e or type(e).__name__}") from None
    finally:
        if tmp is not None:
            try:
                os.unlink(tmp)
            except FileNotFoundError:
                pass
        if tmp_name is not None:
            supervisor.temp_file(tmp_name, open_=False)
    return path


def _remove_dead_writers_temp_files(path: Path) -> None:
    # Temp files of earlier writes of the same file whose process is gone (a kill -9
    # mid-write): ``.<name>.<pid>.<8 characters>``.
    prefix = f".{path.name}."
    try:
        entries = list(path.parent.iterdir())
    except OSError:
        return
    for entry in entries:
        rest = entry.name[len(prefix):] if entry.name.startswith(prefix) else ""
        pid, _, tail = rest.partition(".")
        if pid.isdigit() and len(tail) == 8 and int(pid) != os.getpid() and not _alive(int(pid)):
            try:
                entry.unlink()
            except OSError:
                pass


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError):
        return True
    return True


def write_json_atomic(path, obj, flag: Optional[str] = None) -> Path:
    """JSON-encode ``obj`` and write it atomically (see :func:`write_bytes_atomic`)."""
    return write_bytes_atomic(path, (json.dumps(obj, indent=2, sort_keys=True) + "\n").encode(), flag)


_TEMP_NAME = re.compile(r"\..+\.[a-z0-9_]{8}")
"""The name :func:`write_bytes_atomic` gives its temp file: ``.<name>.`` and mkstemp's 8 characters."""


def remove_stale_temp_files(folder) -> list[Path]:
    """Remove the temp files that :func:`write_bytes_atomic` left in ``folder`` when its
    process was killed outright (``kill -9``: nothing could clean up); the removed paths.

    Only for a folder that one process writes at a time, such as a run directory being
    resumed: a live writer's temp file looks the same."""
    removed = []
    for entry in sorted(Path(folder).glob(".*")):
        if entry.is_file() and _TEMP_NAME.fullmatch(entry.name):
            try:
                entry.unlink()
            except OSError:
                continue
            removed.append(entry)
    return removed



def read_text(path, shown: str, what: str, directory_hint: str = "") -> str:
    """The UTF-8 text of the ``what`` file at ``path``; MjnavError (one line, naming
    ``shown``) when it is missing, a directory (``directory_hint`` appended), not
    UTF-8, or unreadable."""
    try:
        return Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise MjnavError(f"{what} file {shown!r} does not exist") from None
    except IsADirectoryError:
        raise MjnavError(f"{what} file {shown!r} is a directory{directory_hint}") from None
    except UnicodeDecodeError:
        raise MjnavError(f"{what} file {shown!r} is not UTF-8 text") from None
    except OSError as e:
        raise MjnavError(f"cannot read {what} file {shown!r}: {e.strerror or e}") from None
