"""Size estimates (cartpos.infra.resources), the --seeds summary and the commands' words."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy import stats

from cartpos.cli.human_text import describe_rollout, num
from cartpos.cli.main import main
from cartpos.cli.train import median_interval
from cartpos.infra.resources import (
    ResourceError,
    available_memory,
    check_memory,
    fmt_bytes,
    parse_size,
    state_bound,
    train_memory,
)
from cartpos.learn.train_config import TrainConfig, parse_voltages
from conftest import TINY_ARGS


def test_parse_size_and_the_limit_from_the_environment(monkeypatch):
    assert parse_size("2G") == 2 * 2**30 and parse_size("512M") == 512 * 2**20
    assert parse_size("1e9") == 10**9 and parse_size("1.5 GiB") == 3 * 2**29
    with pytest.raises(ResourceError, match="CARTPOS_MEMORY_LIMIT must be a size"):
        parse_size("lots")
    monkeypatch.setenv("CARTPOS_MEMORY_LIMIT", "1G")
    assert available_memory() == 2**30
    check_memory(0.8 * 2**30, "this")  # exactly at the margin: allowed
    with pytest.raises(ResourceError, match=r"this needs about 859 MB of memory, more than the "
                                            r"80% of the 1.07 GB available.*; less"):
        check_memory(0.8 * 2**30 + 1, "this", "less")
    assert fmt_bytes(float("inf")) == "an unbounded amount" and fmt_bytes(999) == "999 B"


def test_state_bound_is_the_lattice_of_paper_code(capsys):
    # paper-code, alpha = -1: x moves by dt beta V, a lattice of 2 m over [-10, 20]: 16 points
    paper = TrainConfig(integrator="paper-code")
    assert state_bound(paper) == 16
    assert state_bound(paper.replace(dt=0.1, reward="tent")) == 31
    assert state_bound(paper.replace(voltages=parse_voltages("step:0.5"))) == 31
    assert state_bound(paper.replace(integrator="euler")) == paper.max_steps + 1
    assert state_bound(paper.replace(state="bins:0.5")) == 62
    assert state_bound(paper.replace(alpha=-0.5)) == paper.max_steps + 1
    # and a trained run stays within it
    code = main(["train", "--seed", "2", "--json", "--integrator", "paper-code", *TINY_ARGS])
    assert code == 0 and json.loads(capsys.readouterr().out)["n_states"] <= 16


def test_seeds_memory_grows_only_by_the_summary_numbers():
    c = TrainConfig(integrator="paper-code")  # the lattice: a Q-table of 16 rows
    small = train_memory(c, "compiled", runs=1000, chunk=256, threads=2)
    large = train_memory(c, "compiled", runs=1_000_000, chunk=256, threads=2)
    assert large - small == 200 * (1_000_000 - 1000)
    # one run keeps every round's trajectory: 24 (steps + 1) + 12 bytes a round; 900 samples
    # x 30 rounds more cost exactly that (the lattice Q-table and the draws are the same)
    more = train_memory(c.replace(samples=1000), "compiled") - train_memory(c, "compiled")
    assert more == (24 * 51 + 12) * 900 * 30


def test_median_interval_is_the_binomial_order_statistic_interval():
    x = np.arange(100.0)[::-1]
    s = median_interval(np.append(x, np.nan))
    assert s["median"] == 49.5 and s["runs"] == 100
    ci = stats.quantile_test(x, q=49.5, p=0.5).confidence_interval(0.95)
    assert (s["ci_low"], s["ci_high"]) == (ci.low, ci.high)
    # hand check: the 95% interval of a median of 100 runs is [x(40), x(61)] (1-based)
    assert (s["ci_low"], s["ci_high"]) == (39.0, 60.0)
    few = median_interval([1.0, 2.0, 3.0])
    assert few["median"] == 2.0 and few["ci_low"] is None  # no 95% interval from 3 runs
    assert median_interval([np.nan])["median"] is None


def test_words_not_python_values():
    assert num(None) == "-" and num(1234567) == "1,234,567" and num(-0.0) == "0"
    assert num(0.123456, "m") == "0.1235 m"
    m = {"total_reward": None, "terminated": False, "settle_step": None,
         "steady_start": None, "n_steps": 50}
    words = describe_rollout(m, 50)
    assert words == "never stays within r ± 1 m; no steady state within 50 steps"
    m = {"total_reward": 230.0, "terminated": False, "settle_step": 4, "settle_time_s": 0.8,
         "settle_step_paper": 3, "steady_start": 4, "steady_time_s": 0.8, "steady_period": 1,
         "steady_width": 0.0, "distance_to_target": 0.0, "n_steps": 50}
    assert describe_rollout(m, 50) == (
        "total reward 230; within r ± 1 m from step 4 (0.8 s) (paper's count 3); steady "
        "state from step 4 (0.8 s), period 1 step, width 0 m, 0 m from r")


def test_human_output_of_train_and_control(capsys):
    assert main(["control", "--kp", "0.2"]) == 0
    out = capsys.readouterr().out
    assert out == ("p controller (kp 0.2 V/m) with euler (default), dt 0.2 s, 50 steps: within "
                   "r ± 1 m from step 36 (7.2 s) (paper's count 35); no steady state within 50 "
                   "steps; final x 9.912 m\n")
    assert main(["train", "--seeds", "0:8", "--out", "/dev/null/x", *TINY_ARGS]) == 2
    capsys.readouterr()
    assert main(["train", "--seeds", "0:8", "--jsonl", *TINY_ARGS]) == 0
    out, err = capsys.readouterr()
    assert len(out.splitlines()) == 8
    assert "None" not in err and "median [95% interval] over runs:" in err
    assert "trained R3 (sparse) with euler (default), dt 0.2 s, seeds 0:8 (8 runs" in err
    assert main(["train", "--seed", "0", "--json", *TINY_ARGS]) == 0
    capsys.readouterr()
