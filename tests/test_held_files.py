"""A store file's own descriptors never drop SQLite's locks (``cartpos.study.held_files``)."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from cartpos.study import held_files
from cartpos.study.store import (
    ARRAYS,
    Row,
    count_runs,
    encode,
    journal_files,
    open_reader,
    open_writer,
)


def _row(seed: int) -> Row:
    return Row("c", seed, "{}", "{}", tuple(encode(n, np.zeros(0)) for n in ARRAYS))


def _count_elsewhere(path) -> int:
    """``count_runs`` in another process: a reader that tidies the journal when it closes."""
    code = f"from cartpos.study.store import count_runs; print(count_runs({str(path)!r}))"
    return int(subprocess.run([sys.executable, "-c", code], check=True, capture_output=True,
                              text=True).stdout)


def _posix_locks(path) -> list[str]:
    ino = f":{os.stat(path).st_ino} "
    with open("/proc/locks") as fh:
        return [line for line in fh if "POSIX" in line and ino in line
                and f" {os.getpid()} " in line]


@pytest.mark.skipif(not os.path.exists("/proc/locks"), reason="needs Linux's /proc/locks")
def test_a_read_back_during_a_write_keeps_the_writer_s_journal(tmp_path):
    """The writer's process reads its store back; another process's reader then closes.

    Before ``held_files``, the read-back's header check closed a descriptor of the store,
    which dropped the writer's shared lock: the other reader then closed as the last
    connection and removed ``-wal`` and ``-shm`` under the writer (a later read failed with
    ``SQLITE_IOERR_SHORT_READ``, and ``train --seeds`` stopped with a disk I/O error).
    """
    path = tmp_path / "s.sqlite"
    with open_writer(path, "tiny") as writer:
        writer.write_rows([_row(0)])
        held = _posix_locks(path)
        assert held  # SQLite's shared lock, while the writer is open
        reader = open_reader(path)
        assert len(reader.dump()) == 1
        reader.close()
        assert _posix_locks(path) == held
        assert _count_elsewhere(path) == 1
        assert len(journal_files(path)) == 2  # the writer's log is still there
        writer.write_rows([_row(1)])
        again = open_reader(path)
        assert [r[1] for r in again.dump()] == [0, 1]
        again.close()
    assert count_runs(path) == 2 and journal_files(path) == []


def test_a_descriptor_closes_with_the_inode_s_last_connection(tmp_path):
    path = tmp_path / "f.sqlite"
    path.write_bytes(b"")
    first = held_files.connect(path, f"file:{path}?mode=rw")
    second = held_files.connect(path, f"file:{path}?mode=rw")
    fd = os.open(path, os.O_RDONLY)
    held_files.close(fd)
    os.fstat(fd)  # still open: two connections hold the inode
    first.close()
    first.close()  # a second close counts once
    os.fstat(fd)
    second.close()
    with pytest.raises(OSError, match="Bad file descriptor"):
        os.fstat(fd)
    other = os.open(path, os.O_RDONLY)  # no connection: closed at once
    held_files.close(other)
    with pytest.raises(OSError, match="Bad file descriptor"):
        os.fstat(other)
    assert held_files.read_head(path, 16) == b""


def test_a_failed_connection_is_not_counted(tmp_path):
    missing = tmp_path / "none.sqlite"
    with pytest.raises(FileNotFoundError):
        held_files.connect(missing, f"file:{missing}?mode=ro")
    path = tmp_path / "f.sqlite"
    path.write_bytes(b"")
    with pytest.raises(TypeError):
        held_files.connect(path, f"file:{path}?mode=ro", no_such_argument=1)
    fd = os.open(path, os.O_RDONLY)
    held_files.close(fd)
    with pytest.raises(OSError, match="Bad file descriptor"):
        os.fstat(fd)


def test_the_writer_lock_is_released_while_its_descriptor_waits(tmp_path):
    """A reader still open when the writer ends: the next writer gets the store at once."""
    path = tmp_path / "s.sqlite"
    with open_writer(path, "tiny") as writer:
        writer.write_rows([_row(0)])
    reader = open_reader(path)
    with open_writer(path, "tiny") as writer:
        writer.write_rows([_row(1)])
    with open_writer(path, "tiny") as writer:  # the last writer's flock is gone
        writer.write_rows([_row(2)])
    assert [r[1] for r in reader.dump()] == [0, 1, 2]
    reader.close()


@pytest.mark.skipif(not os.path.exists("/proc/locks"), reason="needs Linux's /proc/locks")
def test_train_seeds_reading_back_keeps_its_journal_beside_another_reader(tmp_path, monkeypatch,
                                                                        capsys):
    """The CI failure, made deterministic: after each read-back, another process reads."""
    from cartpos.cli import train
    from conftest import TINY_ARGS, run_train

    store = tmp_path / "out" / "runs.sqlite"
    seen = []
    real_stored = train.SeedsWriter.stored

    def stored(self, chunk=None):
        real_stored(self, chunk)  # reads the chunks stored so far back (the writer is open)
        if chunk is not None:
            seen.append((_count_elsewhere(store), len(journal_files(store))))

    monkeypatch.setattr(train.SeedsWriter, "stored", stored)
    code, _, err = run_train(capsys, *TINY_ARGS, "--seeds", "0:6", "--chunk-size", "2",
                             "--out", str(tmp_path / "out"))
    assert code == 0, err
    assert seen == [(2, 2), (4, 2), (6, 2)]  # the other reader left the writer's log alone
    assert count_runs(store) == 6


def test_a_store_gone_before_its_connection_is_one_line(tmp_path, monkeypatch):
    import cartpos.study.store as st

    path = tmp_path / "s.sqlite"
    with open_writer(path, "tiny") as writer:
        writer.write_rows([_row(0)])
    st_ = os.stat(path)
    real = held_files.connect

    def gone(file, uri, **kwargs):  # removed between open_reader's checks and its connection
        os.unlink(file)
        return real(file, uri, **kwargs)

    monkeypatch.setattr(held_files, "connect", gone)
    with pytest.raises(st.StoreError, match=r"cannot open store '.*s\.sqlite' \(No such file"):
        open_reader(path)
    assert (st_.st_dev, st_.st_ino) not in held_files._OPEN  # nothing left counted
