"""Hostile output folders and stores: a user's file is never replaced, a gone store is no success.

Every command with ``--out`` refuses to replace a file it did not write (exit 2, one line,
the file byte for byte as it was) unless ``--force``; ``export --out DIR/`` is a folder, so it
is refused; ``report`` and ``export`` refuse a store that does not exist; a store removed or
replaced while ``study run`` writes it stops the command with one line and exit 1; a store
whose rows cannot be decoded is "damaged" on every read path; a file-size limit is named as
such, not as damage.
"""

from __future__ import annotations

import errno
import os
import resource
import shutil
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest

from cartpos.cli.main import main
from cartpos.study.runner import LocalBackend, run_study
from cartpos.study.spec import load_study
from cartpos.study.store import StoreGoneError
from hostile import TINY_TOML, refused

SRC = Path(__file__).resolve().parents[1] / "src"

TRAIN = ["train", "--samples", "2", "--rounds", "2", "--steps", "4", "--engine", "reference",
         "--no-progress"]


# ---------------------------------------------------------------------- a user's own files
OUT_CASES = {
    "report-md": (["study", "report", "tiny.toml", "--out", "rep", "--no-progress"], "rep",
                  "report.md"),
    "report-json": (["study", "report", "tiny.toml", "--out", "rep", "--no-progress"], "rep",
                    "report.json"),
    "report-figures-file": (["study", "report", "tiny.toml", "--out", "rep", "--no-progress"],
                            "rep", "figures"),
    "train-run-json": ([*TRAIN, "--out", "o"], "o", "run.json"),
    "train-qtable": ([*TRAIN, "--out", "o"], "o", "qtable.npz"),
    "train-seeds-runs-csv": ([*TRAIN, "--seeds", "0:2", "--out", "o"], "o", "runs.csv"),
    "train-seeds-runs-json": ([*TRAIN, "--seeds", "0:2", "--out", "o"], "o", "runs.json"),
    "train-deep-run-json": (["train", "--agent", "dqn", "--timesteps", "100", "--out", "o"],
                            "o", "run.json"),
    "reproduce-report-md": (["reproduce", "--out", "res", "--seeds", "1", "--samples", "4",
                             "--no-progress", "--no-baselines", "--no-beyond"], "res",
                            "report.md"),
    "reproduce-claims": (["reproduce", "--out", "res", "--seeds", "1", "--samples", "4",
                          "--no-progress", "--no-baselines", "--no-beyond"], "res",
                         "claims.json"),
}
"""Commands whose --out folder holds a file of the user's of a name the command writes."""


@pytest.mark.parametrize("case", OUT_CASES)
def test_a_users_file_in_out_is_kept_and_refused_before_the_work(case, capsys, work):
    argv, folder, name = OUT_CASES[case]
    (work / folder).mkdir()
    mine = work / folder / name
    mine.write_text("my own notes\n")
    refused(argv, rf"--out '{folder}' holds '{name}', which cartpos did not write.*--force",
            capsys, work, keep=[mine])


@pytest.mark.slow  # over a CPU-second of its own (DEVELOPERS.md, the quick loop)
def test_report_with_force_replaces_the_users_file_and_keeps_the_others(capsys, work):
    (work / "rep").mkdir()
    (work / "rep" / "report.md").write_text("mine")
    (work / "rep" / "notes.txt").write_text("also mine")
    assert main(["study", "report", "tiny.toml", "--out", "rep", "--no-progress",
                 "--force"]) == 0
    capsys.readouterr()
    assert (work / "rep" / "report.md").read_text().startswith("#")
    assert (work / "rep" / "notes.txt").read_text() == "also mine"
    # the second report replaces the first: cartpos wrote it
    assert main(["study", "report", "tiny.toml", "--out", "rep", "--no-progress"]) == 0


def test_a_user_file_inside_cartpos_figures_folder_is_kept(capsys, work):
    assert main([*TRAIN, "--out", "o"]) == 0
    capsys.readouterr()
    before = (work / "o" / "run.json").read_bytes()
    # the user writes a file where the next run writes one, through cartpos's folder
    os.unlink(work / "o" / "rounds.csv")
    (work / "o" / "rounds.csv").write_text("my rounds\n")
    refused([*TRAIN, "--out", "o"], r"holds 'rounds.csv', which cartpos did not write", capsys,
            work, keep=[work / "o" / "rounds.csv"])
    assert (work / "o" / "run.json").read_bytes() == before


@pytest.mark.parametrize("out", ["newdir/", "newdir//", ".", "..", "sub/."])
def test_export_to_a_folder_name_is_refused(out, capsys, work):
    refused(["study", "export", "tiny.toml", "--format", "csv", "--out", out],
            r"names a folder; an export is one file", capsys, work)
    assert not (work / "newdir").exists()


# ---------------------------------------------------------------------- stores
@pytest.mark.parametrize("command", [["report", "--no-progress"], ["export", "--format", "csv"]])
@pytest.mark.parametrize("store", ["nope.sqlite", "results/nope.sqlite", "dir/"])
def test_a_store_that_does_not_exist_is_an_error_for_a_reader(command, store, capsys, work):
    (work / "dir").mkdir()
    match = r"is a folder" if store == "dir/" else rf"store '{store}' does not exist"
    refused(["study", command[0], "tiny.toml", "--store", store, *command[1:]], match, capsys,
            work)


