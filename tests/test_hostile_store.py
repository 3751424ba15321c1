"""Hostile stores and export targets: nothing lost, nothing mixed, a foreign file never written.

One small store is trained once per module (reference engine); each case works on a copy, or
reads the original, and checks the refusal (``tests/hostile.py``): exit code 2, one line, and
the store and the study file byte for byte as they were.
"""

from __future__ import annotations

import os
import shutil
import sqlite3
import stat
import subprocess
import sys
from pathlib import Path

import pytest

from cartpos.cli.main import main
from cartpos.study.spec import study_from_dict
from cartpos.study.store import MARKER, open_reader, open_writer
from hostile import TINY_TOML, listing, refused, snapshot

COMMANDS = {
    "run": ["--no-progress", "--engine", "reference"],
    "status": [],
    "report": [],
    "export": ["--format", "csv"],
}

ROOT = os.geteuid() == 0
"""Permissions do not bind root: the read-only cases run for other users only."""


def _sql(path: Path, *statements: str) -> None:
    conn = sqlite3.connect(path)
    for s in statements:
        conn.execute(s)
    conn.commit()
    conn.close()


def _foreign(path: Path) -> None:
    _sql(path, "CREATE TABLE t (x)", "INSERT INTO t VALUES (1)")


def _schema_1(path: Path) -> None:
    """A store of schema 1, as cartpos wrote it before the compact rows (one run in it)."""
    arrays = ("learning_curve", "greedy_positions", "greedy_velocities", "greedy_voltages",
              "greedy_rewards", "eval_positions", "eval_voltages", "sample1_lengths",
              "sample1_exits")
    _sql(path, "CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL)",
         "CREATE TABLE runs (config_id TEXT NOT NULL, seed INTEGER NOT NULL, config TEXT NOT "
         "NULL, metrics TEXT NOT NULL, " + ", ".join(f"{a} BLOB NOT NULL" for a in arrays)
         + ", UNIQUE (config_id, seed))",
         "INSERT INTO meta VALUES ('schema_version', '1'), ('format', "
         "'\"cartpos-study-store\"'), ('study', '\"tiny\"')",
         "INSERT INTO runs VALUES ('0123456789abcdef', 0, '{}', '{}', "
         + ", ".join("x''" for _ in arrays) + ")")


def _damage(path: Path) -> None:
    """Overwrite the store's second page (its page size is in the header, bytes 16-17)."""
    with open(path, "r+b") as fh:
        fh.seek(16)
        size = int.from_bytes(fh.read(2), "big")
        fh.seek(size)
        fh.write(bytes((i * 37 + 11) % 256 for i in range(size)))


def _store_copy(work: Path, edit) -> Path:
    p = work / "copy.sqlite"
    shutil.copy(work / "results" / "tiny.sqlite", p)
    edit(p)
    return p


