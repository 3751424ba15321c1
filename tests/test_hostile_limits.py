"""Hostile values and sizes: every number in its range, every size limited before work.

One bullet of the "nothing silent" round two per section: the field schema (the same refusal
from a config, an env's kwargs, a study file and the command line), limits before work,
seeds near 2**63, options that do not apply, non-finite env steps, expression size, integer
arithmetic in user functions, and user code that replaces numpy's random machinery.
"""

from __future__ import annotations

import importlib
import math
import re
import sys
import time
from dataclasses import replace
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import cartpos  # noqa: F401  (registers the envs)
from cartpos.cli.main import main
from cartpos.core.validate import FIELDS, MAX_SEEDS, Field, schema_table
from cartpos.deep import DeepConfig
from cartpos.envs.env import EnvSettings
from cartpos.errors import CartposError, NonFiniteError, RewardError
from cartpos.infra.resources import ResourceError
from cartpos.learn.train_config import TrainConfig
from cartpos.rewards.expression import compile_expression
from cartpos.study.runner import run_study
from cartpos.study.spec import StudyError, study_from_dict
from conftest import dump_store
from hostile import TINY_TOML, refused

ENV = "cartpos/CartPosition-v0"


def _study(text: str, **replace: str) -> dict:
    import tomllib

    for old, new in replace.items():
        assert old in text
        text = text.replace(old, new)
    return tomllib.loads(text)


def _module(folder: Path, name: str, source: str) -> str:
    (folder / f"{name}.py").write_text(source)
    sys.modules.pop(name, None)
    importlib.invalidate_caches()
    return name


# ---------------------------------------------------------------------- 1. the schema
BAD_VALUES = [
    ("dt", 1e-300, r"dt must lie in \[1e-09, 10000\] s, got 1e-300"),
    ("dt", True, r"dt must be a number, got True"),
    ("dt", 0.0, r"dt must be > 0 s, got 0.0"),
    ("dt", 1e300, r"dt must lie in \[1e-09, 10000\] s, got 1e\+300"),
    ("v0", 1e300, r"v0 must lie in \[-1e\+09, 1e\+09\] m/s, got 1e\+300"),
    ("x0", True, r"x0 must be a number, got True"),
    ("x_max", 1e300, r"x_max must lie in \[-1e\+09, 1e\+09\] m, got 1e\+300"),
    ("alpha", np.True_, r"alpha must be a number, got np.True_"),
    ("beta", math.nan, r"beta must be finite, got nan"),
]
"""Cart values no config, env or study file may hold: (field, value, message)."""

CONFIG_VALUES = [
    ("eps_min", -1.0, r"eps_min must lie in \[0, 1\], got -1.0"),
    ("eps_min", 1.5, r"eps_min must lie in \[0, 1\], got 1.5"),
    ("q_init", 1e308, r"q_init must lie in \[-1e\+12, 1e\+12\], got 1e\+308"),
    ("q_init", True, r"q_init must be a number, got True"),
    ("gamma", True, r"gamma must be a number, got True"),
    ("lr", 0.0, r"lr must lie in \(0, 1\], got 0.0"),
    ("samples", True, r"samples must be an integer, got True"),
]
"""Q-learning values a config or a study file may not hold."""


@pytest.mark.parametrize("field, value, match", BAD_VALUES + CONFIG_VALUES)
def test_train_config_refuses_out_of_range(field, value, match):
    with pytest.raises(CartposError, match=match):
        TrainConfig(**{field: value})


@pytest.mark.parametrize("field, value, match", BAD_VALUES)
def test_env_kwargs_refuse_out_of_range(field, value, match):
    with pytest.raises(CartposError, match=match):
        gym.make(ENV, **{field: value})
    with pytest.raises(CartposError, match=match):
        gym.make_vec(ENV, num_envs=2, vectorization_mode="vector_entry_point",
                     **{field: value})


@pytest.mark.parametrize("field, value, match",
                         [b for b in BAD_VALUES + CONFIG_VALUES
                          if not isinstance(b[1], (bool, np.bool_))
                          and math.isfinite(b[1])])
def test_study_file_refuses_out_of_range(field, value, match):
    d = _study(TINY_TOML, **{"samples = 2": f"samples = 2\n{field} = {value!r}"})
    with pytest.raises(StudyError, match=r"\[base\]: " + match):
        study_from_dict(d, "s.toml")


