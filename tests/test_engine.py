"""The compiled engine against the reference loop, to the bit."""

from __future__ import annotations

import itertools
import re

import numpy as np
import pytest

from cartpos.core.dynamics import INTEGRATORS
from cartpos.errors import ConfigError, UnstableStepError
from cartpos.learn.engine import BatchResult, train_batch, train_one
from cartpos.learn.engine import batch as engine_batch
from cartpos.learn.engine import pack as engine_pack
from cartpos.learn.qlearning import exploration_schedule, train_reference
from cartpos.learn.train_config import TrainConfig, voltage_grid
from cartpos.learn.trajectory import rollout
from cartpos.rewards import REWARDS
from conftest import SMALL_BUDGET

KEYINGS = [
    ("exact", "position"),
    ("bins:0.5", "position"),
    ("bins:0.5,2", "position-velocity"),
    ("exact", "position-velocity"),
]
SEEDS = (0, 7)


def small_configs() -> list[TrainConfig]:
    return [
        TrainConfig(reward=r, integrator=i, state=k, observation=o, seed=s, **SMALL_BUDGET)
        for r, i, (k, o), s in itertools.product(REWARDS, INTEGRATORS, KEYINGS, SEEDS)
    ]


def assert_same_result(fast, ref) -> None:
    for name in ("learning_curve", "round_totals", "round_lengths", "q", "keys"):
        a, b = getattr(fast, name), getattr(ref, name)
        assert a.dtype == b.dtype and a.shape == b.shape, name
        assert np.array_equal(a, b), name
    for name in ("positions", "velocities", "voltages"):
        assert np.array_equal(getattr(fast, name), getattr(ref, name), equal_nan=True), name
    for name in ("positions", "velocities", "voltages", "rewards"):
        assert np.array_equal(getattr(fast.greedy, name), getattr(ref.greedy, name)), name
    assert fast.greedy.terminated == ref.greedy.terminated
    assert fast.greedy.dt == ref.greedy.dt
    assert fast.total_steps == ref.total_steps


@pytest.fixture(scope="module")
def references() -> dict:
    return {c: train_reference(c) for c in small_configs()}


@pytest.mark.parametrize("config", small_configs(), ids=lambda c: (
    f"{c.reward}-{c.integrator}-{c.state}-{c.observation}-s{c.seed}"))
def test_train_one_matches_reference(config, references):
    assert_same_result(train_one(config), references[config])


@pytest.mark.parametrize("reward", ["R1", "R2", "R3"])
def test_paper_protocol_parity(reward):
    # the full paper protocol (100 x 30 x 50, n_train 30000), paper-code integrator
    c = TrainConfig(reward=reward, integrator="paper-code", seed=3,
                    dt=0.1 if reward == "R2" else 0.2)
    ref = train_reference(c)
    fast = train_one(c)
    assert_same_result(fast, ref)
    assert ref.total_steps > 30000


def test_many_states_grow_storage():
    # euler + exact keys sees hundreds of states even on a short protocol (growth by doubling)
    c = TrainConfig(integrator="euler", reward="quadratic", samples=20, rounds=10, steps=30,
                    n_train=3000, seed=5)
    ref = train_reference(c)
    assert ref.q.shape[0] > 1000
    assert_same_result(train_one(c), ref)


def mixed_configs() -> list[TrainConfig]:
    base = small_configs()[::5]
    extra = [
        TrainConfig(voltages=voltage_grid(5, 0.5), seed=11, **SMALL_BUDGET),
        TrainConfig(voltages=(-1.0, 0.0, 1.0), integrator="exact", reward="tent", seed=12,
                    **SMALL_BUDGET),
        TrainConfig(lr=0.3, gamma=0.5, schedule="exponential", eps_min=0.05, seed=13,
                    **SMALL_BUDGET),
        TrainConfig(schedule="linear", epsilon0=0.5, alpha=-1.5, beta=4.0, dt=0.05,
                    target=5.0, x_min=-3.0, x_max=8.0, integrator="semi-implicit", seed=14,
                    **SMALL_BUDGET),
        TrainConfig(x0=1.0, v0=0.5, state="bins:0.25", integrator="exact", seed=15, **SMALL_BUDGET),
        TrainConfig(epsilon0=0.0, seed=16, **SMALL_BUDGET),
    ]
    return base + extra


