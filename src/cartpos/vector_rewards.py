"""Rewards over arrays of transitions, for the vector environment.

:func:`array_reward` is the one place that decides how a reward spec is scored over a batch:
the built-in rewards have NumPy twins here that perform the scalar functions' operations in
the same order (so each element equals the scalar reward to the bit); every other spec
(a registered name, ``module:function``, ``expr:...``) falls back to a loop over the batch
through :func:`cartpos.rewards.transition_reward`. A vectorised form of another kind of
reward (expression rewards, for example) plugs in by adding a branch to
:func:`array_reward`.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from cartpos import rewards
from cartpos.rewards import TransitionFn, canonical_reward, transition_reward

ArrayReward = Callable[..., np.ndarray]
"""``score(x, v, V, x_next, v_next, r, dt) -> rewards``: arrays of shape ``(n,)`` in, ``r``
and ``dt`` scalars (see :data:`cartpos.rewards.TRANSITION_ARGS`)."""


def quadratic(x: np.ndarray, r: float) -> np.ndarray:
    """R1 over an array: :func:`cartpos.rewards.quadratic` is already elementwise."""
    return rewards.quadratic(x, r)


def tent(x: np.ndarray, r: float) -> np.ndarray:
    """R2 over an array, in the operations of :func:`cartpos.rewards.tent`."""
    inside = (r / 2.0 < x) & (x < 3.0 * r / 2.0)
    return np.where(inside, r / 2.0 - np.abs(x - r), 0.0)


def sparse(x: np.ndarray, r: float) -> np.ndarray:
    """R3 over an array, in the comparisons of :func:`cartpos.rewards.sparse`."""
    near = (r - 0.1 < x) & (x < r + 0.1)
    band = ((r - 1.0 <= x) & (x <= r - 0.1)) | ((r + 0.1 <= x) & (x <= r + 1.0))
    return np.where(near, 5.0, np.where(band, 1.0, 0.0))


BUILTIN_ARRAY_REWARDS: dict[str, Callable[[np.ndarray, float], np.ndarray]] = {
    "quadratic": quadratic, "tent": tent, "sparse": sparse,
}
"""Array twins of the built-in position rewards, keyed by canonical name."""


def _position_reward(fn: Callable[[np.ndarray, float], np.ndarray]) -> ArrayReward:
    def score(x, v, V, x_next, v_next, r, dt):
        return np.asarray(fn(x_next, r), dtype=np.float64)

    return score


def _scalar_loop(scalar: TransitionFn) -> ArrayReward:
    def score(x, v, V, x_next, v_next, r, dt):
        cols = [np.asarray(a, dtype=np.float64).tolist() for a in (x, v, V, x_next, v_next)]
        return np.array([float(scalar(*t, r, dt)) for t in zip(*cols, strict=True)],
                        dtype=np.float64)

    return score


def array_reward(spec) -> ArrayReward:
    """Return reward ``spec`` as a function over arrays of transitions.

    Parameters
    ----------
    spec : str or callable
        Anything :func:`cartpos.rewards.transition_reward` accepts.

    Returns
    -------
    callable
        ``score(x, v, V, x_next, v_next, r, dt) -> numpy.ndarray`` (float64, one reward per
        transition), equal element by element to ``transition_reward(spec)``.
    """
    if isinstance(spec, str):
        key = canonical_reward(spec)
        if key in BUILTIN_ARRAY_REWARDS:
            return _position_reward(BUILTIN_ARRAY_REWARDS[key])
    return _scalar_loop(transition_reward(spec))

