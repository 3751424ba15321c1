"""Checks shared by every frozen config: numbers, integers, voltage sets, plain-dict records."""

from __future__ import annotations

import hashlib
import json
import math
import re
from dataclasses import asdict, fields
from typing import ClassVar

import numpy as np

from cartpos.errors import CartposError, ConfigError


def as_float(name: str, value, error: type[CartposError] = ConfigError) -> float:
    """Return ``value`` as a finite ``float``, else raise ``error`` naming it and its value."""
    try:
        f = float(value)
    except (TypeError, ValueError):
        raise error(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(f):
        raise error(f"{name} must be finite, got {value!r}")
    return f


INT_MAX = 2**63 - 1
"""Largest integer a config may hold: counts and seeds are packed as int64 for the engine."""


def as_int(name: str, value, lowest: int, error: type[CartposError] = ConfigError) -> int:
    """Return ``value`` as an ``int`` in ``[lowest, INT_MAX]`` (bools refused), else ``error``.

    The upper bound is :data:`INT_MAX` (``2**63 - 1``): the engine and the files hold these
    numbers as 64-bit integers, so a larger one (such as a seed ``2**70``) is refused here
    rather than overflowing after the work.
    """
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise error(f"{name} must be an integer, got {value!r}")
    if int(value) < lowest:
        raise error(f"{name} must be >= {lowest}, got {value!r}")
    if int(value) > INT_MAX:
        raise error(f"{name} must be <= 2**63 - 1 = {INT_MAX}, got {value!r}")
    return int(value)


_SEED_RANGE = re.compile(r"(-?[0-9]+):(-?[0-9]+)", re.ASCII)
"""The grammar of a seed range: ASCII digits, one colon, ASCII digits (nothing else)."""


def seed_range(text, where: str, error: type[CartposError] = ConfigError) -> range:
    """Parse ``"A:B"`` into ``range(A, B)``: seeds ``A .. B-1``, ``0 <= A < B <= 2**63``.

    The one parser of seed ranges (``cartpos train --seeds``, ``cartpos study run --seeds``,
    a study file's ``seeds``); ``where`` names the value in the message of ``error``.
    """
    if not isinstance(text, str):
        raise error(f"{where} must be a string 'A:B' (B exclusive), got {text!r}")
    m = _SEED_RANGE.fullmatch(text)
    if m is None:
        raise error(f"{where} must be 'A:B' with integers (B exclusive), got {text!r} (only "
                    "the digits 0-9 and one ':'; no spaces, signs or '_')")
    if len(m.group(1)) > 40 or len(m.group(2)) > 40:  # int() of a huge string is slow
        raise error(f"{where} {text[:50]!r}: seeds must be <= 2**63 - 1 (B <= 2**63)")
    lo, hi = int(m.group(1)), int(m.group(2))
    if lo < 0:
        raise error(f"{where} {text!r}: seeds must be >= 0")
    if hi <= lo:
        raise error(f"{where} {text!r} is reversed or empty: need A < B")
    if hi - 1 > INT_MAX:
        raise error(f"{where} {text!r}: seeds must be <= 2**63 - 1 (B <= 2**63)")
    return range(lo, hi)


def as_voltages(values) -> tuple[float, ...]:
    """Return a voltage set as a tuple of at least two distinct finite floats (V)."""
    volts = tuple(float(v) + 0.0 for v in values)
    if len(volts) < 2 or not all(math.isfinite(v) for v in volts) or \
            len(set(volts)) != len(volts):
        raise ConfigError(f"voltages must be at least two distinct finite values, got {volts!r}")
    return volts


class Record:
    """Mixin for frozen config dataclasses: validated copies and plain-``dict`` round trips.

    ``to_dict()`` gives a JSON-ready record (tuples as lists) that a results store can hold
    and key on; ``from_dict(record)`` rebuilds the same config, refusing unknown keys.
    """

    record_name: ClassVar[str] = "config"
    """What the record is called in error messages."""

    def _unknown(self_or_cls, keys) -> None:
        unknown = set(keys) - {f.name for f in fields(self_or_cls)}
        if unknown:
            raise ConfigError(
                f"unknown {self_or_cls.record_name} field(s): {', '.join(sorted(unknown))}"
            )

    def replace(self, **changes):
        """Return a validated copy with some fields changed."""
        self._unknown(changes)
        d = asdict(self)
        d.update(changes)
        return type(self)(**d)

    def to_dict(self) -> dict:
        """Return the config as a JSON-ready ``dict`` (tuples as lists)."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}

    def record_id(self) -> str:
        """Return a stable 16-hex-digit id of the config: a results store's key.

        The SHA-256 of the record's canonical JSON (sorted keys), so equal configs get equal
        ids on any machine and a resumed sweep can tell which runs it already holds.
        """
        text = json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]

    @classmethod
    def from_dict(cls, record: dict):
        """Rebuild a config from :meth:`to_dict` output, refusing unknown keys."""
        if not isinstance(record, dict):
            raise ConfigError(
                f"a {cls.record_name} must be a mapping, got {type(record).__name__}"
            )
        Record._unknown(cls, record)
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in record.items()})