def test_batch_matches_train_one():
    configs = mixed_configs()
    kept = (1, 4, 6)
    b = train_batch(configs, keep_samples=kept, return_q=True, threads=2, chunk_size=4)
    assert isinstance(b, BatchResult) and len(b) == len(configs)
    assert b.kept_samples == kept
    rounds, steps = SMALL_BUDGET["rounds"], SMALL_BUDGET["steps"]
    assert b.kept_positions.shape == (len(configs), 3, rounds, steps + 1)
    assert b.kept_voltages.shape == (len(configs), 3, rounds, steps)
    assert b.round_lengths.dtype == np.int32 and b.total_steps.dtype == np.int64
    for i, c in enumerate(configs):
        f = train_one(c)
        assert np.array_equal(b.learning_curves[i], f.learning_curve)
        assert np.array_equal(b.round_totals[i], f.round_totals)
        assert np.array_equal(b.round_lengths[i], f.round_lengths)
        for j, s in enumerate(kept):
            rows = f.sample_rounds(s)
            assert np.array_equal(b.kept_positions[i, j], f.positions[rows], equal_nan=True)
            assert np.array_equal(b.kept_velocities[i, j], f.velocities[rows], equal_nan=True)
            assert np.array_equal(b.kept_voltages[i, j], f.voltages[rows], equal_nan=True)
        g = b.greedy_rollout(i)
        for name in ("positions", "velocities", "voltages", "rewards"):
            assert np.array_equal(getattr(g, name), getattr(f.greedy, name)), name
        assert g.terminated == f.greedy.terminated == bool(b.greedy_terminated[i])
        assert b.total_steps[i] == f.total_steps
        assert b.n_states[i] == f.q.shape[0]
        q, keys = b.q_tables[i]
        assert np.array_equal(q, f.q) and np.array_equal(keys, f.keys)


def test_batch_q_overflow_path(monkeypatch):
    # a Q-table larger than the copy buffer is trained again alone: same table
    monkeypatch.setattr(engine_batch, "Q_ARENA_ROWS", 4)
    configs = [TrainConfig(integrator="exact", seed=s, **SMALL_BUDGET) for s in range(3)]
    b = train_batch(configs, return_q=True)
    for i, c in enumerate(configs):
        f = train_one(c)
        assert f.q.shape[0] > 4
        assert np.array_equal(b.q_tables[i][0], f.q)
        assert np.array_equal(b.q_tables[i][1], f.keys)


def test_batch_deterministic_and_thread_independent():
    configs = [TrainConfig(seed=s, **SMALL_BUDGET) for s in range(6)] + mixed_configs()[:4]
    a = train_batch(configs, keep_samples=(2,), threads=1)
    b = train_batch(configs, keep_samples=(2,), threads=2, chunk_size=3)
    for name in ("learning_curves", "round_totals", "round_lengths", "kept_positions",
                 "greedy_positions", "greedy_voltages", "greedy_rewards", "total_steps",
                 "n_states", "greedy_terminated"):
        assert np.array_equal(getattr(a, name), getattr(b, name), equal_nan=True), name
    assert a.q_tables is None and a.eval_positions is None


def test_eval_carts_match_rollout_of_greedy_policy():
    configs = [
        TrainConfig(seed=1, **SMALL_BUDGET),
        TrainConfig(seed=2, integrator="exact", reward="quadratic", **SMALL_BUDGET),
        TrainConfig(seed=3, integrator="euler", state="bins:0.5,2",
                    observation="position-velocity", reward="tent", **SMALL_BUDGET),
    ]
    carts = np.array([[-1.0, 10.0], [-1.01, 10.0], [-0.9, 9.5]])
    b = train_batch(configs, eval_carts=carts, return_q=True)
    assert b.eval_positions.shape == (3, 3, SMALL_BUDGET["steps"] + 1)
    assert b.eval_voltages.shape == (3, 3, SMALL_BUDGET["steps"])
    assert b.eval_terminated.shape == (3, 3)
    for i, c in enumerate(configs):
        policy = train_one(c).policy()
        for j, (alpha, beta) in enumerate(carts):
            ro = rollout(policy, c.cart.replace(alpha=alpha, beta=beta), c.integrator, c.steps,
                         reward=c.reward)
            n = ro.voltages.size
            assert np.array_equal(b.eval_positions[i, j, :n + 1], ro.positions)
            assert np.all(np.isnan(b.eval_positions[i, j, n + 1:]))
            assert np.array_equal(b.eval_voltages[i, j, :n], ro.voltages)
            assert bool(b.eval_terminated[i, j]) == ro.terminated
            e = b.eval_rollout(i, j)
            assert np.array_equal(e.velocities, ro.velocities)
            assert np.array_equal(e.rewards, ro.rewards)
        # eval cart equal to the training cart reproduces the validation rollout
        g = b.greedy_rollout(i)
        assert np.array_equal(b.eval_positions[i, 0, :g.positions.size], g.positions)


