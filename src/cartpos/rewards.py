"""The paper's three reward functions, and a registry for user rewards.

Every reward is a function ``R(x, r)`` of the position ``x`` *after* the step (in m) and the
target ``r`` (in m). The environment, the reference Q-learning loop and the compiled engine
all score a step by the position it ends at, including a step that leaves the bounds.

``quadratic`` (R1, equation 2)
    ``-(x - r)^2``.
``tent`` (R2, equation 3)
    ``r/2 - |x - r|`` for ``r/2 < x < 3r/2`` (open interval), else 0.
``sparse`` (R3, equation 4)
    5 for ``x`` in the open interval ``(r - 0.1, r + 0.1)``; 1 for ``x`` in the closed
    intervals ``[r - 1, r - 0.1]`` or ``[r + 0.1, r + 1]``; 0 otherwise.

User rewards are given as ``"module:function"``; the function takes ``(x, r)`` and returns a
float. They run in the reference implementation and the environment (the compiled engine
only knows the built-in three).

Rewards of the whole transition
-------------------------------
Every caller scores a step through :func:`transition_reward`, which returns a function of the
whole transition ``(x, v, V, x_next, v_next, r, dt)`` (see :data:`TRANSITION_ARGS`): the
position (m) and velocity (m/s) before the step, the voltage (V) held over it, the position
and velocity after it, the target (m) and the step (s). A position-only reward ``R(x, r)``
is scored as ``R(x_next, r)``.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable

from cartpos.errors import UnknownNameError

RewardFn = Callable[[float, float], float]
"""A position-only reward ``R(x_next, r)``."""

TransitionFn = Callable[[float, float, float, float, float, float, float], float]
"""A reward of the whole transition ``R(x, v, V, x_next, v_next, r, dt)``."""

TRANSITION_ARGS: tuple[str, ...] = ("x", "v", "V", "x_next", "v_next", "r", "dt")
"""Arguments of a :data:`TransitionFn`, in order: before (m, m/s), voltage (V), after, r, dt."""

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


_BUILTIN: dict[str, RewardFn] = {"quadratic": quadratic, "tent": tent, "sparse": sparse}
_ALIASES: dict[str, str] = {"r1": "quadratic", "r2": "tent", "r3": "sparse"}
_USER: dict[str, RewardFn] = {}


def register_reward(name: str, fn: RewardFn) -> None:
    """Register a user reward under ``name`` (it must not shadow a built-in)."""
    if name in _BUILTIN or name.lower() in _ALIASES:
        raise UnknownNameError(f"reward name {name!r} is built in and cannot be replaced")
    if not callable(fn):
        raise UnknownNameError(f"reward {name!r} must be callable, got {fn!r}")
    _USER[name] = fn


def canonical_reward(name: str) -> str:
    """Return the canonical name of ``name`` (``R1`` -> ``quadratic``, ...), checking it."""
    key = _ALIASES.get(name.lower(), name)
    if key in _BUILTIN or key in _USER or ":" in key:
        return key
    raise UnknownNameError(
        f"unknown reward {name!r}; allowed: 'quadratic' (R1), 'tent' (R2), 'sparse' (R3), "
        "a registered name, or 'module:function'"
    )


def reward_code(name: str) -> int:
    """Return the engine code of a built-in reward, or -1 for a user reward."""
    key = canonical_reward(name)
    return REWARDS.index(key) if key in REWARDS else -1


def get_reward(name: str) -> RewardFn:
    """Look a reward up by name, alias (``R1``..``R3``) or ``"module:function"``.

    Raises
    ------
    UnknownNameError
        If the name is not known or the module or function cannot be loaded.
    """
    key = canonical_reward(name)
    if key in _BUILTIN:
        return _BUILTIN[key]
    if key in _USER:
        return _USER[key]
    module_name, _, fn_name = key.partition(":")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise UnknownNameError(
            f"reward {name!r}: cannot import module {module_name!r} ({exc})"
        ) from None
    fn = getattr(module, fn_name, None)
    if not callable(fn):
        raise UnknownNameError(f"reward {name!r}: module {module_name!r} has no function "
                               f"{fn_name!r}")
    return fn


def transition_reward(reward: str | RewardFn) -> TransitionFn:
    """Return the reward ``reward`` as a function of the whole transition.

    Parameters
    ----------
    reward : str or callable
        A name accepted by :func:`get_reward`, or a position-only reward ``R(x_next, r)``.

    Returns
    -------
    callable
        ``score(x, v, V, x_next, v_next, r, dt) -> float`` (see :data:`TRANSITION_ARGS`).
    """
    fn = get_reward(reward) if isinstance(reward, str) else reward

    def score(x: float, v: float, V: float, x_next: float, v_next: float, r: float,
              dt: float) -> float:
        return fn(x_next, r)

    return score
