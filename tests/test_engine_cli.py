"""``cartpos train`` with both engines and with ``--seeds``: tiny budgets."""

from __future__ import annotations

import json

import pandas as pd
import pytest

from cartpos.cli.main import main

TINY = ["--samples", "4", "--rounds", "3", "--steps", "15", "--n-train", "120",
        "--no-progress"]


def run_cli(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(["train", *argv])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize("engine", ["fast", "reference"])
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
                    "--engine", e, "--json")[1] for e in ("fast", "reference")]
    assert outs[0] == outs[1]
    default = run_cli(capsys, *TINY, "--seed", "1", "--reward", "R1", "--integrator", "exact",
                      "--json")[1]
    assert default == outs[0]


def test_seeds_json(capsys):
    code, out, _ = run_cli(capsys, *TINY, "--seeds", "0:3", "--json")
    assert code == 0
    rec = json.loads(out)
    for key in ("config", "seeds", "runs", "total_steps", "elapsed_s", "learning_curves",
                "greedy_metrics", "run_total_steps", "n_states", "engine"):
        assert key in rec, key
    assert "seed" not in rec["config"]
    assert rec["seeds"] == [0, 1, 2] and rec["runs"] == 3
    assert len(rec["learning_curves"]) == 3 and len(rec["learning_curves"][0]) == 4
    assert rec["total_steps"] == sum(rec["run_total_steps"])
    assert {"settle_step", "steady_start", "total_reward"} <= set(rec["greedy_metrics"][0])
    # the same runs one at a time, and with the reference engine
    for i, seed in enumerate(rec["seeds"]):
        one = json.loads(run_cli(capsys, *TINY, "--seed", str(seed), "--json")[1])
        assert one["learning_curve"] == rec["learning_curves"][i]
        assert one["greedy"]["metrics"] == rec["greedy_metrics"][i]
    ref = json.loads(run_cli(capsys, *TINY, "--seeds", "0:3", "--engine", "reference",
                             "--json")[1])
    for d in (rec, ref):
        d.pop("elapsed_s")
        d.pop("engine")
    assert ref == rec
    again = json.loads(run_cli(capsys, *TINY, "--seeds", "0:3", "--json")[1])
    again.pop("elapsed_s")
    again.pop("engine")
    assert again == rec


def test_seeds_out_files_identical_twice(tmp_path, capsys):
    outs = []
    for name in ("a", "b"):
        d = tmp_path / name
        code, _, err = run_cli(capsys, *TINY, "--seeds", "2:5", "--out", str(d))
        assert code == 0 and "3 runs" in err
        outs.append({p.name: p.read_bytes() for p in sorted(d.iterdir())})
    assert set(outs[0]) == {"runs.json", "learning_curves.csv", "greedy.csv"}
    assert outs[0] == outs[1]
    curves = pd.read_csv(tmp_path / "a" / "learning_curves.csv")
    assert list(curves.columns) == ["seed", "sample", "average_reward"]
    assert len(curves) == 3 * 4
    greedy = pd.read_csv(tmp_path / "a" / "greedy.csv")
    assert list(greedy.columns) == ["seed", "step", "position", "velocity", "voltage", "reward"]
    assert sorted(set(greedy["seed"])) == [2, 3, 4]


@pytest.mark.parametrize("argv, message", [
    (["--seeds", "5:5"], "0 <= A < B"),
    (["--seeds", "x"], "--seeds must be A:B"),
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
    assert rec["config"]["reward"] == "cartpos.rewards:quadratic" and rec["engine"] == "fast"
    r1 = json.loads(run_cli(capsys, *TINY, "--seeds", "1:3", "--reward", "R1", "--json")[1])
    assert rec["learning_curves"] == r1["learning_curves"]
