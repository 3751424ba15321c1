"""The paper's three reward functions of the position after a step.

Each is a function ``R(x, r)`` of the position ``x`` *after* the step (m) and the target
``r`` (m); :func:`reward_value` dispatches on the integer code the compiled engine uses
(the index in :data:`REWARDS`) and is compiled by numba as it stands.

``quadratic`` (R1, equation 2)
    ``-(x - r)^2``.
``tent`` (R2, equation 3)
    ``r/2 - |x - r|`` for ``r/2 < x < 3r/2`` (open interval), else 0.
``sparse`` (R3, equation 4)
    5 for ``x`` in the open interval ``(r - 0.1, r + 0.1)``; 1 for ``x`` in the closed
    intervals ``[r - 1, r - 0.1]`` or ``[r + 0.1, r + 1]``; 0 otherwise.
"""

from __future__ import annotations

REWARDS: tuple[str, ...] = ("quadratic", "tent", "sparse")
"""Built-in reward names, in the order of their integer codes used by the engine."""

PAPER_NAMES: dict[str, str] = {"quadratic": "R1", "tent": "R2", "sparse": "R3"}
"""The paper's label of each built-in reward."""


def quadratic(x: float, r: float) -> float:
    """R1: ``-(x - r)^2`` (m^2, negated)."""
    d = x - r
    return -(d * d)


def tent(x: float, r: float) -> float:
    """R2: ``r/2 - |x - r|`` on the open interval ``(r/2, 3r/2)``, else 0."""
    if r / 2.0 < x < 3.0 * r / 2.0:
        return r / 2.0 - abs(x - r)
    return 0.0


def sparse(x: float, r: float) -> float:
    """R3: 5 within ``(r-0.1, r+0.1)``, 1 within ``[r-1, r-0.1] U [r+0.1, r+1]``, else 0."""
    if r - 0.1 < x < r + 0.1:
        return 5.0
    if (r - 1.0 <= x <= r - 0.1) or (r + 0.1 <= x <= r + 1.0):
        return 1.0
    return 0.0


def reward_value(code: int, x: float, r: float) -> float:
    """Evaluate built-in reward ``code`` (index in :data:`REWARDS`); numba compiles this."""
    if code == 0:
        return quadratic(x, r)
    if code == 1:
        return tent(x, r)
    return sparse(x, r)
