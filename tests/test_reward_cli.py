"""``cartpos train --reward-expr`` / ``--potential``: any expression as written, and the errors."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from functools import partial

import pytest

from cartpos.cli.train import glue_expressions
from conftest import TINY_ARGS, run_train

TINY = [*TINY_ARGS, "--seed", "0"]
train = partial(run_train, budget=TINY)


def _record(capsys, *argv: str) -> dict:
    code, out, err = train(capsys, *argv, "--json")
    assert code == 0, err
    rec = json.loads(out)
    for key in ("engine", "elapsed_s", "steps_per_s"):
        rec.pop(key, None)
    return rec


def test_glue_expressions():
    assert glue_expressions(["--reward-expr", "-x", "--potential", "-v", "--json"]) == \
        ["--reward-expr=-x", "--potential=-v", "--json"]
    assert glue_expressions(["--potential=-v", "--", "--potential", "-x"]) == \
        ["--potential=-v", "--", "--potential", "-x"]
    assert glue_expressions(["--reward-expr"]) == ["--reward-expr"]


def test_reward_expr_starting_with_minus_as_written(capsys):
    a = _record(capsys, "--reward-expr", "-(x_next-r)**2")
    b = _record(capsys, "--reward-expr=-(x_next-r)**2")
    c = _record(capsys, "--reward", "expr:-(x_next - r)**2")
    assert a == b == c
    assert a["config"]["reward"] == "expr:-(x_next - r) ** 2"
    assert _record(capsys, "--reward-expr", "-x_next")["config"]["reward"] == "expr:-x_next"


def test_potential_option_in_both_forms(capsys):
    a = _record(capsys, "--reward", "R3", "--potential", "-abs(x-r)")
    b = _record(capsys, "--reward", "R3", "--potential=-abs(x-r)")
    ref = _record(capsys, "--reward", "R3", "--potential", "-abs(x-r)", "--engine", "reference")
    plain = _record(capsys, "--reward", "R3")
    assert a == b == ref
    assert a["config"]["potential"] == "-abs(x - r)" and "potential" not in plain["config"]
    assert a["config_id"] != plain["config_id"]
    g = a["greedy"]  # the rollout reports the base reward (R3: 0, 1 or 5)
    assert set(g["rewards"]) <= {0.0, 1.0, 5.0}


@pytest.mark.parametrize("argv, message", [
    (["--reward-expr", "gauss(x_next)"], "unknown function 'gauss' (allowed: abs, exp"),
    (["--reward-expr", "exp(x_next, r)"], "exp() takes 1 argument, got 2"),
    (["--reward-expr", "not " * 300 + "x"], "nested too deeply (at most 100 levels)"),
    (["--potential", "-abs(x_next - r)"], "bad potential '-abs(x_next - r)' at column 6"),
    (["--potential", "clip(x)"], "clip() takes 3 arguments, got 1"),
    (["--reward-expr", "log(x_next - 1)"],
     "reward 'expr:log(x_next - 1)' is nan at x=0 m, v=0 m/s, V=2 V -> x_next=0 m, v_next=4 "
     "m/s (training seed 0, sample 1, round 1, step 1)"),
    (["--potential", "sqrt(x - 1)"],
     "potential 'sqrt(x - 1)' is nan at the state before or after the step x=0 m"),
])
def test_errors_are_one_line_exit_2(capsys, tmp_path, argv, message):
    out = tmp_path / "o"
    code, _, err = train(capsys, *argv, "--out", str(out))
    assert code == 2, err
    assert err.count("\n") == 1 and err.startswith("cartpos train: error: ")
    assert message in err
    assert not out.exists() or not any(p.name != ".cartpos" for p in out.iterdir())


def test_no_traceback_from_the_command(tmp_path):
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    for argv in (["--reward-expr", "not " * 490 + "x"], ["--potential", "x +"]):
        proc = subprocess.run([sys.executable, "-m", "cartpos.cli.main", "train", *TINY, *argv,
                               "--json"], capture_output=True, text=True, env=env, timeout=300)
        assert proc.returncode == 2, proc.stderr
        assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr
