"""How a continuous cart state becomes a row of the Q-table.

A keying turns an observation into a pair of 64-bit integers ``(k1, k2)``; the Q-table gives
each distinct pair a row, in the order the pairs are first seen. The reference loop keeps the
pairs in a ``dict``; the compiled engine keeps them in an open-addressing hash table over the
same integers, so both number the rows identically.

``exact``
    The paper's table of seen states: the float position itself (and the float velocity for
    the ``position-velocity`` observation), keyed by its IEEE-754 bit pattern. ``-0.0`` is
    folded onto ``0.0``.
``bins:W`` / ``bins:W,WV``
    Uniform bins: ``k1 = floor((x - x_min) / W)``; for ``position-velocity`` also
    ``k2 = floor(v / WV)`` (``WV`` defaults to ``W``). Widths in m and m/s.
``round:W`` / ``round:W,WV``
    The position rounded to the nearest multiple of ``W`` (halves up): ``k1 = floor(x / W +
    0.5)``, so ``round:1`` keys 9.6 and 10.4 as the same state 10 and ``round:0.1`` keeps one
    decimal (the figures print positions such as 10.0 and 8.0); likewise the velocity with
    ``WV`` for ``position-velocity``. An implementation variant of the paper's exact table
    (:mod:`cartpos.learn.qlearning`).

Key range
---------
Bin keys must lie within +-:data:`KEY_LIMIT` (2^62), where both engines compute them exactly
(a float beyond 2^63 has no ``int64``). :meth:`Keying.check_span` refuses, before any work, a
position width too narrow for the track (and a velocity width too narrow for the start
velocity); a velocity met in training whose key would leave the range stops the run with a
:class:`~cartpos.errors.NonFiniteError` in both engines (:func:`key_in_range`). Looking a
state up (the greedy policy) never stores it: an out-of-range key is simply unseen.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

from cartpos.core.validate import FIELDS
from cartpos.errors import ConfigError

OBSERVATIONS: tuple[str, ...] = FIELDS["observation"].choices

KEY_LIMIT = 2 ** 62
"""Bin keys must satisfy ``|k| < KEY_LIMIT``."""

KEYING_CODES: dict[str, int] = {"exact": 0, "bins": 1, "round": 2}
"""Engine code of each keying kind."""

KEY_OVERFLOW = -(2 ** 63)
"""The compiled engine's key for a bin index out of range (no stored key can equal it)."""


@dataclass(frozen=True)
class Keying:
    """A parsed state keying.

    Parameters
    ----------
    kind : {"exact", "bins", "round"}
        Exact float keys, uniform bins, or positions rounded to a multiple of ``width``.
    width : float
        Position bin width in m (bins only; 0 for exact).
    vwidth : float
        Velocity bin width in m/s (bins with ``position-velocity`` only).
    use_velocity : bool
        Whether the velocity is part of the state (``position-velocity`` observation).
    """

    kind: str
    width: float = 0.0
    vwidth: float = 0.0
    use_velocity: bool = False

    @property
    def code(self) -> int:
        """Engine code: 0 for exact, 1 for bins, 2 for rounded."""
        return KEYING_CODES[self.kind]

    def key(self, x: float, v: float, x_min: float) -> tuple[int, int]:
        """Return the key pair of state ``(x, v)``."""
        return state_key(self.code, self.use_velocity, x, v, x_min, self.width, self.vwidth)

    def check_span(self, x_min: float, x_max: float, v0: float = 0.0) -> None:
        """Refuse bins whose keys over the track ``[x_min, x_max]`` (m) can leave the range.

        Raises
        ------
        ConfigError
            If ``(x_max - x_min) / width`` or ``|v0| / vwidth`` reaches :data:`KEY_LIMIT`.
        """
        if self.kind == "exact":
            return
        span = (x_max - x_min) / self.width
        if self.kind == "round":  # keys of x_min .. x_max from x_min / width on
            span = max(abs(x_min), abs(x_max)) / self.width + 1.0
        if not span < KEY_LIMIT:
            least = (x_max - x_min) / KEY_LIMIT
            raise ConfigError(
                f"state keying {self.kind}:{self.width:g} is too narrow: the track [{x_min:g}, "
                f"{x_max:g}] m spans {span:.3g} bins, beyond the 64-bit key range (2^62); "
                f"use a width above {least:.3g} m"
            )
        if self.use_velocity and not abs(v0) / self.vwidth < KEY_LIMIT:
            raise ConfigError(
                f"state keying with velocity bins of {self.vwidth:g} m/s is too narrow for "
                f"the start velocity {v0:g} m/s (key beyond 2^62); use wider bins"
            )


