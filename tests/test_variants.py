"""Implementation variants (TrainConfig switches): records, hand-derived rounds, engine parity.

The hand-derived rounds use a cart on which every step is a whole number of metres:
``paper-code`` with ``alpha = -1`` gives ``v' = beta V`` and ``x' = x + dt beta V``, so with
``beta = 10``, ``dt = 0.1`` and ``V = +-1`` the cart moves by exactly 1 m. The reward is the
position reached (``expr:x_next``), epsilon is 0 (every action greedy, nothing drawn),
``lr = gamma = 0.5``, three steps from 0, and action 0 is ``V = +1``, action 1 ``V = -1``.
"""

from __future__ import annotations

import numpy as np
import pytest

from cartpos.core import keying
from cartpos.core.schedules import clock_schedule
from cartpos.errors import CartposError
from cartpos.learn import greedy
from cartpos.learn.engine import kernels as K
from cartpos.learn.engine import train_batch, train_one
from cartpos.learn.qlearning import (
    GreedyPolicy,
    draw_exploration,
    exploration_schedule,
    mix64,
    pick_action,
    tie_key,
    train_reference,
)
from cartpos.learn.train_config import VARIANT_DEFAULTS, TrainConfig
from conftest import SMALL_BUDGET
from test_engine import assert_same_result

HAND = dict(integrator="paper-code", alpha=-1.0, beta=10.0, dt=0.1, x0=0.0, target=1.0,
            voltages=(1.0, -1.0),
            samples=1, rounds=1, steps=3, epsilon0=0.0, lr=0.5, gamma=0.5,
            reward="expr:x_next")


def hand(**kw) -> TrainConfig:
    return TrainConfig(**{**HAND, **kw})


def q_of(result, x: float) -> list[float]:
    """The Q-row of exact position ``x``."""
    k = TrainConfig().keying.key(x, 0.0, -10.0)
    rows = [i for i, key in enumerate(result.keys.tolist()) if tuple(key) == k]
    assert len(rows) == 1, x
    return result.q[rows[0]].tolist()


def both(config: TrainConfig):
    ref = train_reference(config)
    assert_same_result(train_one(config), ref)
    return ref


# ---------------------------------------------------------------------- records
def test_default_record_is_unchanged():
    # record ids of the code before the variant fields existed
    assert TrainConfig().record_id() == "81cd597fe1859a24"
    assert TrainConfig(reward="quadratic", integrator="paper-code", seed=3).record_id() == \
        "43d615fff7b0ecc1"
    assert not set(VARIANT_DEFAULTS) & set(TrainConfig().to_dict())


@pytest.mark.parametrize("change", [
    {"ties": "last"}, {"ties": "random"}, {"reward_of": "left"}, {"on_leave": "bootstrap"},
    {"on_cut": "terminal"}, {"q_init": 1.0}, {"eps_clock": "round"}, {"eps_clock": "sample"},
    {"bounds_check": "before"}, {"state": "round:1"}, {"state": "round:0.1"},
])
def test_variant_round_trips_and_changes_the_id(change):
    c = TrainConfig(**change)
    d = c.to_dict()
    assert all(d[k] == v for k, v in change.items())
    assert TrainConfig.from_dict(d) == c
    assert c.record_id() != TrainConfig().record_id()
    assert c.variant() == {k: v for k, v in change.items() if k != "state"}


@pytest.mark.parametrize("change, match", [
    ({"ties": "middle"}, "ties"), ({"reward_of": "next"}, "reward_of"),
    ({"on_leave": "x"}, "on_leave"), ({"on_cut": "x"}, "on_cut"),
    ({"eps_clock": "episode"}, "eps_clock"), ({"bounds_check": "never"}, "bounds_check"),
    ({"q_init": float("nan")}, "q_init"), ({"state": "round:0"}, "round:W"),
    ({"state": "round:1e-30"}, "too narrow"),
])
def test_bad_variant_values_are_refused(change, match):
    with pytest.raises(CartposError, match=match):
        TrainConfig(**change)


# ---------------------------------------------------------------------- the random rule
def test_mix64_is_splitmix64_and_the_kernel_agrees():
    assert mix64(0) == 0xE220A8397B1DCDAF  # SplitMix64's first output from state 0
    for z in (0, 1, 12345, 2**63, 2**64 - 1, tie_key(7)):
        assert int(K.mix64(np.uint64(z))) == mix64(z)


