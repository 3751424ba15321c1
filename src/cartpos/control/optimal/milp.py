"""Mixed-integer and linear programs (HiGHS) over the affine response of the horizon.

Every integrator is linear, so each position ``x_k`` is an affine function of the voltage
sequence (:mod:`cartpos.control.optimal.linear`). The voltage of each step is an integer variable
(an index into an evenly spaced voltage set), one binary per allowed voltage (any other set),
or a real number in ``[min V, max V]`` (the continuous bound). Band membership, the
episode's end at the bounds and the piecewise rewards are modelled with binaries and big-M
rows whose ``M`` come from interval bounds on every ``x_k``, so they never cut a solution.

What these programs are used for
--------------------------------
HiGHS works to feasibility tolerances of about 1e-9 and its presolve can declare a program
with rows that narrow "infeasible" when it is not: rest at step 6 under ``euler`` (issue 11)
was missed that way. So a solver's verdict is never taken as a proof here. The programs give
the continuous-voltage bounds (reported as not proven), a witness sequence when an exhaustive
search runs out of budget (kept only if it re-simulates correctly) and a relaxation bound
next to an unproven best reward. ``EDGE`` = 1e-7 m shrinks band edges (for a verified
answer) or grows them (for an upper bound).
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.optimize import Bounds, LinearConstraint, milp

from cartpos.control.optimal.linear import Response, grid_step

EDGE = 1e-7
"""Margin (m) by which band edges are shrunk (verified answer) or grown (upper bound)."""

TOL = 1e-9
"""Feasibility tolerance handed to HiGHS (``mip_feasibility_tolerance`` etc.)."""

TIME_LIMIT = 30.0
"""Per-program time limit of HiGHS, in s; hitting it is reported, never silently used."""


@dataclass
class Solution:
    """What one program returned.

    Attributes
    ----------
    status : str
        ``"optimal"``, ``"infeasible"`` or ``"limit"`` (time limit; ``voltages`` may still
        hold the incumbent).
    voltages : list of float or None
        The decoded voltage sequence (V).
    objective : float or None
        Objective of the program at the solution (maximisation sense).
    bound : float or None
        Proven upper bound of the program (maximisation sense).
    seconds : float
        Wall time of the solve.
    """

    status: str
    voltages: list[float] | None = None
    objective: float | None = None
    bound: float | None = None
    seconds: float = 0.0
    x: np.ndarray | None = field(default=None, repr=False)


class MilpProgram:
    """A mixed-integer program over one horizon, built row by row.

    Parameters
    ----------
    resp : Response
        The affine response.
    voltages : tuple of float
        Sorted distinct voltage set (V).
    continuous : bool
        Relax the voltage of each step to the interval ``[min, max]`` of the set.
    """

    def __init__(self, resp: Response, voltages: tuple[float, ...], continuous: bool = False):
        self.resp = resp
        self.volts = np.asarray(voltages, dtype=float)
        n = resp.Gx.shape[1]
        self.n = n
        self.lb: list[float] = []
        self.ub: list[float] = []
        self.integ: list[int] = []
        self.cost: list[float] = []
        self.rows: list[tuple[np.ndarray, np.ndarray]] = []
        self.rlo: list[float] = []
        self.rhi: list[float] = []
        m = len(voltages)
        step = grid_step(voltages)
        if continuous:
            self.mode = "continuous"
            self.vidx = self.add_vars(n, self.volts[0], self.volts[-1], integer=False)
            self.t0, self.tscale = np.zeros(n), 1.0
        elif step is not None or m == 1:
            self.mode = "grid"
            self.vidx = self.add_vars(n, 0.0, float(m - 1), integer=True)
            self.t0, self.tscale = np.full(n, self.volts[0]), (step or 0.0)
        else:
            self.mode = "set"
            self.zidx = self.add_vars(n * m, 0.0, 1.0, integer=True).reshape(n, m)
            for j in range(n):
                self.add_row(0.0, self.zidx[j], np.ones(m), 1.0, 1.0)
        # interval bounds of every x_k (for big-M), from the voltage range
        vlo, vhi = self.volts[0], self.volts[-1]
        G = resp.Gx
        self.xlo = resp.cx + np.minimum(G * vlo, G * vhi).sum(axis=1)
        self.xhi = resp.cx + np.maximum(G * vlo, G * vhi).sum(axis=1)

    # ------------------------------------------------------------------ building
    def add_vars(self, count: int, lo: float, hi: float, integer: bool, cost: float = 0.0):
        """Append ``count`` variables; returns their indices."""
        start = len(self.lb)
        self.lb += [float(lo)] * count
        self.ub += [float(hi)] * count
        self.integ += [1 if integer else 0] * count
        self.cost += [float(cost)] * count
        return np.arange(start, start + count)

    def add_row(self, const: float, idx, coef, lo: float, hi: float) -> None:
        """Add ``lo <= const + coef . var[idx] <= hi``."""
        self.rows.append((np.asarray(idx, dtype=np.int64), np.asarray(coef, dtype=float)))
        self.rlo.append(lo - const)
        self.rhi.append(hi - const)

    def state(self, k: int, which: str = "x") -> tuple[float, np.ndarray, np.ndarray]:
        """``(const, idx, coef)`` of ``x_k`` (or ``v_k``) in the voltage variables."""
        c = (self.resp.cx if which == "x" else self.resp.cv)[k]
        g = (self.resp.Gx if which == "x" else self.resp.Gv)[k]
        if self.mode == "set":
            coef = (g[:, None] * self.volts[None, :]).ravel()
            return float(c), self.zidx.ravel(), coef
        const = float(c + g @ self.t0)
        scale = 1.0 if self.mode == "continuous" else self.tscale
        return const, self.vidx, g * scale

    def fix_voltage(self, j: int, value: float) -> bool:
        """Force ``V_j = value``; False if ``value`` is not allowed."""
        if self.mode == "continuous":
            if not self.volts[0] <= value <= self.volts[-1]:
                return False
            self.lb[self.vidx[j]] = self.ub[self.vidx[j]] = value
            return True
        hits = np.flatnonzero(self.volts == value)
        if hits.size == 0:
            return False
        i = int(hits[0])
        if self.mode == "grid":
            self.lb[self.vidx[j]] = self.ub[self.vidx[j]] = float(i)
        else:
            for ii in range(len(self.volts)):
                self.ub[self.zidx[j, ii]] = 1.0 if ii == i else 0.0
                self.lb[self.zidx[j, ii]] = 1.0 if ii == i else 0.0
        return True

    def bound_x(self, k: int, lo: float, hi: float) -> None:
        """Hard row ``lo <= x_k <= hi``."""
        c, idx, coef = self.state(k)
        self.add_row(c, idx, coef, lo, hi)

    def indicator_x(self, k: int, ind: int, lo: float, hi: float) -> None:
        """Rows ``ind = 1  =>  lo <= x_k <= hi`` (big-M from the interval bounds of ``x_k``)."""
        c, idx, coef = self.state(k)
        full_idx = np.append(idx, ind)
        if np.isfinite(hi):
            m_hi = max(0.0, self.xhi[k] - hi) + 1.0
            # x_k + M ind <= hi + M
            self.add_row(c, full_idx, np.append(coef, m_hi), -np.inf, hi + m_hi)
        if np.isfinite(lo):
            m_lo = max(0.0, lo - self.xlo[k]) + 1.0
            # x_k - M ind >= lo - M
            self.add_row(c, full_idx, np.append(coef, -m_lo), lo - m_lo, np.inf)

    # ------------------------------------------------------------------ solving
    def solve(self, maximize: bool = True, time_limit: float = TIME_LIMIT,
              gap: float = 0.0) -> Solution:
        """Solve with HiGHS to relative gap ``gap``; decode the voltages."""
        nv = len(self.lb)
        c = np.asarray(self.cost) * (-1.0 if maximize else 1.0)
        if self.rows:
            data, ri, ci = [], [], []
            for r, (idx, coef) in enumerate(self.rows):
                ci.append(idx)
                data.append(coef)
                ri.append(np.full(idx.size, r))
            A = sp.csr_matrix((np.concatenate(data), (np.concatenate(ri), np.concatenate(ci))),
                              shape=(len(self.rows), nv))
            cons = [LinearConstraint(A, np.asarray(self.rlo), np.asarray(self.rhi))]
        else:
            cons = []
        opts = {"mip_rel_gap": float(gap), "time_limit": float(time_limit), "presolve": True,
                "mip_feasibility_tolerance": TOL, "primal_feasibility_tolerance": TOL}
        t = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            res = milp(c, integrality=np.asarray(self.integ), bounds=Bounds(self.lb, self.ub),
                       constraints=cons, options=opts)
        secs = time.perf_counter() - t
        if res.status == 2:
            return Solution("infeasible", seconds=secs)
        if res.x is None:
            return Solution("limit", seconds=secs)
        sign = -1.0 if maximize else 1.0
        bound = getattr(res, "mip_dual_bound", None)
        bound = None if bound is None or not np.isfinite(bound) else sign * float(bound)
        status = "optimal" if res.status == 0 else "limit"
        if status == "optimal" and bound is None:
            bound = sign * float(res.fun)
        return Solution(status, self.decode(res.x), sign * float(res.fun), bound, secs, res.x)

    def decode(self, x: np.ndarray) -> list[float]:
        """Voltage sequence (V) of a solution vector: members of the set (or the interval)."""
        if self.mode == "continuous":
            return [float(min(self.volts[-1], max(self.volts[0], x[i]))) for i in self.vidx]
        if self.mode == "grid":
            return [float(self.volts[int(np.rint(x[i]))]) for i in self.vidx]
        return [float(self.volts[int(np.argmax(x[row]))]) for row in self.zidx]


# ---------------------------------------------------------------------- the programs
def band_program(resp: Response, voltages, params, k: int, band: float, continuous: bool):
    """Feasibility: ``|x_j - r| <= band`` for ``j = k..N`` and ``x_j`` in bounds for all ``j``."""
    prog = MilpProgram(resp, voltages, continuous)
    r = params.target
    for j in range(1, prog.n + 1):
        lo, hi = params.x_min, params.x_max
        if j >= k:
            lo, hi = max(lo, r - band), min(hi, r + band)
        prog.bound_x(j, lo, hi)
    return prog


def rest_program(resp: Response, voltages, params, k: int, continuous: bool, tol: float):
    """Feasibility: ``x_k = r``, ``v_k = 0`` (to ``tol``), ``V_j = 0`` for ``j >= k``, in bounds.

    Returns ``None`` if ``V = 0`` is not allowed but needed (``k < N``).
    """
    prog = MilpProgram(resp, voltages, continuous)
    for j in range(k, prog.n):
        if not prog.fix_voltage(j, 0.0):
            return None
    for j in range(1, k):
        prog.bound_x(j, params.x_min, params.x_max)
    r = params.target
    if not params.x_min <= r <= params.x_max:
        return None
    c, idx, coef = prog.state(k, "x")
    prog.add_row(c, idx, coef, r - tol, r + tol)
    c, idx, coef = prog.state(k, "v")
    prog.add_row(c, idx, coef, -tol, tol)
    return prog


def _alive_vars(prog: MilpProgram, params) -> np.ndarray:
    """Binaries ``a_1..a_N`` (index ``k-1``): ``a_k = 1`` only if ``x_1..x_k`` all in bounds."""
    n = prog.n
    a = prog.add_vars(n, 0.0, 1.0, integer=True)
    for k in range(1, n + 1):
        prog.indicator_x(k, int(a[k - 1]), params.x_min, params.x_max)
        if k > 1:  # a_k <= a_{k-1}
            prog.add_row(0.0, [a[k - 1], a[k - 2]], [1.0, -1.0], -np.inf, 0.0)
    return a


def sparse_program(resp: Response, voltages, params, edge: float, continuous: bool):
    """Maximise the sparse reward R3 (5 inside +-0.1, 1 inside +-1), bands moved by ``edge``.

    The episode's end is relaxed (the program may "stop" early, scoring 0 afterwards): as R3
    is never negative this never raises the optimum, and every solution is re-simulated.
    """
    prog = MilpProgram(resp, voltages, continuous)
    n, r = prog.n, params.target
    a = _alive_vars(prog, params)
    w = prog.add_vars(n, 0.0, 1.0, integer=True, cost=1.0)  # within [r-1, r+1]
    y = prog.add_vars(n, 0.0, 1.0, integer=True, cost=4.0)  # within (r-0.1, r+0.1)
    for k in range(1, n + 1):
        prog.indicator_x(k, int(w[k - 1]), r - 1.0 - edge, r + 1.0 + edge)
        prog.indicator_x(k, int(y[k - 1]), r - 0.1 - edge, r + 0.1 + edge)
        prog.add_row(0.0, [y[k - 1], w[k - 1]], [1.0, -1.0], -np.inf, 0.0)
        if k > 1:  # rewarded only if alive before the step
            prog.add_row(0.0, [w[k - 1], a[k - 2]], [1.0, -1.0], -np.inf, 0.0)
    return prog


def tent_program(resp: Response, voltages, params, continuous: bool):
    """Maximise the tent reward R2 ``max(0, r/2 - |x - r|)`` (continuous, so no edge issue).

    The episode's end is relaxed as in :func:`sparse_program` (R2 is never negative).
    """
    prog = MilpProgram(resp, voltages, continuous)
    n, r = prog.n, params.target
    half = r / 2.0
    a = _alive_vars(prog, params)
    b = prog.add_vars(n, 0.0, 1.0, integer=True)
    t = prog.add_vars(n, 0.0, max(half, 0.0), integer=False, cost=1.0)
    for k in range(1, n + 1):
        tk, bk = int(t[k - 1]), int(b[k - 1])
        c, idx, coef = prog.state(k)
        big = max(prog.xhi[k] - r, r - prog.xlo[k], 0.0) + abs(half) + 1.0
        # t <= half - (x - r) + big (1 - b)   <=>  t + x + big b <= half + r + big
        prog.add_row(c, np.append(idx, [tk, bk]), np.append(coef, [1.0, big]), -np.inf,
                     half + r + big)
        # t <= half + (x - r) + big (1 - b)   <=>  t - x + big b <= half - r + big
        prog.add_row(-c, np.append(idx, [tk, bk]), np.append(-coef, [1.0, big]), -np.inf,
                     half - r + big)
        prog.add_row(0.0, [tk, bk], [1.0, -max(half, 0.0)], -np.inf, 0.0)  # t <= half b
        if k > 1:
            prog.add_row(0.0, [bk, a[k - 2]], [1.0, -1.0], -np.inf, 0.0)
    return prog
