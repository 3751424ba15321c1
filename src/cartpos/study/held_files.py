"""A store file's descriptors, closed only when closing them keeps SQLite's locks.

POSIX advisory locks (``fcntl``) belong to a process and an inode, not to a descriptor:
closing *any* descriptor of a file drops every such lock the process holds on it, SQLite's
included (SQLite's "How To Corrupt An SQLite Database File", section 2.2). SQLite keeps its
own descriptors of an inode open until its last connection to it closes. cartpos opens the
store file itself too (the writer's ``flock`` descriptor, the reader's header check), so it
does the same here.

What goes wrong otherwise: a writer in WAL mode holds a shared lock on the store for as long
as it is open, and that lock tells every other process's connection that it is not the last
one. If this process closes a descriptor of the store while its writer is open (a read-back
of the runs stored so far), the lock is gone; another process's reader (``count_runs``, a
``study status``) then closes as "the last connection" and removes the ``-wal`` and ``-shm``
files under the writer, whose next reads fail (``SQLITE_IOERR_SHORT_READ``) and whose next
commits go to a log no one can read.

So every SQLite connection cartpos opens on a store is counted against the store's inode
(:func:`connect`), and a descriptor of a counted inode is closed when its last connection
closes (:func:`close`).
"""

from __future__ import annotations

import os
import sqlite3
import threading
from collections import Counter
from pathlib import Path

__all__ = ["HeldConnection", "close", "connect", "read_head"]

_GUARD = threading.Lock()
_OPEN: Counter[tuple[int, int]] = Counter()
"""SQLite connections of this process open on each inode ``(st_dev, st_ino)``."""
_LATE: dict[tuple[int, int], list[int]] = {}
"""Descriptors whose close waits for the inode's last connection to close."""


def _inode(st: os.stat_result) -> tuple[int, int]:
    return st.st_dev, st.st_ino


class HeldConnection(sqlite3.Connection):
    """A :class:`sqlite3.Connection` counted against its file's inode until it closes."""

    _key: tuple[int, int] | None = None

    def close(self) -> None:
        """Close the connection, then any descriptor of its inode that waited for it."""
        try:
            super().close()
        finally:
            key, self._key = self._key, None
            if key is not None:
                _release(key)


def connect(real: Path | str, uri: str, **kwargs) -> HeldConnection:
    """``sqlite3.connect(uri, uri=True, **kwargs)``, counted against ``real``'s inode.

    Parameters
    ----------
    real : path
        The file the URI names (symlinks resolved), which must exist.
    uri : str
        Its ``file:`` URI.
    **kwargs
        Passed to :func:`sqlite3.connect`.
    """
    key = _inode(os.stat(real))
    with _GUARD:
        _OPEN[key] += 1
    try:
        conn = sqlite3.connect(uri, uri=True, factory=HeldConnection, **kwargs)
    except BaseException:
        _release(key)
        raise
    conn._key = key
    return conn


def _release(key: tuple[int, int]) -> None:
    with _GUARD:
        _OPEN[key] -= 1
        if _OPEN[key] > 0:
            return
        del _OPEN[key]
        waiting = _LATE.pop(key, [])
    for fd in waiting:
        os.close(fd)


def close(fd: int) -> None:
    """Close ``fd`` now, or when the last SQLite connection to its inode closes."""
    key = _inode(os.fstat(fd))
    with _GUARD:
        if _OPEN[key] > 0:
            _LATE.setdefault(key, []).append(fd)
            return
    os.close(fd)


def read_head(path: Path | str, size: int) -> bytes:
    """The first ``size`` bytes of the file ``path``, read without dropping SQLite's locks.

    Raises
    ------
    OSError
        If the file cannot be opened or read.
    """
    fd = os.open(path, os.O_RDONLY | os.O_CLOEXEC)
    try:
        return os.pread(fd, size, 0)
    finally:
        close(fd)