def test_the_tie_rules_are_one_source_for_both_engines():
    # the kernels compile the very functions the reference calls (jit_same), no retyped twin
    for name in ("row_argmax", "mix64", "tie_pick"):
        assert getattr(K, name).py_func.__code__ is getattr(greedy, name).__code__, name
    assert K.state_key.py_func.__code__ is keying.state_key.__code__
    for args in [(1, True, 10.3, -2.5, 0.0, 0.5, 0.25), (2, False, -3.5, 0.0, 0.0, 1.0, 1.0),
                 (1, False, 1e300, 0.0, 0.0, 1e-10, 1.0), (0, True, -0.0, 7.25, 0.0, 0.0, 0.0)]:
        assert tuple(map(int, K.state_key(*args))) == tuple(map(int, keying.state_key(*args)))
    assert keying.state_key(1, False, 1e300, 0.0, 0.0, 1e-10, 1.0)[0] == keying.KEY_OVERFLOW
    row = [1.0, 3.0, 0.0, 3.0, 3.0]
    key = tie_key(3)
    for ties in (1, 2):
        for counter in (0, 17, 2**40):
            want = K.tie_pick(np.array(row), 0, 5, ties, np.uint64(key), counter)
            assert pick_action(row, ties, key, counter) == want
    assert K.row_argmax(np.array(row), 0, 5) == pick_action(row, 0, key, 0) == 1


def test_tie_key_leaves_the_exploration_streams_alone():
    u, _ = draw_exploration(5, 10, 11)
    ss = np.random.SeedSequence(5).spawn(3)
    assert np.array_equal(np.random.Generator(np.random.PCG64(ss[0])).random(10), u)
    assert tie_key(5) == int(ss[2].generate_state(1, np.uint64)[0]) != tie_key(6)


def test_pick_action_rules():
    row = [1.0, 3.0, 0.0, 3.0, 3.0]
    assert pick_action(row, 0, 0, 0) == 1
    assert pick_action(row, 1, 0, 0) == 4
    key = tie_key(3)
    assert pick_action(row, 2, key, 17) == [1, 3, 4][mix64(key + 17) % 3]
    assert pick_action([0.0, 2.0], 2, key, 17) == 1  # a single maximum is not a tie


def test_unseen_state_follows_the_tie_rule():
    empty = np.zeros((0, 3)), np.zeros((0, 2), np.int64)
    kw = dict(keying=TrainConfig().keying, x_min=-10.0, voltages=(-1.0, 0.0, 1.0))
    assert GreedyPolicy(*empty, **kw)(0.0, 0.0) == -1.0
    assert GreedyPolicy(*empty, **kw, ties="last")(0.0, 0.0) == 1.0
    pol = GreedyPolicy(*empty, **kw, ties="random", tie_key=9, counter=100)
    assert pol(0.0, 0.0, 2) == kw["voltages"][mix64(9 + 102) % 3]


# ---------------------------------------------------------------------- hand-derived rounds
def test_hand_default_round():
    # every row all-zero when first met, so argmax goes to V = +1: x = 1, 2, 3, rewards 1, 2, 3
    # Q(0,+1) = 0.5 (1 + 0.5 * 0) = 0.5; Q(1,+1) = 1; Q(2,+1) = 1.5; row 3 created, zeros
    r = both(hand())
    assert r.positions[0].tolist() == [0, 1, 2, 3]
    assert r.round_totals.tolist() == [6.0]
    assert q_of(r, 0.0) == [0.5, 0.0] and q_of(r, 1.0) == [1.0, 0.0]
    assert q_of(r, 2.0) == [1.5, 0.0] and q_of(r, 3.0) == [0.0, 0.0]


def test_hand_ties_last():
    # ties to the last action, V = -1: x = -1, -2, -3, rewards -1, -2, -3
    r = both(hand(ties="last"))
    assert r.positions[0].tolist() == [0, -1, -2, -3]
    assert r.round_totals.tolist() == [-6.0]
    assert q_of(r, 0.0) == [0.0, -0.5] and q_of(r, -2.0) == [0.0, -1.5]
    # the validation rollout: Q(0) = [0, -0.5] prefers +1, then unseen 1 ties to -1
    assert r.greedy.positions[:4].tolist() == [0, 1, 0, 1]


