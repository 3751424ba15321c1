"""The results store of a study: one SQLite file, one row per run, written in chunks.

Layout (schema 2)
-----------------
``cells``: one row per config (``cell``, a small integer; ``config_id``, the
:meth:`~cartpos.core.validate.Record.record_id` of the config with seed 0, so all seeds of one
config share it; ``config``, the full :meth:`TrainConfig.to_dict` as JSON, stored once, its
``seed`` that of the cell's first stored run; ``zdict``, the metrics JSON of that run, the
preset dictionary of its rows' compression). ``runs``: one row per run, unique on ``(cell,
seed)``, with one ``data`` BLOB: zlib (preset dictionary ``zdict``) of the run's metrics JSON
(:mod:`cartpos.study.measure`) and its arrays (:data:`ARRAYS`: little-endian ``float64``, or
``int32`` / ``uint8``, which round-trip every float exactly), behind a header of their byte
lengths (:func:`pack_data`). ``meta``: key/value facts of the store (schema version, the study's
name, its ``eval_carts``). What a run costs is measured in ``docs/benchmarks.md`` (the store's
bytes per run, generated from ``benchmarks/store_bytes.json``).

A store of schema 1 (cartpos before the compact rows: config JSON and one column per array on
every row) is refused with one line naming its schema; rerun the study into a new store.

Guarantees
----------
* **Chunks are transactions.** :meth:`Store.write_rows` inserts one chunk in one transaction:
  after any crash a chunk is in the store whole or not at all. A run is inserted with a plain
  ``INSERT``, so a duplicate is an error, never a second row.
* **Durability.** WAL journal with ``synchronous = FULL``: a committed chunk survives a killed
  process (``SIGKILL``) and a power cut; the cost is one ``fsync`` per chunk.
* **One writer.** :func:`open_writer` holds an exclusive ``flock`` on the store file itself
  (its inode) for as long as it writes, so a symlink or a deleted lock file cannot let a
  second writer in, and refuses a file with several hard links (SQLite names its journal
  after the path, so two names would keep two journals of one file); a second writer is refused with
  :class:`~cartpos.infra.locks.BusyError`. Readers (:func:`open_reader`) never take that lock: in
  WAL mode they read the last committed state while a writer runs.
* **Readers beside the writer.** This process's own descriptors of a store (the writer's
  ``flock``, a reader's header check) close only once its last SQLite connection to the store
  has closed (:mod:`cartpos.study.held_files`): closing one earlier would drop SQLite's locks,
  and another process's reader could then remove the journal under a running writer.
* **Where we write.** A writer checks at every commit (:meth:`Store.check_in_place`) that the
  store's path still names the file it opened (device and inode): a store removed or replaced
  mid-run stops the command with one line (:class:`StoreGoneError`, exit 1), never a success
  reported on a file that is gone.
* **Checked on opening.** Every open checks the file (:func:`check_store`): a SQLite header,
  ``PRAGMA quick_check`` (bounded by :data:`QUICK_CHECK_S`), the exact table layout and the
  marker :data:`MARKER` in ``meta``. A damaged, foreign or unreadable file is refused with one
  line and never written; a store of an earlier cartpos (same layout, no marker) is taken as
  ours and gets the marker on its first write.
* **One study.** :meth:`Store.check_study` is the one check that a store belongs to a study
  (its name and ``eval_carts``): the runner and every reader (``status``, ``report``,
  ``export``) call it.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import sqlite3
import stat
import struct
import time
import zlib
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cartpos.errors import ConfigError
from cartpos.infra.locks import BusyError, flock_holder
from cartpos.study import held_files

SCHEMA_VERSION = 2
"""Version of the table layout, stored in ``meta``: 2 keeps each config once (``cells``) and a
run's metrics and arrays in one compressed ``data`` blob; 1 kept them on every row, uncompressed."""

MEASURE_VERSION = 2
"""Version of what a row's metrics hold (:mod:`cartpos.study.measure`), stored in ``meta``
with the task's band and hold (``measure``): 2 added the task criteria. A store whose rows
were measured otherwise is refused by the writer, so one store never mixes rows of two."""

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

MARKER_KEY = "format"
MARKER = "cartpos-study-store"
"""``meta`` entry that marks a SQLite file as a cartpos study store."""

QUICK_CHECK_S = 5.0
"""Longest time ``PRAGMA quick_check`` may take on opening (s); a larger store is checked
that long (SQLite checks pages in order), then opened."""

SQLITE_HEADER = b"SQLite format 3\x00"

COLUMNS: tuple[str, ...] = ("cell", "seed", "data")
"""Columns of the ``runs`` table, in order."""

CELL_COLUMNS: tuple[str, ...] = ("cell", "config_id", "config", "zdict")
"""Columns of the ``cells`` table, in order."""

TABLES = frozenset({"meta", "cells", "runs"})
"""The tables of a store."""

RUN_FIELDS: tuple[str, ...] = ("config", "metrics", *ARRAYS)
"""What :meth:`Store.read` can give of a run."""

LEVEL = 6
"""zlib level of a row's ``data``."""

_INDEX = {name: i for i, name in enumerate(ARRAYS)}

PAGE_SIZE = 16384
"""SQLite page size of a new store (bytes): a page holds about 20 rows of the paper's
protocol, so a page's unused tail costs a run little (SQLite's default, 4096, held 4)."""

