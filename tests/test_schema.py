"""The one field schema (core.validate.FIELDS) drives every config's words and numbers.

Table tests: every field a config names in its ``schema_fields`` is refused with the schema's
one-line message, and its words are the schema's (no second list of them anywhere).
"""

from __future__ import annotations

import re

import numpy as np
import pytest

from cartpos.core.validate import FIELDS, VARIANT_SWITCHES, Field, check_fields
from cartpos.deep import DeepConfig
from cartpos.envs.env import ACTION_TYPES, RENDER_MODES, EnvSettings
from cartpos.errors import ConfigError, UnknownNameError
from cartpos.learn.train_config import VARIANT_CHOICES, VARIANT_DEFAULTS, TrainConfig

OWNERS = {"TrainConfig": TrainConfig, "DeepConfig": DeepConfig,
          "EnvSettings": EnvSettings.from_kwargs}
"""Each record that the schema checks, by name, with how it is built from keywords."""

SCHEMAS = {"TrainConfig": TrainConfig.schema_fields, "DeepConfig": DeepConfig.schema_fields,
           "EnvSettings": EnvSettings.schema_fields}

WORD_CASES = [(owner, name) for owner, names in SCHEMAS.items() for name in names
              if FIELDS[name].kind == "choice"]
"""Every word field of every record."""


def test_each_record_names_only_schema_fields_and_no_field_twice():
    for owner, names in SCHEMAS.items():
        assert len(set(names)) == len(names), owner
        assert set(names) <= set(FIELDS), owner


def test_the_records_word_fields_are_the_expected_ones():
    """Known answer: which words each record takes (a dropped entry would go unchecked)."""
    words = {o: {n for n in names if FIELDS[n].kind == "choice"} for o, names in SCHEMAS.items()}
    assert words == {
        "TrainConfig": {*VARIANT_SWITCHES, "integrator", "schedule"},
        "DeepConfig": {"algo", "integrator", "observation"},
        "EnvSettings": {"observation", "action_type", "render_mode"},
    }


@pytest.mark.parametrize("owner, name", WORD_CASES, ids=[f"{o}-{n}" for o, n in WORD_CASES])
def test_an_unknown_word_is_refused_by_the_schema_in_one_line(owner, name):
    f = FIELDS[name]
    label = f.label or f.name
    allowed = ", ".join(repr(c) for c in f.choices)
    with pytest.raises(UnknownNameError,
                       match=re.escape(f"unknown {label} 'nope'; allowed: {allowed}")) as exc:
        OWNERS[owner](**{name: "nope"})
    assert "\n" not in str(exc.value)
    with pytest.raises(UnknownNameError, match=re.escape(f"{label} must be one of {allowed}, "
                                                         "got 3")):
        OWNERS[owner](**{name: 3})


@pytest.mark.parametrize("owner, name", WORD_CASES, ids=[f"{o}-{n}" for o, n in WORD_CASES])
def test_every_word_of_the_schema_is_accepted(owner, name):
    for word in FIELDS[name].choices:
        extra = {}
        if owner == "DeepConfig" and name == "algo" and word == "ppo":
            extra = {"n_envs": 2}
        built = OWNERS[owner](**{name: word}, **extra)
        assert getattr(built, name) == word


def test_the_word_lists_are_the_schemas():
    from cartpos.deep.config import ALGOS

    assert VARIANT_CHOICES == {n: FIELDS[n].choices for n in VARIANT_SWITCHES}
    assert list(VARIANT_CHOICES) == ["ties", "reward_of", "on_leave", "on_cut", "eps_clock",
                                     "bounds_check"]  # the engine's code order
    assert {n: VARIANT_DEFAULTS[n] for n in VARIANT_SWITCHES} == {
        "ties": "first", "reward_of": "reached", "on_leave": "terminal", "on_cut": "bootstrap",
        "eps_clock": "step", "bounds_check": "after"}  # the paper's text
    assert ALGOS == ("dqn", "ppo", "sac", "td3")
    assert ACTION_TYPES == ("discrete", "continuous")
    assert RENDER_MODES == ("rgb_array", "ansi")


def test_labels_name_the_value_in_the_message():
    with pytest.raises(UnknownNameError, match="unknown deep algorithm 'a2c'"):
        DeepConfig.for_algo("a2c")
    with pytest.raises(UnknownNameError, match="unknown render mode 'human'"):
        EnvSettings(render_mode="human")


@pytest.mark.parametrize("value, message", [
    (0, "horizon must be a positive integer or None, got 0"),
    (True, "horizon must be a positive integer or None, got True"),
    ("5", "horizon must be a positive integer or None, got '5'"),
])
def test_an_optional_field_says_none_is_allowed(value, message):
    with pytest.raises(ConfigError, match=re.escape(message)):
        EnvSettings(horizon=value)
    assert EnvSettings(horizon=None).horizon is None
    assert EnvSettings(horizon=7).horizon == 7


def test_a_required_field_with_a_message_does_not_offer_none():
    with pytest.raises(ConfigError, match=re.escape("horizon must be a positive integer, got 0")):
        DeepConfig(horizon=0)