def test_hand_ties_random():
    # each step's state is new (seeds 6 and 8), so both actions tie: a_t = mix64(key + t) % 2;
    # seed 6 draws +1, +1, -1 (x = 1, 2, 1), seed 8 draws -1, -1, +1 (x = -1, -2, -1)
    for seed, moves in ((6, [1, 1, -1]), (8, [-1, -1, 1])):
        key = tie_key(seed)
        assert [1 - 2 * (mix64(key + t) % 2) for t in range(3)] == moves
        r = both(hand(ties="random", seed=seed))
        assert r.voltages[0].tolist() == [float(m) for m in moves]
        x = np.cumsum([0, *moves])
        assert r.positions[0].tolist() == x.tolist()
        assert q_of(r, 0.0)[0 if moves[0] > 0 else 1] == 0.5 * x[1]


def test_hand_reward_of_state_left():
    # rewards 0, 1, 2 (positions left); Q(0,+1) = 0 keeps row 0 tied, V = +1 throughout
    r = both(hand(reward_of="left"))
    assert r.round_totals.tolist() == [3.0]
    assert q_of(r, 0.0) == [0.0, 0.0] and q_of(r, 1.0) == [0.5, 0.0]
    assert q_of(r, 2.0) == [1.0, 0.0]
    assert r.greedy.rewards.tolist()[:3] == [0.0, 1.0, 2.0]


def test_hand_q_init():
    # rows start at 1: Q(0,+1) = 1 + 0.5 (1 + 0.5 * 1 - 1) = 1.25; Q(1,+1) = 1.75; Q(2,+1) = 2.25
    r = both(hand(q_init=1.0))
    assert q_of(r, 0.0) == [1.25, 1.0] and q_of(r, 1.0) == [1.75, 1.0]
    assert q_of(r, 2.0) == [2.25, 1.0] and q_of(r, 3.0) == [1.0, 1.0]


def test_hand_on_cut_terminal():
    # with rows at 1, the cut last step's target is r = 3, not 3 + 0.5 * 1:
    # Q(2,+1) = 1 + 0.5 (3 - 1) = 2 (bootstrap: 2.25)
    r = both(hand(q_init=1.0, on_cut="terminal"))
    assert q_of(r, 2.0) == [2.0, 1.0] and q_of(r, 1.0) == [1.75, 1.0]


def test_hand_on_leave():
    # x_max = 2.5: the third step leaves at x = 3 (reward 3). Terminal: Q(2,+1) = 1 + 0.5 (3 - 1)
    # = 2 and no row for 3; bootstrap: 1 + 0.5 (3 + 0.5 * 1 - 1) = 2.25 and a row for 3
    term = both(hand(q_init=1.0, x_max=2.5))
    boot = both(hand(q_init=1.0, x_max=2.5, on_leave="bootstrap"))
    assert q_of(term, 2.0) == [2.0, 1.0] and term.q.shape[0] == 3
    assert q_of(boot, 2.0) == [2.25, 1.0] and q_of(boot, 3.0) == [1.0, 1.0]
    assert term.round_lengths.tolist() == boot.round_lengths.tolist() == [3]


def test_hand_bounds_check_before():
    # x_max = 2.5: the leaving step gets no reward and no update: total 1 + 2, Q(2) stays 0
    after = both(hand(x_max=2.5))
    before = both(hand(x_max=2.5, bounds_check="before"))
    assert after.round_totals.tolist() == [6.0] and q_of(after, 2.0) == [1.5, 0.0]
    assert before.round_totals.tolist() == [3.0] and q_of(before, 2.0) == [0.0, 0.0]
    assert before.positions[0].tolist() == [0, 1, 2, 3] and before.round_lengths[0] == 3
    assert before.greedy.rewards.tolist() == [1.0, 2.0, 0.0]


def test_hand_state_rounded_to_1m():
    # dt = 0.05: steps of 0.5 m, x = 0.5, 1.0, 1.5 keyed 1, 1, 2 (floor(x + 0.5)).
    # Q(k0,+1) = 0.5 * 0.5 = 0.25; Q(k1,+1) = 0.5 (1 + 0.5 * 0) = 0.5, then at x = 1.0 (same
    # row) 0.5 + 0.5 (1.5 + 0.5 * 0 - 0.5) = 1.0
    r = both(hand(dt=0.05, state="round:1"))
    assert r.keys.tolist() == [[0, 0], [1, 0], [2, 0]]
    assert r.q.tolist() == [[0.25, 0.0], [1.0, 0.0], [0.0, 0.0]]
    tenth = both(hand(dt=0.05, state="round:0.1"))
    assert tenth.keys[:, 0].tolist() == [0, 5, 10, 15]


