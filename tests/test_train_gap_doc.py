"""docs/benchmarks.md quotes the training-gap and store-bytes records as they are (issue 30)."""

import json
from pathlib import Path

import pytest

from conftest import load_script

ROOT = Path(__file__).resolve().parents[1]
RECORDS = {"train-gap": ROOT / "benchmarks" / "train_gap.json",
           "store-bytes": ROOT / "benchmarks" / "store_bytes.json"}


def _generate():
    return load_script("docs/generate.py", "docs_generate_gap")


def _block(name: str) -> str:
    text = (ROOT / "docs" / "benchmarks.md").read_text(encoding="utf-8")
    begin = f"<!-- generated: {name} -->\n"
    start = text.index(begin) + len(begin)
    return text[start:text.index("\n<!-- end generated -->", start)]


@pytest.mark.parametrize("name", sorted(RECORDS))
def test_benchmarks_page_quotes_the_record(name):
    gen = _generate()
    render = {"train-gap": gen.train_gap_block, "store-bytes": gen.store_bytes_block}[name]
    assert _block(name) == render(RECORDS[name])


@pytest.mark.parametrize("name", sorted(RECORDS))
def test_the_record_says_how_and_where_it_was_measured(name):
    rec = json.loads(RECORDS[name].read_text(encoding="utf-8"))
    for key in ("value", "unit", "command", "commit", "date", "cores", "load_start",
                "load_end"):
        assert key in rec, key


def test_the_gap_record_measures_every_path_in_every_round():
    rec = json.loads(RECORDS["train-gap"].read_text(encoding="utf-8"))
    paths = {"sketch", "train_batch", "train --seeds", "study run"}
    if "before_commit" in rec:  # measured with --before: one more path, the checkout named
        paths.add("train_batch (before)")
        assert "--before BEFORE/src" in rec["command"]
    assert set(rec["value"]) == paths
    assert not any(root in rec["command"] for root in ("/tmp/", "/work/", "/home/", "/root/"))
    for path, ratios in rec["value"].items():
        assert len(ratios) == rec["rounds"] == len(rec["steps_per_s"][path])
    assert rec["value"]["sketch"] == [1.0] * rec["rounds"]


def test_the_store_record_adds_up():
    rec = json.loads(RECORDS["store-bytes"].read_text(encoding="utf-8"))
    pages = sum(rec["pages_bytes_per_run"].values())
    assert abs(pages - rec["file_bytes_per_run"]) < 1.0  # every page is counted
    assert rec["data_bytes_per_run"] < rec["pages_bytes_per_run"]["runs"]
    assert rec["value"] == rec["file_bytes_per_run"] == round(rec["file_bytes"] / rec["runs"], 1)
    assert rec["value"] <= 2048  # issue 30: at most 2 KiB a run for the paper's protocol


def test_a_gap_measured_with_before_names_its_commit_not_its_path(tmp_path):
    rec = json.loads(RECORDS["train-gap"].read_text(encoding="utf-8"))
    rec.update(command="python benchmarks/bench_train.py --before BEFORE/src",
               before_commit="abc1234")
    rec["value"]["train_batch (before)"] = [0.5] * rec["rounds"]
    rec["steps_per_s"]["train_batch (before)"] = [1e7] * rec["rounds"]
    path = tmp_path / "train_gap.json"
    path.write_text(json.dumps(rec), encoding="utf-8")
    block = _generate().train_gap_block(path)
    assert "BEFORE is a checkout of abc1234" in block
    assert "| train_batch (before) | 10.0-10.0 M | 0.50-0.50 |" in block


def test_the_gap_record_times_start_up_and_its_ceiling_adds_up():
    rec = json.loads(RECORDS["train-gap"].read_text(encoding="utf-8"))
    secs, top = rec["seconds"], rec["ceiling"]
    assert set(secs) == set(rec["value"]) | {"start-up"}
    assert all(len(v) == rec["rounds"] for v in (*secs.values(), top))
    for i in range(rec["rounds"]):
        sketch, up, engine = secs["sketch"][i], secs["start-up"][i], secs["train_batch"][i]
        assert top[i] == pytest.approx(sketch / (engine + up), abs=2e-3)
        assert rec["steps_per_s"]["sketch"][i] == pytest.approx(
            rec["steps"]["sketch"] / sketch, rel=2e-3)
    block = _generate().train_gap_block(RECORDS["train-gap"])
    assert f"{min(top):.2f}-{max(top):.2f} of the sketch" in block
