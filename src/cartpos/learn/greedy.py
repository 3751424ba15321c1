"""The greedy choice over a Q-table row: one source for the reference loop and the kernels.

A row is ``q[base:base + na]`` of a table (the reference passes one row, ``base`` 0). The
compiled kernels call these very functions, compiled by
:func:`~cartpos.learn.engine.jitted.jit_same`; the reference loop calls them as plain Python
(:func:`cartpos.learn.qlearning.pick_action`), so ties are broken alike, to the bit.

The random tie draw is SplitMix64's output function (:func:`mix64`) of the run's tie key plus
a counter, in ``uint64`` arithmetic that wraps modulo 2^64: numba's ``uint64`` when compiled,
NumPy's ``uint64`` scalars in Python (whose callers silence NumPy's overflow warning, as the
wrap-around is the arithmetic meant).
"""

from __future__ import annotations

import numpy as np

JIT_INLINE = ("row_argmax", "mix64")
"""Functions numba inlines into the kernels (see :func:`~cartpos.learn.engine.jitted.jit_same`)."""


def row_argmax(q, base, na):
    """Index of the largest of ``q[base:base + na]``, ties to the lowest (``numpy.argmax``)."""
    best = q[base]
    arg = 0
    for j in range(1, na):
        y = q[base + j]
        gt = y > best
        best = y if gt else best
        arg = j if gt else arg
    return arg


def mix64(z):
    """SplitMix64's output function of ``uint64`` ``z`` (wrapping modulo 2^64)."""
    z = z + np.uint64(0x9E3779B97F4A7C15)
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return z ^ (z >> np.uint64(31))


def tie_pick(q, base, na, ties, tkey, counter):
    """Greedy action of ``q[base:base + na]`` under tie rule ``ties`` 1 (last) or 2 (random).

    The random rule picks the ``mix64(tkey + counter) % m``-th of the ``m`` tied actions, in
    index order. ``base < 0``: an unseen state (every action tied).
    """
    if base < 0:
        if ties == 1:
            return na - 1
        return np.int64(mix64(tkey + np.uint64(counter)) % np.uint64(na))
    best = q[base]
    for j in range(1, na):
        best = max(best, q[base + j])
    m = 0
    last = 0
    for j in range(na):
        if q[base + j] == best:
            m += 1
            last = j
    if ties == 1 or m == 1:
        return last
    c = np.int64(mix64(tkey + np.uint64(counter)) % np.uint64(m))
    for j in range(na):
        if q[base + j] == best:
            if c == 0:
                return j
            c -= 1
    return last
