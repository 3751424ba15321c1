"""benchmarks/records.py: the one record format of the benchmarks, and when a record is stale."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import pytest

from conftest import load_script

ROOT = Path(__file__).resolve().parents[1]


def _records():
    return load_script("benchmarks/records.py", "cartpos_benchmark_records", cached=True)


records = _records()


def test_record_round_trip(tmp_path):
    rec = records.Record("demo", measures=("src/cartpos/core",), note="reduced: 2 seeds",
                         command="python benchmarks/bench_demo.py --json")
    rec.figure("first_s", 12.5, "s", "wall s of the first run")
    path = rec.write(tmp_path / "new" / "demo.json", data={"rows": [1, 2]})  # makes the folder
    back = records.read(path)
    assert back["figures"] == {"first_s": {"value": 12.5, "unit": "s",
                                           "what": "wall s of the first run"}}
    assert back["command"] == "python benchmarks/bench_demo.py --json"
    assert back["note"] == "reduced: 2 seeds" and back["data"] == {"rows": [1, 2]}
    assert len(back["load_start"]) == 3 and len(back["load_end"]) == 3
    assert back["cores"] >= 1 and back["date"].endswith("UTC")
    assert records.all_records(tmp_path / "new") == {"demo": back}
    assert records.load("demo", tmp_path / "new") == back


def test_bad_figures_and_names_are_refused(tmp_path):
    rec = records.Record("demo", measures=())
    with pytest.raises(records.RecordError, match="unit 'furlongs'"):
        rec.figure("a", 1.0, "furlongs", "?")
    with pytest.raises(records.RecordError, match="value nan"):
        rec.figure("a", float("nan"), "s", "?")
    with pytest.raises(records.RecordError, match="has no figure"):
        rec.write(tmp_path / "x.json")
    with pytest.raises(records.RecordError, match=r"'\.\./x' is not a plain"):
        records.Record("../x", measures=())
    with pytest.raises(records.RecordError, match="no benchmark record 'missing'"):
        records.load("missing", tmp_path)
    (tmp_path / "bad.json").write_text(json.dumps({"name": "bad"}), encoding="utf-8")
    with pytest.raises(records.RecordError, match=r"bad\.json: record lacks command"):
        records.read(tmp_path / "bad.json")


def test_load_words():
    assert records.load_words({"load_start": [1.234, 0, 0], "load_end": [10.5, 0, 0]}) == \
        "load 1.2 at the start, 10 at the end"


@pytest.mark.skipif(shutil.which("git") is None, reason="needs git")
def test_stale_when_the_measured_code_changes(tmp_path):
    def git(*args):
        subprocess.run(["git", "-c", "user.name=t", "-c", "user.email=t@t", *args],
                       cwd=tmp_path, check=True, capture_output=True)

    git("init", "-q")
    (tmp_path / "pkg").mkdir()
    (tmp_path / "pkg" / "a.py").write_text("x = 1\n")
    (tmp_path / "other.py").write_text("y = 1\n")
    git("add", ".")
    git("commit", "-q", "-m", "one")
    code = records.code_hashes(("pkg",), root=tmp_path)
    rec = {"code": code, "dirty": False, "commit": "one"}
    assert records.stale(rec, root=tmp_path) is None
    (tmp_path / "other.py").write_text("y = 2\n")  # not measured: still fresh
    git("commit", "-q", "-am", "two")
    assert records.stale(rec, root=tmp_path) is None
    (tmp_path / "pkg" / "a.py").write_text("x = 2\n")
    git("commit", "-q", "-am", "three")
    assert records.stale(rec, root=tmp_path) == "pkg changed since one"
    assert "uncommitted" in records.stale({**rec, "code": records.code_hashes(
        ("pkg",), root=tmp_path), "dirty": True}, root=tmp_path)
    assert records.stale({"code": None}, root=tmp_path).startswith("the record names no")
