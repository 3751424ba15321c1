"""The continuous-voltage optimum: any real ``V`` in ``[min V, max V]`` at every step.

This relaxes the voltage set to its interval, so its values bound every controller whose
voltages stay in that interval (P, PD and LQR saturated at 5 V, every agent on the grid).

* Minimum time for a band: a linear program (feasibility) per ``k``, bisected on ``k``.
* Rest: a linear program (``x_k = r``, ``v_k = 0``, then ``V = 0``), first feasible ``k``.
* Tent (R2) and sparse (R3): mixed-integer programs with real voltages (band binaries);
  R3 is solved with its bands grown by :data:`~cartpos.optimal.milp.EDGE`, a valid upper
  bound, and with them shrunk, an achieved value.
* Quadratic (R1): the least-squares problem ``min sum (x_k - r)^2`` over the voltage box
  (:func:`scipy.optimize.lsq_linear`, bounded-variable least squares, exact to its
  tolerance). It is the optimum if its trajectory stays in bounds and no trajectory that
  leaves the track can do better, which is checked with the interval bound of
  :mod:`cartpos.optimal.search` (reported as ``None`` when the check fails).
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import lsq_linear

from cartpos.optimal.linear import Response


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
    if np.any(x < params.x_min) or np.any(x > params.x_max):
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
