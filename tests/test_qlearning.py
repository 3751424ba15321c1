import numpy as np
import pytest

from cartpos.core.keying import float_bits, parse_keying
from cartpos.errors import ConfigError, UnstableStepError
from cartpos.learn.qlearning import draw_exploration, exploration_arrays, train_reference
from cartpos.learn.train_config import TrainConfig, voltage_grid
from conftest import SMALL_BUDGET


def test_exploration_draws_deterministic_and_spawned():
    u1, a1 = draw_exploration(7, 100, 11)
    u2, a2 = draw_exploration(7, 100, 11)
    assert np.array_equal(u1, u2) and np.array_equal(a1, a2)
    u3, _ = draw_exploration(8, 100, 11)
    assert not np.array_equal(u1, u3)
    u4, a4 = draw_exploration(7, 100, 101)  # more actions: same uniforms
    assert np.array_equal(u1, u4) and a4.max() < 101 and a1.max() < 11


def test_exploration_only_while_epsilon_positive():
    eps, u, a = exploration_arrays(TrainConfig())
    assert eps.size == u.size == a.size == 30000
    eps, _, _ = exploration_arrays(TrainConfig(schedule="exponential"))
    assert eps.size == TrainConfig().max_steps == 150000


def test_paper_protocol_bounds():
    r = train_reference(TrainConfig(seed=3))
    assert r.total_steps <= 150000
    assert r.round_lengths.max() <= 50 and r.round_lengths.min() >= 1
    assert r.total_steps == int(r.round_lengths.sum())
    assert r.learning_curve.shape == (100,)
    np.testing.assert_allclose(r.learning_curve, r.round_totals.reshape(100, 30).mean(axis=1))
    # every round starts at rest at 0
    assert np.all(r.positions[:, 0] == 0.0)


def test_first_sample_is_random_and_mostly_leaves_bounds_fast():
    # the paper's sample 1 (claim 5): its carts leave the bounds within 10 steps (paper-code)
    r = train_reference(TrainConfig(reward="quadratic", integrator="paper-code", seed=0))
    first = r.round_lengths[:30]
    assert np.median(first) <= 10


def test_q_update_by_hand_one_step():
    # eps0 = 0: greedy from the start; action 0 (V=-5) from x=0 under paper-code goes to -10
    # (inside the closed bounds), then -20: out of bounds, terminal, no bootstrap.
    cfg = TrainConfig(reward="quadratic", integrator="paper-code", epsilon0=0.0, samples=1,
                      rounds=1, steps=5)
    r = train_reference(cfg)
    assert r.positions[0, :3].tolist() == [0.0, -10.0, -20.0]
    assert r.round_lengths[0] == 2
    q0 = 0.05 * (-400.0 + 0.9 * 0.0)  # state 0, action 0: reward -(−10−10)^2, next row zeros
    q1 = 0.05 * (-900.0)  # state -10, action 0: terminal
    assert r.q[0, 0] == q0 and r.q[1, 0] == q1
    assert np.count_nonzero(r.q) == 2
    assert r.keys[:, 0].tolist() == [float_bits(0.0), float_bits(-10.0)]


def test_truncation_bootstraps():
    # one step per round, greedy: reach x=-10 (inside, paper-code), truncated, so bootstrap
    cfg = TrainConfig(reward="sparse", integrator="paper-code", epsilon0=0.0, samples=1,
                      rounds=2, steps=1, gamma=0.5)
    r = train_reference(cfg)
    assert r.round_lengths.tolist() == [1, 1]
    # first update 0 (sparse reward 0 at -10); second the same: Q stays 0 but rows exist
    assert r.q.shape[0] == 2


def test_bins_keying_shares_rows():
    cfg = TrainConfig(integrator="euler", state="bins:1", **SMALL_BUDGET)
    r = train_reference(cfg)
    assert r.q.shape[0] <= 31 + 1  # at most one row per 1-m bin of [-10, 20]
    assert set(r.keys[:, 1].tolist()) == {0}