BAD_STORES = {
    "empty-name": (lambda w: "", "--store must not be empty"),
    "folder": (lambda w: (w / "results").as_posix(), "is a folder, not a store file"),
    "dev-null": (lambda w: "/dev/null", "is not a regular file"),
    "link-to-dev-null": (lambda w: (os.symlink("/dev/null", w / "l.sqlite"), "l.sqlite")[1],
                         "is not a regular file"),
    "fifo": (lambda w: (os.mkfifo(w / "f.sqlite"), "f.sqlite")[1], "is not a regular file"),
    "foreign-db": (lambda w: (_foreign(w / "f.db"), "f.db")[1],
                   r"not a cartpos study store \(it holds the tables t\); cartpos never writes"),
    "text-file": (lambda w: ((w / "t.sqlite").write_text("hello\n" * 20), "t.sqlite")[1],
                  "is not a SQLite database"),
    "random-bytes": (lambda w: ((w / "r.sqlite").write_bytes(bytes(range(256)) * 16),
                                "r.sqlite")[1], "is not a SQLite database"),
    "damaged": (lambda w: _store_copy(w, _damage).name, "is damaged"),
    "extra-table": (lambda w: _store_copy(w, lambda p: _sql(p, "CREATE TABLE mine (a)")).name,
                    r"not a cartpos study store \(it holds the tables cells, meta, mine, runs\)"),
    "other-columns": (lambda w: _store_copy(w, lambda p: _sql(
        p, "ALTER TABLE runs ADD COLUMN extra TEXT")).name, "runs table has other columns"),
    "no-schema": (lambda w: _store_copy(w, lambda p: _sql(
        p, "DELETE FROM meta WHERE key = 'schema_version'")).name, "no schema_version"),
    "future-schema": (lambda w: _store_copy(w, lambda p: _sql(
        p, "UPDATE meta SET value = '99' WHERE key = 'schema_version'")).name,
        "has schema 99, this cartpos reads 2"),
    "bad-marker": (lambda w: _store_copy(w, lambda p: _sql(
        p, "UPDATE meta SET value = '\"other\"' WHERE key = 'format'")).name,
        r"not a cartpos study store \(format \"other\"\)"),
    "other-study": (lambda w: _store_copy(w, lambda p: _sql(
        p, "UPDATE meta SET value = '\"paper\"' WHERE key = 'study'")).name,
        "was written with study = \"paper\", the study now gives \"tiny\""),
    "other-eval-carts": (lambda w: _store_copy(w, lambda p: _sql(
        p, "UPDATE meta SET value = '[[-2.0, 10.0]]' WHERE key = 'eval_carts'")).name,
        "was written with eval_carts"),
    "schema-1": (lambda w: (_schema_1(w / "old.sqlite"), "old.sqlite")[1],
                 r"has schema 1 \(an earlier cartpos: a config and uncompressed arrays on every "
                 r"row\); this cartpos reads schema 2: rerun the study into a new --store"),
}
"""Stores every command refuses: (make it in the working folder -> --store, message)."""


@pytest.mark.parametrize("command", COMMANDS)
@pytest.mark.parametrize("case", BAD_STORES)
def test_bad_store(case, command, capsys, work):
    make, match = BAD_STORES[case]
    store = make(work)
    keep = [work / "tiny.toml", work / "results" / "tiny.sqlite"]
    if store and (work / store).is_file():
        keep.append(work / store)
    refused(["study", command, "tiny.toml", "--store", store, *COMMANDS[command]], match,
            capsys, work, keep=keep)


BAD_ROWS = {
    "data-not-zlib": ("data", "x'0102030405'", ("report", "export")),
    "data-text": ("data", "'abc'", ("report", "export")),
    "data-a-number": ("data", "7", ("report", "export")),
    "data-short": ("data", "x'789c030000000001'", ("report", "export")),
}
"""Malformed rows (column, SQL value): the commands that read that column refuse them."""


@pytest.mark.parametrize("case, command", [(c, cmd) for c, (_, _, cmds) in BAD_ROWS.items()
                                           for cmd in cmds])
def test_malformed_row(case, command, capsys, work):
    column, value, _ = BAD_ROWS[case]
    store = work / "results" / "tiny.sqlite"
    _sql(store, f"UPDATE runs SET {column} = {value} WHERE seed = 1")
    refused(["study", command, "tiny.toml", *COMMANDS[command]],
            rf"the row of config [0-9a-f]{{16}} seed 1 has a malformed {column}", capsys, work,
            keep=[store, work / "tiny.toml"])


EXPORT_TARGETS = {
    "the-store": (lambda w: "results/tiny.sqlite", "is the study's store"),
    "the-store-by-link": (lambda w: (os.symlink("results/tiny.sqlite", w / "s.csv"),
                                     "s.csv")[1], "is the study's store"),
    "the-wal": (lambda w: "results/tiny.sqlite-wal", "is a journal file of the study's store"),
    "the-study-file": (lambda w: "tiny.toml", "is the study file"),
    "dev-null": (lambda w: "/dev/null", "is not a regular file"),
    "dev-full": (lambda w: "/dev/full", "is not a regular file"),
    "a-folder": (lambda w: "results", "is a folder; give a file name"),
    "a-link": (lambda w: ((w / "real.csv").write_text("mine\n"),
                          os.symlink("real.csv", w / "link.csv"), "link.csv")[2],
               "is a symbolic link"),
    "a-sqlite-file": (lambda w: (_foreign(w / "data.csv"), "data.csv")[1],
                      "is a SQLite database"),
    "a-user-file": (lambda w: ((w / "notes.csv").write_text("a,b\n1,2\n"), "notes.csv")[1],
                    r"exists and is not a previous cartpos (csv|parquet) export; give a new file "
                    r"name, or --force"),
    "empty": (lambda w: "", "--out must not be empty"),
    "under-a-file": (lambda w: "tiny.toml/x.csv", "tiny.toml"),
}
"""``export --out`` values refused: (make it -> --out, message)."""