def test_study_file_refuses_a_bool_number():
    d = _study(TINY_TOML, **{"samples = 2": "samples = 2\ndt = true"})
    with pytest.raises(StudyError, match=r"\[base\]: dt must be a number, got True"):
        study_from_dict(d, "s.toml")


@pytest.mark.parametrize("argv, match", [
    (["--v0", "1e300"], r"v0 must lie in \[-1e\+09, 1e\+09\] m/s, got 1e\+300"),
    (["--dt", "1e-300"], r"dt must lie in \[1e-09, 10000\] s, got 1e-300"),
    (["--x0", "1e300"], r"x0 must lie in \[-1e\+09, 1e\+09\] m, got 1e\+300"),
])
def test_cli_refuses_out_of_range(argv, match, capsys, folder):
    refused(["train", "--json", *argv], match, capsys, folder)


def test_deep_config_refuses_out_of_range():
    with pytest.raises(CartposError, match=r"dt must lie in \[1e-09, 10000\] s"):
        DeepConfig(dt=1e-300)
    with pytest.raises(CartposError, match=r"tau must be a number, got True"):
        DeepConfig(tau=True)
    with pytest.raises(CartposError, match=r"clip_range must lie in \(0, 1\], got 0.0"):
        DeepConfig(clip_range=0.0)


def test_configs_and_envs_store_the_schema_s_floats():
    for record in (TrainConfig(dt=1, x0=2, q_init=3), EnvSettings(dt=1, x0=2),
                   DeepConfig(dt=1, x0=2)):
        assert type(record.dt) is float and record.dt == 1.0
        assert type(record.x0) is float and record.x0 == 2.0
    assert TrainConfig(dt=1).record_id() == TrainConfig(dt=1.0).record_id()


def test_start_ranges_stay_finite():
    with pytest.raises(CartposError, match=r"v0_range must lie within \+-1e\+09 m/s"):
        gym.make(ENV, v0_range=(0.0, 1e308))
    env = gym.make(ENV, observation="position-velocity", v0_range=(-1e9, 1e9))
    assert np.all(np.isfinite(env.observation_space.high))
    obs, _ = env.reset(seed=0)
    assert np.all(np.isfinite(obs))


def test_env_refuses_a_velocity_that_never_decays():
    with pytest.raises(CartposError, match=r"velocity factor .* rounds to 1.0 .* never decays"):
        gym.make(ENV, alpha=-1e-300)
    with pytest.raises(CartposError, match=r"speeds are unbounded in double precision"):
        gym.make(ENV, beta=1e308)


def test_the_smallest_dt_still_moves_the_cart():
    env = gym.make(ENV, dt=1e-9, integrator="exact").unwrapped
    env.reset(seed=0)
    env.step(10)
    env.step(10)
    assert env._x > 0.0


@pytest.mark.parametrize("action", [True, False, np.True_, np.array(True)])
@pytest.mark.parametrize("action_type", ["discrete", "continuous"])
def test_step_refuses_bools_alike(action, action_type):
    env = gym.make(ENV, action_type=action_type)
    env.reset(seed=0)
    with pytest.raises(CartposError, match=r"is a bool, not an action"):
        env.step(action)


def test_schema_ranges_are_stated_and_checked():
    f = Field("w", low=0.0, high=1.0, low_open=True)
    assert f.range_text() == "lie in (0, 1]"
    assert f.check(1) == 1.0 and type(f.check(1)) is float
    with pytest.raises(CartposError, match=r"w must lie in \(0, 1\], got 0"):
        f.check(0)
    table = schema_table()
    for name in ("dt", "v0", "eps_min", "q_init", "x0"):
        assert f"| `{name}` |" in table
    assert FIELDS["eps_min"].contains(0.0) and not FIELDS["eps_min"].contains(-1e-12)


# ---------------------------------------------------------------------- 2. limits before work
def test_optimal_steps_refused_before_work(capsys, folder):
    t0 = time.perf_counter()
    refused(["optimal", "--steps", "100000"], r"--steps 100,000: cartpos optimal searches "
            r"horizons of at most 500 steps", capsys, folder)
    assert time.perf_counter() - t0 < 5.0


