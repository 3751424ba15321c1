"""The compiled exploration draws against NumPy: PCG64's primitives and the engine's fold.

:func:`cartpos.learn.engine.draws.draw_folded` must write, to the bit, what the reference's
:func:`cartpos.learn.qlearning.draw_exploration` draws, folded with the schedule
(``a[t]`` where ``u[t] <= eps[t]``, else -1); the action counts include 1 (NumPy draws
nothing) and counts whose Lemire threshold rejects about a third of the 32-bit outputs, so the
rejection path and its hand-over from the two-at-a-time loop are exercised.
"""

from __future__ import annotations

import numpy as np
import pytest
from numba import njit

from cartpos.core.pcg64 import lemire_threshold, mulhi, seed_states, seed_words, spawn_words
from cartpos.learn.engine.draws import draw_folded, exploration_words
from cartpos.learn.engine.pack import schedule
from cartpos.learn.qlearning import draw_exploration
from cartpos.learn.train_config import TrainConfig

THIRD = 1431655766
"""``2**32 // 3 + 1``: Lemire's threshold ``(2**32 - n) % n`` rejects about 1/3 of outputs."""


def reference_fold(seed: int, eps: np.ndarray, n_actions: int) -> np.ndarray:
    u, a = draw_exploration(seed, eps.size, n_actions)
    return np.where(u <= eps, a, -1).astype(np.int32)


@njit
def _mulhi(a, b):
    return mulhi(a, b)


def test_mulhi_is_the_high_half_of_the_exact_product():
    pairs = [(0, 0), (1, 1), (2**64 - 1, 2**64 - 1), (2**63, 2), (2**64 - 1, 2),
             (4865540595714422341, 12345678901234567890)]
    for a, b in pairs:
        assert int(_mulhi(np.uint64(a), np.uint64(b))) == (a * b) >> 64


def test_seeded_state_is_numpys():
    words = np.stack([np.random.SeedSequence(s).generate_state(4, np.uint64)
                      for s in range(20)])
    state = np.empty_like(words)
    seed_states(words, state)
    for s in range(20):
        st = np.random.PCG64(np.random.SeedSequence(s)).state["state"]
        assert int(state[s, 0]) << 64 | int(state[s, 1]) == st["state"]
        assert int(state[s, 2]) << 64 | int(state[s, 3]) == st["inc"]


def test_spawn_words_are_seedsequence_spawns():
    # seeds of 1 to 7 32-bit words (padded to the pool of 4, or longer), mixed in one call
    seeds = [0, 1, 7, 2**32 - 1, 2**32, 2**64 + 5, 2**96 + 3, 2**128 - 1, 2**128,
             2**200 + 12345, *range(100, 110)]
    for child in range(3):
        got = spawn_words(seeds, child)
        assert got.shape == (len(seeds), 4) and got.dtype == np.uint64
        for row, seed in zip(got, seeds, strict=True):
            want = np.random.SeedSequence(seed).spawn(child + 1)[child].generate_state(
                4, np.uint64)
            np.testing.assert_array_equal(row, want)


def test_seed_words_hand_values():
    assert seed_words(0) == [0]
    assert seed_words(2**32 + 7) == [7, 1]
    with pytest.raises(ValueError, match="a seed must be >= 0, got -1"):
        seed_words(-1)


def test_lemire_threshold_hand_values():
    # (2**32 - n) % n: 2**32 = 4 (mod 11), = 1 (mod 3), = 0 (mod 2)
    assert [int(lemire_threshold(n)) for n in (11, 3, 2, 1)] == [4, 1, 0, 0]
    assert int(lemire_threshold(THIRD)) == 2**32 - 2 * THIRD


@pytest.mark.parametrize("n_actions", [1, 2, 3, 11, 101, THIRD, 2**31])
def test_fold_matches_the_reference_to_the_bit(n_actions):
    rng = np.random.default_rng(0)
    for seed in (0, 1, 7, 123456789, 2**40 + 3):
        for n in (0, 1, 2, 3, 8, 1001):
            eps = rng.random(n)
            out = np.full(n + 3, 99, np.int32)
            draw_folded(exploration_words([seed])[0], eps, n_actions, out)
            np.testing.assert_array_equal(out[:n], reference_fold(seed, eps, n_actions))
            assert (out[n:] == 99).all()  # nothing past the schedule is written


def test_fold_of_the_paper_schedule_matches_over_seeds():
    eps = schedule(TrainConfig())
    out = np.empty(eps.size, np.int32)
    for seed in range(12):
        draw_folded(exploration_words([seed])[0], eps, 11, out)
        ref = reference_fold(seed, eps, 11)
        np.testing.assert_array_equal(out, ref)
    assert (ref >= 0).any() and (ref == -1).any()  # both branches are taken


def test_rejections_follow_lemire_on_the_raw_32_bit_stream():
    # the action stream's raw 32-bit outputs (integers over the whole 32-bit range take them
    # as they come), and Lemire's method by hand: (r * n) >> 32 unless (r * n) mod 2**32 < thr
    n_steps, n = 64, THIRD
    child = np.random.SeedSequence(3).spawn(2)[1]
    raw = np.random.Generator(np.random.PCG64(child)).integers(0, 2**32, 3 * n_steps,
                                                               dtype=np.uint32)
    thr = 2**32 - 2 * n
    want, rejected, k = [], 0, 0
    while len(want) < n_steps:
        m = int(raw[k]) * n
        k += 1
        if m % 2**32 < thr:
            rejected += 1
            continue
        want.append(m >> 32)
    assert rejected >= 5  # about a third of 64 or more
    out = np.empty(n_steps, np.int32)
    draw_folded(exploration_words([3])[0], np.ones(n_steps), n, out)
    np.testing.assert_array_equal(out, want)