class _RemovingBackend(LocalBackend):
    """Runs the chunks, and removes (or replaces) the store once two chunks are written."""

    def __init__(self, store: Path, how: str):
        super().__init__()
        self.store, self.how = store, how

    def run(self, chunks):
        for k, item in enumerate(super().run(chunks)):
            if k == 2:
                for suffix in ("", "-wal", "-shm"):
                    Path(f"{self.store}{suffix}").unlink(missing_ok=True)
                if self.how == "replaced":
                    shutil.copy(self.store.with_name("copy.sqlite"), self.store)
            yield item


@pytest.mark.parametrize("how", ["removed", "replaced"])
def test_a_store_removed_mid_run_stops_the_run(how, work):
    study = load_study(str(work / "tiny.toml"))
    store = work / "m.sqlite"
    shutil.copy(work / "results" / "tiny.sqlite", work / "copy.sqlite")
    with pytest.raises(StoreGoneError, match=rf"store '.*m.sqlite' was {how}.*while this "
                                             r"command wrote it \(2 runs written by it\)"):
        run_study(study, store, backend=_RemovingBackend(store, how), chunk_size=1,
                  progress=False, engine="reference")


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(SRC), env.get("PYTHONPATH", "")])
    env["MPLBACKEND"] = "Agg"
    return env


@pytest.mark.slow
def test_a_store_deleted_mid_run_gives_a_nonzero_exit(tmp_path):
    (tmp_path / "big.toml").write_text(TINY_TOML.replace('"0:3"', '"0:2000"'))
    proc = subprocess.Popen([sys.executable, "-m", "cartpos_entry", "study", "run", "big.toml",
                             "--store", "m.sqlite", "--no-progress", "--engine", "reference",
                             "--chunk-size", "2"], cwd=tmp_path, env=_env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    store = tmp_path / "m.sqlite"
    conn = None
    try:
        import time

        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and proc.poll() is None:
            if store.exists():
                try:
                    conn = conn or sqlite3.connect(f"file:{store}?mode=ro", uri=True)
                    if conn.execute("SELECT COUNT(*) FROM runs").fetchone()[0] >= 40:
                        break
                except sqlite3.Error:
                    pass
            time.sleep(0.05)
        if conn is not None:
            conn.close()
        for suffix in ("", "-wal", "-shm"):
            Path(f"{store}{suffix}").unlink(missing_ok=True)
        out, err = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 1, (out, err)
    assert out == "" and err.count("\n") == 1, (out, err)
    assert "store 'm.sqlite' was removed while this command wrote it" in err
    assert not store.exists()


def _bad_text(work: Path) -> Path:
    """A copy of the tiny store whose cells' config texts are not UTF-8."""
    p = work / "bad.sqlite"
    shutil.copy(work / "results" / "tiny.sqlite", p)
    conn = sqlite3.connect(p)
    conn.execute("UPDATE cells SET config = CAST(X'7bff22' AS TEXT)")
    conn.commit()
    conn.close()
    return p


@pytest.mark.parametrize("command", [["report", "--no-progress"], ["export", "--format", "csv"],
                                     ["run", "--no-progress", "--seeds", "0:5",
                                      "--engine", "reference"]])
def test_a_row_that_cannot_be_decoded_is_a_damaged_store(command, capsys, work):
    store = _bad_text(work)  # run too reads a cell's text (which seeds it holds) first
    refused(["study", command[0], "tiny.toml", "--store", "bad.sqlite", *command[1:]],
            r"store 'bad.sqlite' is damaged \(OperationalError: Could not decode to UTF-8",
            capsys, work, keep=[store])


@pytest.mark.slow  # over a CPU-second of its own (DEVELOPERS.md, the quick loop)
def test_a_file_size_limit_is_named_not_called_damage(work):
    def limit():
        resource.setrlimit(resource.RLIMIT_FSIZE, (1024, 1024))

    res = subprocess.run([sys.executable, "-m", "cartpos_entry", "study", "export", "tiny.toml",
                          "--format", "csv", "--out", "t.csv"], cwd=work, env=_env(),
                         capture_output=True, text=True, preexec_fn=limit, timeout=300)
    # a slow start-up on a loaded machine adds heartbeat lines ("...: 2 s so far"): not errors
    lines = [ln for ln in res.stderr.splitlines() if not ln.endswith(" so far")]
    assert res.returncode == 1 and res.stdout == "" and len(lines) == 1, res
    assert "file-size limit of this process (1,024 bytes" in lines[0], res.stderr
    assert "damaged" not in res.stderr.replace("not damaged", "")
    assert not (work / "t.csv").exists()


@pytest.mark.parametrize("code, words", [
    (errno.ENOSPC, r"the disk is full: No space left on device \(t.csv\)"),
    (errno.EFBIG, r"the file-size limit of this process \(ulimit -f\) is reached: File too "
                  r"large \(t.csv\)"),
    (errno.EDQUOT, r"the disk quota is full: Disk quota exceeded \(t.csv\)"),
])
def test_a_full_disk_during_an_export_says_so(code, words, capsys, work, monkeypatch):
    from cartpos.study import export as export_mod

    def full(path, frame):
        raise OSError(code, os.strerror(code), "t.csv")

    monkeypatch.setattr(export_mod, "write_csv", full)
    refused(["study", "export", "tiny.toml", "--format", "csv", "--out", "t.csv"],
            rf"^cartpos study: error: {words}$", capsys, work, code=1)