def test_hand_epsilon_clock_round():
    # 2 rounds, n_train = 1 round: round 0 explores at all 3 of its slots (eps 1), round 1 none.
    # Under the step clock with n_train = 1 only the first step explores.
    c = hand(rounds=2, epsilon0=1.0, schedule="linear", n_train=1, eps_clock="round", seed=4)
    eps = exploration_schedule(c)
    assert eps.tolist() == [1.0, 1.0, 1.0]
    _, a = draw_exploration(4, 3, 2)
    r = both(c)
    assert r.voltages[0].tolist() == [c.voltages[j] for j in a]
    step = exploration_schedule(c.replace(eps_clock="step"))
    assert step.tolist() == [1.0]


def test_epsilon_clock_sample_and_units():
    assert clock_schedule("linear", "sample", 2, 1, 2, n_train=2).tolist() == [1, 1, .5, .5]
    c = TrainConfig(samples=4, rounds=2, steps=3, schedule="linear", n_train=2,
                    eps_clock="sample")
    assert exploration_schedule(c).tolist() == [1.0] * 6 + [0.5] * 6


# ---------------------------------------------------------------------- engine parity
VARIANTS = [
    {}, {"ties": "last"}, {"ties": "random"}, {"reward_of": "left"},
    {"on_leave": "bootstrap"}, {"on_cut": "terminal"}, {"q_init": 1.0}, {"q_init": -2.5},
    {"eps_clock": "round", "n_train": 40}, {"eps_clock": "sample", "n_train": 4},
    {"state": "round:1"}, {"state": "round:0.1"}, {"state": "round:0.5,2",
                                                   "observation": "position-velocity"},
    {"bounds_check": "before"}, {"voltages": (-5.0, -4.0, -3.0, -2.0, -1.0, 1.0, 2.0, 3.0, 4.0,
                                             5.0)},
    {"ties": "random", "q_init": 1.0, "on_leave": "bootstrap"},
    {"reward_of": "left", "bounds_check": "before", "eps_clock": "round", "n_train": 40},
]


@pytest.mark.parametrize("integrator", ["paper-code", "euler"])
@pytest.mark.parametrize("reward", ["quadratic", "tent", "sparse", "expr:-abs(x_next - r)"])
@pytest.mark.parametrize("variant", VARIANTS, ids=lambda v: ",".join(f"{k}={v[k]}" for k in v)
                         or "default")
def test_variant_parity(variant, reward, integrator):
    for seed in (0, 5):
        c = TrainConfig(reward=reward, integrator=integrator, seed=seed,
                        **{**SMALL_BUDGET, **variant})
        assert_same_result(train_one(c), train_reference(c))


def test_mixed_variant_batch_with_eval_carts():
    configs = [TrainConfig(reward="sparse", integrator="paper-code", seed=s,
                           **{**SMALL_BUDGET, **v}) for s, v in enumerate(VARIANTS)]
    carts = np.array([[-1.01, 10.0]])
    b = train_batch(configs, keep_samples=(1,), eval_carts=carts, return_q=True)
    for i, c in enumerate(configs):
        ref = train_reference(c)
        assert np.array_equal(b.round_totals[i], ref.round_totals)
        assert np.array_equal(b.q_tables[i][0], ref.q)
        assert np.array_equal(b.greedy_rollout(i).rewards, ref.greedy.rewards)
        from cartpos.learn.qlearning import rollout_reward
        from cartpos.learn.trajectory import rollout
        ev = rollout(ref.policy(), c.cart.replace(alpha=-1.01), c.integrator, c.steps,
                     reward=rollout_reward(c))
        assert np.array_equal(b.eval_rollout(i, 0).positions, ev.positions)
        assert np.array_equal(b.eval_rollout(i, 0).rewards, ev.rewards)


def test_study_keys_and_description_of_variants():
    from cartpos.study.spec import describe_config, study_from_dict

    spec = study_from_dict({"name": "v", "seeds": "0:2", "grid": {
        "ties": ["first", "random"], "q_init": [0.0, 1.0], "state": ["exact", "round:1"]}})
    assert len(spec.cells) == 8
    c = spec.cells[-1].config
    assert (c.ties, c.q_init, c.state) == ("random", 1.0, "round:1")
    assert describe_config(c) == "state=round:1, ties=random, q_init=1"
    assert spec.cells[0].config_id == TrainConfig().record_id()