def test_check_fields_stores_the_checked_values_and_routes_the_errors():
    """Known answers of the one checker: floats stored as float, words refused as names."""
    from dataclasses import dataclass

    @dataclass
    class Rec:
        lr: object = 1
        ties: object = "first"
        horizon: object = None

    r = Rec()
    check_fields(r, ("lr", "ties", "horizon"), optional=("horizon",))
    assert type(r.lr) is float and r.lr == 1.0 and r.horizon is None
    with pytest.raises(UnknownNameError, match="unknown ties 'none'"):
        check_fields(Rec(ties="none"), ("ties",))
    with pytest.raises(ConfigError, match=re.escape(r"lr must lie in (0, 1], got 2")):
        check_fields(Rec(lr=2), ("lr",))
    with pytest.raises(ConfigError, match="horizon must be a positive integer, got None"):
        check_fields(Rec(), ("horizon",))  # not optional here


def test_a_field_label_and_message_compose():
    f = Field("w", "int", low=1, high=10, message="must be an integer in 1..10", label="width")
    assert f.check(3) == 3
    with pytest.raises(ConfigError, match=re.escape("width must be an integer in 1..10 or "
                                                    "None, got 11")):
        f.check(11, optional=True)
    assert f.check(None, optional=True) is None


# ---------------------------------------------------------------------- an environment's values
ENV_VALUE_CASES = [
    ("voltages", 5, "voltages must be a sequence of numbers (V), got 5"),
    ("voltages", "ab", "voltages must be a sequence of numbers (V), got 'ab'"),
    ("voltages", ("a", 1), "every entry of voltages must be a number, got 'a'"),
    ("voltages", (1, float("nan")), "every entry of voltages must be finite, got nan"),
    ("voltages", (0, 0.0), "voltages must include a nonzero voltage, got (0.0, 0.0)"),
    ("voltages", (-1, 0, 1, 1), "voltages must be distinct, got 1.0 twice in "
                                "(-1.0, 0.0, 1.0, 1.0)"),
    ("voltages", (0, -0.0, 3), "voltages must be distinct, got 0.0 twice in (0.0, 0.0, 3.0)"),
    ("voltages", (2.0,), "voltages must be at least two distinct finite values, got (2.0,)"),
    ("dtype", "float16", "dtype must be one of float32, float64, got 'float16'"),
    ("dtype", int, "dtype must be one of float32, float64, got <class 'int'>"),
    ("dtype", True, "dtype must be one of float32, float64, got True"),
    ("dtype", "nonsense", "dtype must be one of float32, float64, got 'nonsense'"),
    ("x0_range", 3.0, "x0_range must be a (low, high) pair of finite numbers with low <= high,"
                      " got 3.0"),
    ("x0_range", (3.0, 1.0), "x0_range must be a (low, high) pair of finite numbers with low "
                             "<= high, got (3.0, 1.0)"),
    ("x0_range", (True, 1.0), "x0_range must be a (low, high) pair of finite numbers with low"
                              " <= high, got (True, 1.0)"),
    ("v0_range", "fast", "v0_range must be a (low, high) pair of finite numbers with low <= "
                         "high, got 'fast'"),
    ("v0_range", (0.0, 1e308), "v0_range must lie within +-1e+09 m/s (the start velocity's "
                               "range, as v0's), got (0.0, 1e+308)"),
    ("v0_range", (-2e9, 0), "v0_range must lie within +-1e+09 m/s (the start velocity's "
                            "range, as v0's), got (-2000000000.0, 0)"),
]
"""Each new schema field x a bad value x the one-line message (naming the value) it gets."""


@pytest.mark.parametrize("name, value, message", ENV_VALUE_CASES,
                         ids=[f"{n}-{v!r}" for n, v, _ in ENV_VALUE_CASES])
def test_an_environments_values_are_refused_by_the_schema(name, value, message):
    with pytest.raises(ConfigError, match=re.escape(message) + "$"):
        FIELDS[name].check(value)
    with pytest.raises(ConfigError, match=re.escape(message) + "$") as exc:
        EnvSettings.from_kwargs(**{name: value})
    assert "\n" not in str(exc.value)
    assert name in EnvSettings.schema_fields


@pytest.mark.parametrize("name, value, stored", [
    ("voltages", [-1, 2], (-1.0, 2.0)),
    ("dtype", np.float32, "float32"),
    ("dtype", np.dtype("float64"), "float64"),
    ("dtype", "float32", "float32"),
    ("x0_range", [1, 2], (1.0, 2.0)),
    ("v0_range", (-1e9, 1e9), (-1e9, 1e9)),
    ("v0_range", None, None),
])
def test_an_environments_values_are_stored_as_the_schema_gives_them(name, value, stored):
    got = getattr(EnvSettings(**{name: value}), name)
    assert got == stored and type(got) is type(stored)
    if isinstance(stored, tuple):
        assert all(type(v) is float for v in got)


def test_the_environments_defaults_and_its_cross_field_checks():
    s = EnvSettings()
    assert s.voltages == tuple(float(v) for v in range(-5, 6)) and s.dtype == "float64"
    assert s.x0_range is None and s.v0_range is None
    # on the track: the cart's ends, not a field's range, so checked after the schema
    with pytest.raises(ConfigError, match=re.escape(
            "x0_range must lie on the track [-10.0, 20.0] m, got (-20, 0)")):
        EnvSettings(x0_range=(-20, 0))
    assert EnvSettings(x0_range=(-10, 20), x_max=20.0).x0_range == (-10.0, 20.0)
