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
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

from cartpos.errors import ConfigError

OBSERVATIONS: tuple[str, ...] = ("position", "position-velocity")


@dataclass(frozen=True)
class Keying:
    """A parsed state keying.

    Parameters
    ----------
    kind : {"exact", "bins"}
        Exact float keys or uniform bins.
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
        """Engine code: 0 for exact, 1 for bins."""
        return 0 if self.kind == "exact" else 1

    def key(self, x: float, v: float, x_min: float) -> tuple[int, int]:
        """Return the key pair of state ``(x, v)``."""
        return state_key(self.code, self.use_velocity, x, v, x_min, self.width, self.vwidth)


def parse_keying(spec: str, observation: str = "position") -> Keying:
    """Parse ``"exact"``, ``"bins:W"`` or ``"bins:W,WV"`` for an observation kind.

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
    if isinstance(spec, str) and spec.startswith("bins:"):
        parts = spec[5:].split(",")
        try:
            widths = [float(p) for p in parts]
        except ValueError:
            raise ConfigError(f"bad state keying {spec!r}: widths must be numbers") from None
        if not 1 <= len(widths) <= 2 or not all(math.isfinite(w) and w > 0 for w in widths):
            raise ConfigError(
                f"bad state keying {spec!r}: expected bins:W or bins:W,WV with widths > 0"
            )
        return Keying("bins", widths[0], widths[-1], use_v)
    raise ConfigError(f"unknown state keying {spec!r}; allowed: 'exact', 'bins:W', 'bins:W,WV'")


def float_bits(x: float) -> int:
    """Return the IEEE-754 bit pattern of ``x`` as a signed 64-bit integer."""
    return struct.unpack("<q", struct.pack("<d", x))[0]


def state_key(
    code: int, use_velocity: bool, x: float, v: float, x_min: float, width: float, vwidth: float
) -> tuple[int, int]:
    """Key pair of ``(x, v)``: reference version of the engine's key function."""
    if code == 0:
        k1 = float_bits(x + 0.0)
        k2 = float_bits(v + 0.0) if use_velocity else 0
    else:
        k1 = math.floor((x - x_min) / width)
        k2 = math.floor(v / vwidth) if use_velocity else 0
    return k1, k2
