"""The study runner's local pipeline: the next chunk trains while the last one is stored."""

import threading

import pytest

from cartpos.errors import ConfigError
from cartpos.study import runner
from cartpos.study.runner import execute_chunk, in_turn, overlaps, plan_chunks
from cartpos.study.spec import study_from_dict
from conftest import TINY_STUDY


def _chunks(size=5):
    return list(plan_chunks(study_from_dict(TINY_STUDY), None, chunk_size=size))


def test_the_next_chunk_trains_while_the_last_is_measured(monkeypatch):
    chunks = _chunks()
    started = {c.index: threading.Event() for c in chunks}
    threads, overlapped = {}, {}
    train, measure = runner.chunk_batch, runner.measure_chunk

    def chunk_batch(chunk, workers=None):
        threads[chunk.index] = threading.current_thread().name
        started[chunk.index].set()
        return train(chunk, workers)

    def measure_chunk(chunk, batch):
        # serially the next chunk cannot start before this one is measured: the wait times out
        nxt = started.get(chunk.index + 1)
        overlapped[chunk.index] = nxt is None or nxt.wait(timeout=30)
        return measure(chunk, batch)

    monkeypatch.setattr(runner, "chunk_batch", chunk_batch)
    monkeypatch.setattr(runner, "measure_chunk", measure_chunk)
    got = [(c.index, [r.values() for r in rows]) for c, rows in in_turn(iter(chunks))]
    assert [i for i, _ in got] == [c.index for c in chunks]
    assert overlapped == {c.index: True for c in chunks}
    assert all(name.startswith("cartpos-train") for name in threads.values())
    monkeypatch.undo()
    for (i, rows), c in zip(got, chunks, strict=True):
        assert rows == [r.values() for r in execute_chunk(c)], f"chunk {i}"


def test_a_failed_chunk_raises_after_those_before_and_no_later_one_starts(monkeypatch):
    chunks = _chunks()
    assert len(chunks) >= 4
    calls = []
    train = runner.chunk_batch

    def chunk_batch(chunk, workers=None):
        calls.append(chunk.index)
        if chunk.index == 2:
            raise ConfigError("chunk 2 fails")
        return train(chunk, workers)

    monkeypatch.setattr(runner, "chunk_batch", chunk_batch)
    yielded = []
    with pytest.raises(ConfigError, match="chunk 2 fails"):
        for chunk, _rows in in_turn(iter(chunks)):
            yielded.append(chunk.index)
    assert yielded == [0, 1] and calls == [0, 1, 2]


def test_chunks_with_user_functions_or_the_reference_loop_run_alone(tmp_path, monkeypatch):
    (tmp_path / "cartpos_in_turn_rewards.py").write_text(
        "def near(x, r):\n    return 1.0 if abs(x - r) < 0.5 else 0.0\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    d = {**TINY_STUDY, "seeds": "0:2", "grid": {"integrator": ["paper-code"]},
         "arm": [{"name": "near", "reward": "cartpos_in_turn_rewards:near"},
                 {"name": "sparse", "reward": "sparse"}]}
    study = study_from_dict(d)
    user, plain = list(plan_chunks(study, None, chunk_size=2))
    assert len(list(plan_chunks(study))) == 1 and not overlaps(next(plan_chunks(study)))
    assert (user.engine, plain.engine) == ("compiled", "compiled")
    assert not overlaps(user) and overlaps(plain)
    forced = list(plan_chunks(study, engine="reference"))
    assert not any(overlaps(c) for c in forced)
    names = []
    monkeypatch.setattr(runner, "execute_chunk",
                        lambda c: names.append(threading.current_thread().name) or [])
    list(in_turn(iter([user])))
    assert names == [threading.current_thread().name]


def test_memory_check_counts_the_chunks_in_flight(monkeypatch, tmp_path):
    from cartpos.infra import resources

    seen = []
    monkeypatch.setattr(resources, "check_memory", lambda need, what, hint: seen.append(need))
    study = study_from_dict({**TINY_STUDY, "seeds": "0:40", "grid": {"integrator": ["euler"]},
                             "arm": [{"name": "R3", "reward": "sparse"}]})
    runner.check_size(study, None, tmp_path / "s.sqlite", chunk_size=8)
    c = study.cells[0].config
    row = runner.row_bytes_estimate(c.samples, c.rounds, c.steps, len(study.eval_carts))
    held = runner.IN_FLIGHT * 8
    assert runner.IN_FLIGHT == 2
    cores = resources.usable_cores()
    assert seen == [resources.train_memory(c, "compiled", runs=held, chunk=held, threads=cores)
                    + held * 4 * row]
