"""The functions and constants of reward expressions: known answers, both engines, errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cartpos.errors import ConfigError, NonFiniteError
from cartpos.learn.engine import train_one
from cartpos.learn.engine.jitted import jit_same
from cartpos.learn.qlearning import train_reference
from cartpos.learn.train_config import TrainConfig
from cartpos.rewards import compile_expression, libm, program, transition_reward

compiled_run = jit_same(program.run_program)

VALUES = (0.0, -0.0, 0.5, -0.5, 1.0, -1.0, 2.5, -3.75, 10.0, 1e-300, 1e300, -1e300, 700.0,
          -700.0, 1e-8, 123.456, math.pi, -math.e, math.inf, -math.inf, math.nan)

ONE_ARG = ("exp", "log", "log1p", "expm1", "sqrt", "tanh", "sin", "cos", "floor", "ceil")


def _same(a: float, b: float) -> bool:
    """Bit-identical, or both NaN."""
    return (math.isnan(a) and math.isnan(b)) or float.hex(a) == float.hex(b)


def _math(name: str, *args: float) -> float:
    """What Python's ``math`` gives, with C's result where ``math`` raises instead."""
    try:
        return float(getattr(math, name)(*args))
    except ValueError:  # domain error: C gives NaN (log(-1), sqrt(-1)) or -inf (log(0))
        return libm.FUNCTIONS[name](*args)
    except OverflowError:  # C gives +-inf (exp(1000)); math.floor(inf) raises
        return libm.FUNCTIONS[name](*args)


def _both(text: str, x: float, v: float = 0.0) -> tuple[float, float]:
    prog = compile_expression(text)
    ref = prog.scorer()(x, v, 0.0, 0.0, 0.0, 10.0, 0.2)
    fast = compiled_run(np.array(prog.code, np.int64), np.array(prog.image), x, v, 0.0, 0.0,
                        0.0, 10.0, 0.2)
    return ref, fast


@pytest.mark.parametrize("name", ONE_ARG)
def test_one_argument_functions_equal_math_in_both_engines(name):
    rng = np.random.default_rng(np.random.SeedSequence(7))
    xs = [*VALUES, *rng.uniform(-30, 30, 200).tolist(), *rng.uniform(0, 1e6, 50).tolist()]
    for x in xs:
        ref, fast = _both(f"{name}(x)", x)
        want = _math(name, x)
        if name in ("floor", "ceil") and want == 0.0:  # math gives the int 0: C keeps -0.0
            assert ref == 0.0 and math.copysign(1.0, ref) == math.copysign(1.0, x)
        else:
            assert _same(ref, want), (name, x, ref, want)
        assert _same(fast, ref), (name, x, fast, ref)


def test_domain_errors_give_nan_or_inf_not_exceptions():
    assert math.isnan(_both("log(x)", -1.0)[0]) and math.isnan(_both("log(x)", -1.0)[1])
    assert math.isnan(_both("sqrt(x)", -1.0)[0]) and math.isnan(_both("sqrt(x)", -1.0)[1])
    assert _both("log(x)", 0.0) == (-math.inf, -math.inf)
    assert _both("exp(x)", 1000.0) == (math.inf, math.inf)
    assert _both("log1p(x)", -1.0) == (-math.inf, -math.inf)


@pytest.mark.parametrize("name", ("atan2", "hypot"))
def test_two_argument_functions_in_both_engines(name):
    rng = np.random.default_rng(np.random.SeedSequence(8))
    pairs = [(a, b) for a in VALUES[:12] for b in VALUES[:12]]
    pairs += [tuple(p) for p in rng.uniform(-50, 50, (300, 2)).tolist()]
    for a, b in pairs:
        ref, fast = _both(f"{name}(x, v)", a, b)
        assert _same(fast, ref), (name, a, b)
        assert _same(ref, libm.FUNCTIONS[name](a, b))
        if name == "atan2":
            assert _same(ref, math.atan2(a, b)), (a, b)
        else:  # CPython's hypot is its own algorithm: equal to the C library's within 1 ulp
            assert ref == pytest.approx(math.hypot(a, b), rel=2.3e-16, abs=0.0)


@pytest.mark.parametrize("a, b, want", [(3.0, 4.0, 5.0), (5.0, -12.0, 13.0), (0.0, -0.0, 0.0),
                                        (math.inf, math.nan, math.inf), (-8.0, 15.0, 17.0)])
def test_hypot_known_answers(a, b, want):
    assert _both("hypot(x, v)", a, b) == (want, want) == (math.hypot(a, b),) * 2


def test_sign_clip_and_constants_known_answers():
    for x, want in ((2.5, 1.0), (-1e-300, -1.0), (0.0, 0.0), (-math.inf, -1.0)):
        assert _both("sign(x)", x) == (want, want)
    ref, fast = _both("sign(x)", -0.0)
    assert math.copysign(1.0, ref) == math.copysign(1.0, fast) == -1.0
    assert all(math.isnan(y) for y in _both("sign(x)", math.nan))
    for x, want in ((-3.0, 0.0), (0.25, 0.25), (7.0, 1.0), (math.inf, 1.0)):
        assert _both("clip(x, 0, 1)", x) == (want, want)
    assert _both("clip(x, v, 2 * v)", 10.0, 3.0) == (6.0, 6.0)
    assert _both("pi + 0 * x", 0.0) == (math.pi, math.pi)
    assert _both("e * x", 2.0) == (math.e * 2.0, math.e * 2.0)
    assert compile_expression("exp(-(pi - 3) ** 2)").n_instructions == 0  # folded


def test_gaussian_reward_worked_example():
    score = transition_reward("expr:exp(-(x_next - r)**2)")
    assert score(0.0, 0.0, 1.0, 9.0, 0.0, 10.0, 0.2) == math.exp(-1.0)
    assert score(0.0, 0.0, 1.0, 10.0, 0.0, 10.0, 0.2) == 1.0


@pytest.mark.parametrize("integrator", ["euler", "paper-code", "semi-implicit", "exact"])
def test_engines_agree_to_the_bit_with_functions(integrator):
    reward = ("expr:exp(-(x_next - r)**2) + 0.1*tanh(v_next) - 0.01*hypot(v, V) "
              "+ clip(log1p(abs(x_next)), 0, 2) - sign(V)*sqrt(abs(V))*cos(x)/(2 + sin(x))"
              " + atan2(x_next - r, 1) + floor(x) / 100 - ceil(v_next) / 1000 + expm1(-dt)")
    for seed in (0, 3):
        c = TrainConfig(reward=reward, integrator=integrator, samples=4, rounds=5, steps=20,
                        n_train=300, seed=seed)
        ref, fast = train_reference(c), train_one(c)
        assert np.array_equal(ref.q, fast.q)
        assert np.array_equal(ref.keys, fast.keys)
        assert np.array_equal(ref.round_totals, fast.round_totals)
        assert np.array_equal(ref.greedy.rewards, fast.greedy.rewards)


@pytest.mark.parametrize("train", [train_reference, train_one])
def test_domain_error_stops_at_the_named_transition(train):
    c = TrainConfig(reward="expr:log(x_next - 1)", samples=2, rounds=2, steps=10, n_train=50)
    with pytest.raises(NonFiniteError, match=r"reward 'expr:log\(x_next - 1\)' is nan at x=0 m, "
                                             r"v=0 m/s, V=2 V -> x_next=0 m, v_next=4 m/s "
                                             r"\(training seed 0, sample 1, round 1, step 1\)"):
        train(c)


def test_function_names_in_messages_and_depth():
    with pytest.raises(ConfigError, match=r"unknown function 'gauss' \(allowed: abs, exp"):
        TrainConfig(reward="expr:gauss(x)")
    with pytest.raises(ConfigError, match=r"hypot\(\) takes 2 arguments, got 3"):
        TrainConfig(reward="expr:hypot(x, v, V)")
    deep = "expr:" + "not " * 490 + "x"
    with pytest.raises(ConfigError, match="nested too deeply") as exc:
        TrainConfig(reward=deep)
    assert "\n" not in str(exc.value) and len(str(exc.value)) < 200
    ok = "expr:" + "-" * 99 + "x"  # 100 levels: the limit itself
    assert TrainConfig(reward=ok).reward.startswith("expr:")
