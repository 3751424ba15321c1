"""The engine's exploration draws, compiled: the reference's numbers, folded, with no arrays.

The reference draws a run's exploration with :func:`cartpos.learn.qlearning.draw_exploration`:
``u = Generator(PCG64(child 0)).random(n)`` and
``a = Generator(PCG64(child 1)).integers(0, n_actions, n, dtype=int32)``, and explores at
step ``t`` when ``u[t] <= eps[t]``. The kernels need only the fold of the two: ``a[t]`` where
the run explores, else -1 (greedy). :func:`draw_folded` seeds both generators from the
run's seed and steps them itself (:mod:`cartpos.core.pcg64`, NumPy's algorithms, no
SeedSequence or Generator object) and writes the fold straight into the run's
slice of the chunk's buffer: no ``u`` or ``a`` array is made, and the two streams advance side
by side in one pass. A test ties it to :func:`~cartpos.learn.qlearning.draw_exploration` to
the bit over many seeds, action counts and lengths, the rejections of Lemire's method
included.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from cartpos.core.pcg64 import (
    M32,
    S32,
    child_words,
    lemire_threshold,
    output,
    seed_state,
    seed_words,
    step,
    to_double,
)
from cartpos.learn.qlearning import ACTION_CHILD, UNIFORM_CHILD

_GREEDY = np.int32(-1)
_NONE = np.uint64(0)


def entropy_words(seed: int) -> np.ndarray:
    """The seed as :func:`draw_folded` takes it: its 32-bit words (uint32), lowest first."""
    return np.array(seed_words(seed), np.uint32)


@njit(cache=True, nogil=True)
def draw_folded(entropy, eps, n_actions, out):
    """Write ``out[t]`` = the random action if the run explores at step ``t``, else -1.

    Parameters
    ----------
    entropy : numpy.ndarray
        The run's seed, as :func:`entropy_words` gives it; the two streams are seeded as
        :func:`~cartpos.learn.qlearning.exploration_seeds` seeds them
        (:func:`cartpos.core.pcg64.child_words`).
    eps : numpy.ndarray
        Epsilon at each step ``t < eps.size`` (float64).
    n_actions : int
        Actions to draw from (``1 <= n_actions <= 2**31``).
    out : numpy.ndarray
        ``int32``, at least ``eps.size`` long; its first ``eps.size`` entries are written.
    """
    words = np.empty((2, 4), np.uint64)
    child_words(entropy, entropy.size, UNIFORM_CHILD, words[0])
    child_words(entropy, entropy.size, ACTION_CHILD, words[1])
    uh, ul, uih, uil = seed_state(words[0, 0], words[0, 1], words[0, 2], words[0, 3])
    ah, al, aih, ail = seed_state(words[1, 0], words[1, 1], words[1, 2], words[1, 3])
    n = eps.size
    if n_actions == 1:  # NumPy draws nothing for integers(0, 1)
        for t in range(n):
            uh, ul = step(uh, ul, uih, uil)
            out[t] = np.int32(0) if to_double(output(uh, ul)) <= eps[t] else _GREEDY
        return
    na = np.uint64(n_actions)
    thr = lemire_threshold(n_actions)
    t = 0
    # two steps per 64-bit output of the action stream (its low half, then its high half),
    # while neither half is rejected
    while t + 1 < n:
        ah2, al2 = step(ah, al, aih, ail)
        r = output(ah2, al2)
        m0 = (r & M32) * na
        m1 = (r >> S32) * na
        if (m0 & M32) < thr or (m1 & M32) < thr:
            break  # a rejection: the rest one 32-bit half at a time
        ah, al = ah2, al2
        uh, ul = step(uh, ul, uih, uil)
        u0 = to_double(output(uh, ul))
        uh, ul = step(uh, ul, uih, uil)
        u1 = to_double(output(uh, ul))
        out[t] = np.int32(m0 >> S32) if u0 <= eps[t] else _GREEDY
        out[t + 1] = np.int32(m1 >> S32) if u1 <= eps[t + 1] else _GREEDY
        t += 2
    have = False  # PCG64's next_uint32 buffer: the high half of the last output, unused
    half = _NONE
    while t < n:
        uh, ul = step(uh, ul, uih, uil)
        u = to_double(output(uh, ul))
        while True:
            if have:
                r = half
                have = False
            else:
                ah, al = step(ah, al, aih, ail)
                full = output(ah, al)
                half = full >> S32
                have = True
                r = full & M32
            m = r * na
            if (m & M32) >= thr:
                break
        out[t] = np.int32(m >> S32) if u <= eps[t] else _GREEDY
        t += 1
