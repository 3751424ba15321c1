"""Every command that opens a study store leaves no ``-wal`` or ``-shm`` file beside it."""

from __future__ import annotations

import sqlite3

import pytest

from cartpos.cli.main import main
from cartpos.study.store import journal_files, open_reader, tidy_journal
from conftest import TINY_STUDY, study_toml


def _tiny(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "tiny.toml").write_text(study_toml(TINY_STUDY))
    assert main(["study", "run", "tiny.toml", "--store", "s.sqlite", "--no-progress"]) == 0
    return tmp_path / "s.sqlite"


def _left(folder) -> list[str]:
    return sorted(p.name for p in folder.rglob("*") if p.name.endswith(("-wal", "-shm")))


def test_study_run_and_its_readers_leave_no_journal(tmp_path, monkeypatch, capsys):
    store = _tiny(tmp_path, monkeypatch)
    assert store.is_file() and _left(tmp_path) == []
    # the commands that read the store: status, export (each a read-only connection, which
    # SQLite alone would leave its -wal and -shm behind for); report: the slow test below
    assert main(["study", "status", "tiny.toml", "--store", "s.sqlite"]) == 0
    assert _left(tmp_path) == []
    assert main(["study", "export", "tiny.toml", "--store", "s.sqlite", "--format", "csv",
                 "--out", "rows.csv"]) == 0
    assert (tmp_path / "rows.csv").is_file() and _left(tmp_path) == []
    capsys.readouterr()


@pytest.mark.slow
def test_study_report_leaves_no_journal(tmp_path, monkeypatch, capsys):
    _tiny(tmp_path, monkeypatch)
    assert main(["study", "report", "tiny.toml", "--store", "s.sqlite", "--out", "rep",
                 "--no-progress"]) == 0
    assert (tmp_path / "rep").is_dir() and _left(tmp_path) == []
    capsys.readouterr()


def test_a_reader_closing_while_the_store_is_held_leaves_it_to_the_last(tmp_path, monkeypatch):
    store = _tiny(tmp_path, monkeypatch)
    held = sqlite3.connect(f"file:{store}?mode=rw", uri=True)  # another holder of the store
    try:
        held.execute("SELECT COUNT(*) FROM runs").fetchone()
        reader = open_reader(store)
        assert reader.conn.execute("SELECT COUNT(*) FROM runs").fetchone()[0] == 24
        reader.close()
        assert [p.name for p in journal_files(store)] == ["s.sqlite-wal", "s.sqlite-shm"]
        assert tidy_journal(store) is False  # still held: SQLite keeps the log, as it must
    finally:
        held.close()  # a writable connection closing last removes both
    assert journal_files(store) == []
    assert len(open_reader(store).dump()) == 24  # nothing lost


def test_tidy_journal_folds_a_reader_s_leftovers_in(tmp_path, monkeypatch):
    store = _tiny(tmp_path, monkeypatch)
    ro = sqlite3.connect(f"file:{store}?mode=ro", uri=True)  # what open_reader alone did
    rows = ro.execute("SELECT COUNT(*) FROM runs").fetchone()[0]
    ro.close()
    assert rows == 24 and journal_files(store) != []  # a read-only close leaves both
    assert tidy_journal(store) is True and journal_files(store) == []
