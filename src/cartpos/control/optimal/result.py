"""The answer of every optimum: a value, the voltages that achieve it, and what is proven."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class OptimumResult:
    """One optimum (a best total reward or a fewest number of steps) and its status.

    Attributes
    ----------
    value : float or int or None
        The best total reward (re-scored from :attr:`voltages` in the simulator), or the
        fewest steps ``k``; ``None`` when nothing was found (for a minimum time: no ``k``
        within the horizon works, proven or not).
    voltages : tuple of float or None
        A voltage sequence (V, one per step of the horizon) that achieves :attr:`value`.
    proven : bool
        ``True`` only when a method proves :attr:`value` optimal (see :attr:`method`);
        ``False`` means :attr:`value` is only achieved, and :attr:`bound` is the best bound
        known.
    bound : float or int or None
        For a reward: a proven upper bound on the best total (equal to :attr:`value` when
        proven), or ``None`` when no valid bound is known. For a minimum time: every ``k``
        below it is proven impossible (equal to :attr:`value` when proven); ``None`` when
        every ``k`` within the horizon is proven impossible.
    method : str
        How it was computed (for example ``"branch-and-bound"``, ``"exact-rational-search"``).
    note : str or None
        The proof, when it is a theorem, or why the result is not proven.
    """

    value: float | int | None
    voltages: tuple[float, ...] | None
    proven: bool
    bound: float | int | None
    method: str
    note: str | None = None

    def to_dict(self) -> dict:
        """Return the result as a JSON-ready ``dict`` (voltages as a list)."""
        return {"value": self.value,
                "voltages": None if self.voltages is None else list(self.voltages),
                "proven": self.proven, "bound": self.bound, "method": self.method,
                "note": self.note}
