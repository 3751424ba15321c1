"""The dense table (binned and integer states) against the hash table, to the byte."""

from __future__ import annotations

from dataclasses import fields

import numpy as np
import pytest

from cartpos.learn.engine import BatchResult, train_batch, train_one
from cartpos.learn.engine import batch as engine_batch
from cartpos.learn.engine import kernels as K
from cartpos.learn.engine.dense import DENSE_TABLE_CELLS, dense_args, dense_cells, integer_positions
from cartpos.learn.qlearning import train_reference
from cartpos.learn.train_config import TrainConfig
from conftest import SMALL_BUDGET

MEDIUM = {"samples": 12, "rounds": 10, "steps": 50, "n_train": 3000}
"""Long enough for runs to visit many cells and leave the track both ways."""

DENSE_CONFIGS = [
    {"integrator": "euler", "state": "bins:0.1", "reward": "sparse"},
    {"integrator": "euler", "state": "bins:0.5", "reward": "quadratic", "x_min": -3.0},
    {"integrator": "semi-implicit", "state": "round:0.1", "reward": "tent"},
    {"integrator": "exact", "state": "round:1", "reward": "sparse", "alpha": -0.5},
    {"integrator": "paper-code", "state": "exact", "reward": "sparse"},
    {"integrator": "paper-code", "state": "exact", "reward": "tent", "dt": 0.1},
    {"integrator": "paper-code", "state": "bins:0.25", "reward": "quadratic", "x0": 3.5},
]
SEEDS = (0, 3, 11)
EVAL = np.array([[-1.0, 10.0], [-0.6, 7.0]])


def _configs() -> list[TrainConfig]:
    return [TrainConfig(**f, **MEDIUM, seed=s) for f in DENSE_CONFIGS for s in SEEDS]


def assert_same_bytes(a: BatchResult, b: BatchResult) -> None:
    for f in fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray):
            assert x.dtype == y.dtype and x.shape == y.shape, f.name
            assert x.tobytes() == y.tobytes(), f.name
    for (q1, k1), (q2, k2) in zip(a.q_tables, b.q_tables, strict=True):
        assert q1.tobytes() == q2.tobytes() and k1.tobytes() == k2.tobytes()


def test_dense_tables_are_known_small_state_spaces():
    base = TrainConfig()  # track [-10, 20] m
    assert dense_cells(base.replace(state="bins:0.1")) == (0, 301)
    assert dense_cells(base.replace(state="bins:0.5", x_min=-3.0)) == (0, 47)
    assert dense_cells(base.replace(state="round:1")) == (-10, 31)
    assert dense_cells(base.replace(state="round:0.1")) == (-100, 301)
    # paper-code, alpha = -1: positions move by dt beta V = 2 V m, integers from x0 = 0
    assert dense_cells(base.replace(integrator="paper-code")) == (-10, 31)
    assert dense_cells(base.replace(integrator="paper-code", x_min=-9.5)) == (-9, 30)
    assert dense_cells(base.replace(integrator="paper-code", state="exact", x0=0.5)) is None
    assert dense_cells(base) is None  # euler, exact floats: the hash table
    assert dense_cells(base.replace(integrator="paper-code", alpha=-0.5)) is None
    assert dense_cells(base.replace(state="bins:0.5,1", observation="position-velocity")) is None
    assert dense_cells(base.replace(state="bins:0.1", on_leave="bootstrap")) is None
    too_many = f"bins:{15 / DENSE_TABLE_CELLS}"  # twice the cells a dense table may have
    assert dense_cells(base.replace(state=too_many)) is None
    assert not integer_positions("paper-code", -1.0, 10.0, 0.1, 0.0, 0.0, (-5.0, 0.5))
    assert integer_positions("paper-code", -1.0, 10.0, 0.1, 0.0, 0.0, (-5.0, 1.0))
    chunk = [base.replace(state="bins:0.1"), base.replace(state="round:1")]
    assert dense_args(chunk).tolist() == [[0, 301], [-10, 31]]
    assert dense_args([*chunk, base]) is None  # a chunk is dense only if every run is


def test_dense_and_hash_tables_give_the_same_bytes():
    configs = _configs()
    kw = {"keep_samples": (1, 12), "eval_carts": EVAL, "return_q": True}
    dense = train_batch(configs, **kw)
    hashed = train_batch(configs, dense=False, **kw)
    assert_same_bytes(dense, hashed)
    assert int(dense.n_states.max()) > 50  # many cells visited: the tables were exercised
    assert dense.greedy_terminated.any() or dense.round_lengths.min() < MEDIUM["steps"]


def test_dense_runs_match_the_reference():
    for f in DENSE_CONFIGS[::3]:
        c = TrainConfig(**f, **SMALL_BUDGET, seed=5)
        assert dense_cells(c) is not None
        fast, ref = train_one(c), train_reference(c)
        assert fast.q.tobytes() == ref.q.tobytes() and fast.keys.tobytes() == ref.keys.tobytes()
        assert fast.round_totals.tobytes() == ref.round_totals.tobytes()
        assert fast.greedy.positions.tobytes() == ref.greedy.positions.tobytes()


def test_dense_variants_match_the_hash_table():
    configs = [TrainConfig(**DENSE_CONFIGS[0], **MEDIUM, seed=s, ties="random", q_init=0.5,
                           reward_of="left", on_cut="terminal", bounds_check="before")
               for s in SEEDS]
    assert dense_args(configs) is not None
    assert_same_bytes(train_batch(configs, return_q=True),
                      train_batch(configs, return_q=True, dense=False))


def test_a_state_without_a_cell_falls_back_to_the_hash_table(monkeypatch):
    configs = [TrainConfig(**DENSE_CONFIGS[0], **MEDIUM, seed=s) for s in SEEDS]
    want = train_batch(configs, return_q=True, dense=False)
    seen = []
    real = K.batch_kernel

    def spy(*args):
        out = real(*args)
        seen.append((args[-1].shape[0] > 0, int(np.count_nonzero(args[31][:, 0] ==
                                                                  K.DENSE_MISS))))
        return out

    # tables of 5 cells: the runs soon step beyond them
    monkeypatch.setattr(engine_batch, "dense_args",
                        lambda chunk: np.array([[0, 5]] * len(chunk), np.int64))
    monkeypatch.setattr(K, "batch_kernel", spy)
    got = train_batch(configs, return_q=True, threads=1)
    assert seen[0] == (True, len(configs)) and seen[-1] == (False, 0)
    assert_same_bytes(got, want)


@pytest.mark.parametrize("threads", [1, 2])
def test_dense_runs_twice_give_the_same_bytes(threads):
    configs = _configs()[:6]
    assert_same_bytes(train_batch(configs, return_q=True, threads=threads),
                      train_batch(configs, return_q=True, threads=threads))
