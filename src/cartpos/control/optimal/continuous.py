"""The continuous-voltage optimum: any real ``V`` in ``[min V, max V]`` at every step.

This relaxes the voltage set to its interval, so its values bound every controller whose
voltages stay in that interval (P, PD and LQR saturated at 5 V, every agent on the grid).
They come from numerical solvers (HiGHS, bounded least squares) with tolerances of about
1e-9, so none of them is reported as proven (``proven`` is ``False`` for each).

* Minimum time for a band: a linear program (feasibility) per ``k``, bisected on ``k``.
* Rest: a linear program (``x_k = r``, ``v_k = 0``, then ``V = 0``), first feasible ``k``.
* Tent (R2) and sparse (R3): mixed-integer programs with real voltages (band binaries);
  R3 is solved with its bands grown by :data:`~cartpos.control.optimal.milp.EDGE`, a valid upper
  bound, and with them shrunk, an achieved value.
* Quadratic (R1): the least-squares problem ``min sum (x_k - r)^2`` over the voltage box
  (:func:`scipy.optimize.lsq_linear`, bounded-variable least squares, exact to its
  tolerance). It is the optimum if its trajectory stays in bounds and no trajectory that
  leaves the track can do better, which is checked with the interval bound of
  :mod:`cartpos.control.optimal.search` (reported as ``None`` when the check fails).
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import lsq_linear

from cartpos.control.optimal import milp as _milp
from cartpos.control.optimal.linear import Response, check_problem, response
from cartpos.control.optimal.verify import score_sequence
from cartpos.core.dynamics import off_track
from cartpos.rewards import REWARDS

BANDS: dict[str, float] = {"0.1": 0.1, "1": 1.0}
"""Bands (m) of the minimum-time criteria, keyed as in the JSON output."""


def quadratic_bound(resp: Response, voltages, params) -> tuple[float | None, list[float] | None]:
    """Best total R1 with real voltages: ``(value, voltages)`` or ``(None, None)``."""
    lo, hi = float(min(voltages)), float(max(voltages))
    r = params.target
    G = resp.Gx[1:]
    b = r - resp.cx[1:]
    if lo == hi:
        return None, None
    res = lsq_linear(G, b, bounds=(lo, hi), method="bvls", tol=1e-14, max_iter=100 * G.shape[1])
    V = np.clip(res.x, lo, hi)
    x = resp.cx[1:] + G @ V
    if np.any(off_track(x, params.x_min, params.x_max)):
        return None, None
    stay = float(np.sum((x - r) ** 2))
    # any trajectory that leaves at step k pays at least the interval bound of steps < k
    # plus (bound - r)^2 at step k
    xlo = resp.cx + np.minimum(resp.Gx * lo, resp.Gx * hi).sum(axis=1)
    xhi = resp.cx + np.maximum(resp.Gx * lo, resp.Gx * hi).sum(axis=1)
    dist = np.maximum(0.0, np.maximum(xlo - r, r - xhi))[1:]
    paid = np.concatenate([[0.0], np.cumsum(dist**2)])
    exit_cost = min((params.x_max - r) ** 2, (params.x_min - r) ** 2)
    for k in range(1, len(dist) + 1):
        can_leave = xlo[k] < params.x_min or xhi[k] > params.x_max
        if can_leave and paid[k - 1] + exit_cost < stay:
            return None, None
    return -stay + 0.0, [float(v) for v in V]


def _lp_min_time(resp: Response, params, volts, steps: int, band: float) -> int | None:
    """Smallest ``k`` whose band linear program is feasible (bisected; monotone in ``k``)."""
    def feasible(k: int) -> bool:
        sol = _milp.band_program(resp, volts, params, k, band, True).solve(maximize=False)
        return sol.status != "infeasible"

    lo = 0 if abs(params.x0 - params.target) <= band else 1
    if not feasible(steps):
        return None
    hi = steps
    while lo < hi:
        mid = (lo + hi) // 2
        lo, hi = (lo, mid) if feasible(mid) else (mid + 1, hi)
    return hi


def _lp_rest(resp: Response, params, volts, steps: int, start: int) -> int | None:
    """First ``k >= start`` whose rest program (``x_k = r``, ``v_k = 0``, then 0 V) is feasible.

    A rest at ``k`` stays within every band from ``k`` on, so the band's time is a ``start``.
    """
    for k in range(start, steps + 1):
        prog = _milp.rest_program(resp, volts, params, k, True, 0.0)
        if prog is not None and prog.solve(maximize=False).status != "infeasible":
            return k
    return None


def continuous_optimum(params, integrator: str, voltages, steps: int = 50, *,
                       reward_params=None) -> dict:
    """Optimum with real voltages in ``[min V, max V]``: bounds on every controller.

    Parameters
    ----------
    params : CartParams
        The cart and task (its ``dt`` for the minimum times).
    integrator : str
        One of :data:`cartpos.core.dynamics.INTEGRATORS`.
    voltages : sequence of float
        The voltage set whose range is allowed (V).
    steps : int
        Horizon.
    reward_params : dict of str to CartParams, optional
        The cart for each reward (for example at the paper's ``dt``); ``params`` otherwise.

    Returns
    -------
    dict
        ``voltage_range`` (V), ``min_time_steps`` (bands and ``rest``), ``best_total_reward``
        (an upper bound: R1 from least squares, R2 the MILP, R3 with bands grown by
        :data:`~cartpos.control.optimal.milp.EDGE`; ``None`` where the solver gives none),
        ``achieved_total_reward`` (re-simulated value of the solver's sequence), ``proven``
        (``False`` for each item: solver results) and ``method``.
    """
    volts, steps = check_problem(params, integrator, voltages, steps)
    resp = response(params, integrator, steps)
    out: dict = {"voltage_range": [volts[0], volts[-1]], "min_time_steps": {},
                 "best_total_reward": {}, "achieved_total_reward": {}, "proven": {},
                 "method": "linear and mixed-integer programs (HiGHS), bounded least squares"}
    for key, band in BANDS.items():
        out["min_time_steps"][key] = _lp_min_time(resp, params, volts, steps, band)
        out["proven"][f"min_time_{key}"] = False
    first = out["min_time_steps"]["0.1"]
    out["min_time_steps"]["rest"] = (None if first is None
                                     else _lp_rest(resp, params, volts, steps, first))
    out["proven"]["min_time_rest"] = False
    for reward in REWARDS:
        p = (reward_params or {}).get(reward, params)
        rresp = resp if p == params else response(p, integrator, steps)
        if reward == "quadratic":
            bound, seq = quadratic_bound(rresp, volts, p)
        elif reward == "tent":
            sol = _milp.tent_program(rresp, volts, p, True).solve()
            bound, seq = sol.bound, sol.voltages
        else:
            bound = _milp.sparse_program(rresp, volts, p, _milp.EDGE, True).solve().bound
            seq = _milp.sparse_program(rresp, volts, p, -_milp.EDGE, True).solve().voltages
        out["best_total_reward"][reward] = None if bound is None else float(bound)
        out["achieved_total_reward"][reward] = (
            None if seq is None else score_sequence(seq, p, integrator, reward))
        out["proven"][f"best_{reward}"] = False
    return out
