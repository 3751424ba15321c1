"""The one stored-run model: run_study's results handle and the kept rounds of a shown seed."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cartpos.study import kept_rounds as K
from cartpos.study.export import runs_frame
from cartpos.study.results import StudyResults, open_results, study_store
from cartpos.study.runner import run_study
from cartpos.study.spec import study_from_dict
from cartpos.study.store import open_reader
from conftest import TINY_STUDY

SMALL = {**TINY_STUDY, "seeds": "0:3", "grid": {"integrator": ["euler"]}}
"""2 arms x 1 integrator x 3 seeds of 3 samples: 6 runs."""


@pytest.fixture(scope="module")
def trained(tmp_path_factory) -> tuple[StudyResults, Path]:
    study = study_from_dict(SMALL)
    path = tmp_path_factory.mktemp("h") / "small.sqlite"
    return run_study(study, path, progress=False), path


def test_run_study_returns_the_handle_with_what_it_trained(trained):
    res, path = trained
    assert isinstance(res, StudyResults)
    assert (res.store, res.total, res.new) == (path, 6, 6) and res.chunks >= 1
    again = run_study(res.study, path, progress=False)
    assert (again.total, again.new, again.chunks) == (6, 0, 0)  # resumed: nothing to train


def test_runs_are_the_stores_rows_cell_by_cell_seed_by_seed(trained):
    res, path = trained
    got = res.runs(("metrics", "learning_curve"))
    assert [(c.config_id, s) for c, s, *_ in got] == [
        (c.config_id, s) for c in res.study.cells for s in range(3)]
    store = open_reader(path)
    try:
        for cell, seed, m, curve in got:
            ((s2, m2, c2),) = list(store.read(cell.config_id, ("metrics", "learning_curve"),
                                              [seed]))
            assert m == m2 and curve.tobytes() == c2.tobytes() and s2 == seed
    finally:
        store.close()


def test_the_handle_of_a_store_trained_before_reads_the_same(trained):
    res, path = trained
    old = open_results(res.study, path)
    assert old.new == 0 and old.total == 6
    a, b = res.cells(("greedy_positions",)), old.cells(("greedy_positions",))
    assert list(a) == list(b)
    for cid in a:
        assert a[cid].metrics == b[cid].metrics and len(a[cid]) == 3
        assert [x.tobytes() for x in a[cid].arrays["greedy_positions"]] == \
            [x.tobytes() for x in b[cid].arrays["greedy_positions"]]
    frame = res.frame()
    assert frame.equals(runs_frame(res.study, path)) and len(frame) == 6
    assert frame["seed"].tolist() == [0, 1, 2, 0, 1, 2]


def test_a_handle_on_no_store_yet_reads_nothing(tmp_path):
    res = open_results(study_from_dict(SMALL), tmp_path / "none.sqlite")
    assert res.runs() == [] and all(len(c) == 0 for c in res.cells().values())
    assert len(res.frame()) == 0


def test_study_store_is_the_given_path_or_a_temporary_one(tmp_path):
    with study_store(tmp_path / "x.sqlite", "y.sqlite") as p:
        assert p == tmp_path / "x.sqlite"
    with study_store(None, "y.sqlite") as p:
        assert p.name == "y.sqlite" and p.parent.is_dir()
        p.write_text("x")
    assert not p.parent.exists()


def test_kept_rounds_are_the_stored_run_trained_once_then_read(trained, monkeypatch):
    res, path = trained
    cell = res.study.cells[0]
    wanted = {cell.config_id: (1, 3)}
    kept = K.keep_rounds(res, wanted, seed=1)
    assert K.kept_path(path) == path.with_name("small.kept.npz") and K.kept_path(path).is_file()
    k = kept[cell.config_id]
    assert k.kept_samples == (1, 3) and k.seed == 1
    assert k.kept_positions.shape == (1, 2, cell.config.rounds, cell.config.steps + 1)
    assert k.kept_voltages.shape == (1, 2, cell.config.rounds, cell.config.steps)
    ((_, curve, pos),) = [r[1:] for r in res.runs(("learning_curve", "greedy_positions"))
                          if r[0] is cell and r[1] == 1]
    assert k.learning_curves[0].tobytes() == curve.tobytes()  # the same run, to the bit
    g = k.greedy_positions[0]
    assert g[np.isfinite(g)].tobytes() == pos.tobytes()

    def no_training(*a, **kw):
        raise AssertionError("kept rounds trained again")

    monkeypatch.setattr(K, "train_configs", no_training)
    again = K.keep_rounds(res, wanted, seed=1)[cell.config_id]
    for name in K.KEPT_ARRAYS:
        assert np.array_equal(getattr(again, name), getattr(k, name), equal_nan=True), name
    with pytest.raises(AssertionError, match="trained again"):
        K.keep_rounds(res, {cell.config_id: (2,)}, seed=1)  # other samples: trained
    with pytest.raises(AssertionError, match="trained again"):
        K.keep_rounds(res, wanted, seed=2)  # another seed: trained


def test_a_damaged_artifact_is_trained_again(trained, tmp_path):
    res, _ = trained
    moved = StudyResults(res.study, tmp_path / "small.sqlite")
    K.kept_path(moved.store).write_bytes(b"not a zip")
    assert K.read_kept(moved.store) == {}
    cell = res.study.cells[1]
    k = K.keep_rounds(moved, {cell.config_id: (1,)}, seed=0)[cell.config_id]
    assert K.read_kept(moved.store)[cell.config_id].key() == k.key()


def test_the_report_layer_only_reads_runs():
    """No module of report/ trains: the runner's trainer is called from the study layer."""
    report = Path(__file__).resolve().parent.parent / "src" / "cartpos" / "report"
    trains = [p.name for p in report.glob("*.py")
              if "train_configs(" in p.read_text() or "train_batch(" in p.read_text()]
    assert trains == []