_HEADER = struct.Struct(f"<{1 + len(ARRAYS)}I")
"""The byte lengths of a row's metrics JSON and of each array, ahead of them in ``data``."""

CODE_PREFIX = "reward_code:"
"""``meta`` keys ``reward_code:<config_id>``: the code identity of a user reward's runs."""

_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS cells (
    cell INTEGER PRIMARY KEY,
    config_id TEXT NOT NULL UNIQUE,
    config TEXT NOT NULL,
    zdict BLOB NOT NULL
);
CREATE TABLE IF NOT EXISTS runs (
    cell INTEGER NOT NULL,
    seed INTEGER NOT NULL,
    data BLOB NOT NULL,
    UNIQUE (cell, seed)
);
"""


class StoreError(ConfigError):
    """A store cannot be opened, or does not match the study."""


class StoreSystemError(OSError):
    """Reading or writing a store failed because of the system, not the input or the file.

    A full disk, the file-size limit, an I/O error: the store itself is not damaged.

    An ``OSError``, so the command line exits 1 with its one line (see :mod:`cartpos.cli.main`).
    """

    def __init__(self, message: str):
        super().__init__(message)
        self.strerror = message


class StoreWriteError(StoreSystemError):
    """Writing a chunk failed (a full disk, an I/O error): the system failed, not the input."""


_SYSTEM_CODES = {"SQLITE_FULL", "SQLITE_IOERR", "SQLITE_CANTOPEN", "SQLITE_NOMEM",
                 "SQLITE_READONLY", "SQLITE_BUSY", "SQLITE_LOCKED", "SQLITE_INTERRUPT",
                 "SQLITE_PERM", "SQLITE_NOLFS"}
"""SQLite result codes (and their extended ``_*`` forms) that say the system failed."""


def _system_reason(folder: Path) -> str:
    """Why the system may have refused a write in ``folder``: the disk, or the size limit."""
    import resource

    with contextlib.suppress(OSError, ValueError):
        soft = resource.getrlimit(resource.RLIMIT_FSIZE)[0]
        if soft != resource.RLIM_INFINITY:
            return (f"the file-size limit of this process ({soft:,} bytes, ulimit -f) is "
                    "in the way")
    with contextlib.suppress(OSError):
        vfs = os.statvfs(folder)
        if vfs.f_bavail * vfs.f_frsize < 1 << 20:
            return "the disk is full"
    return "an I/O error"


def store_failure(exc: sqlite3.Error, path: Path, doing: str = "read") -> OSError | StoreError:
    """The one-line error for a SQLite error on the store at ``path``.

    A full disk, the file-size limit or an I/O error (SQLite's ``SQLITE_FULL``,
    ``SQLITE_IOERR``, ... codes) is :class:`StoreSystemError` (exit 1), saying which; every
    other error (a decode error such as "Could not decode to UTF-8", ``SQLITE_CORRUPT``,
    ``SQLITE_NOTADB``, a broken constraint) means the file is damaged: :class:`StoreError`.
    """
    name = str(path)
    code = str(getattr(exc, "sqlite_errorname", "") or "")
    base = code.split("_")[:2]
    if "_".join(base) in _SYSTEM_CODES or (not code and isinstance(exc, sqlite3.OperationalError)
                                           and "disk" in str(exc) and "image" not in str(exc)):
        return StoreSystemError(f"cannot {doing} store {name!r} ({exc}): "
                                f"{_system_reason(Path(os.path.abspath(name)).parent)}; the "
                                "store itself is not damaged")
    return StoreError(f"store {name!r} is damaged ({type(exc).__name__}: {exc}); restore it "
                      "from a copy or use another --store")


@dataclass(frozen=True)
class Row:
    """One run as stored: its key, config and metrics (JSON text) and its arrays (bytes)."""

    config_id: str
    seed: int
    config: str
    metrics: str
    arrays: tuple[bytes, ...]

    def values(self) -> tuple:
        """The row as :meth:`Store.dump` gives it back: key, config, metrics, arrays."""
        return (self.config_id, self.seed, self.config, self.metrics, *self.arrays)


def encode(name: str, values) -> bytes:
    """Array column ``name`` as stored bytes."""
    return np.ascontiguousarray(values, dtype=ARRAYS[name]).tobytes()


def decode(name: str, blob: bytes) -> np.ndarray:
    """Stored bytes of array column ``name`` as a (read-only) numpy array."""
    return np.frombuffer(blob, dtype=ARRAYS[name])


def pack_data(row: Row, zdict: bytes) -> bytes:
    """A row's ``data``: zlib (preset dictionary ``zdict``) of its lengths, metrics and arrays."""
    metrics = row.metrics.encode("utf-8")
    head = _HEADER.pack(len(metrics), *(len(a) for a in row.arrays))
    z = zlib.compressobj(LEVEL, zdict=zdict)
    return z.compress(b"".join((head, metrics, *row.arrays))) + z.flush()


