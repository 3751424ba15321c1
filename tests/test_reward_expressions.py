"""Reward expressions: the whitelist, canonical specs, and the program's semantics."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cartpos.errors import ConfigError
from cartpos.learn.engine.jitted import jit_same
from cartpos.learn.train_config import TrainConfig
from cartpos.rewards import canonical_reward, compile_expression, program, transition_reward

# (expression, the same reward written by hand, over x, v, V, x_next, v_next, r, dt)
CASES = [
    ("-(x_next - r)**2 - 0.1*V**2",
     lambda x, v, V, xn, vn, r, dt: -((xn - r) * (xn - r)) - 0.1 * (V * V)),
    ("5 if r - 0.1 < x_next < r + 0.1 else (1 if r - 1 <= x_next <= r + 1 else 0)",
     lambda x, v, V, xn, vn, r, dt: 5.0 if r - 0.1 < xn < r + 0.1 else
     (1.0 if r - 1 <= xn <= r + 1 else 0.0)),
    ("abs(v_next - v) / dt + min(x, x_next, 3) - max(V, 0)",
     lambda x, v, V, xn, vn, r, dt: abs(vn - v) / dt + min(x, xn, 3.0) - max(V, 0.0)),
    ("(x_next > r) - (x_next < r) + (x == x_next) + (v != 0) + (V >= 1) + (V <= -1)",
     lambda x, v, V, xn, vn, r, dt: float((xn > r) - (xn < r) + (x == xn) + (v != 0)
                                          + (V >= 1) + (V <= -1))),
    ("x and v or not V", lambda x, v, V, xn, vn, r, dt: float((x and v) or not V)),
    ("20 > x_next >= r", lambda x, v, V, xn, vn, r, dt: float(20 > xn >= r)),
    ("1 < x < 2 < x_next", lambda x, v, V, xn, vn, r, dt: float(1 < x < 2 < xn)),
    ("x_next ** -2 + (r - 2 * dt) ** 3", lambda x, v, V, xn, vn, r, dt:
     1.0 / (xn * xn) + (r - 2 * dt) * (r - 2 * dt) * (r - 2 * dt)),
    ("+x - -v", lambda x, v, V, xn, vn, r, dt: x + v),
    ("2 ** 3 * x", lambda x, v, V, xn, vn, r, dt: 8.0 * x),
]
TRANSITIONS = [
    (0.0, 0.0, -5.0, -10.0, -50.0, 10.0, 0.2),
    (8.0, -10.0, 1.0, 10.0, 10.0, 10.0, 0.2),
    (9.95, 0.5, 0.0, 10.05, 0.5, 10.0, 0.1),
    (1.5, 2.0, 3.0, 9.0, 5.0, 10.0, 0.2),
    (-0.0, 1e-3, 5.0, 19.999, 40.0, 5.0, 0.05),
]
compiled_run = jit_same(program.run_program)


@pytest.mark.parametrize("text, by_hand", CASES, ids=[c[0] for c in CASES])
def test_expression_values_known_answers(text, by_hand):
    prog = compile_expression(text)
    score = prog.scorer()
    code = np.array(prog.code, np.int64)
    for t in TRANSITIONS:
        want = by_hand(*t)
        assert score(*t) == want, (text, t)
        regs = np.array(prog.image)
        assert compiled_run(code, regs, *t) == want, (text, t)


def test_known_values_of_the_worked_example():
    score = transition_reward("expr:-(x_next - r)**2 - 0.1*V**2")
    assert score(0.0, 0.0, 1.0, 8.0, 0.0, 10.0, 0.2) == -4.1
    assert score(0.0, 0.0, -5.0, 10.0, 0.0, 10.0, 0.2) == -2.5


def test_integer_powers_are_repeated_products():
    # x**3 is (x*x)*x in both engines, whatever pow() would round to
    score = transition_reward("expr:x ** 3 + x_next ** -1")
    for x in (1.1, -2.7, 3.3e5, 1e-200):
        assert score(x, 0, 0, 4.0, 0, 0, 0) == (x * x) * x + 1.0 / 4.0


@pytest.mark.parametrize("a, b, expected", [
    (2.0, 0.5, math.sqrt(2.0)),
    (-8.0, 1 / 3, math.nan),          # negative base, non-integer exponent
    (0.0, -0.5, math.inf),            # zero to a negative power
    (10.0, 400.5, math.inf),          # overflow
    (-10.0, 401.0, -math.inf),        # odd whole exponent beyond the repeated-product range
    (math.inf, 0.5, math.inf),
    (math.nan, 0.0, 1.0),             # IEEE: anything to the 0 is 1
    (1.0, math.nan, 1.0),
    (3.0, -2.0, 1.0 / 9.0),
])
def test_general_power_never_raises_and_agrees(a, b, expected):
    score = transition_reward("expr:x ** v")
    got = score(a, b, 0, 0, 0, 0, 0)
    code = np.array(compile_expression("x ** v").code, np.int64)
    regs = np.array(compile_expression("x ** v").image)
    compiled = compiled_run(code, regs, a, b, 0.0, 0.0, 0.0, 0.0, 0.0)
    if math.isnan(expected):
        assert math.isnan(got) and math.isnan(compiled)
    else:
        assert got == pytest.approx(expected, rel=1e-15) and compiled == got


@pytest.mark.parametrize("a, b, expected", [
    (1.0, 0.0, math.inf), (-1.0, 0.0, -math.inf), (1.0, -0.0, -math.inf),
    (0.0, 0.0, math.nan), (math.nan, 0.0, math.nan), (6.0, 4.0, 1.5),
])
def test_division_is_ieee_without_raising(a, b, expected):
    score = transition_reward("expr:x / v")
    got = score(a, b, 0, 0, 0, 0, 0)
    assert (math.isnan(got) and math.isnan(expected)) or got == expected


def test_program_hoists_what_depends_on_r_and_dt_only():
    prog = compile_expression("5 if r - 0.1 < x_next < r + 0.1 else "
                              "(1 if r - 1 <= x_next <= r + 1 else 0)")
    assert prog.n_prologue == 4  # r - 0.1, r + 0.1, r - 1, r + 1
    assert prog.n_instructions - prog.n_prologue == 3  # two range tests and one select
    assert compile_expression("x_next").n_instructions == 0
    assert compile_expression("x if 1 else v * 2").n_instructions == 0  # folded, dead code gone


def test_canonical_spec_and_record_id_ignore_spelling():
    a = TrainConfig(reward="expr:-(x_next-r)**2   -0.1*V**2")
    b = TrainConfig(reward="expr: -((x_next - r) ** 2) - 0.1 * V ** 2")
    assert a.reward == b.reward == "expr:-(x_next - r) ** 2 - 0.1 * V ** 2"
    assert a.record_id() == b.record_id()
    assert TrainConfig.from_dict(a.to_dict()) == a
    assert canonical_reward("expr:x+1") == "expr:x + 1"
    assert TrainConfig(reward="expr:x + 2").record_id() != TrainConfig(
        reward="expr:x + 1").record_id()


@pytest.mark.parametrize("text, match", [
    ("x +", r"'x \+' at the end: invalid syntax"),
    ("foo + 1", r"at column 1 \('foo'\): unknown name 'foo' \(allowed names: x, v, V"),
    ("-(x_next - r)**2 + x_next % 2", r"at column 20 \('x_next % 2'\): operator '%'"),
    ("x // 2", r"operator '//' is not allowed"),
    ("abs", r"abs is a function"),
    ("abs(x, v)", r"abs\(\) takes 1 argument, got 2"),
    ("min(x)", r"min\(\) takes at least 2 arguments"),
    ("max(x, key=v)", r"max\(\) takes plain arguments only"),
    ("sqroot(x)", r"column 1 \('sqroot\(x\)'\): unknown function 'sqroot' \(allowed: abs, exp"),
    ("exp(x, v)", r"exp\(\) takes 1 argument, got 2"),
    ("atan2(x)", r"atan2\(\) takes 2 arguments, got 1"),
    ("clip(x, 0)", r"clip\(\) takes 3 arguments, got 2"),
    ("pi(x)", r"pi is a constant, not a function"),
    ("not " * 490 + "x", r"nested too deeply \(at most 100 levels\)"),
    ("-" * 1900 + "x", r"too long \(1,900 operations, more than the 1000 allowed\)"),
    ("-" * 150 + "x", r"nested too deeply \(at most 100 levels\)"),
    ("__import__('os').system('true')", r"calling \"__import__\('os'\).system\" is not"),
    ("__import__('os')", r"unknown function '__import__'"),
    ("x.real", r"attribute access is not allowed"),
    ("x[0]", r"indexing is not allowed"),
    ("'abc'", r"only numbers are allowed, not 'abc'"),
    ("True + x", r"only numbers are allowed, not True"),
    ("1e999", r"number too large for a float"),
    ("lambda: 1", r"lambda is not allowed"),
    ("(x, v)", r"a tuple is not allowed"),
    ("x is v", r"comparison 'is' is not allowed"),
    ("~x", r"operator '~' is not allowed"),
    ("(y := 2)", r"assignment \(:=\) is not allowed"),
    ("   ", r"it is empty"),
    ("x + " * 1200 + "x", r"at most 2000 are allowed"),
])
def test_bad_expressions_refused_in_one_line(text, match):
    with pytest.raises(ConfigError, match=match) as exc:
        TrainConfig(reward="expr:" + text)
    assert "\n" not in str(exc.value)
    assert str(exc.value).startswith("bad reward expression")
