"""Store schema 2: each config once, a run's metrics and arrays in one compressed blob."""

from __future__ import annotations

import sqlite3
import zlib

import numpy as np
import pytest

from cartpos.study.store import (
    ARRAYS,
    Row,
    StoreError,
    config_text,
    encode,
    open_reader,
    open_writer,
    pack_data,
    unpack_data,
)


def _row(config_id: str, seed: int, alpha: float = -1.0) -> Row:
    rng = np.random.default_rng(seed)
    arrays = {name: (rng.integers(0, 50, 30) if ARRAYS[name] != "<f8"
                     else rng.standard_normal(int(rng.integers(0, 60)))) for name in ARRAYS}
    metrics = config_text({"final_reward": float(rng.standard_normal()), "n_states": seed,
                           "settle_step": None, "cycle_voltages": [1.0, -1.0]})
    return Row(config_id, seed, config_text({"alpha": alpha, "seed": seed, "steps": 50}),
               metrics, tuple(encode(n, arrays[n]) for n in ARRAYS))


def test_rows_come_back_to_the_bit_with_each_config_stored_once(tmp_path):
    rows = [_row("a" * 16, s) for s in (3, 1, 2)] + [_row("b" * 16, s, 0.5) for s in (0, 7)]
    path = tmp_path / "s.sqlite"
    with open_writer(path, "t") as store:
        store.write_rows(rows[:2])
        store.write_rows(rows[2:])
    reader = open_reader(path)
    try:
        assert reader.dump() == sorted((r.values() for r in rows), key=lambda v: (v[0], v[1]))
        got = list(reader.read("a" * 16, ("config", "metrics", "learning_curve")))
        assert [g[0] for g in got] == [1, 2, 3]
        assert got[0][1] == {"alpha": -1.0, "seed": 1, "steps": 50}
        assert got[2][2]["n_states"] == 3
        want = np.frombuffer(rows[0].arrays[0], "<f8")
        assert np.array_equal(got[2][3], want)
        assert reader.counts() == {"a" * 16: 3, "b" * 16: 2}
        assert reader.done_seeds("b" * 16) == {0, 7} and reader.done_seeds("c" * 16) == set()
    finally:
        reader.close()
    conn = sqlite3.connect(path)
    assert conn.execute("SELECT COUNT(*) FROM cells").fetchone()[0] == 2
    assert [r[1] for r in conn.execute("PRAGMA table_info(runs)")] == ["cell", "seed", "data"]
    conn.close()


def test_a_row_under_another_configs_key_is_refused(tmp_path):
    with open_writer(tmp_path / "s.sqlite", "t") as store:
        store.write_rows([_row("a" * 16, 0)])
        with pytest.raises(StoreError, match=r"seed 4 keyed a{16} has another config"):
            store.write_rows([_row("a" * 16, 4, alpha=-2.0)])
        assert store.done_seeds("a" * 16) == {0}  # the refused chunk left nothing


def test_data_round_trips_and_garbage_is_a_value_error():
    row = _row("a" * 16, 5)
    zdict = row.metrics.encode()
    data = pack_data(row, zdict)
    assert unpack_data(data, zdict) == (row.metrics, row.arrays)
    assert len(data) < len(row.metrics) + sum(map(len, row.arrays))
    with pytest.raises(ValueError, match="not a compressed row"):
        unpack_data(b"\x01\x02", zdict)
    with pytest.raises(ValueError, match="shorter than its header"):
        unpack_data(zlib.compress(b"abc"), b"")
    with pytest.raises(ValueError, match="lengths do not add up"):
        unpack_data(zlib.compress(bytes(40) + b"x"), b"")
    with pytest.raises(ValueError, match="a str, not bytes"):
        unpack_data("abc", zdict)