def unpack_data(data: bytes, zdict: bytes) -> tuple[str, tuple[bytes, ...]]:
    """``(metrics JSON, array bytes in ARRAYS order)`` of a row's ``data``.

    Raises
    ------
    ValueError
        If ``data`` is not such a blob (not bytes, not zlib, lengths that do not add up).
    """
    if not isinstance(data, bytes):
        raise ValueError(f"a {type(data).__name__}, not bytes")
    try:
        z = zlib.decompressobj(zdict=zdict)
        raw = z.decompress(data) + z.flush()
    except zlib.error as exc:
        raise ValueError(f"not a compressed row ({exc})") from None
    if len(raw) < _HEADER.size:
        raise ValueError("shorter than its header")
    sizes = _HEADER.unpack_from(raw)
    if _HEADER.size + sum(sizes) != len(raw):
        raise ValueError("its lengths do not add up")
    parts, at = [], _HEADER.size
    for n in sizes:
        parts.append(raw[at:at + n])
        at += n
    return parts[0].decode("utf-8"), tuple(parts[1:])


def config_text(config: dict) -> str:
    """A config as stored: compact JSON, keys sorted (the text :class:`Row` carries)."""
    return json.dumps(config, sort_keys=True, separators=(",", ":"))


def lock_path(path: Path) -> Path:
    """The lock file guarding the store ``path`` against a second writer."""
    return path.with_name(path.name + ".lock")


class StoreGoneError(StoreWriteError):
    """The store file was removed or replaced while a writer had it open."""


