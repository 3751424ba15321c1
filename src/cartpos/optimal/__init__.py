"""The best achievable on the paper's task: minimum times and best total rewards.

For one cart, integrator, voltage set and horizon (the paper's: integers -5..5 V, 50 steps,
start at rest at 0, bounds [-10, 20]) this package computes

* **minimum time** ``min_time_steps``: for band ``"0.1"`` / ``"1"``, the smallest step ``k``
  such that some allowed voltage sequence has ``|x_j - r| <= band`` for every
  ``j = k..steps`` and never leaves the bounds; ``"rest"``: the smallest ``k`` with
  ``x_k = r`` and ``v_k = 0`` exactly in the model (checked on re-simulation to 1e-9 m and
  1e-9 m/s) after which ``V = 0`` keeps the cart there through ``steps``. ``None`` when
  impossible within the horizon;
* **best total reward** for each built-in reward (R1 quadratic, R2 tent, R3 sparse), scored on
  the position after each step, the episode ending (with that step's reward counted) when
  the cart leaves the bounds;
* the same with **continuous voltages** in ``[min V, max V]`` (a bound on every controller).

Methods and what is proven
--------------------------
* ``paper-code`` with ``alpha = -1``: exact dynamic programming on the position lattice
  (:mod:`cartpos.optimal.lattice`), in integers.
* Best total reward, any integrator: exact depth-first branch and bound
  (:mod:`cartpos.optimal.search`) in the same floating-point arithmetic as the simulator;
  ``complete = True`` is a proof of optimality. Cross-checked against the MILPs in tests.
* Minimum time, other integrators: mixed-integer feasibility programs (HiGHS via
  :func:`scipy.optimize.milp`, :mod:`cartpos.optimal.milp`), bisected on ``k``; a ``k`` is
  proven minimal because ``k - 1`` is infeasible (to the solver's 1e-9 tolerance).
* Rest, other integrators: for ``v0 = 0`` it is impossible for ``exact`` (``v_k = 0`` would
  make ``e^{alpha dt}`` a root of a rational polynomial, contradicting Lindemann's theorem)
  and for euler-type updates whose velocity factor ``q = a/b`` (in lowest terms, read from
  the decimal parameters) has ``b`` larger than every voltage in units of the grid (then
  ``sum q^(k-1-j) m_j = 0`` forces every ``m_j = 0`` modulo ``b``); otherwise a MILP is
  solved for each ``k`` and its solution checked in exact rational arithmetic.

Every returned voltage sequence is re-simulated with :func:`cartpos.dynamics.simulate` /
:func:`cartpos.rollout.rollout` and re-scored with the real reward functions; the reported
numbers are those of the re-simulation.
"""

from __future__ import annotations

import time
from fractions import Fraction

import numpy as np

from cartpos.config import voltage_grid
from cartpos.dynamics import CartParams, simulate
from cartpos.errors import ParameterError
from cartpos.optimal import lattice as _lattice
from cartpos.optimal import milp as _milp
from cartpos.optimal.continuous import quadratic_bound
from cartpos.optimal.linear import check_problem, response
from cartpos.optimal.search import best_sequence
from cartpos.rewards import REWARDS
from cartpos.rollout import rollout

BANDS: dict[str, float] = {"0.1": 0.1, "1": 1.0}
"""Bands (m) of the minimum-time criteria, keyed as in the JSON output."""

REST_TOL = 1e-9
"""Tolerance (m and m/s) of the re-simulated rest check."""

__all__ = [
    "BANDS", "baseline_rollouts", "best_reward", "continuous_optimum", "min_time",
    "optimum_summary", "rest_time", "score_sequence",
]


# ---------------------------------------------------------------------- verification
def _fixed(seq):
    seq = list(seq)
    return lambda x, v, k: seq[k]


def score_sequence(seq, params: CartParams, integrator: str, reward: str) -> float:
    """Total ``reward`` of a fixed voltage sequence, with the episode ending at the bounds."""
    ro = rollout(_fixed(seq), params, integrator, len(seq), reward=reward)
    return float(ro.rewards.sum())


