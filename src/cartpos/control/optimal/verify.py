"""Re-simulating and re-scoring a voltage sequence: how every reported optimum is checked.

Every value :mod:`cartpos.control.optimal` reports is the re-simulated value of the sequence it
returns, computed here with :func:`cartpos.core.dynamics.simulate` and
:func:`cartpos.learn.trajectory.rollout`, the same code that scores the agents and controllers.
"""

from __future__ import annotations

import numpy as np

from cartpos.core.dynamics import CartParams, off_track, simulate
from cartpos.learn.trajectory import rollout

REST_TOL = 1e-9
"""Tolerance (m and m/s) of the re-simulated rest check."""


def _fixed(seq):
    seq = list(seq)
    return lambda x, v, k: seq[k]


def score_sequence(seq, params: CartParams, integrator: str, reward) -> float:
    """Total ``reward`` of a fixed voltage sequence, the episode ending at the bounds.

    Parameters
    ----------
    seq : sequence of float
        One voltage (V) per step.
    params : CartParams
        The cart.
    integrator : str
        One of :data:`cartpos.core.dynamics.INTEGRATORS`.
    reward : str or callable
        A reward spec (see :func:`cartpos.rewards.transition_reward`) or a transition reward.

    Returns
    -------
    float
        The sum of the rewards of the steps played (the step that leaves the track counts).
    """
    ro = rollout(_fixed(seq), params, integrator, len(seq), reward=reward)
    return float(ro.rewards.sum())


def band_ok(seq, params: CartParams, integrator: str, k: int, band: float) -> bool:
    """Re-simulate: in bounds throughout and ``|x_j - r| <= band`` (m) for ``j >= k``."""
    xs = np.asarray(simulate(seq, params, integrator)[0])
    if np.any(off_track(xs[1:], params.x_min, params.x_max)):
        return False
    return bool(np.all(np.abs(xs[k:] - params.target) <= band))


def rest_ok(seq, params: CartParams, integrator: str, k: int) -> bool:
    """Re-simulate: in bounds and at ``r`` with zero velocity from step ``k`` on (1e-9)."""
    xs, vs = (np.asarray(a) for a in simulate(seq, params, integrator))
    tol = REST_TOL
    if np.any(xs[1:] < params.x_min - tol) or np.any(xs[1:] > params.x_max + tol):
        return False
    return bool(np.all(np.abs(xs[k:] - params.target) <= tol) and np.all(np.abs(vs[k:]) <= tol))


def trajectory(seq, params: CartParams, integrator: str) -> list[float] | None:
    """Positions (m) of ``seq`` from ``x0`` on (``len(seq) + 1`` values), or ``None``."""
    if seq is None:
        return None
    return [float(x) for x in simulate(seq, params, integrator)[0]]