class Store:
    """An open store (use :func:`open_writer` or :func:`open_reader`).

    A writer knows the file it opened (``real``, its resolved path, and ``ident``, the
    ``(st_dev, st_ino)`` of the file it holds): :meth:`check_in_place` compares them at every
    commit.
    """

    def __init__(self, conn: sqlite3.Connection, path: Path, writable: bool,
                 real: Path | None = None, ident: tuple[int, int] | None = None):
        self.conn = conn
        self.path = path
        self.writable = writable
        self.real = real
        self.ident = ident
        self.written = 0
        self._cells: dict[str, tuple[int, str, bytes]] = {}

    def check_in_place(self) -> None:
        """Stop unless the store's path still names the file this writer opened.

        SQLite goes on writing a removed file (its open descriptor keeps it alive) and reports
        success; what it writes then is lost when it closes. So every commit checks the path.

        Raises
        ------
        StoreGoneError
            If the file was removed, or its path now names another file.
        """
        if self.ident is None or self.real is None:
            return
        try:
            st = os.stat(self.real)
        except FileNotFoundError:
            what = "was removed"
        except OSError as exc:
            what = f"cannot be checked ({exc.strerror})"
        else:
            if (st.st_dev, st.st_ino) == self.ident:
                return
            what = "was replaced by another file"
        raise StoreGoneError(f"store {str(self.path)!r} {what} while this command wrote it "
                             f"({self.written} runs written by it); nothing more is written: "
                             "rerun to train the missing runs into the store at that path")

    # ------------------------------------------------------------------ meta
    def meta(self) -> dict[str, str]:
        """Every ``meta`` entry."""
        return dict(self._execute("SELECT key, value FROM meta"))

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
            try:
                with self.conn:
                    self.conn.executemany("INSERT INTO meta (key, value) VALUES (?, ?)",
                                          fresh.items())
            except sqlite3.Error as exc:
                raise store_failure(exc, self.path, "write") from None

    def has_runs(self) -> bool:
        """Whether the store holds at least one run."""
        return next(self._execute("SELECT 1 FROM runs LIMIT 1"), None) is not None

    def measured(self) -> dict | None:
        """What the rows were measured with: ``{"version", "band", "hold"}``.

        ``None``: a store of an earlier cartpos, whose rows lack the task criteria.
        """
        text = self.meta().get("measure")
        return None if text is None else json.loads(text)

    def check_study(self, study) -> None:
        """Refuse the store unless it belongs to ``study`` (name, ``eval_carts``, measure).

        The one "does this store belong to this study" check: the runner calls it (and a
        writer records the facts on first use), and so does every reader. ``study`` is a
        :class:`cartpos.study.spec.Study` (anything with ``name``, ``eval_carts``, ``band``
        and ``hold``). A writer also refuses a store whose runs were measured by an earlier
        cartpos (no ``measure`` entry), so new rows never join rows without the task criteria.

        Raises
        ------
        StoreError
            If the store was written by another study, with other ``eval_carts``, another
            band or hold, or (writing) by an earlier measure.
        """
        expected = {"study": study.name,
                    "eval_carts": [list(c) for c in study.eval_carts],
                    "measure": {"version": MEASURE_VERSION, "band": float(study.band),
                                "hold": int(study.hold)}}
        if self.writable:
            if "measure" not in self.meta() and self.has_runs():
                raise StoreError(
                    f"store {str(self.path)!r} holds runs measured by an earlier cartpos "
                    f"(without the task criteria of measure version {MEASURE_VERSION}); new "
                    "runs would mix with them: give another --store (rerun the study there)")
            self.check_meta(expected)
            return
        have = self.meta()
        for key, value in expected.items():
            text = json.dumps(value, sort_keys=True)
            if key in have and have[key] != text:
                raise StoreError(
                    f"store {str(self.path)!r} was written with {key} = {have[key]}, the study "
                    f"now gives {text}; it holds another study's runs (give that study, or "
                    "another --store)")

    def code_records(self) -> dict[str, dict]:
        """The recorded code identities of user rewards, by ``config_id``."""
        out = {}
        for key, value in self.meta().items():
            if key.startswith(CODE_PREFIX):
                with contextlib.suppress(ValueError):
                    out[key[len(CODE_PREFIX):]] = json.loads(value)
        return out

    def record_code(self, config_id: str, identity: dict) -> None:
        """Record the code identity of a user reward's runs under ``config_id`` (once)."""
        assert self.writable, "store opened read-only"
        try:
            with self.conn:
                self.conn.execute("INSERT OR IGNORE INTO meta (key, value) VALUES (?, ?)",
                                  (CODE_PREFIX + config_id,
                                   json.dumps(identity, sort_keys=True)))
        except sqlite3.Error as exc:
            raise store_failure(exc, self.path, "write") from None

    # ------------------------------------------------------------------ runs
    def _cell(self, config_id: str) -> tuple[int, str, bytes] | None:
        """``(cell, config, zdict)`` of ``config_id`` (``None``: no run of it stored yet)."""
        if config_id not in self._cells:
            hit = next(self._execute("SELECT cell, config, zdict FROM cells WHERE config_id = ?",
                                     (config_id,)), None)
            if hit is None:
                return None  # not cached: a writer may add it later
            self._cells[config_id] = (int(hit[0]), hit[1], bytes(hit[2]))
        return self._cells[config_id]

    def done_seeds(self, config_id: str, seeds: range | None = None) -> set[int]:
        """Seeds of ``config_id`` in the store (within ``seeds`` if given)."""
        cell = self._cell(config_id)
        if cell is None:
            return set()
        sql = "SELECT seed FROM runs WHERE cell = ?"
        args: list = [cell[0]]
        if seeds is not None:
            if not seeds:
                return set()
            sql += " AND seed BETWEEN ? AND ?"  # stop - 1: the top seed 2**63 - 1 included
            args += [seeds.start, seeds[-1]]
        return {int(s) for (s,) in self._execute(sql, args)}

    def _execute(self, sql: str, args=()) -> Iterator[tuple]:
        """The rows of ``sql``, fetched with any SQLite error turned into one line.

        A damaged file shows while rows are fetched as well as on ``execute`` ("Could not
        decode to UTF-8", a malformed page): :func:`store_failure` names it.
        """
        try:
            cursor = self.conn.execute(sql, args)
            while True:
                batch = cursor.fetchmany(512)
                if not batch:
                    return
                yield from batch
        except sqlite3.Error as exc:
            raise store_failure(exc, self.path) from None

    def counts(self) -> dict[str, int]:
        """Number of stored runs per ``config_id``."""
        return dict(self._execute("SELECT c.config_id, COUNT(*) FROM runs AS r JOIN cells AS c "
                                  "ON r.cell = c.cell GROUP BY c.config_id"))

    def _add_cell(self, row: Row) -> tuple[int, str, bytes]:
        """Record ``row``'s config as a new cell (inside the chunk's transaction)."""
        zdict = row.metrics.encode("utf-8")
        cur = self.conn.execute("INSERT INTO cells (config_id, config, zdict) VALUES (?, ?, ?)",
                                (row.config_id, row.config, zdict))
        return int(cur.lastrowid), row.config, zdict

    def _check_config(self, row: Row, config: str) -> None:
        """Refuse a row whose config (its seed aside) is not its cell's: a wrong key."""
        mine, cells = json.loads(row.config), json.loads(config)
        mine.pop("seed", None)
        cells.pop("seed", None)
        if mine != cells:
            raise StoreError(f"store {str(self.path)!r}: the run of seed {row.seed} keyed "
                             f"{row.config_id} has another config than that key's stored runs")

    def write_rows(self, rows: list[Row]) -> None:
        """Insert one chunk of runs in one transaction (all or nothing).

        A config seen for the first time becomes a cell (its config and preset dictionary
        stored once); each run is one compressed ``data`` blob (:func:`pack_data`).
        """
        assert self.writable, "store opened read-only"
        self.check_in_place()
        added: dict[str, tuple[int, str, bytes]] = {}
        try:
            with self.conn:
                values, checked = [], set()
                for r in rows:
                    cell = added.get(r.config_id) or self._cell(r.config_id)
                    if cell is None:
                        cell = added[r.config_id] = self._add_cell(r)
                    if r.config_id not in checked:
                        self._check_config(r, cell[1])
                        checked.add(r.config_id)
                    values.append((cell[0], r.seed, pack_data(r, cell[2])))
                self.conn.executemany("INSERT INTO runs (cell, seed, data) VALUES (?, ?, ?)",
                                      values)
        except sqlite3.Error as exc:  # full disk, I/O error: the system failed; or damaged
            err = store_failure(exc, self.path, "write")
            if isinstance(err, StoreSystemError):
                raise StoreWriteError(f"{err.strerror}; the chunks committed before are kept, "
                                      "rerun to resume") from None
            raise err from None
        self._cells.update(added)
        self.written += len(rows)
        self.check_in_place()  # removed during the commit: its rows are not where we said

    def read(self, config_id: str, columns: tuple[str, ...] = ("metrics",),
             seeds: Iterable[int] | None = None) -> Iterator[tuple]:
        """Rows ``(seed, *columns)`` of ``config_id``, by seed; JSON and arrays decoded.

        ``columns`` may name ``config``, ``metrics`` and any of :data:`ARRAYS`.
        """
        for c in columns:
            if c not in RUN_FIELDS:
                raise StoreError(f"unknown store column {c!r}")
        cell = self._cell(config_id)
        if cell is None:
            return
        sql = "SELECT seed, data FROM runs WHERE cell = ?"
        args: list = [cell[0]]
        wanted = None
        if isinstance(seeds, range) and seeds.step == 1:
            if not seeds:
                return
            sql += " AND seed BETWEEN ? AND ?"  # stop - 1: the top seed 2**63 - 1 included
            args += [seeds.start, seeds[-1]]
        elif seeds is not None:
            wanted = set(seeds)
            if not wanted:
                return
            sql += " AND seed BETWEEN ? AND ?"
            args += [min(wanted), max(wanted)]
        sql += " ORDER BY seed"
        config = json.loads(cell[1]) if "config" in columns else None
        for seed, data in self._execute(sql, args):
            if wanted is not None and seed not in wanted:
                continue
            metrics, arrays = self._unpack(config_id, seed, data, cell[2])
            out: list = [int(seed)]
            for c in columns:
                if c == "config":
                    out.append({**config, "seed": int(seed)})
                elif c == "metrics":
                    out.append(self._decode(config_id, seed, c, metrics))
                else:
                    out.append(self._decode(config_id, seed, c, arrays[_INDEX[c]]))
            yield tuple(out)

    def _unpack(self, config_id: str, seed, data, zdict: bytes) -> tuple[str, tuple]:
        """:func:`unpack_data`, or :class:`StoreError` naming the malformed row."""
        try:
            return unpack_data(data, zdict)
        except (ValueError, UnicodeDecodeError) as exc:
            raise StoreError(f"store {str(self.path)!r}: the row of config {config_id} seed "
                             f"{seed} has a malformed data ({str(exc)[:80]}); the store is "
                             "damaged: restore it from a copy or use another --store") from None

    def _decode(self, config_id: str, seed, column: str, value):
        """One stored value decoded, or :class:`StoreError` naming the malformed row."""
        try:
            if column in ("config", "metrics"):
                out = json.loads(value)
                if not isinstance(out, dict):
                    raise ValueError(f"a JSON {type(out).__name__}, not an object")
                return out
            if not isinstance(value, bytes):
                raise ValueError(f"a {type(value).__name__}, not bytes")
            return decode(column, value)
        except (ValueError, TypeError) as exc:
            raise StoreError(f"store {str(self.path)!r}: the row of config {config_id} seed "
                             f"{seed} has a malformed {column} ({str(exc)[:80]}); the store is "
                             "damaged: restore it from a copy or use another --store") from None

    def dump(self) -> list[tuple]:
        """Every run in key order as ``(config_id, seed, config, metrics, *arrays)``, raw.

        The texts and bytes :class:`Row` carried when it was written (for comparing two
        stores to the bit, whatever the order their runs were written in).
        """
        out = []
        for config_id, config, zdict, seed, data in self._execute(
                "SELECT c.config_id, c.config, c.zdict, r.seed, r.data FROM runs AS r "
                "JOIN cells AS c ON r.cell = c.cell ORDER BY c.config_id, r.seed"):
            metrics, arrays = self._unpack(config_id, seed, data, bytes(zdict))
            full = {**json.loads(config), "seed": int(seed)}
            out.append((config_id, int(seed), config_text(full), metrics, *arrays))
        return out

    def integrity(self) -> str:
        """``PRAGMA integrity_check``: ``"ok"`` for a sound file."""
        return str(self.conn.execute("PRAGMA integrity_check").fetchone()[0])

    def close(self) -> None:
        """Close the connection; a reader then tidies the journal (:func:`tidy_journal`)."""
        self.conn.close()
        if not self.writable:
            tidy_journal(Path(os.path.realpath(self.path)))