def test_unseen_state_uses_action_zero_and_is_not_inserted():
    # epsilon 0, one round of one step: the only seen state is x0; the greedy rollout on a
    # cart that starts elsewhere meets only unseen states and applies voltages[0]
    c = TrainConfig(epsilon0=0.0, samples=1, rounds=1, steps=3, n_train=1, x0=0.5)
    b = train_batch([c], eval_carts=[[-1.0, 10.0]], return_q=True)
    f = train_one(c)
    assert b.n_states[0] == f.q.shape[0]
    assert np.array_equal(b.q_tables[0][0], f.q)


def test_positive_schedule_equals_reference_schedule():
    for kw in ({}, {"n_train": 400, "samples": 6}, {"schedule": "linear", "epsilon0": 0.3},
               {"schedule": "exponential", "n_train": 100, "samples": 2},
               {"epsilon0": 0.0}, {"n_train": 10**6, "samples": 3}):
        c = TrainConfig(**kw)
        assert np.array_equal(engine_pack.positive_schedule(c), exploration_schedule(c)), kw


def test_progress_callback_counts_runs():
    seen = []
    train_batch([TrainConfig(seed=s, **SMALL_BUDGET) for s in range(5)], progress=seen.append,
                chunk_size=2)
    assert seen == [2, 4, 5]


def test_batch_errors():
    with pytest.raises(ConfigError, match="samples/rounds/steps"):
        train_batch([TrainConfig(**SMALL_BUDGET), TrainConfig(**{**SMALL_BUDGET, "samples": 7})])
    with pytest.raises(ConfigError, match="at least one config"):
        train_batch([])
    with pytest.raises(ConfigError, match=r"keep_samples entry 7 is outside 1\.\.6"):
        train_batch([TrainConfig(**SMALL_BUDGET)], keep_samples=(7,))
    with pytest.raises(ConfigError, match="duplicates"):
        train_batch([TrainConfig(**SMALL_BUDGET)], keep_samples=(2, 2))
    with pytest.raises(ConfigError, match=r"shape \(n, 2\)"):
        train_batch([TrainConfig(**SMALL_BUDGET)], eval_carts=np.zeros((2, 3)))
    with pytest.raises(UnstableStepError, match="paper-code"):  # |1 + alpha| = 1.5 > 1
        train_batch([TrainConfig(**SMALL_BUDGET, integrator="paper-code")],
                    eval_carts=[[-2.5, 10.0]])
    with pytest.raises(ConfigError, match="threads"):
        train_batch([TrainConfig(**SMALL_BUDGET)], threads=0)
    with pytest.raises(ConfigError, match="expected a TrainConfig"):
        train_batch([{"seed": 1}])
    b = train_batch([TrainConfig(**SMALL_BUDGET)])
    with pytest.raises(ConfigError, match="without eval_carts"):
        b.eval_rollout(0, 0)


@pytest.mark.slow
def test_second_process_loads_kernels_from_disk_cache():
    import subprocess
    import sys

    code = (
        "from cartpos.cli.main import main\n"
        "from cartpos.learn.engine import kernels\n"
        "main(['train', '--samples', '2', '--rounds', '2', '--steps', '5', '--n-train', '10',"
        " '--seed', '1', '--json'])\n"
        "s = kernels.batch_kernel.stats\n"
        "print(sum(s.cache_hits.values()), sum(s.cache_misses.values()))\n"
    )
    runs = [subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                           check=True) for _ in range(2)]
    hits, misses = map(int, runs[-1].stdout.split()[-2:])
    assert hits >= 1 and misses == 0
    assert "compil" not in runs[-1].stderr  # nothing compiled: nothing said


