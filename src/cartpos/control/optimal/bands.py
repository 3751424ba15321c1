"""Minimum time into a band: the first step from which the cart can stay near ``r``.

For a band ``b`` (m) the minimum time is the smallest ``k`` such that some allowed voltage
sequence keeps the cart within the bounds at every step and ``|x_j - r| <= b`` for every
``j = k..steps``, in the simulator's own arithmetic
(:func:`cartpos.control.optimal.verify.band_ok`).

Proof
-----
Feasibility is monotone in ``k`` (the constraints for ``k + 1`` are weaker). So ``k`` is the
minimum when a sequence achieves it (re-simulated) and no sequence achieves ``k - 1``. Both
come from the exhaustive depth-first search :func:`cartpos.control.optimal.dfs.band_dfs`, run for
``k = 0, 1, 2, ...``: each ``k`` it finishes without a sequence is proven impossible. If the
search runs out of its node budget at some ``k``, the result is not proven: ``bound = k``
(every smaller ``k`` is impossible) and a sequence for a larger ``k`` is looked for with the
mixed-integer program of :mod:`cartpos.control.optimal.milp` (HiGHS), kept only if it re-simulates
inside the band.
"""

from __future__ import annotations

import numpy as np

from cartpos.control.optimal import milp as _milp
from cartpos.control.optimal.dfs import band_dfs
from cartpos.control.optimal.linear import check_problem, response
from cartpos.control.optimal.result import OptimumResult
from cartpos.control.optimal.search import tables
from cartpos.control.optimal.verify import band_ok
from cartpos.core.dynamics import CartParams, integrator_code
from cartpos.errors import ParameterError

BAND_NODE_LIMIT = 5_000_000
"""Default node budget of the band search, over all ``k`` (about a second)."""


def _search(params: CartParams, integrator: str, volts, steps: int, k: int, band: float,
            node_limit: int, horizon: tuple):
    """One exhaustive search for step ``k``: ``(status, voltages or None, nodes)``.

    ``horizon`` holds the interval tables ``(a, lo, hi)`` of :func:`~.search.tables`.
    """
    p = params
    v = np.asarray(volts, dtype=float)
    a, lo, hi = horizon
    out = np.zeros(steps, dtype=np.int64)
    status, nodes = band_dfs(integrator_code(integrator), p.x0, p.v0, steps, k, v, p.dt,
                             p.alpha, p.beta, *p.zoh, p.target, band, p.x_min, p.x_max, a, lo,
                             hi, int(node_limit), out)
    seq = [float(v[i]) for i in out] if status == 1 else None
    return int(status), seq, int(nodes)


def _milp_witness(params: CartParams, integrator: str, volts, steps: int, band: float,
                  lo: int):
    """Smallest ``k >= lo`` whose MILP solution re-simulates inside the band, or ``None``."""
    resp = response(params, integrator, steps)
    found = None
    hi = steps
    while lo <= hi:
        mid = (lo + hi) // 2
        seq = None
        for shrink in (0.0, _milp.EDGE):
            sol = _milp.band_program(resp, volts, params, mid, band - shrink,
                                     False).solve(maximize=False)
            if sol.voltages is not None and band_ok(sol.voltages, params, integrator, mid,
                                                    band):
                seq = sol.voltages
                break
        if seq is None:
            lo = mid + 1
        else:
            found, hi = (mid, seq), mid - 1
    return found


def min_time(
    params: CartParams,
    integrator: str,
    band: float,
    voltages=None,
    steps: int = 50,
    *,
    node_limit: int = BAND_NODE_LIMIT,
) -> OptimumResult:
    """Smallest step from which the cart can stay within ``band`` (m) of ``r`` to ``steps``.

    Parameters
    ----------
    params : CartParams
        The cart and task.
    integrator : str
        One of :data:`cartpos.core.dynamics.INTEGRATORS`.
    band : float
        Half-width of the band, in m (> 0).
    voltages : sequence of float, optional
        Allowed voltages (default ``voltage_grid()``: -5..5 V).
    steps : int
        Horizon.
    node_limit : int
        Node budget of the exhaustive search, over all ``k``.

    Returns
    -------
    OptimumResult
        ``value`` the step ``k`` (``None`` if no ``k <= steps`` works), ``voltages`` a
        sequence achieving it (re-simulated), ``proven`` and ``bound`` (every ``k`` below it
        is proven impossible) as described in the module docstring.
    """
    from cartpos.learn.train_config import voltage_grid

    volts, steps = check_problem(params, integrator,
                                 voltage_grid() if voltages is None else voltages, steps)
    band = float(band)
    if not band > 0:
        raise ParameterError(f"band must be > 0 m, got {band!r}")
    first = 0 if abs(params.x0 - params.target) <= band else 1
    budget = int(node_limit)
    horizon = tables(params, integrator, volts, steps)
    for k in range(first, steps + 1):
        status, seq, nodes = _search(params, integrator, volts, steps, k, band, budget,
                                     horizon)
        budget -= nodes
        if status == 1:
            assert band_ok(seq, params, integrator, k, band), "band search: re-simulation"
            return OptimumResult(k, tuple(seq), True, k, "depth-first search")
        if status == -1:
            break
    else:
        return OptimumResult(None, None, True, None, "depth-first search",
                             f"no sequence stays within {band:g} m of r by step {steps}")
    found = _milp_witness(params, integrator, volts, steps, band, k)
    note = (f"the exhaustive search ran out of its {int(node_limit)} nodes at k = {k}; "
            "steps is the fewest the MILP (HiGHS) found, re-simulated")
    if found is None:
        return OptimumResult(None, None, False, k, "depth-first search+milp", note)
    kk, seq = found
    return OptimumResult(kk, tuple(seq), kk == k, k, "depth-first search+milp",
                         None if kk == k else note)
