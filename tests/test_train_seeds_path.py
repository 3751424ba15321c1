"""``train --seeds``' own path: runs.csv without pandas, the stored metrics, a lean start-up."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from cartpos.analysis.metrics import TRAJECTORY_KEYS, trajectory_metrics
from cartpos.cli.train import RUNS_COLUMNS, SEEDS_FILES, runs_csv_text
from cartpos.infra.io import csv_text
from cartpos.study.runner import ChunkPace
from conftest import TINY_ARGS, run_train


def _pandas_frame(rows):
    """The frame runs.csv was written from before it needed no pandas (the oracle)."""
    pd = pytest.importorskip("pandas")
    ints = ("seed", "total_steps", "n_states", "converged_after", "n_steps", "settle_step",
            "settle_step_paper", "steady_start", "steady_period")
    data = {}
    for col in RUNS_COLUMNS:
        values = [r[col] for r in rows]
        if col == "steady_positions":
            data[col] = pd.Series([None if v is None else json.dumps(v) for v in values],
                                  dtype="object")
        elif col in ints:
            data[col] = pd.array(values, dtype="Int64")
        elif col in ("terminated", "target_in_range"):
            data[col] = pd.array(values, dtype="boolean")
        else:
            data[col] = pd.array([np.nan if v is None else v for v in values],
                                 dtype="float64")
    return pd.DataFrame(data)


def _row(seed, xs, **extra):
    m = trajectory_metrics(np.asarray(xs, float), 10.0, 0.2, voltages=np.ones(len(xs) - 1),
                           velocities=np.linspace(0, 1.3, len(xs)),
                           rewards=np.full(len(xs) - 1, 0.1))
    return {"seed": seed, "total_steps": 3000 + seed, "n_states": 17,
            "final_average_reward": 1 / 3, "converged_after": extra.get("conv"), **m}


def test_runs_csv_text_is_the_bytes_of_the_pandas_frame():
    rows = [_row(0, [0, 5, 9.7, 10.3, 9.7, 10.3, 9.7, 10.3], conv=4),  # a steady 2-cycle
            _row(1, [0, 3, 6, 25.0]),  # leaves: no settling, no steady state
            _row(2, [0, 10.0, 10.0, 10.0, 10.0], conv=0)]
    assert rows[0]["steady_positions"] is not None and rows[1]["steady_start"] is None
    text = runs_csv_text(rows)
    assert text == csv_text(_pandas_frame(rows))
    assert '"[9.7, 10.3]"' in text  # a list of positions is one quoted cell
    assert runs_csv_text(rows[1:], header=False) == csv_text(_pandas_frame(rows[1:]),
                                                             header=False)


def test_trajectory_keys_are_trajectory_metrics_order():
    assert tuple(trajectory_metrics([0.0, 1.0], 10.0, 0.2)) == TRAJECTORY_KEYS


HEAVY = ("pandas", "gymnasium", "scipy.stats", "matplotlib")


@pytest.mark.slow
def test_train_seeds_imports_no_pandas_gymnasium_scipy_stats_or_matplotlib(tmp_path):
    probe = (
        "import sys\n"
        "from cartpos.cli.main import main\n"
        "sys.argv = ['cartpos', 'train', '--seeds', '0:20', '--samples', '2', '--rounds', '3',"
        f" '--no-progress', '--out', {str(tmp_path / 'out')!r}]\n"
        "rc = main()\n"
        f"print([m for m in {HEAVY!r} if m in sys.modules])\n"
        "raise SystemExit(rc)\n"
    )
    proc = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip().splitlines()[-1] == "[]"


def test_chunk_pace_fits_the_measured_cost_per_run_into_its_seconds():
    pace = ChunkPace(seconds=2.0, first=100, low=10, high=500)
    assert pace.size() == 100  # nothing measured yet
    pace.record(100, 0.5)  # 5 ms a run: 400 runs in 2 s
    assert pace.size() == 400
    pace.record(400, 8.5)  # 9 s for 500 runs: 18 ms a run, 111 runs in 2 s
    assert pace.size() == 111
    pace.record(10, 100.0)
    assert pace.size() == 10  # slow runs: never below low
    fast = ChunkPace(seconds=2.0, first=100, low=10, high=500)
    fast.record(100, 0.001)
    assert fast.size() == 500  # never above high


def test_auto_chunks_give_the_files_of_fixed_chunks(tmp_path, capsys, monkeypatch):
    import cartpos.study.runner as runner

    outs = {}
    for name, extra in (("fixed", ["--chunk-size", "3"]), ("auto", [])):
        outs[name] = tmp_path / name
        argv = [*TINY_ARGS, "--seeds", "0:9", "--out", str(outs[name]), *extra]
        if name == "auto":  # a pace that changes the chunk size from chunk to chunk
            monkeypatch.setattr(runner, "ChunkPace", lambda: ChunkPace(0.0, 2, 1, 4))
        assert run_train(capsys, *argv)[0] == 0
    for f in SEEDS_FILES:
        assert (outs["fixed"] / f).read_bytes() == (outs["auto"] / f).read_bytes(), f


def test_files_are_written_while_later_chunks_train(tmp_path, capsys, monkeypatch):
    import cartpos.cli.train as train_cli
    import cartpos.study.runner as runner

    events = []
    batch, write = runner.chunk_batch, train_cli.SeedsWriter._write
    monkeypatch.setattr(runner, "chunk_batch",
                        lambda chunk, workers=None: events.append(("train", chunk.index))
                        or batch(chunk, workers))
    monkeypatch.setattr(train_cli.SeedsWriter, "_write",
                        lambda self, lo, part: events.append(("write", lo, lo + len(part)))
                        or write(self, lo, part))
    out = tmp_path / "o"
    assert run_train(capsys, *TINY_ARGS, "--seeds", "0:12", "--chunk-size", "4",
                     "--out", str(out))[0] == 0
    trains = [e for e in events if e[0] == "train"]
    assert trains == [("train", 0), ("train", 1), ("train", 2)]
    # seeds 0..3 are in the files before the third chunk trains, 4..7 before the run ends
    assert events.index(("write", 0, 4)) < events.index(("train", 2))
    assert [e for e in events if e[0] == "write"] == [("write", 0, 4), ("write", 4, 8),
                                                      ("write", 8, 12)]
    assert len((out / "runs.csv").read_text().splitlines()) == 13


def test_resumed_and_out_of_order_stores_give_the_files_of_a_fresh_run(tmp_path, capsys):
    from types import SimpleNamespace

    import cartpos.cli.train as train_cli
    from cartpos.learn.train_config import TrainConfig
    from cartpos.study.results import StudyResults
    from cartpos.study.spec import config_study

    fresh, resumed = tmp_path / "fresh", tmp_path / "resumed"
    base = [*TINY_ARGS, "--chunk-size", "4"]
    assert run_train(capsys, *base, "--seeds", "0:12", "--out", str(fresh))[0] == 0
    store = tmp_path / "s.sqlite"
    assert run_train(capsys, *base, "--seeds", "4:9", "--store", str(store))[0] == 0
    assert run_train(capsys, *base, "--seeds", "0:12", "--store", str(store),
                     "--out", str(resumed))[0] == 0
    for f in SEEDS_FILES[1:]:
        assert (fresh / f).read_bytes() == (resumed / f).read_bytes(), f
    # chunks committed out of seed order (a Ray cluster): nothing is written past a gap
    config = TrainConfig.from_dict(json.loads((fresh / "runs.json").read_text())["config"])
    seeds = range(12)
    study = config_study(train_cli.SEEDS_STUDY, config, seeds)
    late = tmp_path / "late.sqlite"
    files = {name: _Sink() for name in SEEDS_FILES[1:4]}
    table = {"total_steps": np.full(12, np.nan)}
    w = train_cli.SeedsWriter(SimpleNamespace(jsonl=False), config, study.cells[0].config_id,
                              StudyResults(study, late), table, files)
    written = []
    for part in ("8:12", "4:8", "0:4"):
        assert run_train(capsys, *base, "--seeds", part, "--store", str(late))[0] == 0
        w.stored()
        written.append(w.written)
    w.finish()
    assert written == [0, 0, 12]
    for name, sink in files.items():
        assert bytes(sink.data) == (fresh / name).read_bytes(), name
    summary = json.loads((fresh / "runs.json").read_text())
    assert table["total_steps"].sum() == summary["total_steps"]


class _Sink:
    def __init__(self):
        self.data = bytearray()

    def write(self, b):
        self.data += b