def test_study_eval_grid_refused_before_it_expands():
    axis = [float(i) for i in range(1000)]
    d = _study(TINY_TOML, **{"eval_carts = [[-1.01, 10.0]]":
                        f"eval_grid = {{alphas = {[-1.0 - a / 1e4 for a in axis]}, betas = "
                        f"{[10.0 + a / 1e3 for a in axis]}}}"})
    t0 = time.perf_counter()
    with pytest.raises(StudyError, match=r"1,000,000 eval carts \(1,000 alphas x 1,000 betas\) "
                                         r"are more than the 10,000"):
        study_from_dict(d, "s.toml")
    assert time.perf_counter() - t0 < 5.0


@pytest.mark.parametrize("spec", ["-5:5:0.0000001", "step:1e-7"])
def test_study_voltage_range_refused_before_it_is_built(spec, folder, capsys):
    text = TINY_TOML.replace("samples = 2", f'samples = 2\nvoltages = "{spec}"')
    Path("v.toml").write_text(text)
    t0 = time.perf_counter()
    refused(["study", "run", "v.toml", "--store", "v.sqlite"],
            r"gives 100,000,001 voltages, more than the 100,001 a voltage set may have "
            r"\(building it alone needs about 10 GB", capsys, folder, keep=["v.toml"])
    assert time.perf_counter() - t0 < 10.0


def test_make_vec_sized_before_work(monkeypatch):
    monkeypatch.setenv("CARTPOS_MEMORY_LIMIT", "2G")
    t0 = time.perf_counter()
    with pytest.raises(ResourceError, match=r"a vector environment of 1,000,000,000 carts "
                                            r"needs about 400 GB of memory"):
        gym.make_vec(ENV, num_envs=10**9, vectorization_mode="vector_entry_point")
    assert time.perf_counter() - t0 < 5.0
    assert gym.make_vec(ENV, num_envs=1000, vectorization_mode="vector_entry_point")


@pytest.mark.parametrize("seeds", ["2", "10"])
def test_reproduce_deep_checks_its_extra_first(seeds, monkeypatch, capsys, folder):
    monkeypatch.setitem(sys.modules, "stable_baselines3", None)  # as if not installed
    refused(["reproduce", "--deep", "--seeds", seeds, "--out", "res"],
            r"deep agents need torch and stable-baselines3 \(stable_baselines3 is missing\)",
            capsys, folder)
    assert not Path("res").exists()


# ---------------------------------------------------------------------- 3. seeds near 2**63
TOP = f"{2**63 - 4}:{2**63}"


def test_top_seeds_run_twice_without_error(capsys, folder):
    Path("top.toml").write_text(TINY_TOML.replace('seeds = "0:3"', f'seeds = "{TOP}"'))
    for _ in range(2):
        assert main(["study", "run", "top.toml", "--store", "top.sqlite", "--engine",
                     "reference", "--no-progress"]) == 0
    first = dump_store("top.sqlite")
    assert sorted({row[1] for row in first}) == list(range(2**63 - 4, 2**63))
    assert len(first) == 8
    capsys.readouterr()
    assert main(["study", "status", "top.toml", "--store", "top.sqlite"]) == 0
    out = capsys.readouterr().out
    assert "8 of 8 runs done, 0 missing" in out


def test_a_seed_range_past_the_limit_refused_in_one_line(capsys, folder):
    seeds = f"0:{MAX_SEEDS + 1}"
    assert seeds == "0:9223372036854775808"
    Path("s.toml").write_text(TINY_TOML.replace('seeds = "0:3"', f'seeds = "{seeds}"'))
    limit = r"more than the 2\*\*63 - 1 = 9,223,372,036,854,775,807 a seed range may hold"
    refused(["study", "run", "s.toml", "--store", "s.sqlite"],
            rf"seeds '{seeds}' holds 9,223,372,036,854,775,808 seeds, {limit}", capsys, folder,
            keep=["s.toml"])
    refused(["study", "status", "s.toml", "--store", "s.sqlite"], limit, capsys, folder,
            keep=["s.toml"])
    refused(["train", "--json", "--seeds", seeds], limit, capsys, folder)


