import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from cartpos.cli.main import main
from cartpos.errors import ConfigError
from cartpos.infra.locks import BusyError
from cartpos.learn.train_config import TrainConfig
from cartpos.study import spec as spec_mod
from cartpos.study.runner import chunk_configs, execute_chunk, plan_chunks, run_study
from cartpos.study.spec import study_from_dict
from cartpos.study.store import ARRAYS, count_runs, decode, open_reader, open_writer
from conftest import TINY_STUDY, dump_store, study_toml

_toml = study_toml
_dump = dump_store


@pytest.fixture(scope="module")
def tiny_store(tmp_path_factory):
    path = tmp_path_factory.mktemp("s") / "tiny.sqlite"
    res = run_study(study_from_dict(TINY_STUDY), path, progress=False)
    assert res.new == 24 and res.total == 24
    return path


def test_rows_round_trip_exactly(tiny_store):
    from cartpos.learn.engine import train_batch

    study = study_from_dict(TINY_STUDY)
    cell = study.find("R3", integrator="euler")
    r = open_reader(tiny_store)
    (seed, metrics, curve, pos, ev), *_ = list(r.read(
        cell.config_id, ("metrics", "learning_curve", "greedy_positions", "eval_positions"),
        seeds=[4]))
    r.close()
    b = train_batch([cell.run_config(4)], keep_samples=(1,), eval_carts=[[-1.01, 10.0]])
    assert seed == 4
    assert curve.tobytes() == b.learning_curves[0].tobytes()
    assert pos.tobytes() == b.greedy_rollout(0).positions.tobytes()
    assert np.array_equal(ev.reshape(1, -1), b.eval_positions[0], equal_nan=True)
    assert metrics["total_steps"] == int(b.total_steps[0])
    assert metrics["final_reward"] == float(b.learning_curves[0, -1])


def test_rows_do_not_depend_on_chunking_order_or_engine(tiny_store, tmp_path):
    study = study_from_dict(TINY_STUDY)
    chunks = list(plan_chunks(study, None, chunk_size=5))
    assert [len(c) for c in chunks] == [5, 5, 5, 5, 4]
    rows = {}
    for c in reversed(chunks):
        for row in execute_chunk(c):
            rows[(row.config_id, row.seed)] = row.values()
    assert sorted(rows.values()) == _dump(tiny_store)
    # the plain-Python reference loop writes the same bytes
    small = {**TINY_STUDY, "seeds": "0:2", "grid": {"integrator": ["euler"]}}
    ref = tmp_path / "ref.sqlite"
    fast = tmp_path / "fast.sqlite"
    run_study(study_from_dict(small), ref, progress=False, engine="reference")
    run_study(study_from_dict(small), fast, progress=False, chunk_size=1)
    assert _dump(ref) == _dump(fast)


def test_resume_adds_only_missing_seeds_and_arms(tmp_path):
    path = tmp_path / "s.sqlite"
    few = {**TINY_STUDY, "seeds": "0:2"}
    assert run_study(study_from_dict(few), path, progress=False).new == 8
    assert run_study(study_from_dict(few), path, progress=False).new == 0
    assert run_study(study_from_dict({**few, "seeds": "0:3"}), path, progress=False).new == 4
    more = {**few, "seeds": "0:3", "arm": [*TINY_STUDY["arm"], {"name": "R2", "reward": "tent"}]}
    assert run_study(study_from_dict(more), path, progress=False).new == 6
    r = open_reader(path)
    assert sorted(r.counts().values()) == [3] * 6
    r.close()


def test_changed_eval_carts_and_other_study_are_refused(tiny_store, capsys):
    with pytest.raises(ValueError, match="was written with eval_carts"):
        run_study(study_from_dict({**TINY_STUDY, "measure": {"eval_carts": []}}), tiny_store,
                  progress=False)
    with pytest.raises(ValueError, match="was written with study"):
        run_study(study_from_dict({**TINY_STUDY, "name": "other"}), tiny_store, progress=False)


