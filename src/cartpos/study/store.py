"""The results store of a study: one SQLite file, one row per run, written in chunks.

Layout
------
``runs``: one row per run, unique on ``(config_id, seed)`` (``config_id`` is the
:meth:`~cartpos.validate.Record.record_id` of the run's config with seed 0, so all seeds of
one config share it). Columns: ``config`` (the full :meth:`TrainConfig.to_dict` as JSON),
``metrics`` (the run's summary metrics as JSON, :mod:`cartpos.study.measure`), and one BLOB
per array (:data:`ARRAYS`): little-endian ``float64`` (or ``int32`` / ``uint8``) bytes, which
round-trip every float exactly. ``meta``: key/value facts of the store (schema version, the
study's name, its ``eval_carts``).

Guarantees
----------
* **Chunks are transactions.** :meth:`Store.write_rows` inserts one chunk in one transaction:
  after any crash a chunk is in the store whole or not at all. A run is inserted with a plain
  ``INSERT``, so a duplicate is an error, never a second row.
* **Durability.** WAL journal with ``synchronous = FULL``: a committed chunk survives a killed
  process (``SIGKILL``) and a power cut; the cost is one ``fsync`` per chunk.
* **One writer.** :func:`open_writer` holds :func:`cartpos.locks.exclusive` on
  ``<store>.lock`` for as long as it writes; a second writer is refused with
  :class:`~cartpos.locks.BusyError`. Readers (:func:`open_reader`) never take that lock: in WAL
  mode they read the last committed state while a writer runs.
"""

from __future__ import annotations

import contextlib
import json
import sqlite3
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cartpos.errors import ConfigError
from cartpos.locks import exclusive

SCHEMA_VERSION = 1
"""Version of the table layout, stored in ``meta``."""

ARRAYS: dict[str, str] = {
    "learning_curve": "<f8",
    "greedy_positions": "<f8",
    "greedy_velocities": "<f8",
    "greedy_voltages": "<f8",
    "greedy_rewards": "<f8",
    "eval_positions": "<f8",
    "eval_voltages": "<f8",
    "sample1_lengths": "<i4",
    "sample1_exits": "|u1",
}
"""Array columns and their stored dtype (little-endian)."""

BUSY_TIMEOUT_MS = 10_000
"""How long a reader waits for a checkpoint to finish before giving up (ms)."""

_SCHEMA = f"""
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS runs (
    config_id TEXT NOT NULL,
    seed INTEGER NOT NULL,
    config TEXT NOT NULL,
    metrics TEXT NOT NULL,
    {", ".join(f"{name} BLOB NOT NULL" for name in ARRAYS)},
    UNIQUE (config_id, seed)
);
"""


class StoreError(ConfigError):
    """A store cannot be opened, or does not match the study."""


@dataclass(frozen=True)
class Row:
    """One run as stored: its key, config and metrics (JSON text) and its arrays (bytes)."""

    config_id: str
    seed: int
    config: str
    metrics: str
    arrays: tuple[bytes, ...]

    def values(self) -> tuple:
        """The row in column order of the ``runs`` table."""
        return (self.config_id, self.seed, self.config, self.metrics, *self.arrays)


def encode(name: str, values) -> bytes:
    """Array column ``name`` as stored bytes."""
    return np.ascontiguousarray(values, dtype=ARRAYS[name]).tobytes()


def decode(name: str, blob: bytes) -> np.ndarray:
    """Stored bytes of array column ``name`` as a (read-only) numpy array."""
    return np.frombuffer(blob, dtype=ARRAYS[name])


def lock_path(path: Path) -> Path:
    """The lock file guarding the store ``path`` against a second writer."""
    return path.with_name(path.name + ".lock")