# ---------------------------------------------------------------------- 4. options not applying
@pytest.mark.parametrize("argv, match", [
    (["train", "--json", "--timesteps", "100"], r"--timesteps 100 is for the deep agents"),
    (["train", "--json", "--n-envs", "4"], r"--n-envs 4 is for the deep agents"),
    (["train", "--json", "--agent", "dqn", "--lr", "0.1"],
     r"--lr 0.1 is a tabular Q-learning option; it does not apply to --agent dqn"),
    (["train", "--json", "--agent", "ppo", "--state", "bins:1"],
     r"--state 'bins:1' is a tabular Q-learning option; it does not apply to --agent ppo"),
    (["train", "--json", "--agent", "sac", "--samples", "5"], r"--samples 5 is a tabular"),
    (["control", "--controller", "p", "--kd", "1"],
     r"--kd 1.0 does not apply to controller 'p', which takes --kp, --clip, --round-to"),
    (["control", "--controller", "p", "--q-x", "5"], r"--q-x 5.0 does not apply to controller"),
    (["control", "--controller", "pd", "--r", "1"], r"--r 1.0 does not apply to controller 'pd'"),
    (["control", "--controller", "lqr", "--kp", "1"],
     r"--kp 1.0 does not apply to controller 'lqr', which takes --q-x, --q-v, --r"),
])
def test_options_that_do_not_apply_are_refused(argv, match, capsys, folder):
    refused(argv, match, capsys, folder)


def test_options_that_apply_still_run(capsys):
    assert main(["control", "--controller", "pd", "--kp", "0.3", "--kd", "0.1", "--json"]) == 0
    assert main(["control", "--controller", "lqr", "--q-x", "5", "--json"]) == 0
    capsys.readouterr()


# ---------------------------------------------------------------------- 5. non-finite env steps
@pytest.mark.parametrize("kwargs, match", [
    ({"reward": "expr:1/0"}, r"reward 'expr:1 / 0' is inf at .* \(the environment, step 1\)"),
    ({"reward": "expr:log(-1)"}, r"reward 'expr:log\(-1\)' is nan at .* \(the environment"),
    ({"potential": "1/0"}, r"the shaped reward of 'sparse' with potential '1 / 0' is nan"),
])
def test_env_step_refuses_non_finite_rewards(kwargs, match):
    env = gym.make(ENV, **kwargs).unwrapped
    env.reset(seed=0)
    with pytest.raises(NonFiniteError, match=match):
        env.step(6)
    assert (env._x, env._v, env._k) == (0.0, 0.0, 0)  # the state as before the step
    vec = gym.make_vec(ENV, num_envs=3, vectorization_mode="vector_entry_point", **kwargs)
    vec.reset(seed=0)
    with pytest.raises(NonFiniteError, match=match.replace("the environment",
                                                           "sub-environment 0")):
        vec.step(np.array([6, 6, 6]))


def test_env_step_refuses_a_reward_non_finite_only_somewhere():
    env = gym.make(ENV, reward="expr:1/(x_next - 2)", integrator="paper-code").unwrapped
    env.reset(seed=0)
    _, r, *_ = env.step(7)  # V = 2: v' = beta V = 20 m/s, x' = 4 m (paper-code, alpha -1)
    assert r == 0.5
    with pytest.raises(NonFiniteError, match=r"is -?inf at x=4 m, .* -> x_next=2 m,.*step 2\)"):
        env.step(4)  # V = -1: x' = 2 m, where the reward divides by zero
    assert env._x == 4.0 and env._k == 1


# ---------------------------------------------------------------------- 6. expression size
def test_a_flat_sum_is_one_level_of_nesting():
    text = "x_next" + " + 1" * 100  # 101 terms
    prog = compile_expression(text)
    assert prog.scorer()(0.0, 0.0, 0.0, 2.0, 0.0, 10.0, 0.2) == 102.0
    long = "x" + "-x" * 900  # 901 terms, 900 operations
    assert compile_expression(long).scorer()(1.0, 0.0, 0.0, 1.0, 0.0, 10.0, 0.2) == -899.0
    assert compile_expression("x" + "*2/2" * 200).scorer()(4.0, 0, 0, 0, 0, 0, 0) == 4.0


def test_too_many_operations_refused_as_a_count():
    with pytest.raises(CartposError, match=r"too long \(1,201 operations, more than the 1000 "
                                           r"allowed\)"):
        compile_expression("-" * 1201 + "x")
    with pytest.raises(CartposError, match=r"nested too deeply \(at most 100 levels\)"):
        compile_expression("-(" * 101 + "x" + ")" * 101)
    with pytest.raises(CartposError, match=r"nested too deeply"):
        compile_expression("x" + "**(x" * 101 + ")" * 101)


# ---------------------------------------------------------------------- 7. integer arithmetic
INT_MODULE = """\
def ovf(x_next, r):
    n = int(abs(x_next) * 1000) + 3
    return float(n ** 9 % 7) - abs(x_next - r)


def floaty(x_next, r):
    return -abs(x_next - r) * 2.0
"""


