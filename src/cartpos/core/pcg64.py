"""NumPy's PCG64 generator in compiled code, bit for bit: seeding, doubles and bounded ints.

Where compiled code needs the numbers a :class:`numpy.random.Generator` over
:class:`numpy.random.PCG64` would draw, without a Python object per stream or an array per
draw, it steps the generator itself with these functions (numba, ``cache=True``), with
NumPy's own algorithms:

* the state: a 128-bit LCG ``state * MULT + inc`` (mod 2**128), held as ``(hi, lo)`` uint64
  halves, the product's high half from one 64 x 64 -> 128-bit multiply (:func:`mulhi`);
* seeding: ``pcg64_set_seed`` of the four words ``SeedSequence.generate_state(4, uint64)``
  (:func:`seed_state`), and those words themselves for the children of
  ``SeedSequence(seed).spawn(n)`` (:func:`child_words`: NumPy's hash mixing of the seed's
  32-bit words and the child's spawn key);
* a 64-bit output: XSL-RR (:func:`output`); a double: ``(u >> 11) * 2**-53``
  (``Generator.random``);
* a bounded ``int32`` (``Generator.integers(0, n, dtype=np.int32)``): Lemire's method on
  32-bit outputs, each 64-bit output giving its low half first and its high half next
  (PCG64's ``next_uint32`` buffer), with the rejection NumPy makes (:func:`lemire_threshold`).

Users: :mod:`cartpos.envs.vector_streams` (the vector env's start-state streams) and
:mod:`cartpos.learn.engine.draws` (the engine's exploration draws). Tests compare both with
NumPy over many seeds.
"""

from __future__ import annotations

import numpy as np
from llvmlite import ir
from numba import njit
from numba.core import types
from numba.extending import intrinsic

MULT_HI = np.uint64(2549297995355413924)
"""High 64 bits of PCG64's 128-bit LCG multiplier (NumPy's ``PCG_DEFAULT_MULTIPLIER_128``)."""

MULT_LO = np.uint64(4865540595714422341)
"""Low 64 bits of the multiplier."""

M32 = np.uint64(0xFFFFFFFF)
"""The low 32 bits of a uint64."""
S32 = np.uint64(32)
_S58 = np.uint64(58)
_S11 = np.uint64(11)
_S63 = np.uint64(63)
_S64 = np.uint64(64)
_ONE = np.uint64(1)
_ZERO = np.uint64(0)
_TO_DOUBLE = 1.0 / 9007199254740992.0  # 2**-53, NumPy's next_double


@intrinsic
def mulhi(typingctx, a, b):
    """High 64 bits of the 128-bit product of two uint64 (one machine multiply)."""
    sig = types.uint64(types.uint64, types.uint64)

    def codegen(context, builder, signature, args):
        wide = ir.IntType(128)
        prod = builder.mul(builder.zext(args[0], wide), builder.zext(args[1], wide))
        return builder.trunc(builder.lshr(prod, ir.Constant(wide, 64)), ir.IntType(64))

    return sig, codegen


@njit(cache=True, inline="always")
def step(s_hi, s_lo, i_hi, i_lo):
    """One LCG step ``state * MULT + inc`` (mod 2**128), as ``(hi, lo)``."""
    lo = s_lo * MULT_LO
    hi = s_hi * MULT_LO + s_lo * MULT_HI + mulhi(s_lo, MULT_LO)
    new_lo = lo + i_lo
    carry = _ONE if new_lo < lo else _ZERO
    return hi + i_hi + carry, new_lo


@njit(cache=True, inline="always")
def output(s_hi, s_lo):
    """PCG64's XSL-RR output of a state (a uint64)."""
    x = s_hi ^ s_lo
    rot = s_hi >> _S58
    return (x >> rot) | (x << ((_S64 - rot) & _S63))


@njit(cache=True, inline="always")
def to_double(u):
    """The double in ``[0, 1)`` NumPy makes of a 64-bit output: ``(u >> 11) * 2**-53``."""
    return (u >> _S11) * _TO_DOUBLE


@njit(cache=True, inline="always")
def seed_state(w0, w1, w2, w3):
    """The state ``(s_hi, s_lo, i_hi, i_lo)`` NumPy's ``pcg64_set_seed`` makes of four words.

    ``w0 .. w3`` are ``SeedSequence.generate_state(4, np.uint64)``: the seed's high and low
    halves, then the increment's.
    """
    i_hi = (w2 << _ONE) | (w3 >> _S63)
    i_lo = (w3 << _ONE) | _ONE
    s_hi, s_lo = step(_ZERO, _ZERO, i_hi, i_lo)
    lo = s_lo + w1
    carry = _ONE if lo < s_lo else _ZERO
    s_hi, s_lo = step(s_hi + w0 + carry, lo, i_hi, i_lo)
    return s_hi, s_lo, i_hi, i_lo