def band_ok(seq, params: CartParams, integrator: str, k: int, band: float) -> bool:
    """Re-simulate: in bounds throughout and within ``band`` of ``r`` from step ``k`` on."""
    xs, _ = simulate(seq, params, integrator)
    xs = np.asarray(xs)
    if np.any(xs[1:] < params.x_min) or np.any(xs[1:] > params.x_max):
        return False
    return bool(np.all(np.abs(xs[k:] - params.target) <= band))


def rest_ok(seq, params: CartParams, integrator: str, k: int) -> bool:
    """Re-simulate: in bounds, and at ``r`` with zero velocity (1e-9) from step ``k`` on."""
    xs, vs = simulate(seq, params, integrator)
    xs, vs = np.asarray(xs), np.asarray(vs)
    if np.any(xs[1:] < params.x_min) or np.any(xs[1:] > params.x_max):
        return False
    return bool(np.all(np.abs(xs[k:] - params.target) <= REST_TOL)
                and np.all(np.abs(vs[k:]) <= REST_TOL))


def _rational_rest(seq, params: CartParams, integrator: str, k: int) -> bool:
    """Exact check (decimal parameters as rationals) of ``x_k = r``, ``v_k = 0``."""
    F = lambda value: Fraction(repr(float(value)))  # noqa: E731
    a, b, h = F(params.alpha), F(params.beta), F(params.dt)
    x, v = F(params.x0), F(params.v0)
    for V in seq[:k]:
        V = F(V)
        if integrator == "euler":
            x, v = x + h * v, v + h * (a * v + b * V)
        elif integrator == "semi-implicit":
            v = v + h * (a * v + b * V)
            x = x + h * v
        else:  # paper-code
            v = v + (a * v + b * V)
            x = x + h * v
    return x == F(params.target) and v == 0


def _trajectory(seq, params, integrator) -> list[float] | None:
    if seq is None:
        return None
    xs, _ = simulate(seq, params, integrator)
    return [float(x) for x in xs]


# ---------------------------------------------------------------------- minimum time
def _bisect(feasible, lo: int, hi: int):
    """Smallest ``k`` in ``[lo, hi]`` with ``feasible(k)`` truthy (monotone), and its value."""
    top = feasible(hi)
    if not top:
        return None, None
    best = (hi, top)
    while lo < hi:
        mid = (lo + hi) // 2
        got = feasible(mid)
        if got:
            best, hi = (mid, got), mid
        else:
            lo = mid + 1
    return best


def min_time(
    params: CartParams,
    integrator: str,
    band: float,
    voltages=None,
    steps: int = 50,
    *,
    continuous: bool = False,
) -> dict:
    """Smallest step from which the cart can stay within ``band`` (m) of ``r`` to ``steps``.

    Parameters
    ----------
    params : CartParams
        The cart and task.
    integrator : str
        One of :data:`cartpos.dynamics.INTEGRATORS`.
    band : float
        Half-width of the band, in m (> 0).
    voltages : sequence of float, optional
        Allowed voltages (default ``voltage_grid()``: -5..5 V).
    steps : int
        Horizon.
    continuous : bool
        Allow any voltage in ``[min V, max V]`` (an LP per ``k``).

    Returns
    -------
    dict
        ``steps`` (int or None), ``voltages``, ``positions`` (re-simulated), ``method``,
        ``verified`` (re-simulation meets the band) and ``seconds``.
    """
    volts, steps = check_problem(params, integrator,
                                 voltage_grid() if voltages is None else voltages, steps)
    band = float(band)
    if not band > 0:
        raise ParameterError(f"band must be > 0 m, got {band!r}")
    t0 = time.perf_counter()
    if not continuous and _lattice.applies(params, integrator, volts):
        k, seq = _lattice.Lattice(params, volts, steps).min_time(band)
        method = "lattice-dp"
    else:
        resp = response(params, integrator, steps)
        method = "lp" if continuous else "milp"

        def feasible(kk: int):
            for shrink in (0.0, _milp.EDGE):
                sol = _milp.band_program(resp, volts, params, kk, band - shrink,
                                         continuous).solve(maximize=False)
                if sol.status == "limit":
                    raise ParameterError(f"min-time program hit the time limit at k={kk}")
                if sol.status == "infeasible":
                    return None
                if band_ok(sol.voltages, params, integrator, kk, band):
                    return sol.voltages
            return sol.voltages  # feasible to solver tolerance but not on re-simulation

        first = 0 if abs(params.x0 - params.target) <= band else 1
        k, seq = _bisect(feasible, first, steps)
    secs = time.perf_counter() - t0
    ok = None if k is None else band_ok(seq, params, integrator, k, band)
    return {"steps": k, "voltages": seq, "positions": _trajectory(seq, params, integrator),
            "method": method, "verified": ok, "seconds": secs}