FORCE_NEVER = ("the-store", "the-store-by-link", "the-wal", "the-study-file", "dev-null",
               "dev-full", "a-folder", "a-link", "a-sqlite-file", "empty")
"""Targets that ``--force`` does not open up."""


def _formats():
    try:
        import pyarrow  # noqa: F401
    except ImportError:
        return ["csv"]
    return ["csv", "parquet"]


@pytest.mark.parametrize("fmt", _formats())
@pytest.mark.parametrize("case, force", [(c, f) for c in EXPORT_TARGETS for f in (False, True)
                                         if not f or c in FORCE_NEVER],
                         ids=lambda v: {False: "plain", True: "force"}.get(v, v))
def test_export_target(case, force, fmt, capsys, work):
    make, match = EXPORT_TARGETS[case]
    out = make(work)
    if case == "dev-full" and not os.path.exists("/dev/full"):
        pytest.skip("no /dev/full here")
    keep = [work / "tiny.toml", work / "results" / "tiny.sqlite"]
    if out and os.path.isfile(work / out):
        keep.append(work / out)
    devices = {p: os.stat(p).st_mode for p in ("/dev/null", "/dev/full") if os.path.exists(p)}
    refused(["study", "export", "tiny.toml", "--format", fmt, "--out", out,
             *(["--force"] if force else [])], match, capsys, work, keep=keep)
    for p, mode in devices.items():
        assert os.stat(p).st_mode == mode and stat.S_ISCHR(mode), p


@pytest.mark.parametrize("fmt", _formats())
def test_a_previous_export_is_replaced_and_force_replaces_a_regular_file(fmt, capsys, work):
    out = work / f"x.{fmt}"
    assert main(["study", "export", "tiny.toml", "--format", fmt, "--out", str(out)]) == 0
    first = out.read_bytes()
    assert main(["study", "export", "tiny.toml", "--format", fmt, "--out", str(out)]) == 0
    assert out.read_bytes() == first  # recognised as ours: replaced without --force
    mine = work / "mine.txt"
    mine.write_text("keep me\n")
    assert main(["study", "export", "tiny.toml", "--format", fmt, "--out", str(mine)]) == 2
    assert mine.read_text() == "keep me\n"
    assert main(["study", "export", "tiny.toml", "--format", fmt, "--out", str(mine),
                 "--force"]) == 0
    assert mine.read_bytes() == first
    capsys.readouterr()


# ---------------------------------------------------------------------- one writer
def _holder(work: Path):
    return open_writer(work / "results" / "tiny.sqlite", "tiny")


@pytest.mark.parametrize("route", ["symlink", "hardlink", "deleted-lock", "same-path",
                                   "relative-path"])
def test_a_second_writer_is_refused_through_any_name(route, capsys, work):
    store = work / "results" / "tiny.sqlite"
    name = {"symlink": "sym.sqlite", "hardlink": "hard.sqlite", "deleted-lock": str(store),
            "same-path": str(store), "relative-path": "results/../results/tiny.sqlite"}[route]
    with _holder(work):  # the links are made while it writes
        if route == "symlink":
            os.symlink(store, work / name)
        elif route == "hardlink":
            os.link(store, work / name)
        if route == "deleted-lock":
            for p in work.rglob("*.lock"):
                p.unlink()
        before = snapshot([store])
        match = r"study store '.*' is in use by another cartpos process \(pid"
        refused(["study", "run", "tiny.toml", "--store", name, "--seeds", "0:5", *COMMANDS["run"]],
                match, capsys, work, keep=[work / "tiny.toml"])
        assert snapshot([store]) == before


# ---------------------------------------------------------------------- sizes and writes
def test_a_full_disk_is_refused_before_the_store_is_created(capsys, work, monkeypatch):
    import cartpos.infra.resources as res

    real = os.statvfs

    class Small:
        def __init__(self, st):
            self.f_blocks, self.f_frsize, self.f_bavail, self.f_flag = st.f_blocks, 4096, 2, 0

    monkeypatch.setattr(res.os, "statvfs", lambda p: Small(real(p)))
    refused(["study", "run", "tiny.toml", "--store", "new/tiny.sqlite", *COMMANDS["run"]],
            r"study run tiny \(6 missing runs\) into its store writes about .* more than the "
            r"8.19 kB free", capsys, work, keep=[work / "tiny.toml"])
    assert not (work / "new").exists()