def test_ensure_compiled_is_a_stage_that_says_so_only_when_it_compiles(tmp_path, monkeypatch,
                                                                      capsys):
    import importlib
    import sys

    from cartpos.learn.engine import compile as engine_compile

    (tmp_path / "cp_tiny_kernel.py").write_text(
        "from numba import njit\n\n\n@njit(cache=True)\ndef twice(x):\n    return 2.0 * x\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    tiny = importlib.import_module("cp_tiny_kernel")
    from numba import float64

    monkeypatch.setattr(engine_compile, "kernel_signatures",
                        lambda *specialisation: [(tiny.twice, (float64,))])
    monkeypatch.setattr(engine_compile, "_READY", set())
    assert engine_compile._is_cached(tiny.twice, (float64,)) is False
    monkeypatch.setattr(engine_compile, "_times_path", lambda: tmp_path / "compile_s.json")
    spent = engine_compile.ensure_compiled()
    err = [ln for ln in capsys.readouterr().err.splitlines() if "so far" not in ln]
    assert len(err) == 2 and spent > 0.0  # (a heartbeat "... so far" line if it took > 2 s)
    stamp = r"\d\d:\d\d:\d\d "  # stderr is not a terminal here: timestamped lines
    assert re.match(stamp + r"cartpos: compiling the default engine \(.+; "
                    r"about (\d+ min )?\d+ s of wall time here, from .+\) \.\.\.$", err[0]), err[0]
    assert re.match(stamp + "cartpos: compiled the default engine in ", err[1]), err[1]
    assert engine_compile._is_cached(tiny.twice, (float64,)) is True
    monkeypatch.setattr(engine_compile, "_READY", set())
    assert engine_compile.ensure_compiled() == 0.0  # loaded: silent
    assert capsys.readouterr().err == ""
    sys.modules.pop("cp_tiny_kernel", None)


def test_workspace_reuse_across_runs_of_different_shapes():
    # one worker trains them all in turn: a many-state run, then fewer actions, then more
    configs = [
        TrainConfig(integrator="euler", reward="quadratic", voltages=voltage_grid(5, 0.5),
                    seed=21, **SMALL_BUDGET),
        TrainConfig(voltages=(-1.0, 0.0, 1.0), seed=22, **SMALL_BUDGET),
        TrainConfig(integrator="exact", state="exact", observation="position-velocity",
                    seed=23, **SMALL_BUDGET),
        TrainConfig(voltages=voltage_grid(5, 0.25), state="bins:0.5", seed=24, **SMALL_BUDGET),
        TrainConfig(seed=25, **SMALL_BUDGET),
    ]
    b = train_batch(configs, threads=1, return_q=True, keep_samples=(3,))
    for i, c in enumerate(configs):
        f = train_one(c)
        assert np.array_equal(b.round_totals[i], f.round_totals)
        assert np.array_equal(b.q_tables[i][0], f.q)
        assert np.array_equal(b.q_tables[i][1], f.keys)
        assert np.array_equal(b.kept_positions[i, 0], f.positions[f.sample_rounds(3)],
                              equal_nan=True)


def test_draws_go_into_a_large_enough_buffer_with_the_same_numbers():
    configs = [TrainConfig(seed=s, **SMALL_BUDGET) for s in (3, 4, 5)]
    plans = engine_batch._plans(configs)

    def draws(buffer=None):
        ip = engine_pack.pack(configs, plans, 11)[0]
        return engine_pack.draw(configs, ip, None, buffer), ip

    fresh, ip = draws()
    big = np.full(fresh.size + 5, 7, np.int32)
    into, ip_big = draws(big)
    assert into.base is big and np.array_equal(into, fresh)
    assert np.array_equal(ip, ip_big)
    small = np.full(fresh.size - 1, 7, np.int32)
    other, _ = draws(small)
    assert other.base is not small and np.array_equal(other, fresh)
    assert np.all(small == 7)  # a buffer too small is left alone


def test_consecutive_runs_are_trained_into_the_batch_outputs(monkeypatch):
    # a chunk of consecutive runs is written by the kernel in place; a chunk whose runs are
    # interleaved with another table's (dense bins, hashed exact keys) is copied in; both
    # give the bits of train_one
    copied: list[int] = []
    real_put = engine_pack.Outputs.put

    def put(self, idx, part):
        copied.append(len(idx))
        return real_put(self, idx, part)

    monkeypatch.setattr(engine_pack.Outputs, "put", put)
    same = [TrainConfig(seed=s, **SMALL_BUDGET) for s in range(6)]
    b = train_batch(same, threads=2, chunk_size=2)
    assert copied == []
    mixed = [TrainConfig(integrator="euler", state=("bins:0.5", "exact")[s % 2], seed=s,
                         **SMALL_BUDGET) for s in range(6)]
    m = train_batch(mixed, threads=2, chunk_size=2)
    assert copied == [2, 2]  # runs 0, 2 and 1, 3; the chunks of run 4 and of run 5 in place
    for batch, configs in ((b, same), (m, mixed)):
        for i, c in enumerate(configs):
            f = train_one(c)
            assert np.array_equal(batch.round_totals[i], f.round_totals)
            assert np.array_equal(batch.round_lengths[i], f.round_lengths)
            assert np.array_equal(batch.learning_curves[i], f.learning_curve)