def _rest_impossible(params: CartParams, integrator: str, volts) -> str | None:
    """A proof that rest at ``r != x0`` is impossible (``v0 = 0``), or ``None``."""
    if params.v0 != 0.0 or params.x0 == params.target:
        return None
    if integrator == "exact":
        return ("exact: v_k = 0 would make exp(alpha dt) a root of a nonzero rational "
                "polynomial (Lindemann-Weierstrass); the voltages would all be 0")
    unit = _lattice.voltage_unit(volts)
    if unit is None:
        return None
    ms = unit[1]
    F = lambda value: Fraction(repr(float(value)))  # noqa: E731
    q = 1 + F(params.alpha) * (F(params.dt) if integrator != "paper-code" else 1)
    if q == 0:
        return None
    if q.denominator > max(abs(m) for m in ms):
        return (f"{integrator}: velocity factor q = {q} has denominator "
                f"{q.denominator} > max |V|/u = {max(abs(m) for m in ms)}, so v_k = 0 forces "
                "every voltage to 0 (induction modulo the denominator)")
    return None


def rest_time(
    params: CartParams,
    integrator: str,
    voltages=None,
    steps: int = 50,
    *,
    continuous: bool = False,
    time_limit: float = 10.0,
    budget: float = 30.0,
    start: int = 0,
) -> dict:
    """Smallest ``k`` at which the cart is at ``r`` with zero velocity and can stay there.

    See the package docstring for the definition and the proofs used. ``start`` is a known
    lower bound on ``k`` (for example the minimum time of the 0.1 m band). Each program
    gets ``time_limit`` seconds and the search ``budget`` seconds in all; a ``k`` whose
    program ran out of time leaves ``proven = False`` (the returned ``k``, if any, is then
    only an upper bound).

    Returns
    -------
    dict
        ``steps``, ``voltages``, ``positions``, ``method``, ``proof`` (text, when impossible
        by a theorem), ``proven`` (whether smaller ``k`` are excluded), ``verified`` and
        ``seconds``.
    """
    volts, steps = check_problem(params, integrator,
                                 voltage_grid() if voltages is None else voltages, steps)
    t0 = time.perf_counter()
    out = {"steps": None, "voltages": None, "positions": None, "proof": None,
           "proven": True, "verified": None}
    if not continuous and _lattice.applies(params, integrator, volts):
        k, seq = _lattice.Lattice(params, volts, steps).rest()
        out.update(steps=k, voltages=seq, method="lattice-dp")
    else:
        proof = None if continuous else _rest_impossible(params, integrator, volts)
        out["method"] = "theorem" if proof else ("lp" if continuous else "milp")
        out["proof"] = proof
        if proof is None:
            resp = response(params, integrator, steps)
            for k in range(max(0, int(start)), steps + 1):
                if time.perf_counter() - t0 > budget:
                    out["proven"] = False
                    break
                # real voltages: exact equalities (the LP meets them to ~1e-12)
                tol = 0.0 if continuous else REST_TOL
                prog = _milp.rest_program(resp, volts, params, k, continuous, tol)
                if prog is None:
                    continue
                sol = prog.solve(maximize=False, time_limit=time_limit)
                if sol.status == "infeasible":
                    continue
                if sol.status == "limit" and sol.voltages is None:
                    out["proven"] = False
                    continue
                exact = (continuous or integrator == "exact"
                         or _rational_rest(sol.voltages, params, integrator, k))
                if exact and rest_ok(sol.voltages, params, integrator, k):
                    out.update(steps=k, voltages=sol.voltages)
                    break
                out["proven"] = False  # a near miss: not a rest
    if out["voltages"] is not None:
        k = out["steps"]
        out["positions"] = _trajectory(out["voltages"], params, integrator)
        out["verified"] = rest_ok(out["voltages"], params, integrator, k)
    out["seconds"] = time.perf_counter() - t0
    return out