def test_second_writer_is_refused_and_readers_work_meanwhile(tmp_path, monkeypatch, capsys):
    f = tmp_path / "tiny.toml"
    f.write_text(_toml({**TINY_STUDY, "seeds": "0:2"}))
    store = tmp_path / "s.sqlite"
    monkeypatch.chdir(tmp_path)
    assert main(["study", "run", str(f), "--store", str(store), "--no-progress"]) == 0
    capsys.readouterr()
    with open_writer(store, "tiny"):
        assert main(["study", "run", str(f), "--store", str(store), "--seeds", "0:3",
                     "--no-progress"]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "in use by another cartpos process" in err
        with pytest.raises(BusyError):
            with open_writer(store, "tiny"):
                pass
        assert main(["study", "status", str(f), "--store", str(store)]) == 0
        out = capsys.readouterr().out
        assert "8 of 8 runs done, 0 missing" in out and "R3 · euler" in out
    assert len(_dump(store)) == 8


def test_user_reward_runs_in_the_reference_loop(tmp_path, monkeypatch):
    # a global dict: numba cannot compile it, so the chunk falls back to the reference loop
    (tmp_path / "cartpos_study_test_rewards.py").write_text(
        "BONUS = {'near': 1.0}\n\n\ndef near(x, r):\n"
        "    return BONUS['near'] if abs(x - r) < 0.5 else 0.0\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    d = {**TINY_STUDY, "seeds": "0:2", "grid": {"integrator": ["paper-code"]},
         "arm": [{"name": "near", "reward": "cartpos_study_test_rewards:near"}]}
    study = study_from_dict(d)
    chunks = list(plan_chunks(study))
    assert [c.engine for c in chunks] == ["reference"]
    rows = execute_chunk(chunks[0])
    from cartpos.learn.qlearning import train_reference

    ref = train_reference(study.cells[0].run_config(1))
    curve = decode("learning_curve", rows[1].arrays[list(ARRAYS).index("learning_curve")])
    assert curve.tobytes() == ref.learning_curve.tobytes()


def test_progress_shows_the_engine_stage_before_the_bar(tmp_path, monkeypatch, capsys):
    f = tmp_path / "tiny.toml"
    f.write_text(_toml({**TINY_STUDY, "seeds": "0:2"}))
    monkeypatch.chdir(tmp_path)
    assert main(["study", "run", str(f)]) == 0
    err = capsys.readouterr().err
    stage = err.index("loading the training engine")
    assert "engine ready in" in err and stage < err.index("training:")
    assert "8/8 runs" in err
    assert (tmp_path / "results" / "tiny.sqlite").exists()


@pytest.mark.slow
def test_sigkill_at_any_moment_loses_nothing_committed(tmp_path):
    """Kill ``cartpos study run`` with SIGKILL at several moments, rerun, compare to the bit."""
    d = {**TINY_STUDY, "seeds": "0:100", "chunk_size": 6, "base": {"samples": 100}}
    f = tmp_path / "kill.toml"
    f.write_text(_toml(d))
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(Path(spec_mod.__file__).resolve().parents[2]), os.environ.get("PYTHONPATH", "")])}
    cmd = [sys.executable, "-m", "cartpos.cli.main", "study", "run", str(f), "--no-progress"]
    whole = tmp_path / "whole.sqlite"
    subprocess.run([*cmd, "--store", str(whole)], check=True, env=env, capture_output=True)
    expected = _dump(whole)
    assert len(expected) == 400

    store = tmp_path / "killed.sqlite"
    seen: set = set()
    # moments: during start-up (no row yet), then after a growing number of stored runs
    for threshold in (None, 1, 200):
        proc = subprocess.Popen([*cmd, "--store", str(store)], env=env,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        t0 = time.monotonic()
        while proc.poll() is None and time.monotonic() - t0 < 60:
            if threshold is None and time.monotonic() - t0 > 0.3:
                break
            if threshold is not None and count_runs(store) >= threshold:
                break
            time.sleep(0.005)
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        if not store.exists():
            continue
        rows = _dump(store)  # integrity_check passes after every kill
        keys = [(r[0], r[1]) for r in rows]
        assert len(keys) == len(set(keys))  # no duplicate
        assert seen <= set(keys)  # nothing committed is ever lost
        assert all(r in expected for r in rows)  # every stored run is final, to the bit
        seen = set(keys)
    assert len(seen) < 400  # the kills did interrupt the study
    subprocess.run([*cmd, "--store", str(store)], check=True, env=env, capture_output=True)
    assert _dump(store) == expected


@pytest.mark.slow  # over a CPU-second of its own (DEVELOPERS.md, the quick loop)
def test_local_worker_processes_write_the_same_store(tmp_path):
    from cartpos.study.runner import LocalBackend

    study = study_from_dict(TINY_STUDY)
    one = tmp_path / "one.sqlite"
    two = tmp_path / "two.sqlite"
    run_study(study, one, chunk_size=5, progress=False)
    res = run_study(study, two, backend=LocalBackend(workers=2), chunk_size=5, progress=False)
    assert res.new == study.n_runs and _dump(two) == _dump(one)
    with pytest.raises(ValueError, match="workers must be an integer >= 1, got 0"):
        LocalBackend(workers=0)


def test_chunk_configs_are_from_dict_of_each_record_however_the_seeds_run():
    base = TrainConfig(reward="sparse", integrator="euler", state="bins:0.1", samples=2)
    other = base.replace(lr=0.5)
    records = [base.replace(seed=s).to_dict() for s in (3, 0, 7)] + \
        [other.replace(seed=1).to_dict(), base.replace(seed=2).to_dict()]
    got = chunk_configs(records)
    assert got == [TrainConfig.from_dict(r) for r in records]
    assert [c.seed for c in got] == [3, 0, 7, 1, 2] and got[3].lr == 0.5
    assert [c.record_id() for c in got] == [TrainConfig.from_dict(r).record_id() for r in records]


@pytest.mark.parametrize("seed", [-1, 1.5, True, "3"])
def test_with_seed_checks_the_seed_as_the_constructor_does(seed):
    base = TrainConfig(samples=2)
    with pytest.raises(ConfigError, match="seed"):
        TrainConfig(samples=2, seed=seed)
    with pytest.raises(ConfigError, match="seed"):
        base.with_seed(seed)
    with pytest.raises(ConfigError, match="seed"):
        chunk_configs([base.to_dict(), {**base.to_dict(), "seed": seed}])
