import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import cartpos
from cartpos.analysis.stats import bootstrap_ci
from cartpos.errors import ConfigError, UnknownNameError
from cartpos.learn.train_config import TrainConfig, voltage_grid
from cartpos.report.finer import (
    STEP_SIZES,
    TABLE_METRICS,
    finer_study,
    finer_voltage_study,
    stored_row,
    summarize_rows,
    table_markdown,
)
from cartpos.study.spec import load_study
from cartpos.study.store import count_runs, open_reader
from conftest import TINY_BUDGET


def test_voltage_grids():
    assert [len(voltage_grid(5.0, s)) for s in STEP_SIZES] == [11, 21, 101]
    g = voltage_grid(5.0, 0.1)
    assert g[0] == -5.0 and g[-1] == 5.0 and 0.0 in g and 0.3 in g and 0.1 in g
    assert voltage_grid(5.0, 0.5)[:3] == (-5.0, -4.5, -4.0)


def test_the_study_file_is_the_study_of_the_report():
    shipped = load_study("finer-voltages")
    same = finer_study(seeds=30, integrators=("paper-code", "euler", "exact"))
    assert [c.config_id for c in shipped.cells] == [c.config_id for c in same.cells]
    assert shipped.seeds == same.seeds == range(30) and shipped.n_runs == 810


def test_study_covers_runs_steps_seeds():
    s = finer_study(seeds=2, integrators=("paper-code", "euler"))
    cs = [c.config for c in s.cells]
    assert len(cs) == 3 * 2 * 3 and s.seeds == range(2)
    assert {len(c.voltages) for c in cs} == {11, 21, 101}
    assert all(c.voltages == voltage_grid(5.0, st)
               for c, st in zip(cs, STEP_SIZES * 6, strict=True))
    r2 = [c for c in cs if c.reward == "tent"]
    assert r2 and all(c.dt == 0.1 for c in r2)  # the paper's R2 uses dt = 0.1 s
    assert s.arms[:2] == ("R1 · paper-code · voltages=-5:5:1",
                          "R1 · paper-code · voltages=-5:5:0.5")
    with pytest.raises(UnknownNameError, match="paper run 'R9'"):
        finer_study(runs=("R9",))
    with pytest.raises(ConfigError, match="seeds must be a positive integer"):
        finer_study(seeds=0)


def test_engine_choice():
    with pytest.raises(UnknownNameError, match="engine 'warp'"):
        finer_voltage_study(seeds=1, engine="warp")


# Known values from the code before the finer study ran through the study runner
# (finer.train_runs over train_batch): R3, paper-code, the paper's protocol.
OLD_R3_ROWS = [
    {"voltage_step": 1.0, "seed": 0, "steady_start": 1, "steady_width": 0.0,
     "distance_to_target": 0.0, "settle_step": 1, "target_in_range": True,
     "total_reward": 250.0, "terminated": False, "converged_after": 53, "n_states": 16},
    {"voltage_step": 0.1, "seed": 0, "steady_start": 3, "steady_width": 0.0,
     "distance_to_target": 0.79999999999999893, "settle_step": 1, "target_in_range": False,
     "total_reward": 54.0, "terminated": False, "converged_after": 60, "n_states": 1423},
    {"voltage_step": 0.1, "seed": 1, "steady_start": 1, "steady_width": 1.0,
     "distance_to_target": 0.0, "settle_step": 1, "target_in_range": True,
     "total_reward": 150.0, "terminated": False, "converged_after": 59, "n_states": 1298},
]


@pytest.mark.slow
def test_study_on_the_papers_cart_is_deterministic_and_as_before(tmp_path):
    store = tmp_path / "finer.sqlite"
    a = finer_voltage_study((1.0, 0.1), seeds=2, integrators=("paper-code",), runs=("R3",),
                            store=store)
    assert a["n_runs"] == 4 and a["budget"]["max_steps_per_run"] == 150000
    assert a["engine"] == "compiled"  # the one engine vocabulary
    for old, row in zip(OLD_R3_ROWS, (a["rows"][0], a["rows"][2], a["rows"][3]), strict=True):
        assert {k: row[k] for k in old} == old
    one_volt = next(r for r in a["table"] if r["voltage_step"] == 1.0)
    # the paper's R3 result: exactly at r after one step of +5 V (paper-code), width 0
    assert one_volt["steady_start_median"] == 1 and one_volt["steady_width_median"] == 0
    assert one_volt["distance_to_target_median"] == 0 and one_volt["settled_share"] == 1.0
    assert one_volt["steady_width_ci_low"] == one_volt["steady_width_ci_high"] == 0.0
    md = table_markdown(a["table"])
    assert md.startswith("| run | integrator |") and "| R3 | paper-code | 0.1 | 101 |" in md
    # a rerun reads the same rows from the store (nothing trained), the reference engine too
    again = finer_voltage_study((1.0, 0.1), seeds=2, integrators=("paper-code",), runs=("R3",),
                                store=store)
    assert again["rows"] == a["rows"]
    ref = finer_voltage_study((1.0, 0.1), seeds=2, integrators=("paper-code",), runs=("R3",),
                              engine="reference", base=None)
    assert ref["rows"] == a["rows"] and ref["engine"] == "reference"


def test_rows_come_from_the_store_with_101_actions(tmp_path):
    store = tmp_path / "s.sqlite"
    res = finer_voltage_study((0.1,), seeds=1, runs=("R1",), base=TINY_BUDGET, store=store)
    (row,) = res["rows"]
    assert row["n_actions"] == 101 and row["voltage_step"] == 0.1 and row["run"] == "R1"
    for k in TABLE_METRICS:
        assert k in row
    reader = open_reader(store)
    ((cid, n),) = reader.counts().items()
    ((_, m),) = reader.read(cid, ("metrics",))
    reader.close()
    config = TrainConfig(reward="quadratic", integrator="paper-code",
                         voltages=voltage_grid(5.0, 0.1), **TINY_BUDGET)
    assert n == 1 and cid == config.record_id()
    assert stored_row(config, m) == row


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


KILLED = """
import sys
from cartpos.report.finer import finer_voltage_study
finer_voltage_study((1.0, 0.5), seeds=20, runs=("R1", "R3"), store=sys.argv[1], chunk_size=4,
                    base={"samples": 100, "rounds": 3, "steps": 15, "n_train": 120})
"""


@pytest.mark.slow  # over a CPU-second of its own (DEVELOPERS.md, the quick loop)
def test_killed_study_resumes_to_the_uninterrupted_rows(tmp_path):
    """SIGKILL the finer study after some chunks are stored; the rerun trains only the rest."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(Path(cartpos.__file__).resolve().parents[1]), os.environ.get("PYTHONPATH", "")])}
    store = tmp_path / "killed.sqlite"
    proc = subprocess.Popen([sys.executable, "-c", KILLED, str(store)], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    t0 = time.monotonic()
    while proc.poll() is None and time.monotonic() - t0 < 120:
        if count_runs(store) >= 8:
            break
        time.sleep(0.005)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    stored = count_runs(store)
    assert 8 <= stored < 80  # interrupted after some chunks
    kwargs = dict(step_sizes=(1.0, 0.5), seeds=20, runs=("R1", "R3"), chunk_size=4,
                  base={"samples": 100, "rounds": 3, "steps": 15, "n_train": 120})
    resumed = finer_voltage_study(**kwargs, store=store)
    whole = finer_voltage_study(**kwargs, store=tmp_path / "whole.sqlite")
    assert count_runs(store) == 80
    assert resumed["rows"] == whole["rows"] and resumed["table"] == whole["table"]