# ---------------------------------------------------------------------- best reward
def _incumbent(params: CartParams, integrator: str, volts, steps: int) -> list[float]:
    """A good first sequence for the search: the default LQR rounded to the voltage set."""
    from cartpos.control import lqr_default

    try:
        ctrl = lqr_default(params, integrator, levels=tuple(volts))
    except (ValueError, np.linalg.LinAlgError):
        return [float(volts[len(volts) // 2])] * steps
    seq = rollout(ctrl, params, integrator, steps).voltages.tolist()
    return seq + [seq[-1]] * (steps - len(seq))


def best_reward(
    params: CartParams,
    integrator: str,
    reward: str,
    voltages=None,
    steps: int = 50,
    *,
    node_limit: int = 20_000_000,
    time_limit: float = 30.0,
) -> dict:
    """Best total ``reward`` over ``steps`` steps with the allowed voltages.

    The branch and bound stops after ``node_limit`` nodes (about 15 s); it never does on
    the paper's settings (at most a few thousand nodes). If it stops, R2/R3 fall back to
    their MILP (``time_limit`` seconds) for a better sequence and a valid upper bound, R1 to
    the continuous-voltage bound; ``complete`` is then ``False``.

    Returns
    -------
    dict
        ``value`` (re-scored total of ``voltages``), ``upper_bound`` (proven; equals
        ``value`` when ``complete``), ``voltages``, ``positions``, ``method``, ``complete``
        (proof of optimality), ``nodes`` (search nodes) and ``seconds``.
    """
    volts, steps = check_problem(params, integrator,
                                 voltage_grid() if voltages is None else voltages, steps)
    if reward not in REWARDS:
        from cartpos.rewards import canonical_reward

        reward = canonical_reward(reward)
        if reward not in REWARDS:
            raise ParameterError(f"the optimum knows the built-in rewards only, got {reward!r}")
    t0 = time.perf_counter()
    nodes = None
    if _lattice.applies(params, integrator, volts):
        _, seq = _lattice.Lattice(params, volts, steps).best_reward(reward)
        method, complete = "lattice-dp", True
    else:
        start = _incumbent(params, integrator, volts, steps)
        seq, _, nodes, complete = best_sequence(params, integrator, reward, volts, steps,
                                                incumbent=start, node_limit=node_limit)
        if seq is None:  # nothing beat the incumbent (or nothing was found)
            seq = start
        method = "branch-and-bound"
    value = score_sequence(seq, params, integrator, reward)
    bound = value if complete else None
    if not complete:
        resp = response(params, integrator, steps)
        if reward == "quadratic":
            bound, _ = quadratic_bound(resp, volts, params)
        else:
            if reward == "tent":
                sol = _milp.tent_program(resp, volts, params, False).solve(time_limit=time_limit)
            else:
                sol = _milp.sparse_program(resp, volts, params, _milp.EDGE, False).solve(
                    time_limit=time_limit)
            bound = sol.bound
            if sol.voltages is not None:
                alt = score_sequence(sol.voltages, params, integrator, reward)
                if alt > value:
                    seq, value, method = sol.voltages, alt, "branch-and-bound+milp"
        if bound is not None and bound <= value + 1e-9:
            complete = True
    return {"value": value, "upper_bound": None if bound is None else float(bound),
            "voltages": seq, "positions": _trajectory(seq, params, integrator),
            "method": method, "complete": bool(complete), "nodes": nodes,
            "seconds": time.perf_counter() - t0}


# ---------------------------------------------------------------------- continuous
def continuous_optimum(params: CartParams, integrator: str, voltages=None,
                       steps: int = 50) -> dict:
    """Optimum with real voltages in ``[min V, max V]``: bounds on every controller.

    Returns
    -------
    dict
        ``voltage_range``, ``min_time_steps`` (bands and ``rest``), ``best_total_reward``
        (an upper bound: R1 from least squares, R2 exact MILP, R3 with bands grown by
        1e-7 m; ``None`` where not proven), ``achieved_total_reward`` (re-simulated value
        of the returned sequence) and ``seconds`` per item.
    """
    volts, steps = check_problem(params, integrator,
                                 voltage_grid() if voltages is None else voltages, steps)
    resp = response(params, integrator, steps)
    out: dict = {"voltage_range": [volts[0], volts[-1]], "min_time_steps": {},
                 "best_total_reward": {}, "achieved_total_reward": {}, "seconds": {}}
    for key, band in BANDS.items():
        res = min_time(params, integrator, band, volts, steps, continuous=True)
        out["min_time_steps"][key] = res["steps"]
        out["seconds"][key] = res["seconds"]
    res = rest_time(params, integrator, volts, steps, continuous=True,
                    start=out["min_time_steps"]["0.1"] or 0)
    out["min_time_steps"]["rest"] = res["steps"]
    out["seconds"]["rest"] = res["seconds"]
    for reward in REWARDS:
        t0 = time.perf_counter()
        if reward == "quadratic":
            bound, seq = quadratic_bound(resp, volts, params)
        elif reward == "tent":
            sol = _milp.tent_program(resp, volts, params, True).solve()
            bound, seq = sol.bound, sol.voltages
        else:
            sol = _milp.sparse_program(resp, volts, params, _milp.EDGE, True).solve()
            bound = sol.bound
            inner = _milp.sparse_program(resp, volts, params, -_milp.EDGE, True).solve()
            seq = inner.voltages
        out["best_total_reward"][reward] = None if bound is None else float(bound)
        out["achieved_total_reward"][reward] = (
            None if seq is None else score_sequence(seq, params, integrator, reward))
        out["seconds"][reward] = time.perf_counter() - t0
    return out


# ---------------------------------------------------------------------- summaries
def optimum_summary(
    params: CartParams,
    integrator: str,
    voltages=None,
    steps: int = 50,
    *,
    continuous: bool = True,
    timings: bool = True,
) -> dict:
    """Everything ``cartpos optimal --json`` prints, as a JSON-ready ``dict``.

    Parameters
    ----------
    params : CartParams
        The cart and task.
    integrator : str
        One of :data:`cartpos.dynamics.INTEGRATORS`.
    voltages : sequence of float, optional
        Allowed voltages (default ``voltage_grid()``).
    steps : int
        Horizon (50).
    continuous : bool
        Also compute the continuous-voltage bounds.
    timings : bool
        Include wall times (``timings_s``); the rest of the output is deterministic.

    Returns
    -------
    dict
        Keys ``integrator``, ``params``, ``voltages``, ``steps``, ``min_time_steps``
        (``"0.1"``, ``"1"``, ``"rest"``; ``None`` where impossible), ``min_time_voltages``,
        ``min_time_positions``, ``best_total_reward`` (by reward name),
        ``best_reward_upper_bound`` (equal to it when proven), ``best_reward_voltages``,
        ``best_reward_positions``, ``methods``, ``proofs``,
        ``continuous`` and (optionally) ``timings_s``.
    """
    volts, steps = check_problem(params, integrator,
                                 voltage_grid() if voltages is None else voltages, steps)
    t_all = time.perf_counter()
    out: dict = {"integrator": integrator, "params": params.to_dict(), "voltages": list(volts),
                 "steps": steps, "min_time_steps": {}, "min_time_voltages": {},
                 "min_time_positions": {}, "best_total_reward": {},
                 "best_reward_upper_bound": {}, "best_reward_voltages": {},
                 "best_reward_positions": {}, "methods": {},
                 "proofs": {}}
    secs: dict = {}
    for key, band in BANDS.items():
        res = min_time(params, integrator, band, volts, steps)
        out["min_time_steps"][key] = res["steps"]
        out["min_time_voltages"][key] = res["voltages"]
        out["min_time_positions"][key] = res["positions"]
        out["methods"][f"min_time_{key}"] = res["method"]
        out["proofs"][f"min_time_{key}"] = res["steps"] is None or bool(res["verified"])
        secs[f"min_time_{key}"] = res["seconds"]
    res = rest_time(params, integrator, volts, steps, start=out["min_time_steps"]["0.1"] or 0)
    out["min_time_steps"]["rest"] = res["steps"]
    out["min_time_voltages"]["rest"] = res["voltages"]
    out["min_time_positions"]["rest"] = res["positions"]
    out["methods"]["min_time_rest"] = res["method"]
    out["proofs"]["min_time_rest"] = res["proof"] or bool(res["proven"])
    secs["min_time_rest"] = res["seconds"]
    for reward in REWARDS:
        res = best_reward(params, integrator, reward, volts, steps)
        out["best_total_reward"][reward] = res["value"]
        out["best_reward_upper_bound"][reward] = res["upper_bound"]
        out["best_reward_voltages"][reward] = res["voltages"]
        out["best_reward_positions"][reward] = res["positions"]
        out["methods"][f"best_{reward}"] = res["method"]
        out["proofs"][f"best_{reward}"] = res["complete"]
        secs[f"best_{reward}"] = res["seconds"]
    if continuous:
        cont = continuous_optimum(params, integrator, volts, steps)
        csecs = cont.pop("seconds")
        out["continuous"] = cont
        secs.update({f"continuous_{k}": v for k, v in csecs.items()})
    secs["total"] = time.perf_counter() - t_all
    if timings:
        out["timings_s"] = secs
    return out


BASELINES: tuple[str, ...] = ("p_kp0.2", "p_kp0.1", "pd", "lqr")
"""Names of :func:`baseline_rollouts`, in order."""


def baseline_controllers(params: CartParams, integrator: str, levels=None) -> dict:
    """The classical baselines with their documented default tuning.

    ``p_kp0.2`` and ``p_kp0.1`` are the paper's P controllers (unsaturated unless ``levels``
    is given, then rounded to it); ``pd`` and ``lqr`` saturate at 5 V
    (:func:`cartpos.control.pd_default`, :func:`cartpos.control.lqr_default`).
    """
    from cartpos.control import PController, lqr_default, pd_default

    lv = None if levels is None else tuple(float(v) for v in levels)
    return {
        "p_kp0.2": PController(0.2, params.target, levels=lv),
        "p_kp0.1": PController(0.1, params.target, levels=lv),
        "pd": pd_default(params, integrator, levels=lv),
        "lqr": lqr_default(params, integrator, levels=lv),
    }


def baseline_rollouts(
    params: CartParams,
    integrator: str,
    steps: int = 50,
    *,
    reward: str | None = None,
    levels=None,
) -> dict:
    """Roll every baseline controller: ``{name: Rollout}`` (names in :data:`BASELINES`).

    Parameters
    ----------
    params : CartParams
        The cart and task.
    integrator : str
        One of :data:`cartpos.dynamics.INTEGRATORS`.
    steps : int
        Horizon (50).
    reward : str, optional
        Score each step with this reward (zeros if omitted).
    levels : sequence of float, optional
        Round every controller's voltage to this set (for example ``voltage_grid()``), so
        that it plays the agents' action set.

    Returns
    -------
    dict of str to Rollout
        Deterministic; the episode ends when the cart leaves the bounds.
    """
    ctrls = baseline_controllers(params, integrator, levels)
    return {name: rollout(c, params, integrator, steps, reward=reward)
            for name, c in ctrls.items()}