def test_position_velocity_keying():
    cfg = TrainConfig(integrator="exact", state="bins:0.5,2", observation="position-velocity",
                      **SMALL_BUDGET)
    r = train_reference(cfg)
    assert len(set(r.keys[:, 1].tolist())) > 1


def test_finer_voltages_run():
    cfg = TrainConfig(voltages=voltage_grid(5, 0.1), **SMALL_BUDGET)
    r = train_reference(cfg)
    assert r.q.shape[1] == 101


def test_run_twice_identical():
    cfg = TrainConfig(reward="tent", dt=0.1, integrator="euler", seed=11, **SMALL_BUDGET)
    a, b = train_reference(cfg), train_reference(cfg)
    assert np.array_equal(a.q, b.q) and np.array_equal(a.keys, b.keys)
    assert np.array_equal(a.positions, b.positions, equal_nan=True)


def test_greedy_policy_matches_greedy_rollout():
    r = train_reference(TrainConfig(seed=2))
    pol = r.policy()
    x, v = 0.0, 0.0
    for k in range(5):
        assert pol(x, v, k) == r.greedy.voltages[k]
        x, v = r.greedy.positions[k + 1], r.greedy.velocities[k + 1]


@pytest.mark.parametrize("kwargs,err,match", [
    ({"lr": 0.0}, ConfigError, r"lr must lie in \(0, 1\]"),
    ({"gamma": 1.5}, ConfigError, r"gamma must lie in \[0, 1\]"),
    ({"samples": 0}, ConfigError, "samples must be >= 1"),
    ({"steps": 2.5}, ConfigError, "steps must be an integer"),
    ({"seed": -1}, ConfigError, "seed must be >= 0"),
    ({"state": "grid"}, ConfigError, "unknown state keying 'grid'"),
    ({"state": "bins:-1"}, ConfigError, "widths > 0"),
    ({"observation": "velocity"}, ConfigError, "unknown observation 'velocity'"),
    ({"voltages": (1.0, 1.0)}, ConfigError, "distinct"),
    ({"integrator": "euler", "dt": 2.5}, UnstableStepError, "unstable"),
])
def test_bad_configs(kwargs, err, match):
    with pytest.raises(err, match=match):
        TrainConfig(**kwargs)


def test_config_roundtrip():
    cfg = TrainConfig(reward="R2", dt=0.1, state="bins:0.25")
    assert cfg.reward == "tent"
    assert TrainConfig.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(ConfigError, match="unknown config field"):
        TrainConfig.from_dict({"rewards": "tent"})


def test_record_id_is_stable_and_distinguishes_configs():
    a, b = TrainConfig(seed=1), TrainConfig(seed=1)
    assert a.record_id() == b.record_id() and len(a.record_id()) == 16
    assert a.record_id() != a.replace(seed=2).record_id()
    assert TrainConfig.from_dict(a.to_dict()).record_id() == a.record_id()
    with pytest.raises(ConfigError, match="a config must be a mapping, got list"):
        TrainConfig.from_dict([1, 2])


def test_parse_keying():
    k = parse_keying("bins:0.5,2", "position-velocity")
    assert (k.kind, k.width, k.vwidth, k.use_velocity) == ("bins", 0.5, 2.0, True)
    assert k.key(0.0, -0.1, -10.0) == (20, -1)
    e = parse_keying("exact")
    assert e.key(-0.0, 0.0, -10.0) == e.key(0.0, 5.0, -10.0)


def test_rollout_and_qlearning_do_not_import_each_other():
    import subprocess
    import sys

    code = ("import sys, cartpos.learn.trajectory\n"
            "print('cartpos.learn.qlearning' in sys.modules)\n"
            "from cartpos.learn.qlearning import Rollout\n"
            "from cartpos.learn.trajectory import Rollout as R2\n"
            "print(Rollout is R2)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.split()
    assert out == ["False", "True"]
