import numpy as np
import pytest

from cartpos.config import TrainConfig, voltage_grid
from cartpos.errors import ConfigError, UnknownNameError
from cartpos.finer import (
    CRITERIA,
    STEP_SIZES,
    engine_in_use,
    finer_configs,
    finer_voltage_study,
    outcome_row,
    summarize_rows,
    table_markdown,
    train_runs,
)
from cartpos.stats import bootstrap_ci
from conftest import TINY_BUDGET

TINY = TrainConfig(**TINY_BUDGET)


def test_voltage_grids():
    assert [len(voltage_grid(5.0, s)) for s in STEP_SIZES] == [11, 21, 101]
    g = voltage_grid(5.0, 0.1)
    assert g[0] == -5.0 and g[-1] == 5.0 and 0.0 in g and 0.3 in g and 0.1 in g
    assert voltage_grid(5.0, 0.5)[:3] == (-5.0, -4.5, -4.0)


def test_configs_cover_runs_steps_seeds():
    cs = finer_configs(seeds=2, integrators=("paper-code", "euler"))
    assert len(cs) == 3 * 2 * 3 * 2
    assert {len(c.voltages) for c in cs} == {11, 21, 101}
    r2 = [c for c in cs if c.reward == "tent"]
    assert r2 and all(c.dt == 0.1 for c in r2)  # the paper's R2 uses dt = 0.1 s
    assert {c.seed for c in cs} == {0, 1}
    with pytest.raises(UnknownNameError, match="paper run 'R9'"):
        finer_configs(runs=("R9",))
    with pytest.raises(ConfigError, match="seeds must be a positive integer"):
        finer_configs(seeds=0)


def test_training_with_101_actions():
    c = TINY.replace(voltages=voltage_grid(5.0, 0.1), seed=3)
    (o,) = train_runs([c], engine="reference", policies=True)
    assert o.policy is not None and o.policy.q.shape[1] == 101
    assert o.learning_curve.shape == (3,)
    assert o.policy(0.0, 0.0) in c.voltages
    row = outcome_row(o)
    assert row["n_actions"] == 101 and row["voltage_step"] == 0.1 and row["run"] == "R3"
    for k in CRITERIA:
        assert k in row


def test_engine_choice():
    assert engine_in_use("reference") == "reference"
    assert engine_in_use("auto") in ("fast", "reference")
    with pytest.raises(UnknownNameError, match="engine 'warp'"):
        engine_in_use("warp")


@pytest.mark.slow
def test_study_on_the_papers_cart_is_deterministic():
    base = TrainConfig(integrator="paper-code")
    a = finer_voltage_study((1.0, 0.1), seeds=2, runs=("R3",), engine="reference", base=base)
    again = train_runs([base.replace(voltages=voltage_grid(5.0, 0.1), seed=1)],
                       engine="reference")
    assert outcome_row(again[0]) == a["rows"][3]
    assert a["n_runs"] == 4 and a["budget"]["max_steps_per_run"] == 150000
    one_volt = next(r for r in a["table"] if r["voltage_step"] == 1.0)
    # the paper's R3 result: exactly at r after one step of +5 V (paper-code), width 0
    assert one_volt["steady_start_median"] == 1 and one_volt["steady_width_median"] == 0
    assert one_volt["distance_to_target_median"] == 0 and one_volt["settled_share"] == 1.0
    assert one_volt["steady_width_ci_low"] == one_volt["steady_width_ci_high"] == 0.0
    md = table_markdown(a["table"])
    assert md.startswith("| run | integrator |") and "| R3 | paper-code | 0.1 | 101 |" in md


def test_summarize_rows_handles_undefined_criteria():
    rows = [{"run": "R1", "integrator": "euler", "voltage_step": 1.0, "n_actions": 11,
             "steady_start": s, "steady_width": None, "distance_to_target": 2.0,
             "settle_step": None} for s in (3, 3, None)]
    (t,) = summarize_rows(rows)
    assert t["seeds"] == 3 and t["settled_share"] == 0.0
    assert t["steady_start_n"] == 2 and t["steady_start_median"] == 3.0
    assert t["steady_start_ci_low"] == t["steady_start_ci_high"] == 3.0
    assert t["steady_width_n"] == 0 and np.isnan(t["steady_width_median"])
    assert "– (0/3)" in table_markdown([t])


def test_bootstrap_ci_known_answers():
    assert bootstrap_ci([2.5] * 7) == (2.5, 2.5)  # constant: degenerate interval
    assert bootstrap_ci([4.0]) == (4.0, 4.0)
    v = np.arange(20.0)
    lo, hi = bootstrap_ci(v, seed=1)
    assert (lo, hi) == bootstrap_ci(v, seed=1)  # deterministic
    assert lo < np.median(v) < hi and 0 <= lo and hi <= 19
    assert all(np.isnan(bootstrap_ci([np.nan, np.nan])))
