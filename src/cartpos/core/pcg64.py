"""NumPy's PCG64 generator in compiled code, bit for bit: seeding, doubles and bounded ints.

Where compiled code needs the numbers a :class:`numpy.random.Generator` over
:class:`numpy.random.PCG64` would draw, without a Python object per stream or an array per
draw, it steps the generator itself with these functions (numba, ``cache=True``), with
NumPy's own algorithms:

* the state: a 128-bit LCG ``state * MULT + inc`` (mod 2**128), held as ``(hi, lo)`` uint64
  halves, the product's high half from one 64 x 64 -> 128-bit multiply (:func:`mulhi`);
* seeding: ``pcg64_set_seed`` of the four words ``SeedSequence.generate_state(4, uint64)``
  (:func:`seed_state`), and those words themselves for the children of
  ``SeedSequence(seed).spawn(n)`` (:func:`spawn_words`, in NumPy array arithmetic: NumPy's
  hash mixing of the seed's 32-bit words and the child's spawn key);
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


@njit(cache=True, no_cpython_wrapper=True)
def step(s_hi, s_lo, i_hi, i_lo):
    """One LCG step ``state * MULT + inc`` (mod 2**128), as ``(hi, lo)``."""
    lo = s_lo * MULT_LO
    hi = s_hi * MULT_LO + s_lo * MULT_HI + mulhi(s_lo, MULT_LO)
    new_lo = lo + i_lo
    carry = _ONE if new_lo < lo else _ZERO
    return hi + i_hi + carry, new_lo


@njit(cache=True, no_cpython_wrapper=True)
def output(s_hi, s_lo):
    """PCG64's XSL-RR output of a state (a uint64)."""
    x = s_hi ^ s_lo
    rot = s_hi >> _S58
    return (x >> rot) | (x << ((_S64 - rot) & _S63))


@njit(cache=True, no_cpython_wrapper=True)
def to_double(u):
    """The double in ``[0, 1)`` NumPy makes of a 64-bit output: ``(u >> 11) * 2**-53``."""
    return (u >> _S11) * _TO_DOUBLE


@njit(cache=True, no_cpython_wrapper=True)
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

@njit(cache=True)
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
_POOL = 4  # SeedSequence's default pool size (32-bit words)
_INIT_A = np.uint32(0x43B0D7E5)
_MULT_A = np.uint32(0x931E8875)
_INIT_B = np.uint32(0x8B51F9DD)
_MULT_B = np.uint32(0x58F38DED)
_MIX_L = np.uint32(0xCA01F9DD)
_MIX_R = np.uint32(0x4973F715)
_X16 = np.uint32(16)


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


def spawn_words(seeds, child: int) -> np.ndarray:
    """``SeedSequence(s).spawn(child + 1)[child].generate_state(4, uint64)`` for each seed.

    NumPy's own hashing (``mix_entropy`` of the seed's 32-bit words, zero-padded to the pool
    of 4, then the spawn key ``child``; then ``generate_state``), done for all the seeds at
    once in 32-bit array arithmetic (which wraps as NumPy's C code does). Returns
    ``(len(seeds), 4)`` uint64, pairs of 32-bit words read as little-endian uint64, as PCG64
    takes them.
    """
    out = np.empty((len(seeds), 4), np.uint64)
    groups: dict[int, list[int]] = {}
    words = [seed_words(int(s)) for s in seeds]
    for i, w in enumerate(words):
        groups.setdefault(max(len(w), _POOL), []).append(i)
    for m, rows in groups.items():  # seeds of as many words as each other
        ent = np.zeros((m + 1, len(rows)), np.uint32)
        for j, i in enumerate(rows):
            ent[:len(words[i]), j] = words[i]
        ent[m] = child
        out[rows] = _generate(_pool(ent))
    return out


def _pool(ent: np.ndarray) -> list[np.ndarray]:
    """``mix_entropy``: the pool of 4 words mixed from entropy rows ``ent`` (one column a seed)."""
    h = _INIT_A

    def hashmix(value: np.ndarray) -> np.ndarray:
        nonlocal h
        value = value ^ h
        h = h * _MULT_A
        value = value * h
        return value ^ (value >> _X16)

    def mix(x: np.ndarray, y: np.ndarray) -> np.ndarray:
        r = _MIX_L * x - _MIX_R * y
        return r ^ (r >> _X16)

    with np.errstate(over="ignore"):
        pool = [hashmix(ent[k]) for k in range(_POOL)]
        for src in range(_POOL):
            for dst in range(_POOL):
                if src != dst:
                    pool[dst] = mix(pool[dst], hashmix(pool[src]))
        for src in range(_POOL, ent.shape[0]):
            for dst in range(_POOL):
                pool[dst] = mix(pool[dst], hashmix(ent[src]))
    return pool


def _generate(pool: list[np.ndarray]) -> np.ndarray:
    """``generate_state(4, uint64)`` of the pools: ``(seeds, 4)`` uint64."""
    h = _INIT_B
    halves = []
    with np.errstate(over="ignore"):
        for k in range(8):
            v = pool[k % _POOL] ^ h
            h = h * _MULT_B
            v = v * h
            halves.append((v ^ (v >> _X16)).astype(np.uint64))
    return np.stack([halves[2 * k] | (halves[2 * k + 1] << np.uint64(32)) for k in range(4)],
                    axis=1)