@njit(cache=True)
def seed_states(words, state):
    """Write the PCG64 states seeded by ``words`` (``SeedSequence.generate_state(4)``) rows.

    ``words[k]`` = ``(seed_hi, seed_lo, inc_hi, inc_lo)`` as NumPy's ``pcg64_set_seed``
    reads them; ``state[k]`` becomes ``(state_hi, state_lo, inc_hi, inc_lo)``.
    """
    for k in range(words.shape[0]):
        s_hi, s_lo, i_hi, i_lo = seed_state(words[k, 0], words[k, 1], words[k, 2],
                                            words[k, 3])
        state[k, 0], state[k, 1], state[k, 2], state[k, 3] = s_hi, s_lo, i_hi, i_lo

@njit(cache=True, inline="always")
def lemire_threshold(n):
    """The rejection threshold of Lemire's method for ``integers(0, n)`` on 32 bits (uint64).

    A 32-bit output ``r`` gives ``(r * n) >> 32`` unless ``(r * n) mod 2**32`` is below
    ``(2**32 - n) mod n`` (NumPy's ``(UINT32_MAX - rng) % rng_excl`` with ``rng = n - 1``);
    then the next output is tried. ``1 <= n <= 2**31``.

    Examples
    --------
    >>> int(lemire_threshold(11)), int(lemire_threshold(2)), int(lemire_threshold(3))
    (4, 0, 1)
    """
    return np.uint64((0xFFFFFFFF - (n - 1)) % n)


# ---------------------------------------------------------------- SeedSequence
# SeedSequence's 32-bit arithmetic, done in uint64 and masked to 32 bits (numba widens
# small integers, so a uint32 product would not wrap at 2**32)
_POOL = 4  # SeedSequence's default pool size (32-bit words)
_INIT_A = np.uint64(0x43B0D7E5)
_MULT_A = np.uint64(0x931E8875)
_INIT_B = np.uint64(0x8B51F9DD)
_MULT_B = np.uint64(0x58F38DED)
_MIX_L = np.uint64(0xCA01F9DD)
_MIX_R = np.uint64(0x4973F715)
_X16 = np.uint64(16)


def seed_words(seed: int) -> list[int]:
    """The 32-bit words SeedSequence takes from an int entropy, lowest first (``[0]`` for 0).

    Raises
    ------
    ValueError
        If ``seed`` is negative (SeedSequence refuses it too).
    """
    if seed < 0:
        raise ValueError(f"a seed must be >= 0, got {seed}")
    words = []
    while True:
        words.append(seed & 0xFFFFFFFF)
        seed >>= 32
        if not seed:
            return words


@njit(cache=True, inline="always")
def _hashmix(value, h):
    """NumPy's ``hashmix``: returns the mixed word and the advanced multiplier."""
    value = value ^ h
    h = (h * _MULT_A) & M32
    value = (value * h) & M32
    return value ^ (value >> _X16), h


@njit(cache=True, inline="always")
def _mix(x, y):
    r = (_MIX_L * x - _MIX_R * y) & M32
    return r ^ (r >> _X16)


@njit(cache=True)
def child_words(entropy, n_words, child, out):
    """``SeedSequence(seed).spawn(child + 1)[child].generate_state(4, uint64)`` into ``out``.

    ``entropy`` (uint32) is :func:`seed_words` of the seed, its first ``n_words`` used;
    ``out`` is 4 uint64. The child's entropy is the seed's words, zero-padded to the pool of
    4, then the spawn key ``child``; the pool is NumPy's ``mix_entropy`` of it and the state
    its ``generate_state``, pairs of 32-bit words read as little-endian uint64.
    """
    m = max(n_words, _POOL)
    ent = np.zeros(m + 1, np.uint64)
    for k in range(n_words):
        ent[k] = entropy[k]
    ent[m] = np.uint64(child)
    pool = np.zeros(_POOL, np.uint64)
    h = _INIT_A
    for k in range(_POOL):
        pool[k], h = _hashmix(ent[k], h)
    for src in range(_POOL):
        for dst in range(_POOL):
            if src != dst:
                v, h = _hashmix(pool[src], h)
                pool[dst] = _mix(pool[dst], v)
    for src in range(_POOL, m + 1):
        for dst in range(_POOL):
            v, h = _hashmix(ent[src], h)
            pool[dst] = _mix(pool[dst], v)
    hb = _INIT_B
    for k in range(4):
        word = _ZERO
        for half in range(2):
            v = pool[(2 * k + half) % _POOL] ^ hb
            hb = (hb * _MULT_B) & M32
            v = (v * hb) & M32
            word |= (v ^ (v >> _X16)) << (S32 * np.uint64(half))
        out[k] = word