def parse_keying(spec: str, observation: str = "position") -> Keying:
    """Parse ``"exact"``, ``"bins:W[,WV]"`` or ``"round:W[,WV]"`` for an observation kind.

    Raises
    ------
    ConfigError
        On an unknown keying, a non-positive or non-finite width, or an unknown observation.
    """
    if observation not in OBSERVATIONS:
        raise ConfigError(
            f"unknown observation {observation!r}; allowed: {', '.join(map(repr, OBSERVATIONS))}"
        )
    use_v = observation == "position-velocity"
    if spec == "exact":
        return Keying("exact", use_velocity=use_v)
    if isinstance(spec, str) and spec.startswith(("bins:", "round:")):
        kind, _, rest = spec.partition(":")
        parts = rest.split(",")
        try:
            widths = [float(p) for p in parts]
        except ValueError:
            raise ConfigError(f"bad state keying {spec!r}: widths must be numbers") from None
        if not 1 <= len(widths) <= 2 or not all(math.isfinite(w) and w > 0 for w in widths):
            raise ConfigError(
                f"bad state keying {spec!r}: expected {kind}:W or {kind}:W,WV with widths > 0"
            )
        return Keying(kind, widths[0], widths[-1], use_v)
    raise ConfigError(f"unknown state keying {spec!r}; allowed: 'exact', 'bins:W', 'bins:W,WV', "
                      "'round:W', 'round:W,WV'")


_PACK_DOUBLE = struct.Struct("<d").pack
_UNPACK_INT64 = struct.Struct("<q").unpack


def float_bits(x: float) -> int:
    """Return the IEEE-754 bit pattern of ``x`` as a signed 64-bit integer."""
    return _UNPACK_INT64(_PACK_DOUBLE(x))[0]


JIT_INLINE = ("state_key",)
"""Functions numba inlines where the compiled engine calls them (see ``jit_same``)."""

_KEY_LIMIT = float(KEY_LIMIT)


def state_key(code, use_velocity, x, v, x_min, width, vwidth):
    """Key pair ``(k1, k2)`` of state ``(x, v)`` (m, m/s) under keying ``code``: both engines'.

    The compiled engine compiles this very function (``jit_same``, with the bit
    reinterpretation of :func:`float_bits` as a numba intrinsic). Exact keys are the float bit
    patterns (``-0.0`` keyed as ``0.0``); a bin index beyond +-:data:`KEY_LIMIT` becomes
    :data:`KEY_OVERFLOW` (:func:`key_in_range` is then false).
    """
    if code == 0:
        k1 = float_bits(x + 0.0)
        k2 = float_bits(v + 0.0) if use_velocity else 0
    else:
        # floor(y) of the bin coordinate y, range-checked on y itself: |floor(y)| < 2^62
        # exactly when |y| < 2^62 (a float that large is an integer; a NaN fails both), so
        # math.floor only ever sees a finite y, whose floor it gives exactly: a Python int
        # (several times faster than numpy's floor of a float and its int64), int64 compiled
        y1 = (x - x_min) / width if code == 1 else x / width + 0.5
        k1 = math.floor(y1) if abs(y1) < _KEY_LIMIT else KEY_OVERFLOW
        k2 = 0
        if use_velocity:
            y2 = v / vwidth if code == 1 else v / vwidth + 0.5
            k2 = math.floor(y2) if abs(y2) < _KEY_LIMIT else KEY_OVERFLOW
    return k1, k2


def key_in_range(key: tuple[int, int]) -> bool:
    """Whether a key pair of :func:`state_key` is in range (neither part :data:`KEY_OVERFLOW`).

    Only bin (and rounded) keys can leave the range: exact keys are float bit patterns and
    never equal :data:`KEY_OVERFLOW` (the bits of ``-0.0``, keyed as ``0.0``).
    """
    return key[0] != KEY_OVERFLOW and key[1] != KEY_OVERFLOW