@pytest.mark.slow  # over a CPU-second of its own (DEVELOPERS.md, the quick loop)
def test_a_write_that_fails_midway_is_one_line_and_keeps_the_committed_chunks(capsys, work,
                                                                             monkeypatch):
    """SQLite's 'database or disk is full' after the first chunk: one line, exit 1 (the
    system failed, as for any full disk), the committed chunks kept."""
    import cartpos.study.store as st

    real = st._connect

    def small(file, uri, path):
        conn = real(file, uri, path)
        if "mode=rw" in uri:
            pages = conn.execute("PRAGMA page_count").fetchone()[0]
            conn.execute(f"PRAGMA max_page_count = {pages + 1}")  # a few chunks fit
        return conn

    monkeypatch.setattr(st, "_connect", small)
    err = refused(["study", "run", "tiny.toml", "--seeds", "0:100", "--chunk-size", "4",
                   *COMMANDS["run"]], r"cannot write store .*database or disk is full.*"
                  "committed before are kept, rerun to resume", capsys, work,
                  keep=[work / "tiny.toml"], code=1)
    assert "Traceback" not in err
    monkeypatch.undo()
    r = open_reader(work / "results" / "tiny.sqlite")
    try:
        assert r.integrity() == "ok"
        # more than the 6 runs of before: new chunks were committed before the disk was full
        assert sum(r.counts().values()) % 2 == 0 and sum(r.counts().values()) > 6, r.counts()
    finally:
        r.close()


@pytest.mark.skipif(ROOT, reason="permissions do not bind root")
@pytest.mark.parametrize("what", ["file", "folder"])
def test_a_read_only_store_is_refused_before_training_and_still_read(what, capsys, work):
    store = work / "results" / "tiny.sqlite"
    target = store if what == "file" else store.parent
    mode = target.stat().st_mode
    target.chmod(0o555 if what == "folder" else 0o444)
    try:
        match = "is read-only" if what == "file" else "its folder .* is not writable"
        refused(["study", "run", "tiny.toml", "--seeds", "0:5", *COMMANDS["run"]], match, capsys,
                work, keep=[store])
        assert main(["study", "status", "tiny.toml"]) == 0
        assert "6 of 6 runs done" in capsys.readouterr().out
    finally:
        target.chmod(mode)


# ---------------------------------------------------------------------- earlier stores
EARLIER_SRC = os.environ.get("CARTPOS_EARLIER_SRC")
"""``src`` folder of a checkout of an earlier cartpos (before the marker), if one is given."""


def test_a_store_of_the_earlier_cartpos_opens_resumes_and_gets_the_marker(tmp_path, capsys,
                                                                          monkeypatch):
    """A store written before the marker existed (same layout) is ours: read, resumed, marked.

    Made by the earlier code if ``CARTPOS_EARLIER_SRC`` names its ``src`` folder; otherwise
    by this code with the marker row removed, which is the file the earlier code wrote.
    """
    monkeypatch.chdir(tmp_path)
    (tmp_path / "tiny.toml").write_text(TINY_TOML)
    store = tmp_path / "old.sqlite"
    if EARLIER_SRC:
        code = ("from cartpos.study.runner import run_study; from cartpos.study.spec import "
                f"load_study; run_study(load_study('tiny.toml'), {str(store)!r}, "
                "progress=False, engine='reference')")
        env = {**os.environ, "PYTHONPATH": EARLIER_SRC}
        subprocess.run([sys.executable, "-c", code], check=True, env=env, cwd=tmp_path)
    else:
        assert main(["study", "run", "tiny.toml", "--store", str(store),
                     *COMMANDS["run"]]) == 0
        _sql(store, "DELETE FROM meta WHERE key = 'format'")
    conn = sqlite3.connect(store)
    assert conn.execute("SELECT value FROM meta WHERE key = 'format'").fetchone() is None
    rows_before = conn.execute("SELECT * FROM runs ORDER BY cell, seed").fetchall()
    conn.close()
    assert main(["study", "status", "tiny.toml", "--store", str(store)]) == 0
    assert "6 of 6 runs done" in capsys.readouterr().out
    assert main(["study", "run", "tiny.toml", "--store", str(store), "--seeds", "0:4",
                 *COMMANDS["run"]]) == 0
    assert "(2 new" in capsys.readouterr().out
    conn = sqlite3.connect(store)
    assert conn.execute("SELECT value FROM meta WHERE key = 'format'").fetchone()[0] == \
        f'"{MARKER}"'
    rows = conn.execute("SELECT * FROM runs ORDER BY cell, seed").fetchall()
    conn.close()
    assert len(rows) == 8 and set(rows_before) <= set(rows)


