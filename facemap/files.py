"""Shared file plumbing: output paths checked, files written atomically (nothing else)."""

from __future__ import annotations

import os
import signal
import tempfile
import threading
from pathlib import Path


from .errors import FacemapError


class OutputError(FacemapError):
    """An output path that cannot be written: its directory is missing, or it is a directory."""


# Directories the command line was told it may create (``--mkdir``); see ``allow_mkdir``.
_MKDIR_OK: set[Path] = set()


def allow_mkdir(path: str | os.PathLike | None) -> None:
    """Let the writers create the missing directories above ``path`` (the CLI's ``--mkdir``).

    ``None`` forgets every permission given so far (each CLI run starts afresh).
    """
    if path is None:
        _MKDIR_OK.clear()
    else:
        _MKDIR_OK.add(Path(os.path.abspath(path)).parent)


def check_output(path: str | os.PathLike, *, mkdir: bool = False, directory: bool = False) -> Path:
    """``path`` if a file (or, with ``directory``, a folder) can be written there, else ``OutputError``.

    A missing parent directory is an error (as with ``cp`` and ffmpeg) unless
    ``mkdir`` (or ``allow_mkdir`` was given this path): then it is created.
    Nothing is created for a path that is refused.
    """
    path = Path(path)
    if str(path) in ("", "."):
        raise OutputError("the output path is empty")
    parent = path.parent
    if parent.exists():
        if not parent.is_dir():
            raise OutputError(f"{path}: {parent} is not a directory")
    elif mkdir or Path(os.path.abspath(path)).parent in _MKDIR_OK:
        try:
            parent.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise OutputError(f"{path}: cannot create the directory {parent} ({e.strerror or e})") from None
    else:
        raise OutputError(f"{path}: the directory {parent} does not exist (create it, or give --mkdir)")
    if not directory and path.is_dir():
        raise OutputError(f"{path}: is a directory")
    if parent.is_dir():  # can a file be made there? (access() says yes to root on a read-only file system)
        try:
            fd, probe = tempfile.mkstemp(prefix=".facemap-probe-", dir=parent)
        except OSError as e:
            raise OutputError(f"{path}: cannot write in the directory {parent} ({e.strerror or e})") from None
        os.close(fd)
        os.unlink(probe)
    if directory and path.exists() and not path.is_dir():
        raise OutputError(f"{path}: exists and is not a directory")
    return path


def file_mode() -> int:
    """The mode a plain ``open(path, "w")`` would give a new file: ``0o666`` less the umask."""
    umask = None
    try:  # Linux >= 4.7 reports it without changing it (os.umask would race other threads)
        with open("/proc/self/status", encoding="ascii", errors="replace") as f:
            for line in f:
                if line.startswith("Umask:"):
                    umask = int(line.split()[1], 8)
                    break
    except (OSError, ValueError):
        pass
    if umask is None:
        umask = os.umask(0o022)
        os.umask(umask)
    return 0o666 & ~umask


def temp_beside(path: str | os.PathLike, suffix: str | None = None, *, owner: list[Path] | None = None) -> Path:
    """A new empty temporary file in ``path``'s folder, with a normal file's mode (not mkstemp's 0600).

    For writers that rename their result into place: once renamed it is
    readable as any file the user makes (a web server, another user).

    ``owner``, a list the caller removes its files from in a ``finally``, gets
    the new path appended before this returns, with SIGINT, SIGTERM and SIGHUP
    held back from the file's creation to the append: a signal (which unwinds
    the command, :mod:`facemap.cli.main`) can never leave a temporary file
    that nobody knows of.
    """
    path = Path(path)
    held = {signal.SIGINT, signal.SIGTERM, signal.SIGHUP}
    on_main = threading.current_thread() is threading.main_thread()
    old = signal.pthread_sigmask(signal.SIG_BLOCK, held) if on_main else None
    try:
        try:
            fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}-", suffix=path.suffix if suffix is None else suffix,
                                       dir=path.parent)
        except OSError as e:  # named after the path given, not the temporary one
            raise OutputError(f"{path}: cannot write there ({e.strerror or e})") from None
        try:
            os.fchmod(fd, file_mode())
        except BaseException:
            os.unlink(tmp)
            raise
        finally:
            os.close(fd)
        if owner is not None:
            owner.append(Path(tmp))
        return Path(tmp)
    finally:
        if old is not None:
            signal.pthread_sigmask(signal.SIG_SETMASK, old)


def write_atomic(path: str | os.PathLike, data: bytes | str, *, mkdir: bool = False) -> Path:
    """Write ``data`` to ``path`` through a temporary file in the same folder and a rename.

    A reader never sees a half-written file, and a failure leaves no file at
    all.  The file gets the mode a normal write would give it (``0o666`` less
    the umask).  A missing directory is an ``OutputError`` unless ``mkdir``
    (see ``check_output``).
    """
    path = check_output(path, mkdir=mkdir)
    temps: list[Path] = []
    try:
        tmp = temp_beside(path, owner=temps)
        with open(tmp, "wb") as f:
            f.write(data.encode("utf-8") if isinstance(data, str) else data)
        os.replace(tmp, path)
        temps.clear()
    finally:
        for t in temps:
            t.unlink(missing_ok=True)
    return path


__all__ = ["OutputError", "allow_mkdir", "check_output", "file_mode", "read_cached_pickle", "temp_beside",
           "write_atomic", "write_cached_pickle"]


def read_cached_pickle(path: Path, key: str) -> dict | None:
    """The dict a cache stored at ``path`` under ``key``; None if missing, unreadable, stale or not this user's.

    Only files owned by this user are loaded, since a pickle runs code when loaded.
    """
    import pickle

    try:
        if path.stat().st_uid != os.getuid():
            return None
        with open(path, "rb") as f:
            state = pickle.load(f)
    except (OSError, pickle.UnpicklingError, EOFError, AttributeError, ImportError, TypeError, ValueError,
            KeyError):
        return None  # missing, unreadable or from other code: the caller makes it again
    return state if isinstance(state, dict) and state.get("key") == key else None


def write_cached_pickle(path: Path, state: dict, what: str) -> None:
    """Store ``state`` (with its ``key``) at ``path`` atomically; a failure is a one-line note, never an error.

    ``what`` names the thing in that note ("the rig", "the look").
    """
    import pickle
    import sys

    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        write_atomic(path, pickle.dumps(state, protocol=pickle.HIGHEST_PROTOCOL))
    except (OSError, pickle.PicklingError, TypeError, AttributeError) as e:
        print(f"facemap: note: cannot store {what} in {path.parent} ({e})", file=sys.stderr)
    except Exception as e:  # noqa: BLE001 - a cache must never fail the command
        print(f"facemap: note: cannot store {what} ({type(e).__name__}: {e})", file=sys.stderr)