class Store:
    """An open store (use :func:`open_writer` or :func:`open_reader`)."""

    def __init__(self, conn: sqlite3.Connection, path: Path, writable: bool):
        self.conn = conn
        self.path = path
        self.writable = writable

    # ------------------------------------------------------------------ meta
    def meta(self) -> dict[str, str]:
        """Every ``meta`` entry."""
        return dict(self.conn.execute("SELECT key, value FROM meta"))

    def check_meta(self, expected: dict[str, object]) -> None:
        """Record ``expected`` in ``meta`` (first write), or refuse a store that differs.

        Raises
        ------
        StoreError
            If the store holds another value for one of the keys.
        """
        have = self.meta()
        fresh = {}
        for key, value in expected.items():
            text = json.dumps(value, sort_keys=True)
            if key in have and have[key] != text:
                raise StoreError(
                    f"store {str(self.path)!r} was written with {key} = {have[key]}, the study "
                    f"now gives {text}; use another --store for the changed study")
            if key not in have:
                fresh[key] = text
        if fresh:
            with self.conn:
                self.conn.executemany("INSERT INTO meta (key, value) VALUES (?, ?)",
                                      fresh.items())

    # ------------------------------------------------------------------ runs
    def done_seeds(self, config_id: str, seeds: range | None = None) -> set[int]:
        """Seeds of ``config_id`` in the store (within ``seeds`` if given)."""
        sql = "SELECT seed FROM runs WHERE config_id = ?"
        args: list = [config_id]
        if seeds is not None:
            sql += " AND seed >= ? AND seed < ?"
            args += [seeds.start, seeds.stop]
        return {int(s) for (s,) in self.conn.execute(sql, args)}

    def counts(self) -> dict[str, int]:
        """Number of stored runs per ``config_id``."""
        return dict(self.conn.execute("SELECT config_id, COUNT(*) FROM runs GROUP BY config_id"))

    def write_rows(self, rows: list[Row]) -> None:
        """Insert one chunk of runs in one transaction (all or nothing)."""
        assert self.writable, "store opened read-only"
        cols = ["config_id", "seed", "config", "metrics", *ARRAYS]
        sql = f"INSERT INTO runs ({', '.join(cols)}) VALUES ({', '.join('?' * len(cols))})"
        with self.conn:
            self.conn.executemany(sql, (r.values() for r in rows))

    def read(self, config_id: str, columns: tuple[str, ...] = ("metrics",),
             seeds: Iterable[int] | None = None) -> Iterator[tuple]:
        """Rows ``(seed, *columns)`` of ``config_id``, by seed; JSON and arrays decoded.

        ``columns`` may name ``config``, ``metrics`` and any of :data:`ARRAYS`.
        """
        for c in columns:
            if c not in ("config", "metrics", *ARRAYS):
                raise StoreError(f"unknown store column {c!r}")
        sql = f"SELECT seed, {', '.join(columns)} FROM runs WHERE config_id = ?"
        args: list = [config_id]
        if seeds is not None:
            seeds = list(seeds)
            if not seeds:
                return
            lo, hi = min(seeds), max(seeds)
            sql += " AND seed BETWEEN ? AND ?"
            args += [lo, hi]
            wanted = set(seeds)
        else:
            wanted = None
        sql += " ORDER BY seed"
        for row in self.conn.execute(sql, args):
            if wanted is not None and row[0] not in wanted:
                continue
            out = [int(row[0])]
            for c, v in zip(columns, row[1:], strict=True):
                out.append(json.loads(v) if c in ("config", "metrics") else decode(c, v))
            yield tuple(out)

    def dump(self) -> list[tuple]:
        """Every run row in key order, raw (for comparing two stores to the bit)."""
        cols = ["config_id", "seed", "config", "metrics", *ARRAYS]
        return list(self.conn.execute(
            f"SELECT {', '.join(cols)} FROM runs ORDER BY config_id, seed"))

    def integrity(self) -> str:
        """``PRAGMA integrity_check``: ``"ok"`` for a sound file."""
        return str(self.conn.execute("PRAGMA integrity_check").fetchone()[0])

    def close(self) -> None:
        """Close the connection."""
        self.conn.close()


def _connect(uri: str, path: Path) -> sqlite3.Connection:
    try:
        conn = sqlite3.connect(uri, uri=True, isolation_level="DEFERRED",
                               timeout=BUSY_TIMEOUT_MS / 1000)
        conn.execute(f"PRAGMA busy_timeout = {BUSY_TIMEOUT_MS}")
        return conn
    except sqlite3.Error as exc:
        raise StoreError(f"cannot open store {str(path)!r}: {exc}") from None


@contextlib.contextmanager
def open_writer(path: Path | str, name: str) -> Iterator[Store]:
    """Open (or create) the store for writing, holding its writer lock throughout.

    Parameters
    ----------
    path : path
        The SQLite file; its folder is created if needed.
    name : str
        The study's name (recorded in ``meta``; a store of another study is refused).

    Raises
    ------
    cartpos.locks.BusyError
        If another process writes this store.
    StoreError
        If the file is not a store of this study.
    """
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise StoreError(f"cannot create the folder of store {str(path)!r} "
                         f"({exc.strerror})") from None
    with exclusive(lock_path(path), f"study store {str(path)!r}"):
        conn = _connect(f"file:{path}?mode=rwc", path)
        try:
            try:
                conn.execute("PRAGMA journal_mode = WAL")
                conn.execute("PRAGMA synchronous = FULL")
                conn.executescript(_SCHEMA)
            except sqlite3.DatabaseError as exc:
                raise StoreError(f"{str(path)!r} is not a cartpos study store ({exc})") from None
            store = Store(conn, path, writable=True)
            store.check_meta({"schema_version": SCHEMA_VERSION, "study": name})
            yield store
        finally:
            conn.close()


def open_reader(path: Path | str) -> Store | None:
    """Open the store read-only (``None`` if it does not exist yet).

    Works while a writer runs (WAL): the reader sees the chunks committed so far.
    """
    path = Path(path)
    if not path.exists():
        return None
    conn = _connect(f"file:{path}?mode=ro", path)
    try:
        version = conn.execute("SELECT value FROM meta WHERE key = 'schema_version'").fetchone()
    except sqlite3.DatabaseError as exc:
        conn.close()
        raise StoreError(f"{str(path)!r} is not a cartpos study store ({exc})") from None
    if version is None or json.loads(version[0]) != SCHEMA_VERSION:
        conn.close()
        raise StoreError(f"store {str(path)!r} has schema {version}, this cartpos reads "
                         f"{SCHEMA_VERSION}")
    return Store(conn, path, writable=False)


def count_runs(path: Path | str) -> int:
    """Number of runs in the store at ``path`` (0 if it does not exist or holds no table yet).

    A cheap, lock-free read for progress and monitoring; safe while a writer runs.
    """
    path = Path(path)
    if not path.exists():
        return 0
    try:
        conn = sqlite3.connect(f"file:{path}?mode=ro", uri=True, timeout=BUSY_TIMEOUT_MS / 1000)
        try:
            return int(conn.execute("SELECT COUNT(*) FROM runs").fetchone()[0])
        finally:
            conn.close()
    except sqlite3.OperationalError:  # no table yet (the writer is creating the file)
        return 0
