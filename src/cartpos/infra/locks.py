"""Exclusive locks on output folders and result stores, so that two writers never interleave.

A lock is an advisory ``fcntl.flock``. The kernel drops it when the holding process ends,
however it ends (``SIGKILL`` included), so a dead run never leaves a stale lock behind.

* :func:`exclusive` locks a small lock file beside what it guards. The file keeps the holder's
  pid for the error message; it is never deleted (deleting a lock file while another process
  has it open would let two processes hold "the" lock). A results store is not guarded this
  way: :func:`cartpos.study.store.open_writer` flocks the store file itself (its inode), which
  no link or deleted file can get around.
* :func:`lock_folder` locks the output folder itself (its directory inode), so it leaves no
  file behind and a failed first run can remove the folder it created. It is re-entrant within
  one process: :func:`cartpos.infra.io.claim_output` takes it before a command's work starts and
  :func:`cartpos.infra.io.output_dir` takes it again around the final commit.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import threading
from collections.abc import Iterator
from pathlib import Path

from cartpos.errors import CartposError

__all__ = ["BusyError", "exclusive", "flock_holder", "lock_folder"]


class BusyError(CartposError):
    """Another cartpos process holds the lock on an output folder or a store."""


def _busy(what: str, holder: str) -> BusyError:
    return BusyError(
        f"{what} is in use by another cartpos process (pid {holder}); "
        "wait for it to finish or write elsewhere"
    )


@contextlib.contextmanager
def exclusive(lock_path: Path | str, what: str) -> Iterator[Path]:
    """Hold an exclusive lock on ``lock_path`` for the ``with`` block, or refuse at once.

    Parameters
    ----------
    lock_path : path
        The lock file (created if missing; its folder must exist).
    what : str
        What the lock guards, for the message (for example ``"output folder 'results'"``).

    Yields
    ------
    pathlib.Path
        ``lock_path``.

    Raises
    ------
    BusyError
        If another process holds the lock (the message names ``what`` and the holder's pid).
    """
    path = Path(lock_path)
    fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 32, 0).decode("ascii", "replace").strip() or "unknown"
            raise _busy(what, holder) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode("ascii"), 0)
        try:
            yield path
        finally:
            fcntl.flock(fd, fcntl.LOCK_UN)
    finally:
        os.close(fd)


# ---------------------------------------------------------------------- folders
_HELD: dict[tuple[int, int], int] = {}
"""Folders this process holds, by ``(st_dev, st_ino)``, with their nesting depth."""

_HELD_GUARD = threading.Lock()


def _flock_holder(st: os.stat_result) -> str:
    """The pid holding a flock on the inode ``st`` (from ``/proc/locks``), or ``"unknown"``."""
    dev = f"{os.major(st.st_dev):02x}:{os.minor(st.st_dev):02x}:{st.st_ino}"
    try:
        with open("/proc/locks", encoding="ascii", errors="replace") as fh:
            for line in fh:
                parts = line.split()
                if "FLOCK" in parts and dev in parts:
                    pid = parts[parts.index(dev) - 1]
                    if pid.isdigit() and int(pid) != os.getpid():
                        return pid
    except OSError:
        pass
    return "unknown"


flock_holder = _flock_holder
"""Public name of :func:`_flock_holder` (the store's writer lock names its holder with it)."""


def _open_locked(folder: Path, what: str) -> tuple[int, tuple[int, int]]:
    """Open ``folder`` and flock it; retry if it was replaced meanwhile. Returns fd and key."""
    for _ in range(10):
        fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY | os.O_CLOEXEC)
        try:
            st = os.fstat(fd)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                raise _busy(what, _flock_holder(st)) from None
            except OSError as exc:  # e.g. a network file system without flock on folders
                raise CartposError(f"cannot lock {what} against other writers "
                                   f"({exc.strerror}); write to a local folder") from None
            try:
                now = os.stat(folder)
            except FileNotFoundError:
                now = None
            if now is not None and (now.st_dev, now.st_ino) == (st.st_dev, st.st_ino):
                return fd, (st.st_dev, st.st_ino)
        except BaseException:
            os.close(fd)
            raise
        os.close(fd)  # the folder was removed or replaced while we locked it: start again
    raise _busy(what, "unknown")


@contextlib.contextmanager
def lock_folder(folder: Path | str, what: str | None = None) -> Iterator[Path]:
    """Hold an exclusive lock on the folder ``folder`` (which must exist), or refuse at once.

    Parameters
    ----------
    folder : path
        The folder to lock. The lock is on the folder itself: no lock file is created.
    what : str, optional
        What the folder is, for the message (default ``"output folder '<folder>'"``).

    Yields
    ------
    pathlib.Path
        ``folder``.

    Raises
    ------
    BusyError
        If another process holds the lock (the message names the folder and, where
        ``/proc/locks`` tells, the holder's pid).

    Notes
    -----
    Re-entrant within one process (a nested ``lock_folder`` of a folder this process already
    holds just enters), so a command can claim its output folder before its work starts and
    the writer can take it again around the final commit.
    """
    folder = Path(folder)
    what = what or f"output folder {str(folder)!r}"
    st = os.stat(folder)
    key = (st.st_dev, st.st_ino)
    with _HELD_GUARD:
        if key in _HELD:
            _HELD[key] += 1
            fd = None
        else:
            fd, key = _open_locked(folder, what)
            _HELD[key] = 1
    try:
        yield folder
    finally:
        with _HELD_GUARD:
            _HELD[key] -= 1
            if _HELD[key] == 0:
                del _HELD[key]
        if fd is not None:
            fcntl.flock(fd, fcntl.LOCK_UN)
            os.close(fd)