def test_a_foreign_database_is_never_written_by_run(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "tiny.toml").write_text(TINY_TOML)
    db = tmp_path / "mine.db"
    _foreign(db)
    refused(["study", "run", "tiny.toml", "--store", str(db), *COMMANDS["run"]],
            "never writes a foreign database", capsys, tmp_path, keep=[db])
    assert listing(tmp_path) == {"tiny.toml", "mine.db"}


def test_an_empty_file_becomes_a_store(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "tiny.toml").write_text(TINY_TOML)
    (tmp_path / "s.sqlite").touch()
    assert main(["study", "status", "tiny.toml", "--store", "s.sqlite"]) == 0
    assert main(["study", "run", "tiny.toml", "--store", "s.sqlite", *COMMANDS["run"]]) == 0
    capsys.readouterr()
    r = open_reader(tmp_path / "s.sqlite", study_from_dict(
        __import__("tomllib").loads(TINY_TOML)))
    assert sum(r.counts().values()) == 6
    r.close()


def test_the_documented_limits_are_the_code_s():
    from cartpos.study.ray_backend import CONNECT_TIMEOUT_S
    from cartpos.study.spec import MAX_CELLS
    from cartpos.study.store import QUICK_CHECK_S

    text = " ".join((Path(__file__).resolve().parent.parent / "docs" / "studies.md")
                    .read_text().split())
    assert f"(at most {QUICK_CHECK_S:g} s of it on a very large store)" in text
    assert f"at most {MAX_CELLS:,} cells, counted before expanding" in text
    assert f"probed for a gRPC answer for at most {CONNECT_TIMEOUT_S:g} s" in text


def test_a_hard_linked_store_is_read_but_never_written(capsys, work):
    store = work / "results" / "tiny.sqlite"
    os.link(store, work / "backup.sqlite")
    assert main(["study", "status", "tiny.toml", "--store", "backup.sqlite"]) == 0
    capsys.readouterr()
    refused(["study", "run", "tiny.toml", "--seeds", "0:5", *COMMANDS["run"]],
            r"store 'results/tiny.sqlite' has 2 names \(hard links\)", capsys, work,
            keep=[store, work / "backup.sqlite"])


def test_a_reader_in_a_folder_it_cannot_write_reads_the_store_immutable(capsys, work,
                                                                       monkeypatch):
    """SQLite cannot make the -shm file in a read-only folder; the reader then opens the
    (checkpointed) store as immutable instead of calling a good store foreign. Simulated, as
    permissions do not bind root: the folder reads as unwritable, and SQLite's plain
    read-only open fails as it does there."""
    import cartpos.study.store as st

    real_connect, real_access = st._connect, os.access
    uris = []

    def connect(file, uri, path):
        uris.append(uri)
        if "mode=ro" in uri and "immutable" not in uri:
            conn = sqlite3.connect(":memory:")
            conn.execute("CREATE TABLE x (y)")  # any query on it now fails like a CANTOPEN
            conn.close()
            return conn
        return real_connect(file, uri, path)

    def access(path, mode):
        if Path(path) == work / "results" and mode & os.W_OK:
            return False
        return real_access(path, mode)

    monkeypatch.setattr(st, "_connect", connect)
    monkeypatch.setattr(st.os, "access", access)
    assert main(["study", "status", "tiny.toml"]) == 0
    assert "6 of 6 runs done" in capsys.readouterr().out
    assert any("immutable=1" in u for u in uris)
    refused(["study", "run", "tiny.toml", "--seeds", "0:5", *COMMANDS["run"]],
            r"its folder .* is not writable \(permission denied\)", capsys, work,
            keep=[work / "results" / "tiny.sqlite"])
