"""User rewards (module:function) and expressions in both engines, and the CLI around them."""

from __future__ import annotations

import json
import re
import sys
import textwrap
from functools import partial

import numpy as np
import pytest

from cartpos.cli.main import main
from cartpos.errors import ConfigError, RewardError, UnknownNameError
from cartpos.learn.engine import compiled_reward, train_batch, train_one
from cartpos.learn.engine import user_cfunc as engine_user
from cartpos.learn.engine.batch import check_engine_config
from cartpos.learn.qlearning import train_reference
from cartpos.learn.train_config import TrainConfig
from cartpos.rewards import register_reward, transition_reward
from cartpos.rewards.user import arity
from conftest import SMALL_BUDGET, TINY_ARGS, run_train

EXPR = "expr:-(x_next - r)**2 - 0.1*V**2 - (1 if abs(v_next) > 30 else 0)"
SOURCE = '''
import math

TABLE = {"scale": 1.0}


def effort(x, v, V, x_next, v_next, r, dt):
    """The same operations as EXPR, written by hand."""
    d = x_next - r
    return -(d * d) - 0.1 * (V * V) - (1.0 if abs(v_next) > 30 else 0.0)


def quad(x, r):
    d = x - r
    return -(d * d)


def quad_uncompilable(x, r):
    d = x - r
    return -(d * d) * TABLE["scale"]  # a global dict: numba cannot type it


def raises_far(x, r):
    if x > 12:
        raise ValueError("boom")
    return 0.0


def returns_str(x, r):
    return "abc"


def returns_none(x, r):
    return None


def returns_list(x, r):
    return [x]


def exits(x, r):
    raise SystemExit(7)


def nan_far(x, r):
    return math.nan if x > 14 else 0.0


def three(a, b, c):
    return 0.0
'''


@pytest.fixture(scope="module", autouse=True)
def user_module(tmp_path_factory):
    folder = tmp_path_factory.mktemp("user_rewards")
    (folder / "cp_user_rewards.py").write_text(textwrap.dedent(SOURCE))
    (folder / "cp_broken_module.py").write_text("x = 1 / 0\n")
    (folder / "cp_exit_module.py").write_text("raise SystemExit(7)\n")
    sys.path.insert(0, str(folder))
    yield folder
    sys.path.remove(str(folder))
    for name in ("cp_user_rewards", "cp_broken_module", "cp_exit_module"):
        sys.modules.pop(name, None)