def journal_files(path: Path | str) -> list[Path]:
    """The ``-wal`` and ``-shm`` files beside the store ``path`` that exist now."""
    path = Path(path)
    return [q for q in (path.with_name(path.name + "-wal"), path.with_name(path.name + "-shm"))
            if q.exists()]


def tidy_journal(path: Path) -> bool:
    """Fold the store's write-ahead log into it and remove its ``-wal`` and ``-shm`` files.

    SQLite removes them when the last connection to a store closes, but only a connection
    that may write can: a read-only reader that closes last (after the writer) leaves them.
    So a reader, once closed, opens the store for writing just long enough to checkpoint it
    (which changes no row) and close it. When another connection still holds the store (a
    writer or reader of this process or of another), that close is not the last and SQLite
    keeps both files, as it must; the last one to close then removes them.

    Parameters
    ----------
    path : Path
        The store file (symlinks resolved).

    Returns
    -------
    bool
        Whether no ``-wal`` or ``-shm`` file remains. A folder this process cannot write,
        a busy store or any SQLite error leaves the files and returns ``False``.
    """
    if not journal_files(path):
        return True
    if not path.is_file() or not os.access(path.parent, os.W_OK):
        return False
    try:
        conn = held_files.connect(path, _uri(path, mode="rw"), timeout=1.0)
        try:
            conn.execute("PRAGMA wal_checkpoint(PASSIVE)")  # opens the log, folds it in
        finally:
            conn.close()  # the last connection: SQLite checkpoints and removes both files
    except (sqlite3.Error, OSError):
        return False
    return not journal_files(path)


