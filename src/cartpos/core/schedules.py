"""Exploration schedules: epsilon as a function of the global time step.

Every schedule is evaluated once into an array ``eps[t]`` for ``t = 0 .. n-1`` (the value used
to choose the action of global step ``t``), which the reference loop and the compiled engine
both read, so they cannot drift apart.

``lin`` (the paper's equation 5, from Lin's 2018 code)
    ``eps`` falls by ``eps0/(3 n_train)`` per step for ``t < 0.3 n_train``, by ``2 eps0/n_train``
    for ``0.3 n_train <= t < 0.7 n_train``, by ``eps0/(3 n_train)`` for
    ``0.7 n_train <= t < n_train``, and is 0 from ``t = n_train`` on. So it passes ``0.9 eps0``
    at 30% and ``0.1 eps0`` at 70%. The paper writes the breakpoints with strict inequalities
    on both sides, which taken literally would set ``eps = 0`` at exactly ``t = 0.3 n_train``
    and ``0.7 n_train``; we read them as the continuous schedule Lin's decrements describe.
    We evaluate the closed form (exact in real arithmetic) rather than summing decrements.
``linear``
    ``eps0 (1 - t/n_train)``, then 0.
``exponential``
    ``max(eps_min, eps0 decay^t)`` with ``decay = (eps_min/eps0)^(1/n_train)``, so it reaches
    ``eps_min`` (default 0.01) at ``n_train``. It never reaches 0.

Clocks
------
The paper updates epsilon "after every time step" (clock ``step``: ``t`` is the global step).
With clock ``round`` or ``sample`` (implementation variants), ``t`` counts rounds or samples
instead, ``n_train`` is in those units, and epsilon is constant within one of them:
:func:`clock_schedule` gives it per *slot* ``j = round * steps + k`` (round ``round`` counted
over the whole run, step ``k`` of the round), the index the learning loops then use.
"""

from __future__ import annotations

import functools

import numpy as np

from cartpos.core.validate import FIELDS
from cartpos.errors import ParameterError, check_choice

SCHEDULES: tuple[str, ...] = FIELDS["schedule"].choices

CLOCKS: tuple[str, ...] = FIELDS["eps_clock"].choices
"""What an epsilon schedule counts (see the module notes)."""


def epsilon_at(t: int, eps0: float, n_train: int) -> float:
    """Lin's schedule (paper equation 5) at global step ``t``; dimensionless in ``[0, eps0]``."""
    n = float(n_train)
    if t >= n_train:
        return 0.0
    if t <= 0.3 * n:
        e = eps0 * (1.0 - t / (3.0 * n))
    elif t <= 0.7 * n:
        e = eps0 * (0.9 - 2.0 * (t - 0.3 * n) / n)
    else:
        e = eps0 * (0.1 - (t - 0.7 * n) / (3.0 * n))
    return min(eps0, max(0.0, e))


@functools.lru_cache(maxsize=8)
def _lin(n_steps: int, eps0: float, n_train: int) -> np.ndarray:
    """Lin's schedule over ``n_steps`` steps (memoised: a Python loop of :func:`epsilon_at`).

    :func:`epsilon_at` is exactly 0 from ``t = n_train`` on, so only the steps before it are
    evaluated.
    """
    out = np.zeros(n_steps)
    head = min(n_steps, n_train)
    out[:head] = [epsilon_at(k, eps0, n_train) for k in range(head)]
    return out


def epsilon_schedule(
    name: str,
    n_steps: int,
    *,
    eps0: float = 1.0,
    n_train: int = 30000,
    eps_min: float = 0.01,
) -> np.ndarray:
    """Return ``eps[t]`` for the first ``n_steps`` global steps.

    Parameters
    ----------
    name : {"lin", "linear", "exponential"}
        The schedule.
    n_steps : int
        How many steps to evaluate (at least the number of steps training may take).
    eps0 : float
        Starting epsilon, in ``[0, 1]``.
    n_train : int
        The schedule's horizon in steps (``n_train = 30000`` in the paper).
    eps_min : float
        Floor of the exponential schedule, in ``(0, eps0]``.

    Returns
    -------
    numpy.ndarray
        ``float64`` array of length ``n_steps``.

    Examples
    --------
    >>> e = epsilon_schedule("lin", 30001, n_train=30000)
    >>> float(e[0]), round(float(e[9000]), 12), round(float(e[21000]), 12), float(e[30000])
    (1.0, 0.9, 0.1, 0.0)
    """
    check_choice("schedule", name, SCHEDULES)
    if not 0.0 <= eps0 <= 1.0:
        raise ParameterError(f"epsilon0 must lie in [0, 1], got {eps0!r}")
    if int(n_train) != n_train or n_train < 1:
        raise ParameterError(f"n_train must be a positive integer, got {n_train!r}")
    if n_steps < 0:
        raise ParameterError(f"n_steps must be >= 0, got {n_steps!r}")
    if name == "lin":
        return _lin(int(n_steps), float(eps0), int(n_train)).copy()
    t = np.arange(n_steps, dtype=np.float64)
    if name == "linear":
        return np.clip(eps0 * (1.0 - t / n_train), 0.0, eps0)
    if not 0.0 < eps_min <= eps0:
        raise ParameterError(f"eps_min must lie in (0, epsilon0], got {eps_min!r}")
    decay = (eps_min / eps0) ** (1.0 / n_train)
    return np.maximum(eps_min, eps0 * decay**t)


def clock_schedule(
    name: str,
    clock: str,
    samples: int,
    rounds: int,
    steps: int,
    *,
    eps0: float = 1.0,
    n_train: int = 30000,
    eps_min: float = 0.01,
) -> np.ndarray:
    """Epsilon of every slot ``j = round * steps + k`` of a run under a ``round``/``sample`` clock.

    The schedule :func:`epsilon_schedule` is evaluated over rounds (``samples * rounds``
    values) or samples (``samples`` values), with ``n_train`` in those units, and each value
    repeated over the ``steps`` slots of a round (``rounds * steps`` of a sample).

    Examples
    --------
    >>> clock_schedule("linear", "sample", 2, 1, 2, n_train=2).tolist()
    [1.0, 1.0, 0.5, 0.5]
    """
    check_choice("epsilon clock", clock, CLOCKS[1:])
    units = samples * rounds if clock == "round" else samples
    per = steps if clock == "round" else rounds * steps
    e = epsilon_schedule(name, units, eps0=eps0, n_train=n_train, eps_min=eps_min)
    return np.repeat(e, per)