def test_integer_arithmetic_is_left_to_the_reference_engine(folder, capsys):
    from cartpos.learn.engine.user_cfunc import compiled_reward
    from cartpos.learn.single_run import train

    name = _module(folder, "limits_intrew", INT_MODULE)
    cf, reason = compiled_reward(f"{name}:ovf")
    assert cf is None and "integer add at line 2 of ovf" in reason
    cf, reason = compiled_reward(f"{name}:floaty")
    assert cf is not None and reason == ""
    config = TrainConfig(reward=f"{name}:ovf", samples=3, rounds=2, steps=10, n_train=60,
                         integrator="paper-code")
    auto = train(config, engine="auto")
    ref = train(config, engine="reference")
    assert np.array_equal(auto.round_totals, ref.round_totals)
    assert np.array_equal(auto.q, ref.q)
    assert "integer add at line 2" in capsys.readouterr().err


# ---------------------------------------------------------------------- 8. the RNG machinery
PATCH_AT_IMPORT = """\
import numpy as np

_Orig = np.random.SeedSequence


class Seeds(_Orig):
    def __init__(self, entropy=None, **kw):
        super().__init__(None if entropy is None else entropy + 1, **kw)


np.random.SeedSequence = Seeds


def reward(x_next, r):
    return -abs(x_next - r)
"""

PATCH_AT_CALL = """\
import numpy as np

_Orig = np.random.default_rng


def reward(x_next, r):
    np.random.default_rng = lambda *a, **k: _Orig(7)
    return -abs(x_next - r)
"""


@pytest.mark.parametrize("source, when", [
    (PATCH_AT_IMPORT, r"importing module 'limits_rng_\w+'"),
    (PATCH_AT_CALL, r"its trial call"),
])
def test_a_reward_that_replaces_numpy_random_is_refused(source, when, folder, capsys):
    saved = (np.random.SeedSequence, np.random.default_rng)
    try:
        _replaces_numpy_random(source, when, folder, capsys, saved)
    finally:
        np.random.SeedSequence, np.random.default_rng = saved


def _replaces_numpy_random(source, when, folder, capsys, saved):
    name = _module(folder, f"limits_rng_{'import' if source is PATCH_AT_IMPORT else 'call'}",
                   source)
    clean = TINY_TOML.replace('name = "tiny"', 'name = "rng"')
    Path("clean.toml").write_text(clean)
    assert main(["study", "run", "clean.toml", "--store", "clean.sqlite", "--engine",
                 "reference", "--no-progress"]) == 0
    capsys.readouterr()
    Path("mixed.toml").write_text(clean + f'[[arm]]\nname = "U"\nreward = "{name}:reward"\n')
    refused(["study", "run", "mixed.toml", "--store", "mixed.sqlite", "--engine", "reference",
             "--no-progress"], when + r".* changed numpy's random machinery \(numpy\.random\."
             r"\w+ is no longer numpy's own\); cartpos refuses to train with it", capsys, folder,
            keep=["clean.sqlite", "mixed.toml"])
    assert not Path("mixed.sqlite").exists()
    # with the machinery back, the built-in arms' rows are those of the unpatched run
    np.random.SeedSequence, np.random.default_rng = saved
    sys.modules.pop(name, None)
    Path("mixed.toml").write_text(clean)
    assert main(["study", "run", "mixed.toml", "--store", "again.sqlite", "--engine",
                 "reference", "--no-progress"]) == 0
    assert dump_store("again.sqlite") == dump_store("clean.sqlite")
    capsys.readouterr()


def test_a_change_during_training_stops_before_rows_are_stored(folder):
    from cartpos.rewards import rng_guard

    saved = np.random.SeedSequence
    assert rng_guard.changed() == ""
    try:
        np.random.SeedSequence = type("Other", (saved,), {})
        with pytest.raises(RewardError, match=r"numpy.random.SeedSequence is no longer numpy's "
                                              r"own"):
            rng_guard.check_rng("a user reward called while training a chunk")
        study = study_from_dict(_study(TINY_TOML), "t.toml")
        with pytest.raises(RewardError, match=r"no longer numpy's own"):
            run_study(study, folder / "never.sqlite", progress=False, engine="reference")
    finally:
        np.random.SeedSequence = saved
    rng_guard.check_rng("nothing")  # back to numpy's own: passes
    assert not (folder / "never.sqlite").exists() or dump_store(folder / "never.sqlite") == []


