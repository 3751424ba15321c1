"""The start-state generators of a vector environment's sub-environments, held as arrays.

Each sub-environment of :class:`cartpos.envs.vector_env.CartPositionVectorEnv` has its own
generator, as each environment of a ``SyncVectorEnv`` has: the ``np_random`` that
``gymnasium.utils.seeding.np_random(seed)`` makes, a :class:`numpy.random.PCG64` seeded by
``SeedSequence(seed)``. A reset that draws the starts of thousands of sub-environments
through thousands of :class:`numpy.random.Generator` objects costs several microseconds per
sub-environment in Python; :class:`Streams` holds the 128-bit states of all those PCG64
generators in one array instead and advances the ones a reset needs in one compiled pass
(:func:`draw_uniform`), with NumPy's own algorithm (the 128-bit LCG step, the XSL-RR output,
``(u >> 11) * 2**-53`` for a double and ``low + (high - low) * u`` for ``uniform``). So
sub-environment ``i`` draws, to the bit, what ``Generator(PCG64(SeedSequence(s_i))).uniform``
draws, in the same order (a test compares them over many seeds).

A generator is seeded lazily, on its first draw: seeding thousands of fixed-start
sub-environments costs nothing. Unseeded, it is seeded from fresh OS entropy
(``SeedSequence()``), as a single environment's ``np_random`` is.
"""

from __future__ import annotations

import numpy as np
from numba import njit

MULT_HI = np.uint64(2549297995355413924)
"""High 64 bits of PCG64's 128-bit LCG multiplier (NumPy's ``PCG_DEFAULT_MULTIPLIER_128``)."""

MULT_LO = np.uint64(4865540595714422341)
"""Low 64 bits of the multiplier."""

_M32 = np.uint64(0xFFFFFFFF)
_S32 = np.uint64(32)
_S58 = np.uint64(58)
_S11 = np.uint64(11)
_S63 = np.uint64(63)
_S64 = np.uint64(64)
_ONE = np.uint64(1)
_ZERO = np.uint64(0)
_TO_DOUBLE = 1.0 / 9007199254740992.0  # 2**-53, NumPy's next_double


@njit(cache=True, inline="always")
def _mulhi(a, b):
    """High 64 bits of the 128-bit product of two uint64."""
    a0, a1 = a & _M32, a >> _S32
    b0, b1 = b & _M32, b >> _S32
    p00, p01, p10, p11 = a0 * b0, a0 * b1, a1 * b0, a1 * b1
    mid = (p00 >> _S32) + (p01 & _M32) + (p10 & _M32)
    return p11 + (p01 >> _S32) + (p10 >> _S32) + (mid >> _S32)


@njit(cache=True, inline="always")
def _step(s_hi, s_lo, i_hi, i_lo):
    """One LCG step ``state * MULT + inc`` (mod 2**128), as ``(hi, lo)``."""
    lo = s_lo * MULT_LO
    hi = s_hi * MULT_LO + s_lo * MULT_HI + _mulhi(s_lo, MULT_LO)
    new_lo = lo + i_lo
    carry = _ONE if new_lo < lo else _ZERO
    return hi + i_hi + carry, new_lo


@njit(cache=True, inline="always")
def _output(s_hi, s_lo):
    """PCG64's XSL-RR output of a state."""
    x = s_hi ^ s_lo
    rot = s_hi >> _S58
    return (x >> rot) | (x << ((_S64 - rot) & _S63))


@njit(cache=True)
def seed_states(words, state):
    """Write the PCG64 states seeded by ``words`` (``SeedSequence.generate_state(4)``) rows.

    ``words[k]`` = ``(seed_hi, seed_lo, inc_hi, inc_lo)`` as NumPy's ``pcg64_set_seed``
    reads them; ``state[k]`` becomes ``(state_hi, state_lo, inc_hi, inc_lo)``.
    """
    for k in range(words.shape[0]):
        i_hi = (words[k, 2] << _ONE) | (words[k, 3] >> _S63)
        i_lo = (words[k, 3] << _ONE) | _ONE
        s_hi, s_lo = _step(_ZERO, _ZERO, i_hi, i_lo)
        lo = s_lo + words[k, 1]
        carry = _ONE if lo < s_lo else _ZERO
        s_hi, s_lo = _step(s_hi + words[k, 0] + carry, lo, i_hi, i_lo)
        state[k, 0], state[k, 1], state[k, 2], state[k, 3] = s_hi, s_lo, i_hi, i_lo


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
            s_hi, s_lo = _step(s_hi, s_lo, i_hi, i_lo)
            u = (_output(s_hi, s_lo) >> _S11) * _TO_DOUBLE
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