def assert_same_run(a, b) -> None:
    for name in ("learning_curve", "round_totals", "round_lengths", "q", "keys"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    for name in ("positions", "velocities", "voltages"):
        assert np.array_equal(getattr(a, name), getattr(b, name), equal_nan=True), name
    for name in ("positions", "velocities", "voltages", "rewards"):
        assert np.array_equal(getattr(a.greedy, name), getattr(b.greedy, name)), name
    assert a.total_steps == b.total_steps


@pytest.mark.parametrize("integrator", ["paper-code", "exact"])
def test_expression_and_function_bit_identical_in_both_engines(integrator):
    runs = [f(TrainConfig(reward=spec, integrator=integrator, seed=4, **SMALL_BUDGET))
            for spec in (EXPR, "cp_user_rewards:effort")
            for f in (train_one, train_reference)]
    assert runs[0].q.shape[0] > 1
    for other in runs[1:]:
        assert_same_run(runs[0], other)
    assert len(set(runs[0].round_totals.tolist())) > 3  # the reward does vary


def test_position_only_function_equals_the_builtin_in_both_engines():
    ref = train_reference(TrainConfig(reward="R1", seed=2, **SMALL_BUDGET))
    for spec in ("cp_user_rewards:quad", "expr:-(x_next - r)**2"):
        c = TrainConfig(reward=spec, seed=2, **SMALL_BUDGET)
        assert_same_run(train_one(c), ref)
        assert_same_run(train_reference(c), ref)


def test_batch_mixes_every_kind_of_reward(capsys, monkeypatch):
    monkeypatch.setattr(engine_user, "_NOTED", set())
    specs = ["R1", EXPR, "cp_user_rewards:effort", "cp_user_rewards:quad_uncompilable",
             "tent", "cp_user_rewards:quad"]
    configs = [TrainConfig(reward=s, seed=k, **SMALL_BUDGET) for k in range(2) for s in specs]
    carts = [[-1.0, 10.0], [-1.01, 10.0]]
    b = train_batch(configs, keep_samples=(2,), eval_carts=carts, return_q=True, chunk_size=3)
    err = capsys.readouterr().err
    assert err.count("cannot run in the compiled engine") == 1  # one line, for one reward
    assert "'cp_user_rewards:quad_uncompilable'" in err
    for i, c in enumerate(configs):
        ref = train_reference(c)
        assert np.array_equal(b.round_totals[i], ref.round_totals)
        assert np.array_equal(b.kept_positions[i, 0], ref.positions[ref.sample_rounds(2)],
                              equal_nan=True)
        assert np.array_equal(b.q_tables[i][0], ref.q)
        g = b.greedy_rollout(i)
        assert np.array_equal(g.rewards, ref.greedy.rewards)
        assert np.array_equal(b.eval_rollout(i, 0).positions, g.positions)
    # the uncompilable runs equal the compiled quad runs, which equal R1
    for k in range(2):
        row = k * len(specs)
        assert np.array_equal(b.round_totals[row + 3], b.round_totals[row])
        assert np.array_equal(b.eval_positions[row + 3], b.eval_positions[row + 5],
                              equal_nan=True)


def test_compiled_reward_reports_why_not():
    cf, why = compiled_reward("cp_user_rewards:quad_uncompilable")
    assert cf is None and "TypingError" in why and "\n" not in why
    with pytest.raises(ConfigError, match=r"reward 'cp_user_rewards:quad_uncompilable' cannot "
                                          r"run in the compiled engine .*needs engine "
                                          r"'reference'"):
        check_engine_config(TrainConfig(reward="cp_user_rewards:quad_uncompilable"))
    assert check_engine_config(TrainConfig(reward="cp_user_rewards:effort")).ufn is not None
    cf, why = compiled_reward("cp_user_rewards:effort")
    assert cf is not None and why == ""
    assert cf(0.0, 0.0, 1.0, 8.0, 0.0, 10.0, 0.2) == -4.1


def test_signature_is_recognised_by_arity():
    assert arity(lambda x, r: 0.0, "f") == 2
    assert arity(lambda x, r, scale=1.0: 0.0, "f") == 2
    assert arity(lambda x, v, V, xn, vn, r, dt: 0.0, "f") == 7
    assert arity(lambda *args: 0.0, "f") == 7
    with pytest.raises(RewardError, match=r"'f' has the signature \(a, b, c\); a reward takes 2"):
        arity(lambda a, b, c: 0.0, "f")
    with pytest.raises(RewardError, match="required keyword-only"):
        arity(lambda x, r, *, k: 0.0, "f")
    register_reward("cp_test_effort", lambda x, v, V, xn, vn, r, dt: -V * V)
    assert transition_reward("cp_test_effort")(0, 0, 3.0, 0, 0, 0, 0) == -9.0


# ---------------------------------------------------------------------- the CLI
train = partial(run_train, budget=TINY_ARGS)


@pytest.mark.parametrize("reward, message", [
    ("cp_user_rewards:raises_far", r"reward 'cp_user_rewards:raises_far' raised ValueError: "
     r"boom \(.*cp_user_rewards.py:\d+\) at x=\S+ m, v=\S+ m/s, V=\S+ V -> x_next=\S+ m, "
     r"v_next=\S+ m/s \(training seed 0, sample \d+, round \d+, step \d+\)"),
    ("cp_user_rewards:returns_str", r"returned str 'abc', not a number, at x=0 m, v=0 m/s, "
     r"V=-5 V -> x_next=-10 m, v_next=-50 m/s \(a trial call before training"),
    ("cp_user_rewards:returns_none", r"returned None, not a number"),
    ("cp_user_rewards:returns_list", r"returned list \[-10.0\], not a number"),
    ("cp_user_rewards:exits", r"raised SystemExit: 7 \(.*cp_user_rewards.py:\d+\)"),
    ("cp_user_rewards:nan_far", r"reward 'cp_user_rewards:nan_far' is nan at .* \(training "
     r"seed 0, sample \d+, round \d+, step \d+\); a reward must be a finite number"),
    ("cp_user_rewards:three", r"has the signature \(a, b, c\)"),
    ("cp_user_rewards:nosuch", r"module 'cp_user_rewards' has no function 'nosuch'"),
    ("cp_no_such_module:f", r"cannot import module 'cp_no_such_module'"),
    ("cp_broken_module:f", r"importing module 'cp_broken_module' failed: ZeroDivisionError: "
     r"division by zero \(.*cp_broken_module.py:1\)"),
    ("cp_exit_module:f", r"importing module 'cp_exit_module' failed: SystemExit: 7"),
    (":", r"bad reward ':': a user reward is 'module:function'"),
    ("a b:c", r"bad reward 'a b:c'"),
])
@pytest.mark.parametrize("engine", [[], ["--engine", "reference"]])
def test_user_reward_failures_are_one_line_exit_2(capsys, tmp_path, reward, message, engine):
    out = tmp_path / "out"
    # the messages quote the trial step from rest at 0 with V = -5 under paper-code
    code, stdout, err = train(capsys, "--reward", reward, "--seed", "0", *engine,
                                "--integrator", "paper-code", "--out", str(out))
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("cartpos train: error: ")
    assert re.search(message, lines[0]), lines[0]
    assert stdout == ""
    assert not out.exists() or not any(out.iterdir())  # nothing written


def test_failures_read_the_same_in_both_engines(capsys):
    msgs = []
    for engine in ("compiled", "reference"):
        for reward in ("cp_user_rewards:raises_far", "cp_user_rewards:nan_far"):
            code, _, err = train(capsys, "--reward", reward, "--seeds", "0:3", "--engine",
                                   engine, "--json")
            assert code == 2
            msgs.append(err)
    assert msgs[:2] == msgs[2:]


def test_uncompilable_reward_falls_back_with_one_line(capsys, monkeypatch):
    monkeypatch.setattr(engine_user, "_NOTED", set())  # said once per process: reset it
    code, out, err = train(capsys, "--reward", "cp_user_rewards:quad_uncompilable",
                             "--seeds", "0:2", "--json")
    assert code == 0
    assert err.count("\n") == 1 and "cannot run in the compiled engine (numba: TypingError" \
        in err and "training it with the reference engine" in err
    rec = json.loads(out)
    assert rec["engine"] == "reference"
    runs = [train(capsys, "--reward", reward, "--seeds", "0:2", "--jsonl")[1]
            for reward in ("cp_user_rewards:quad_uncompilable", "R1")]
    curves = [[json.loads(ln)["learning_curve"] for ln in text.splitlines()] for text in runs]
    assert len(curves[0]) == 2 and curves[0] == curves[1]
    code, _, err = train(capsys, "--reward", "cp_user_rewards:quad_uncompilable",
                           "--engine", "fast", "--seed", "0", "--json")  # fast: the old word
    assert code == 2 and "--engine compiled: reward 'cp_user_rewards:quad_uncompilable' cannot " \
        "run in the compiled engine" in err and err.count("\n") == 1


@pytest.mark.parametrize("seeds", [["--seed", "3"], ["--seeds", "1:4"]])
def test_reward_expr_option_works_like_reward(capsys, seeds):
    text = "-(x_next - r)**2"
    fmt = "--json" if seeds[0] == "--seed" else "--jsonl"  # --seeds: one record per run

    def records(*argv):
        out = train(capsys, *argv, *seeds, fmt)[1]
        recs = [json.loads(out)] if fmt == "--json" else [json.loads(ln) for ln in out.splitlines()]
        for d in recs:  # records of one run say which engine ran and how long it took
            for key in ("engine", "elapsed_s", "steps_per_s"):
                d.pop(key, None)
        return recs

    a = records("--reward-expr", text)
    b = records("--reward", "expr:" + text, "--engine", "reference")
    r1 = records("--reward", "R1")
    assert a == b and len(a) == (1 if fmt == "--json" else 3)
    if fmt == "--json":
        assert a[0]["config"]["reward"] == "expr:-(x_next - r) ** 2"
    assert [d["learning_curve"] for d in a] == [d["learning_curve"] for d in r1]  # R1 to the bit


def test_reward_expr_errors_and_exclusivity(capsys, tmp_path):
    code, _, err = train(capsys, "--reward-expr", "x_next - foo", "--seed", "0", "--out",
                           str(tmp_path / "o"))
    assert code == 2 and err.count("\n") == 1
    assert "bad reward expression 'x_next - foo' at column 10 ('foo'): unknown name" in err
    assert not (tmp_path / "o").exists()
    with pytest.raises(SystemExit) as exc:
        main(["train", *TINY_ARGS, "--reward", "R1", "--reward-expr", "x", "--json"])
    assert exc.value.code == 2
    assert "not allowed with argument" in capsys.readouterr().err


def test_unknown_names_stay_unknown():
    with pytest.raises(UnknownNameError, match="unknown reward 'R4'"):
        TrainConfig(reward="R4")


def test_reward_expr_starting_with_minus(capsys):
    code, out, err = train(capsys, "--reward-expr=-abs(x_next-r)", "--seed", "0", "--json")
    assert code == 0, err
    rec = json.loads(out)
    assert rec["config"]["reward"] == "expr:-abs(x_next - r)"
    g = rec["greedy"]
    assert g["rewards"] == [-abs(x - 10.0) for x in g["positions"][1:]]


def test_environment_scores_an_expression_on_the_transition():
    from cartpos.envs.env import CartPositionEnv

    env = CartPositionEnv(reward="expr:-(x_next - r)**2 - 0.1*V**2", integrator="paper-code")
    env.reset(seed=0)
    _, reward, *_ = env.step(6)  # voltages[6] = 1 V: x 0 -> 2 m under paper-code
    assert reward == -(8.0 * 8.0) - 0.1