# ---------------------------------------------------------------------- the docs
def test_the_docs_state_the_schema_and_the_limits():
    from cartpos.cli.optimal import STEPS_MAX
    from cartpos.envs.vector_env import ENV_BYTES
    from cartpos.learn.train_config import MAX_VOLTAGES
    from cartpos.rewards.expression import MAX_DEPTH, MAX_INSTRUCTIONS
    from cartpos.study.spec import MAX_EVAL_CARTS

    text = (Path(__file__).resolve().parent.parent / "docs" / "usage.md").read_text()
    flat = " ".join(text.split())
    assert schema_table() in text
    for stated in (f"at most {MAX_VOLTAGES:,} voltages", f"at most {MAX_EVAL_CARTS:,} eval carts",
                   f"horizons of at most {STEPS_MAX} steps", "at most 2**63 - 1 seeds",
                   f"{ENV_BYTES} bytes a cart", f"at most {MAX_INSTRUCTIONS} operations and "
                   f"{MAX_DEPTH} levels of nesting"):
        assert stated in flat, stated


# ---------------------------------------------------------------------- the schema as a table
def _bad_values(f: Field) -> list[tuple[object, str]]:
    """Values outside ``f``'s type or range, each with the start of its message (the field's
    own ``message`` for every refusal when it has one)."""
    if f.message:
        return [(v, f.message) for v, _ in _bad_values(replace(f, message=""))]
    out: list[tuple[object, str]] = [(True, "must be a number" if f.kind == "float" else
                                      "must be an integer")]
    if f.kind == "int":
        out.append((2.5, "must be an integer"))
        out.append((int(f.low) - 1, f"must be >= {int(f.low)}"))
        out.append((2**63, "must be <= 2**63 - 1"))
        return out
    out.append((math.nan, "must be finite"))
    out.append((math.inf, "must be finite"))
    rule = "must " + f.range_text()
    if f.low is not None:
        below = f.low if f.low_open else f.low - max(1.0, abs(f.low))
        out.append((below, "must be > 0" if f.positive and below <= 0 else rule))
    if f.high is not None:
        out.append((f.high if f.high_open else f.high + max(1.0, abs(f.high)), rule))
    if f.positive:
        out.append((f.low / 2, rule))
    return out


def _owners(name: str) -> list[str]:
    from cartpos.core.dynamics import CART_FIELDS

    if FIELDS[name].kind not in ("float", "int"):
        return []  # the words: test_the_words_of_each_config_are_the_schemas
    owners = []
    if name in CART_FIELDS or name in TrainConfig.schema_fields:
        owners += ["TrainConfig", "study"]
    if name in CART_FIELDS or name in EnvSettings.schema_fields:
        owners.append("env")
    if name in CART_FIELDS or name in DeepConfig.schema_fields:
        owners.append("DeepConfig")
    return owners


SCHEMA_CASES = [(owner, name, value, start) for name, f in FIELDS.items()
                for owner in _owners(name) for value, start in _bad_values(f)
                if not (owner == "study" and name == "seed")]
"""Every field of the schema x every place that takes it x every kind of bad value."""


@pytest.mark.parametrize("owner, name, value, start", SCHEMA_CASES,
                         ids=[f"{o}-{n}-{v!r}" for o, n, v, _ in SCHEMA_CASES])
def test_every_field_refused_alike_everywhere(owner, name, value, start):
    """One schema: the same message for the same value from a config, an env or a study."""
    expected = re.escape(f"{name} {start}") + r".*, got " + re.escape(repr(value))
    with pytest.raises(CartposError, match=expected) as exc:
        if owner == "TrainConfig":
            TrainConfig(**{name: value})
        elif owner == "DeepConfig":
            DeepConfig(**{name: value})
        elif owner == "env":
            EnvSettings.from_kwargs(**{name: value})
        else:
            text = TINY_TOML.replace("samples = 2\n", "").replace("rounds = 2\n", "").replace(
                "steps = 5\n", "")
            literal = {True: "true"}.get(value, None) if isinstance(value, bool) else None
            if literal is None:
                literal = ("nan" if value != value else "inf" if value == math.inf else
                           repr(value))
            study_from_dict(_study(text, **{"[base]\n": f"[base]\n{name} = {literal}\n"}),
                            "s.toml")
    assert "\n" not in str(exc.value)