def _connect(real: Path, uri: str, path: Path) -> sqlite3.Connection:
    """A connection to ``real`` by its ``uri`` (``path`` as the user named it, for errors)."""
    try:
        conn = held_files.connect(real, uri, isolation_level="DEFERRED",
                                  timeout=BUSY_TIMEOUT_MS / 1000)
    except OSError as exc:  # the file went between the caller's check and this open
        raise StoreError(f"cannot open store {str(path)!r} ({exc.strerror})") from None
    except sqlite3.Error as exc:
        raise StoreError(f"cannot open store {str(path)!r}: {exc}") from None
    try:
        conn.execute(f"PRAGMA busy_timeout = {BUSY_TIMEOUT_MS}")
    except sqlite3.Error as exc:
        conn.close()  # counted against the inode until closed (held_files)
        raise StoreError(f"cannot open store {str(path)!r}: {exc}") from None
    return conn


def _uri(path: Path, **params: str) -> str:
    """A ``file:`` URI of ``path`` (quoted, so ``?`` and ``#`` in names are kept)."""
    from urllib.parse import quote

    query = "&".join(f"{k}={v}" for k, v in params.items())
    return f"file:{quote(str(path))}?{query}"


def check_store_path(path: Path | str, option: str = "--store") -> Path:
    """Check a store's path without creating anything; return it with symlinks resolved.

    Refuses an empty name, a folder, and anything that is not a regular file (a device such
    as ``/dev/null``, a FIFO, a socket), naming ``option`` and the value.
    """
    text = os.fspath(path)
    if text == "":
        raise StoreError(f"{option} must not be empty (give the store's file name)")
    if "\0" in text:
        raise StoreError(f"{option} {text!r} contains a NUL byte")
    real = Path(os.path.realpath(text))
    try:
        st = os.stat(real)
    except FileNotFoundError:
        return real
    except OSError as exc:
        raise StoreError(f"{option} {text!r}: cannot read it ({exc.strerror})") from None
    if stat.S_ISDIR(st.st_mode):
        raise StoreError(f"{option} {text!r} is a folder, not a store file")
    if not stat.S_ISREG(st.st_mode):
        raise StoreError(f"{option} {text!r} is not a regular file (a device, FIFO or "
                         "socket); give a store file")
    return real


def _quick_check(conn: sqlite3.Connection, seconds: float) -> str:
    """``PRAGMA quick_check`` stopped after ``seconds`` (``"ok"`` if the part checked was)."""
    deadline = time.monotonic() + seconds
    conn.set_progress_handler(lambda: int(time.monotonic() > deadline), 10_000)
    try:
        rows = conn.execute("PRAGMA quick_check(5)").fetchall()
    except sqlite3.OperationalError as exc:
        if "interrupt" in str(exc):
            return "ok"
        raise
    finally:
        conn.set_progress_handler(None, 0)
    return " ".join("; ".join(str(r[0]) for r in rows).split())[:160]


_CHECKED: set[tuple] = set()
"""Files this process found sound, by ``(dev, inode, size, mtime_ns)`` and their journal's:
opened again unchanged (the runner reads, then writes), they are not checked twice."""


def _file_key(real: Path) -> tuple | None:
    try:
        st = os.stat(real)
        wal = os.stat(f"{real}-wal") if os.path.exists(f"{real}-wal") else None
    except OSError:
        return None
    w = (wal.st_size, wal.st_mtime_ns) if wal is not None else None
    return (st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns, w)


