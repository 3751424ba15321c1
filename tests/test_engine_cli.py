"""``cartpos train`` with both engines and with ``--seeds``: tiny budgets."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from cartpos.cli.main import main
from conftest import TINY_ARGS, TINY_BUDGET, run_train


@pytest.mark.parametrize("engine", ["compiled", "reference"])
def test_single_seed_json_keys_and_bytes(capsys, engine):
    code, out, _ = run_train(capsys, *TINY_ARGS, "--seed", "3", "--engine", engine, "--json")
    assert code == 0
    rec = json.loads(out)
    assert {"config", "learning_curve", "greedy"} <= set(rec)
    assert {"positions", "voltages", "metrics"} <= set(rec["greedy"])
    assert rec["config"]["seed"] == 3
    code2, out2, _ = run_train(capsys, *TINY_ARGS, "--seed", "3", "--engine", engine, "--json")
    assert code2 == 0 and out2 == out


def test_engines_print_the_same_record(capsys):
    outs = [run_train(capsys, *TINY_ARGS, "--seed", "1", "--reward", "R1", "--integrator", "exact",
                    "--engine", e, "--json")[1] for e in ("compiled", "reference")]
    assert outs[0] == outs[1]
    default = run_train(capsys, *TINY_ARGS, "--seed", "1", "--reward", "R1", "--integrator",
                        "exact", "--json")[1]
    assert default == outs[0]


def test_seeds_json_is_a_summary_and_jsonl_the_runs(capsys):
    code, out, _ = run_train(capsys, *TINY_ARGS, "--seeds", "0:8", "--json")
    assert code == 0
    rec = json.loads(out)
    for key in ("config", "seeds", "runs", "total_steps", "train_s", "wall_s", "steps_per_wall_s",
                "metrics", "engine"):
        assert key in rec, key
    assert "seed" not in rec["config"]
    assert rec["seeds"] == {"first": 0, "last": 7, "count": 8} and rec["runs"] == 8
    m = rec["metrics"]["final_average_reward"]
    assert m["runs"] == 8 and m["ci_low"] <= m["median"] <= m["ci_high"]
    assert out.count("\n") < 200  # a summary, not every run
    code, lines, _ = run_train(capsys, *TINY_ARGS, "--seeds", "0:8", "--jsonl")
    runs = [json.loads(line) for line in lines.splitlines()]
    assert [r["seed"] for r in runs] == list(range(8))
    assert rec["total_steps"] == sum(r["total_steps"] for r in runs)
    curves = [r["learning_curve"] for r in runs]
    assert m["median"] == float(np.median([c[-1] for c in curves]))
    # the same runs one at a time, and with the reference engine
    for seed in (0, 5):
        one = json.loads(run_train(capsys, *TINY_ARGS, "--seed", str(seed), "--json")[1])
        assert one["learning_curve"] == runs[seed]["learning_curve"]
        assert one["greedy"]["positions"] == runs[seed]["greedy"]["positions"]
        assert one["greedy"]["metrics"]["steady_start"] == runs[seed]["steady_start"]
    ref = run_train(capsys, *TINY_ARGS, "--seeds", "0:8", "--engine", "reference", "--jsonl")[1]
    assert ref == lines
    assert run_train(capsys, *TINY_ARGS, "--seeds", "0:8", "--jsonl")[1] == lines


def test_seeds_out_files_identical_twice(tmp_path, capsys):
    outs = []
    for name in ("a", "b"):
        d = tmp_path / name
        code, out, _ = run_train(capsys, *TINY_ARGS, "--seeds", "2:5", "--out", str(d))
        assert code == 0 and "3 runs" in out
        outs.append({p.name: p.read_bytes() for p in sorted(d.iterdir())
                     if not p.name.startswith(".") and not p.name.startswith("runs.sqlite")})
        assert (d / "runs.sqlite").is_file()  # the store, beside the output set
    assert set(outs[0]) == {"runs.json", "runs.csv", "learning_curves.csv", "greedy.csv"}
    assert outs[0] == outs[1]
    curves = pd.read_csv(tmp_path / "a" / "learning_curves.csv")
    assert list(curves.columns) == ["seed", "sample", "average_reward"]
    assert len(curves) == 3 * TINY_BUDGET["samples"]  # 3 runs
    greedy = pd.read_csv(tmp_path / "a" / "greedy.csv")
    assert list(greedy.columns) == ["seed", "step", "position", "velocity", "voltage", "reward"]
    assert sorted(set(greedy["seed"])) == [2, 3, 4]
    runs = pd.read_csv(tmp_path / "a" / "runs.csv")
    assert list(runs["seed"]) == [2, 3, 4] and len(runs.columns) == 20
    assert runs["seed"].dtype == np.int64  # integers stay integers, not 2.0


def test_seeds_are_written_chunk_by_chunk_like_one_batch(tmp_path, capsys, monkeypatch):
    import cartpos.cli.train as train_cli

    one = tmp_path / "one"
    assert run_train(capsys, *TINY_ARGS, "--seeds", "0:7", "--out", str(one))[0] == 0
    monkeypatch.setattr(train_cli, "SEEDS_CHUNK", 3)
    chunked = tmp_path / "chunked"
    assert run_train(capsys, *TINY_ARGS, "--seeds", "0:7", "--out", str(chunked))[0] == 0
    for name in train_cli.SEEDS_FILES:
        assert (one / name).read_bytes() == (chunked / name).read_bytes(), name


@pytest.mark.parametrize("argv, message", [
    (["--seeds", "5:5"], "'5:5' is reversed or empty: need A < B"),
    (["--seeds", "x"], "--seeds must be 'A:B' with integers"),
    (["--seeds", "0:2", "--engine", "warp"], "unknown engine 'warp'"),
    (["--seed", "1", "--engine", "fast", "--reward", "cartpos.rewards:nosuch"],
     "module 'cartpos.rewards' has no function 'nosuch'"),
])
def test_cli_errors(capsys, argv, message):
    code, _, err = run_train(capsys, *TINY_ARGS, *argv, "--json")
    assert code == 2
    assert message in err


def test_seed_and_seeds_are_exclusive(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["train", *TINY_ARGS, "--seed", "1", "--seeds", "0:2", "--json"])
    assert exc.value.code == 2
    assert "not allowed with" in capsys.readouterr().err


def test_user_reward_runs_compiled_and_equals_the_builtin(capsys):
    code, out, err = run_train(capsys, *TINY_ARGS, "--seeds", "1:3", "--reward",
                             "cartpos.rewards:quadratic", "--json")
    assert code == 0 and err == ""
    rec = json.loads(out)
    assert rec["config"]["reward"] == "cartpos.rewards:quadratic" and rec["engine"] == "compiled"
    user = run_train(capsys, *TINY_ARGS, "--seeds", "1:3", "--reward", "cartpos.rewards:quadratic",
                   "--jsonl")[1]
    r1 = run_train(capsys, *TINY_ARGS, "--seeds", "1:3", "--reward", "R1", "--jsonl")[1]
    curves = [[json.loads(line)["learning_curve"] for line in text.splitlines()]
              for text in (user, r1)]
    assert len(curves[0]) == 2 and curves[0] == curves[1]


# Known values from the code before --seeds ran through the study runner (cli/train.py's own
# chunk loop over train_batch), so the runner path is checked against the old numbers.
OLD_SEEDS_RUNS_CSV_HEAD = (
    "seed,total_steps,n_states,final_average_reward,converged_after,n_steps,terminated,"
    "settle_step,settle_time_s,settle_step_paper,steady_start,steady_time_s,steady_period,"
    "steady_width,distance_to_target,target_in_range,steady_positions,total_reward,"
    "peak_acceleration,control_effort\n"
    '3,113,16,0,,12,False,,,,0,0,2,10,0,True,"[0.0, 10.0]",30,500,60\n'
    "4,152,16,1.25,,12,False,1,0.20000000000000001,0,1,0.20000000000000001,1,0,0,True,[10.0],"
    "60,250,5\n")
OLD_ARGS = ["--samples", "5", "--rounds", "4", "--steps", "12", "--reward", "sparse",
            "--integrator", "paper-code", "--no-progress"]


def test_seeds_through_the_runner_give_the_old_numbers(tmp_path, capsys):
    d = tmp_path / "old"
    assert main(["train", *OLD_ARGS, "--seeds", "3:9", "--out", str(d)]) == 0
    capsys.readouterr()
    text = (d / "runs.csv").read_text()
    assert text.startswith(OLD_SEEDS_RUNS_CSV_HEAD)
    assert len(text.splitlines()) == 7
    summary = json.loads((d / "runs.json").read_text())
    assert summary["total_steps"] == 756
    assert summary["metrics"]["final_average_reward"]["median"] == 1.25


def test_seeds_resume_from_the_store(tmp_path, capsys):
    d = tmp_path / "a"
    assert main(["train", *TINY_ARGS, "--seeds", "0:3", "--out", str(d)]) == 0
    assert "3 trained now, 0 there before" in capsys.readouterr().out
    assert main(["train", *TINY_ARGS, "--seeds", "0:5", "--out", str(d), "--chunk-size", "2"]) == 0
    assert "2 trained now, 3 there before" in capsys.readouterr().out
    whole = tmp_path / "b"
    assert main(["train", *TINY_ARGS, "--seeds", "0:5", "--out", str(whole)]) == 0
    for name in ("runs.csv", "learning_curves.csv", "greedy.csv", "runs.json"):
        assert (d / name).read_bytes() == (whole / name).read_bytes(), name


def test_seeds_store_and_chunk_size_need_seeds(capsys):
    for extra, word in ((["--store", "x.sqlite"], "--store"), (["--chunk-size", "3"],
                                                               "--chunk-size")):
        code, _, err = run_train(capsys, *TINY_ARGS, "--seed", "1", *extra, "--json")
        assert code == 2 and f"{word} trains the runs of --seeds" in err
    code, _, err = run_train(capsys, *TINY_ARGS, "--seeds", "0:2", "--chunk-size", "0", "--json")
    assert code == 2 and "--chunk-size must be an integer >= 1, got 0" in err


@pytest.mark.slow
def test_seeds_killed_then_rerun_give_the_uninterrupted_files(tmp_path):
    """SIGKILL ``train --seeds`` after some chunks are stored; the rerun finishes them."""
    import os
    import signal
    import subprocess
    import sys
    import time
    from pathlib import Path

    import cartpos
    from cartpos.study.store import count_runs

    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(Path(cartpos.__file__).resolve().parents[1]), os.environ.get("PYTHONPATH", "")])}
    cmd = [sys.executable, "-m", "cartpos.cli.main", "train", "--samples", "100", "--rounds",
           "3", "--steps", "15", "--n-train", "120", "--no-progress", "--seeds", "0:120",
           "--chunk-size", "4"]
    whole = tmp_path / "whole"
    subprocess.run([*cmd, "--out", str(whole)], check=True, env=env, capture_output=True)
    killed = tmp_path / "killed"
    proc = subprocess.Popen([*cmd, "--out", str(killed)], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    t0 = time.monotonic()
    while proc.poll() is None and time.monotonic() - t0 < 120:
        if count_runs(killed / "runs.sqlite") >= 8:
            break
        time.sleep(0.005)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    stored = count_runs(killed / "runs.sqlite")
    assert 8 <= stored < 120  # the kill interrupted the training, after some chunks
    assert not (killed / "runs.csv").exists()  # no half-written output
    res = subprocess.run([*cmd, "--out", str(killed)], check=True, env=env,
                         capture_output=True, text=True)
    assert f"{120 - stored} trained now, {stored} there before" in res.stdout
    for name in ("runs.csv", "learning_curves.csv", "greedy.csv", "runs.json"):
        assert (killed / name).read_bytes() == (whole / name).read_bytes(), name


@pytest.mark.parametrize("cached", [True, False])
def test_auto_trains_one_run_in_the_reference_loop_while_the_engine_is_cold(
        capsys, monkeypatch, cached):
    from cartpos.learn import single_run
    from cartpos.learn.engine import compile as engine_compile

    asked = []
    monkeypatch.setattr(engine_compile, "is_cached", lambda **w: asked.append(w) or cached)
    code, out, err = run_train(capsys, *TINY_ARGS, "--seed", "2", "--reward-expr=-abs(x_next - r)",
                               "--json")
    assert code == 0 and asked == [{"programs": True, "potentials": False, "variants": False}]
    assert ("not in numba's cache yet; this one run goes to the reference loop" in err) \
        is not cached
    compiled = run_train(capsys, *TINY_ARGS, "--seed", "2", "--reward-expr=-abs(x_next - r)",
                         "--json", "--engine", "compiled")[1]
    assert out == compiled  # the same record to the byte, either way
    # --seeds, an explicit engine, or a run over the step bound never take the rule
    for argv in (("--seeds", "0:2"), ("--engine", "compiled")):
        asked.clear()
        assert run_train(capsys, *TINY_ARGS, *argv, "--json")[0] == 0 and asked == []
    from cartpos.learn.train_config import TrainConfig

    big = TrainConfig(samples=1000, rounds=30, steps=50)
    asked.clear()
    assert single_run.skip_cold_compile("auto", "compiled", big) == "compiled" and asked == []
    # the refusal of bad input comes first, the note only before training
    code, _, err = run_train(capsys, *TINY_ARGS, "--out", "/proc/no/such/dir")
    assert code == 2 and "numba's cache" not in err
