"""Exact branch and bound over voltage sequences for the best total of a built-in reward.

R1 ``-(x - r)^2`` is not linear, so its optimum is found by a depth-first search over the
voltage of each step (in time order), compiled with numba
(:func:`cartpos.control.optimal.dfs.reward_dfs`). A branch is cut when the cost already paid plus
a *valid lower bound* on the cost still to come is no better than the best complete sequence
found so far.

The bound: the position ``m`` steps after the state ``(x, v)`` lies in an interval (every
future voltage free in ``[min V, max V]``, see :mod:`cartpos.control.optimal.dfs`), and the
reward of that step can be no better than its best over the interval. Leaving the track ends
the episode (its step's reward counts, later steps score nothing), so for R1 a future step at
which the cart may be outside the bounds ends the bound there. Every leaf is scored in the
simulator's own arithmetic, and the returned sequence is re-simulated and re-scored by the
caller: a finished search (``complete``) proves that no sequence scores more.
"""

from __future__ import annotations

import numpy as np

from cartpos.control.lqr import discrete_model
from cartpos.control.optimal.dfs import reward_dfs
from cartpos.control.optimal.verify import score_sequence
from cartpos.core.dynamics import integrator_code
from cartpos.errors import UnknownNameError
from cartpos.rewards import reward_code


def horizon_tables(A: np.ndarray, B: np.ndarray, steps: int, vlo: float, vhi: float):
    """Tables ``(a, lo, hi)``: ``x_{k+m} - x_k - a[m] v_k`` lies in ``[lo[m], hi[m]]``.

    ``a[m]`` is the displacement per unit of velocity over ``m`` steps at ``V = 0``, and
    ``lo[m]``, ``hi[m]`` (m) the extremes of the voltages' contribution with every voltage
    in ``[vlo, vhi]`` (V).
    """
    a = np.zeros(steps + 1)
    lo = np.zeros(steps + 1)
    hi = np.zeros(steps + 1)
    Am = np.eye(2)
    imp = []
    for m in range(1, steps + 1):
        imp.append((np.linalg.matrix_power(A, m - 1) @ B)[0])
        Am = A @ Am
        a[m] = Am[0, 1]
        g = np.array(imp)
        lo[m] = np.minimum(g * vlo, g * vhi).sum()
        hi[m] = np.maximum(g * vlo, g * vhi).sum()
    return a, lo, hi


def tables(params, integrator: str, voltages, steps: int):
    """:func:`horizon_tables` of ``integrator`` over ``steps`` with the range of ``voltages``."""
    A, B = discrete_model(params, integrator)
    volts = np.asarray(voltages, dtype=float)
    return horizon_tables(A, B, steps, float(volts.min()), float(volts.max()))


def best_sequence(params, integrator: str, reward: str, voltages, steps: int, incumbent=None,
                  node_limit: int = 500_000_000):
    """Exact maximum of the total reward over voltage sequences, by branch and bound.

    Parameters
    ----------
    params : CartParams
        The cart.
    integrator : str
        One of :data:`cartpos.core.dynamics.INTEGRATORS`.
    reward : str
        ``quadratic``, ``tent`` or ``sparse``.
    voltages : tuple of float
        Allowed voltages (V), sorted.
    steps : int
        Horizon.
    incumbent : sequence of float, optional
        A known sequence; its cost (plus 1e-9) seeds the search, which then only looks
        for strictly better ones.
    node_limit : int
        Give up (``complete = False``) after this many nodes.

    Returns
    -------
    voltages : list of float
        Optimal sequence (steps after an exit repeat the last voltage); ``None`` if the
        incumbent could not be beaten (then the incumbent is optimal).
    cost : float
        Its total cost (minus the total reward) over the steps played.
    nodes : int
        Nodes visited.
    complete : bool
        Whether the search finished (a proof of optimality).
    """
    rcode = reward_code(reward)
    if rcode < 0:
        raise UnknownNameError(f"the branch and bound knows the built-in rewards only, got "
                               f"{reward!r}")
    volts = np.asarray(voltages, dtype=float)
    a, lo, hi = tables(params, integrator, volts, steps)
    best_cost = np.array([np.inf])
    if incumbent is not None:
        best_cost[0] = -score_sequence(incumbent, params, integrator, reward) + 1e-9
    best_seq = np.full(steps, -2, dtype=np.int64)
    p = params
    nodes, complete = reward_dfs(rcode, integrator_code(integrator), p.x0, p.v0, int(steps),
                                 volts, p.dt, p.alpha, p.beta, *p.zoh, p.target, p.x_min,
                                 p.x_max, a, lo, hi, best_cost, best_seq, int(node_limit))
    if best_seq[0] == -2:
        return None, float(best_cost[0]), int(nodes), bool(complete)
    out: list[float] = []
    for i in best_seq:
        out.append(float(volts[i]) if i >= 0 else out[-1])
    return out, float(best_cost[0]), int(nodes), bool(complete)
