"""``cartpos train`` with both engines and with ``--seeds``: tiny budgets."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from cartpos.cli.main import main
from conftest import TINY_ARGS, TINY_BUDGET, run_main

TINY = TINY_ARGS


def run_cli(capsys, *argv: str) -> tuple[int, str, str]:
    return run_main(capsys, "train", *argv)


@pytest.mark.parametrize("engine", ["compiled", "reference"])
def test_single_seed_json_keys_and_bytes(capsys, engine):
    code, out, _ = run_cli(capsys, *TINY, "--seed", "3", "--engine", engine, "--json")
    assert code == 0
    rec = json.loads(out)
    assert {"config", "learning_curve", "greedy"} <= set(rec)
    assert {"positions", "voltages", "metrics"} <= set(rec["greedy"])
    assert rec["config"]["seed"] == 3
    code2, out2, _ = run_cli(capsys, *TINY, "--seed", "3", "--engine", engine, "--json")
    assert code2 == 0 and out2 == out


def test_engines_print_the_same_record(capsys):
    outs = [run_cli(capsys, *TINY, "--seed", "1", "--reward", "R1", "--integrator", "exact",
                    "--engine", e, "--json")[1] for e in ("compiled", "reference")]
    assert outs[0] == outs[1]
    default = run_cli(capsys, *TINY, "--seed", "1", "--reward", "R1", "--integrator", "exact",
                      "--json")[1]
    assert default == outs[0]


def test_seeds_json_is_a_summary_and_jsonl_the_runs(capsys):
    code, out, _ = run_cli(capsys, *TINY, "--seeds", "0:8", "--json")
    assert code == 0
    rec = json.loads(out)
    for key in ("config", "seeds", "runs", "total_steps", "elapsed_s", "steps_per_s",
                "metrics", "engine"):
        assert key in rec, key
    assert "seed" not in rec["config"]
    assert rec["seeds"] == {"first": 0, "last": 7, "count": 8} and rec["runs"] == 8
    m = rec["metrics"]["final_average_reward"]
    assert m["runs"] == 8 and m["ci_low"] <= m["median"] <= m["ci_high"]
    assert out.count("\n") < 200  # a summary, not every run
    code, lines, _ = run_cli(capsys, *TINY, "--seeds", "0:8", "--jsonl")
    runs = [json.loads(line) for line in lines.splitlines()]
    assert [r["seed"] for r in runs] == list(range(8))
    assert rec["total_steps"] == sum(r["total_steps"] for r in runs)
    curves = [r["learning_curve"] for r in runs]
    assert m["median"] == float(np.median([c[-1] for c in curves]))
    # the same runs one at a time, and with the reference engine
    for seed in (0, 5):
        one = json.loads(run_cli(capsys, *TINY, "--seed", str(seed), "--json")[1])
        assert one["learning_curve"] == runs[seed]["learning_curve"]
        assert one["greedy"]["positions"] == runs[seed]["greedy"]["positions"]
        assert one["greedy"]["metrics"]["steady_start"] == runs[seed]["steady_start"]
    ref = run_cli(capsys, *TINY, "--seeds", "0:8", "--engine", "reference", "--jsonl")[1]
    assert ref == lines
    assert run_cli(capsys, *TINY, "--seeds", "0:8", "--jsonl")[1] == lines


def test_seeds_out_files_identical_twice(tmp_path, capsys):
    outs = []
    for name in ("a", "b"):
        d = tmp_path / name
        code, out, _ = run_cli(capsys, *TINY, "--seeds", "2:5", "--out", str(d))
        assert code == 0 and "3 runs" in out
        outs.append({p.name: p.read_bytes() for p in sorted(d.iterdir())
                     if not p.name.startswith(".")})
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
    assert run_cli(capsys, *TINY, "--seeds", "0:7", "--out", str(one))[0] == 0
    monkeypatch.setattr(train_cli, "SEEDS_CHUNK", 3)
    chunked = tmp_path / "chunked"
    assert run_cli(capsys, *TINY, "--seeds", "0:7", "--out", str(chunked))[0] == 0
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
    code, _, err = run_cli(capsys, *TINY, *argv, "--json")
    assert code == 2
    assert message in err


def test_seed_and_seeds_are_exclusive(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["train", *TINY, "--seed", "1", "--seeds", "0:2", "--json"])
    assert exc.value.code == 2
    assert "not allowed with" in capsys.readouterr().err


def test_user_reward_runs_compiled_and_equals_the_builtin(capsys):
    code, out, err = run_cli(capsys, *TINY, "--seeds", "1:3", "--reward",
                             "cartpos.rewards:quadratic", "--json")
    assert code == 0 and err == ""
    rec = json.loads(out)
    assert rec["config"]["reward"] == "cartpos.rewards:quadratic" and rec["engine"] == "compiled"
    user = run_cli(capsys, *TINY, "--seeds", "1:3", "--reward", "cartpos.rewards:quadratic",
                   "--jsonl")[1]
    r1 = run_cli(capsys, *TINY, "--seeds", "1:3", "--reward", "R1", "--jsonl")[1]
    curves = [[json.loads(line)["learning_curve"] for line in text.splitlines()]
              for text in (user, r1)]
    assert len(curves[0]) == 2 and curves[0] == curves[1]
