"""Exclusive locks on output folders and result stores, so that two writers never interleave.

A lock is an advisory ``fcntl.flock`` on a small file beside what it guards. The kernel drops it
when the holding process ends, however it ends (``SIGKILL`` included), so a dead run never
leaves a stale lock behind. The file keeps the holder's pid for the error message; it is never
deleted (deleting a lock file while another process waits on it would let two hold it).
"""

from __future__ import annotations

import contextlib
import fcntl
import os
from collections.abc import Iterator
from pathlib import Path

from cartpos.errors import CartposError

LOCK_NAME = ".cartpos.lock"
"""Name of the lock file inside a locked folder."""


class BusyError(CartposError):
    """Another cartpos process holds the lock on an output folder or a store."""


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
            raise BusyError(
                f"{what} is in use by another cartpos process (pid {holder}); "
                "wait for it to finish or write elsewhere"
            ) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode("ascii"), 0)
        try:
            yield path
        finally:
            fcntl.flock(fd, fcntl.LOCK_UN)
    finally:
        os.close(fd)


def lock_folder(folder: Path | str, what: str | None = None):
    """:func:`exclusive` on the lock file :data:`LOCK_NAME` inside ``folder`` (which must exist)."""
    folder = Path(folder)
    return exclusive(folder / LOCK_NAME, what or f"output folder {str(folder)!r}")
