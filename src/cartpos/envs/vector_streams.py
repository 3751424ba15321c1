"""The start-state generators of a vector environment's sub-environments, held as arrays.

Each sub-environment of :class:`cartpos.envs.vector_env.CartPositionVectorEnv` has its own
generator, as each environment of a ``SyncVectorEnv`` has: the ``np_random`` that
``gymnasium.utils.seeding.np_random(seed)`` makes, a :class:`numpy.random.PCG64` seeded by
``SeedSequence(seed)``. A reset that draws the starts of thousands of sub-environments
through thousands of :class:`numpy.random.Generator` objects costs several microseconds per
sub-environment in Python; :class:`Streams` holds the 128-bit states of all those PCG64
generators in one array instead and advances the ones a reset needs in one compiled pass
(:func:`draw_uniform`), with NumPy's own algorithm (:mod:`cartpos.core.pcg64`, and
``low + (high - low) * u`` for ``uniform``). So
sub-environment ``i`` draws, to the bit, what ``Generator(PCG64(SeedSequence(s_i))).uniform``
draws, in the same order (a test compares them over many seeds).

A generator is seeded lazily, on its first draw: seeding thousands of fixed-start
sub-environments costs nothing. Unseeded, it is seeded from fresh OS entropy
(``SeedSequence()``), as a single environment's ``np_random`` is.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from cartpos.core.pcg64 import output, seed_states, step, to_double

__all__ = ["Streams", "draw_uniform", "seed_states"]


@njit(cache=True)
def draw_uniform(state, index, lows, spans, out):
    """Uniform draws ``out[j, c] = lows[c] + spans[c] * u`` from the streams of ``index``.

    For each ``j``, sub-environment ``index[j]`` draws ``lows.size`` doubles in order
    (``c = 0, 1, ...``: the position first, then the velocity), advancing its state.
    """
    for j in range(index.size):
        k = index[j]
        s_hi, s_lo, i_hi, i_lo = state[k, 0], state[k, 1], state[k, 2], state[k, 3]
        for c in range(lows.size):
            s_hi, s_lo = step(s_hi, s_lo, i_hi, i_lo)
            u = to_double(output(s_hi, s_lo))
            out[j, c] = lows[c] + spans[c] * u
        state[k, 0], state[k, 1] = s_hi, s_lo


class Streams:
    """The PCG64 generators of ``n`` sub-environments (see the module notes).

    Parameters
    ----------
    n : int
        Number of sub-environments.
    """

    def __init__(self, n: int) -> None:
        self.state = np.zeros((n, 4), dtype=np.uint64)
        self.ready = np.zeros(n, dtype=bool)
        self.seeds: list[int | None] = [None] * n
        self._all_ready = False
        self._bounds: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}

    def seed(self, i: int, seed: int | None) -> None:
        """Seed sub-environment ``i``'s generator with ``seed`` (on its next draw)."""
        self.seeds[i] = seed
        self.ready[i] = False
        self._all_ready = False

    def _prepare(self, index: np.ndarray) -> None:
        """Seed the generators of ``index`` that have not drawn since they were seeded."""
        if self._all_ready:
            return
        todo = index[~self.ready[index]]
        if not todo.size:
            return
        words = np.stack([np.random.SeedSequence(self.seeds[i]).generate_state(4, np.uint64)
                          for i in todo.tolist()])
        fresh = np.empty((todo.size, 4), dtype=np.uint64)
        seed_states(words, fresh)
        self.state[todo] = fresh
        self.ready[todo] = True
        self._all_ready = bool(self.ready.all())

    def uniform(self, index: np.ndarray, ranges: list[tuple[float, float]]) -> np.ndarray:
        """Draws of shape ``(index.size, len(ranges))``: ``Generator.uniform(low, high)`` each.

        Sub-environment ``index[j]`` draws the ranges in order, as one generator called
        ``len(ranges)`` times would.
        """
        index = np.ascontiguousarray(index, dtype=np.int64)
        self._prepare(index)
        key = tuple(ranges)
        if key not in self._bounds:
            self._bounds[key] = (np.array([lo for lo, _ in ranges], dtype=np.float64),
                                 np.array([hi - lo for lo, hi in ranges], dtype=np.float64))
        lows, spans = self._bounds[key]
        out = np.empty((index.size, lows.size))
        draw_uniform(self.state, index, lows, spans, out)
        return out

    def warm(self) -> None:
        """Load (or compile) the kernels now, not at the first reset that draws."""
        one = np.zeros((1, 4), dtype=np.uint64)
        seed_states(one, one.copy())
        draw_uniform(one, np.zeros(1, dtype=np.int64), np.zeros(1), np.ones(1),
                     np.empty((1, 1)))

    def generator(self, i: int) -> np.random.Generator:
        """A :class:`numpy.random.Generator` at sub-environment ``i``'s stream position.

        A copy: what it draws is what the sub-environment would draw next, but drawing from
        it does not advance the sub-environment's stream.
        """
        idx = np.array([i], dtype=np.int64)
        self._prepare(idx)
        bg = np.random.PCG64()
        s = self.state[i].tolist()
        bg.state = {"bit_generator": "PCG64",
                    "state": {"state": (s[0] << 64) | s[1], "inc": (s[2] << 64) | s[3]},
                    "has_uint32": 0, "uinteger": 0}
        return np.random.Generator(bg)
