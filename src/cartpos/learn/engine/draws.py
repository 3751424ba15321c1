"""The engine's exploration draws, compiled: the reference's numbers, folded, with no arrays.

The reference draws a run's exploration with :func:`cartpos.learn.qlearning.draw_exploration`:
``u = Generator(PCG64(child 0)).random(n)`` and
``a = Generator(PCG64(child 1)).integers(0, n_actions, n, dtype=int32)``, and explores at
step ``t`` when ``u[t] <= eps[t]``. The kernels need only the fold of the two: ``a[t]`` where
the run explores, else -1 (greedy). :func:`exploration_words` seeds the streams of a whole
chunk at once and :func:`draw_folded` steps them itself (:mod:`cartpos.core.pcg64`, NumPy's
algorithms, no SeedSequence or Generator object per run), writing the fold straight into the
run's slice of the chunk's buffer: no ``u`` or ``a`` array is made, and the two streams
advance side by side in one pass. A test ties them to
:func:`~cartpos.learn.qlearning.draw_exploration` to the bit over many seeds, action counts
and lengths, the rejections of Lemire's method included.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from cartpos.core.pcg64 import (
    M32,
    S32,
    lemire_threshold,
    output,
    seed_state,
    spawn_words,
    step,
    to_double,
)
from cartpos.learn.qlearning import ACTION_CHILD, UNIFORM_CHILD

_GREEDY = np.int32(-1)
_NONE = np.uint64(0)


def exploration_words(seeds) -> np.ndarray:
    """The seed words of the runs' two exploration streams: ``(len(seeds), 2, 4)`` uint64.

    Row ``[i, 0]`` seeds run ``i``'s uniforms, ``[i, 1]`` its actions
    (:func:`~cartpos.learn.qlearning.exploration_seeds`), as ``PCG64`` reads them
    (``SeedSequence.generate_state(4, uint64)``, by :func:`cartpos.core.pcg64.spawn_words`).
    """
    return np.stack([spawn_words(seeds, UNIFORM_CHILD), spawn_words(seeds, ACTION_CHILD)],
                    axis=1)


@njit(cache=True, nogil=True)
def draw_folded(words, eps, n_actions, out):
    """Write ``out[t]`` = the random action if the run explores at step ``t``, else -1.

    Parameters
    ----------
    words : numpy.ndarray
        ``(2, 4)`` uint64: the run's row of :func:`exploration_words`.
    eps : numpy.ndarray
        Epsilon at each step ``t < eps.size`` (float64).
    n_actions : int
        Actions to draw from (``1 <= n_actions <= 2**31``).
    out : numpy.ndarray
        ``int32``, at least ``eps.size`` long; its first ``eps.size`` entries are written.
    """
    uh, ul, uih, uil = seed_state(words[0, 0], words[0, 1], words[0, 2], words[0, 3])
    ah, al, aih, ail = seed_state(words[1, 0], words[1, 1], words[1, 2], words[1, 3])
    na = np.uint64(n_actions)
    thr = lemire_threshold(n_actions)
    have = False  # PCG64's next_uint32 buffer: the high half of the last output, unused
    half = _NONE
    for t in range(eps.size):
        uh, ul = step(uh, ul, uih, uil)
        u = to_double(output(uh, ul))
        a = np.int32(0)
        if n_actions > 1:  # NumPy draws nothing for integers(0, 1)
            while True:  # Lemire's method on 32-bit outputs, low half first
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
            a = np.int32(m >> S32)
        out[t] = a if u <= eps[t] else _GREEDY