def check_store(conn: sqlite3.Connection, path: Path, writable: bool,
                key: tuple | None = None) -> str:
    """Check an open SQLite file: sound, cartpos's layout, our marker.

    Returns
    -------
    str
        ``"new"`` (no tables yet), ``"legacy"`` (a store of an earlier cartpos: the layout,
        no marker) or ``"ours"``.

    Raises
    ------
    StoreError
        For a damaged file (``quick_check`` fails), a foreign database (other tables or
        columns, or no marker) or a schema this cartpos does not read.
    """
    name = str(path)
    try:
        result = "ok" if key is not None and key in _CHECKED else \
            _quick_check(conn, QUICK_CHECK_S)
        tables = {n: sql for n, sql in conn.execute(
            "SELECT name, sql FROM sqlite_master WHERE type = 'table'")}
    except sqlite3.Error as exc:
        err = store_failure(exc, path)
        if isinstance(err, StoreSystemError):
            raise err from None
        raise StoreError(f"store {name!r} is damaged or not a database ({exc}); restore it "
                         "from a copy or use another --store") from None
    if result != "ok":
        raise StoreError(f"store {name!r} is damaged (quick_check: {result}); restore it "
                         "from a copy or use another --store")
    if key is not None:
        _CHECKED.add(key)
    user = {t for t in tables if not t.startswith("sqlite_")}
    if not user:
        return "new"
    meta: dict = {}
    if "meta" in user:
        try:
            meta = dict(conn.execute("SELECT key, value FROM meta"))
        except sqlite3.Error as exc:
            raise store_failure(exc, path) from None
    version = meta.get("schema_version")
    if version == "1" and user == {"meta", "runs"}:
        raise StoreError(f"store {name!r} has schema 1 (an earlier cartpos: a config and "
                         "uncompressed arrays on every row); this cartpos reads schema "
                         f"{SCHEMA_VERSION}: rerun the study into a new --store")
    if user != TABLES:
        raise StoreError(f"{name!r} is not a cartpos study store (it holds the tables "
                         f"{', '.join(sorted(user))}); cartpos never writes a foreign "
                         "database: give another --store")
    try:
        cols = tuple(r[1] for r in conn.execute("PRAGMA table_info(runs)"))
        cell_cols = tuple(r[1] for r in conn.execute("PRAGMA table_info(cells)"))
    except sqlite3.Error as exc:
        raise store_failure(exc, path) from None
    if cols != COLUMNS or cell_cols != CELL_COLUMNS:
        raise StoreError(f"{name!r} is not a cartpos study store (its runs table has other "
                         "columns); cartpos never writes a foreign database: give another "
                         "--store")
    if version is None:
        raise StoreError(f"{name!r} is not a cartpos study store (no schema_version); "
                         "cartpos never writes a foreign database: give another --store")
    if version != json.dumps(SCHEMA_VERSION):
        raise StoreError(f"store {name!r} has schema {version}, this cartpos reads "
                         f"{SCHEMA_VERSION}")
    marker = meta.get(MARKER_KEY)
    if marker is None:
        return "legacy"
    if marker != json.dumps(MARKER):
        raise StoreError(f"{name!r} is not a cartpos study store (format {marker}); give "
                         "another --store")
    return "ours"


def _header_ok(fd: int) -> bool:
    head = os.pread(fd, len(SQLITE_HEADER), 0)
    return head == b"" or head == SQLITE_HEADER


def _check_writable(path: Path, option: str) -> None:
    """Refuse a read-only store file or folder before any work (SQLite would fail later)."""
    folder = path.parent
    if path.exists() and not os.access(path, os.W_OK):
        raise StoreError(f"store {str(path)!r} is read-only (permission denied); cartpos "
                         "cannot add runs to it: make it writable or give another --store")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise StoreError(f"store {str(path)!r}: its folder {str(folder)!r} is not writable "
                         "(permission denied); the store's journal (-wal, -shm) is kept "
                         "beside it: give a store in a writable folder")
    with contextlib.suppress(OSError):
        if os.statvfs(folder).f_flag & os.ST_RDONLY:
            raise StoreError(f"store {str(path)!r} lies on a read-only file system; give "
                             "another --store")


def _make_folder(path: Path) -> None:
    anchor = path.parent
    while not anchor.exists() and anchor != anchor.parent:
        anchor = anchor.parent
    if not anchor.is_dir():
        raise StoreError(f"store {str(path)!r}: {str(anchor)!r} is not a folder")
    if anchor != path.parent and not os.access(anchor, os.W_OK | os.X_OK):
        raise StoreError(f"store {str(path)!r}: cannot create its folder, {str(anchor)!r} is "
                         "not writable (permission denied)")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise StoreError(f"cannot create the folder of store {str(path)!r} "
                         f"({exc.strerror})") from None


def check_writer_path(path: Path | str, option: str = "--store") -> Path:
    """Every check :func:`open_writer` makes before it creates anything (path resolved)."""
    real = check_store_path(path, option)
    if real.parent.exists():
        _check_writable(real, option)
    return real


