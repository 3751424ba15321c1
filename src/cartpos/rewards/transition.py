"""The arguments of a reward of the whole transition, and how a transition is printed."""

from __future__ import annotations

from collections.abc import Callable

RewardFn = Callable[[float, float], float]
"""A position-only reward ``R(x_next, r)``."""

TransitionFn = Callable[[float, float, float, float, float, float, float], float]
"""A reward of the whole transition ``R(x, v, V, x_next, v_next, r, dt)``."""

TRANSITION_ARGS: tuple[str, ...] = ("x", "v", "V", "x_next", "v_next", "r", "dt")
"""Arguments of a :data:`TransitionFn`, in order: before (m, m/s), voltage (V), after, r, dt."""


def describe_transition(x: float, v: float, V: float, x_next: float, v_next: float) -> str:
    """One-line text of a transition, as every error message about one prints it.

    Examples
    --------
    >>> describe_transition(0.0, 0.0, -5.0, -10.0, -50.0)
    'x=0 m, v=0 m/s, V=-5 V -> x_next=-10 m, v_next=-50 m/s'
    """
    return (f"x={x:.6g} m, v={v:.6g} m/s, V={V:.6g} V -> x_next={x_next:.6g} m, "
            f"v_next={v_next:.6g} m/s")