def test_rows_stream_the_runs_and_close_the_store(trained, monkeypatch):
    from cartpos.study.store import Store

    res, _ = trained
    closed = []
    real_close = Store.close
    monkeypatch.setattr(Store, "close", lambda self: (closed.append(1), real_close(self)))
    it = res.rows(("metrics", "learning_curve"))
    first = next(it)
    assert closed == []  # open while the rows stream
    rest = list(it)
    assert closed == [1]  # closed at the end
    listed = res.runs(("metrics", "learning_curve"))
    assert [(c, s, m) for c, s, m, _ in [first, *rest]] == [(c, s, m) for c, s, m, _ in listed]
    assert [r[3].tobytes() for r in [first, *rest]] == [r[3].tobytes() for r in listed]
    part = res.rows()
    next(part)
    part.close()  # a reader that stops early closes the store too
    assert len(closed) == 3


def test_cells_measured_refuses_rows_of_an_earlier_measure(tmp_path):
    from cartpos.report.study_report import write_report
    from cartpos.study.store import ARRAYS, Row, StoreError, encode, open_writer

    study = study_from_dict(SMALL)
    path = tmp_path / "old.sqlite"
    with open_writer(path, study.name) as store:  # an earlier cartpos: rows, no measure entry
        store.write_rows([Row(study.cells[0].config_id, 0, "{}", "{}",
                              tuple(encode(n, np.zeros(0)) for n in ARRAYS))])
    old = open_results(study, path)
    assert len(old.cells()[study.cells[0].config_id]) == 1  # a plain read reads them
    with pytest.raises(StoreError, match=r"old\.sqlite' was measured by an earlier cartpos"):
        old.cells(measured=True)
    with pytest.raises(StoreError, match="measured by an earlier cartpos"):
        write_report(study, path, tmp_path / "report")
    assert not (tmp_path / "report").exists()
    assert all(len(c) == 0 for c in open_results(study, tmp_path / "none.sqlite")
               .cells(measured=True).values())


def test_train_seeds_reads_its_runs_back_through_the_handle(tmp_path, capsys, monkeypatch):
    import json

    from conftest import TINY_ARGS, run_train

    store = tmp_path / "runs.sqlite"
    assert run_train(capsys, *TINY_ARGS, "--seeds", "0:5", "--store", str(store),
                     "--json")[0] == 0
    read = []
    real_rows = StudyResults.rows

    def rows(self, columns=("metrics",), seeds=None):
        read.append((self.store, self.study.seeds, seeds))
        return real_rows(self, columns, seeds)

    monkeypatch.setattr(StudyResults, "rows", rows)
    code, out, _ = run_train(capsys, *TINY_ARGS, "--seeds", "1:3", "--store", str(store),
                             "--jsonl")
    assert code == 0
    assert read == [(store, range(1, 3), range(1, 3))]
    got = [json.loads(line) for line in out.splitlines()]
    assert [r["seed"] for r in got] == [1, 2]  # the store's other seeds are not this call's
    whole = [json.loads(line) for line in run_train(
        capsys, *TINY_ARGS, "--seeds", "0:5", "--store", str(store), "--jsonl")[1].splitlines()]
    assert got == whole[1:3]