@contextlib.contextmanager
def open_writer(path: Path | str, name: str) -> Iterator[Store]:
    """Open (or create) the store for writing, holding its writer lock throughout.

    Parameters
    ----------
    path : path
        The SQLite file (a symlink is followed); its folder is created if needed.
    name : str
        The study's name (recorded in ``meta``; a store of another study is refused).

    Raises
    ------
    cartpos.infra.locks.BusyError
        If another process writes this store (through any of its names).
    StoreError
        If the file is not a sound store of this study, or cannot be written.
    """
    shown = Path(path)
    real = check_store_path(path)
    folders = [p for p in real.parents if not p.exists()]
    _make_folder(real)
    _check_writable(real, "--store")
    created = not real.exists()
    try:
        fd = os.open(real, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
    except OSError as exc:
        raise StoreError(f"cannot open store {str(shown)!r} ({exc.strerror})") from None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise BusyError(f"study store {str(shown)!r} is in use by another cartpos process "
                            f"(pid {flock_holder(os.fstat(fd))}); wait for it to finish or "
                            "write elsewhere") from None
        st, now = os.fstat(fd), os.stat(real)
        if (st.st_dev, st.st_ino) != (now.st_dev, now.st_ino):
            raise BusyError(f"study store {str(shown)!r} was replaced while it was opened; "
                            "try again")
        if st.st_nlink > 1:
            raise StoreError(f"store {str(shown)!r} has {st.st_nlink} names (hard links); "
                             "SQLite keeps a store's journal beside the name it is opened by, "
                             "and a write through one name changes every copy, so cartpos "
                             "writes a store through one name only: copy the file, or remove "
                             "the other links")
        if not _header_ok(fd):
            raise StoreError(f"{str(shown)!r} is not a SQLite database, so not a cartpos study "
                             "store; cartpos never overwrites it: give another --store")
        conn = _connect(real, _uri(real, mode="rw"), shown)
        try:
            kind = check_store(conn, shown, writable=True, key=_file_key(real))
            try:
                if kind == "new":  # before WAL: a WAL file keeps its page size
                    conn.execute(f"PRAGMA page_size = {PAGE_SIZE}")
                conn.execute("PRAGMA journal_mode = WAL")
                conn.execute("PRAGMA synchronous = FULL")
                if kind == "new":
                    conn.executescript(_SCHEMA)
                store = Store(conn, shown, writable=True, real=real,
                              ident=(st.st_dev, st.st_ino))
                store.check_meta({"schema_version": SCHEMA_VERSION, MARKER_KEY: MARKER,
                                  "study": name})
            except sqlite3.Error as exc:
                raise store_failure(exc, shown, "write") from None
            yield store
            created = False  # the block ended well: the store is the user's now
        finally:
            if created:  # a store this call made: keep it only if it holds a run
                with contextlib.suppress(sqlite3.Error):
                    created = conn.execute("SELECT 1 FROM runs LIMIT 1").fetchone() is None
            conn.close()
    finally:
        if created:  # made here and failed before its first run: leave nothing behind
            for suffix in ("", "-wal", "-shm", "-journal"):
                with contextlib.suppress(OSError):
                    os.unlink(f"{real}{suffix}")
            for folder in folders:
                with contextlib.suppress(OSError):
                    folder.rmdir()
        fcntl.flock(fd, fcntl.LOCK_UN)  # now, even if the close must wait (held_files)
        held_files.close(fd)


def open_reader(path: Path | str, study=None) -> Store | None:
    """Open the store read-only (``None`` if it holds no runs yet: missing, empty), checked.

    Works while a writer runs (WAL): the reader sees the chunks committed so far. In a
    folder this process cannot write (so no writer can be running there either), a store
    whose journal was checkpointed is read as an immutable file.

    Parameters
    ----------
    path : path
    study : Study, optional
        If given, the store must belong to it (:meth:`Store.check_study`).
    """
    shown = Path(path)
    real = check_store_path(path)
    if not real.exists():
        return None
    try:
        head = held_files.read_head(real, len(SQLITE_HEADER))
    except OSError as exc:
        raise StoreError(f"cannot read store {str(shown)!r} ({exc.strerror})") from None
    if head and head != SQLITE_HEADER:
        raise StoreError(f"{str(shown)!r} is not a SQLite database, so not a cartpos study "
                         "store")
    if not head:
        return None  # an empty file: no runs yet (a writer makes it a store)
    conn = _connect(real, _uri(real, mode="ro"), shown)
    try:
        try:
            kind = check_store(conn, shown, writable=False, key=_file_key(real))
        except (StoreError, StoreSystemError):
            wal = real.with_name(real.name + "-wal")
            if os.access(real.parent, os.W_OK) or wal.exists():
                raise
            conn.close()  # a read-only folder: SQLite cannot make the -shm file
            conn = _connect(real, _uri(real, mode="ro", immutable="1"), shown)
            kind = check_store(conn, shown, writable=False, key=_file_key(real))
        if kind == "new":
            conn.close()
            return None  # a SQLite file without tables: no runs yet
        store = Store(conn, shown, writable=False)
        if study is not None:
            store.check_study(study)
    except BaseException:
        conn.close()
        raise
    return store


def count_runs(path: Path | str) -> int:
    """Number of runs in the store at ``path`` (0 if it does not exist or holds no table yet).

    A cheap, lock-free read for progress and monitoring; safe while a writer runs.
    """
    path = Path(path)
    if not path.exists():
        return 0
    try:
        conn = held_files.connect(path, _uri(path, mode="ro"), timeout=BUSY_TIMEOUT_MS / 1000)
        try:
            return int(conn.execute("SELECT COUNT(*) FROM runs").fetchone()[0])
        finally:
            conn.close()
            tidy_journal(Path(os.path.realpath(path)))
    except (sqlite3.Error, OSError):  # no table yet (the writer is creating it), unreadable
        return 0


def row_bytes_estimate(samples: int, rounds: int, steps: int, n_eval: int) -> int:
    """Bytes one run may take in the store: an upper bound (for the disk check).

    Its arrays uncompressed (compression only shrinks them): the learning curve (``samples``
    doubles), the greedy rollout (four arrays of at most ``steps + 1`` doubles), the eval
    rollouts (``2 (steps + 1)`` doubles each) and sample 1's lengths and exits (5 bytes a
    round), plus 1 kB for the metrics, the index entry and SQLite's page slack (a run of the
    paper's protocol takes far less once compressed: ``docs/benchmarks.md``).
    """
    return int(8 * samples + 32 * (steps + 1) + 16 * n_eval * (steps + 1) + 5 * rounds + 1024)


__all__ = ["ARRAYS", "MARKER", "MEASURE_VERSION", "SCHEMA_VERSION", "Row", "Store", "StoreError",
           "StoreGoneError", "StoreWriteError", "check_store", "check_store_path",
           "check_writer_path", "config_text", "count_runs", "decode", "encode",
           "journal_files", "lock_path", "open_reader", "open_writer", "pack_data",
           "row_bytes_estimate", "tidy_journal", "unpack_data"]
