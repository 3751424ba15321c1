"""Everything ``cartpos optimal`` reports, as one JSON-ready record."""

from __future__ import annotations

import time

from cartpos.control.optimal.bands import min_time
from cartpos.control.optimal.best import best_total_reward
from cartpos.control.optimal.continuous import BANDS, continuous_optimum
from cartpos.control.optimal.linear import check_problem
from cartpos.control.optimal.rest import rest_time
from cartpos.control.optimal.verify import trajectory
from cartpos.core.dynamics import CartParams
from cartpos.learn.train_config import PAPER_RUNS, voltage_grid
from cartpos.rewards import PAPER_NAMES, REWARDS

PAPER_DT: dict[str, float] = {run["reward"]: run["dt"] for run in PAPER_RUNS.values()}
"""The paper's time step (s) for each built-in reward: R1 and R3 at 0.2 s, R2 at 0.1 s."""


def reward_carts(params: CartParams, paper_settings: bool = False) -> dict[str, CartParams]:
    """The cart each built-in reward is scored on: ``params``, or at the paper's ``dt``."""
    if not paper_settings:
        return dict.fromkeys(REWARDS, params)
    return {rw: params.replace(dt=PAPER_DT[rw]) for rw in REWARDS}


def settings(params: CartParams, integrator: str, voltages, steps: int,
             carts: dict[str, CartParams], paper_settings: bool) -> dict:
    """The settings an optimum was computed for (``settings`` of :func:`optimum_summary`)."""
    return {"integrator": integrator, "cart": params.to_dict(), "voltages": list(voltages),
            "steps": steps, "horizon_s": steps * params.dt,
            "reward_dt": {rw: carts[rw].dt for rw in REWARDS},
            "reward_labels": dict(PAPER_NAMES), "paper_settings": bool(paper_settings)}


def optimum_summary(
    params: CartParams,
    integrator: str,
    voltages=None,
    steps: int = 50,
    *,
    continuous: bool = True,
    timings: bool = True,
    paper_settings: bool = False,
) -> dict:
    """Everything ``cartpos optimal --json`` prints, as a JSON-ready ``dict``.

    Parameters
    ----------
    params : CartParams
        The cart and task (its ``dt`` for the minimum times, and for the rewards unless
        ``paper_settings``).
    integrator : str
        One of :data:`cartpos.core.dynamics.INTEGRATORS`.
    voltages : sequence of float, optional
        Allowed voltages (default ``voltage_grid()``).
    steps : int
        Horizon (50).
    continuous : bool
        Also compute the continuous-voltage bounds (solver results, never proven).
    timings : bool
        Include wall times (``timings_s``); the rest of the output is deterministic.
    paper_settings : bool
        Score each reward at the paper's ``dt`` (:data:`PAPER_DT`: R2 at 0.1 s).

    Returns
    -------
    dict
        ``settings`` (integrator, cart, voltages, steps, the ``dt`` of each reward),
        ``min_time_steps`` (``"0.1"``, ``"1"``, ``"rest"``; ``None`` where none was found),
        ``min_time_voltages``, ``min_time_positions``, ``best_total_reward`` (by reward
        name), ``best_reward_voltages``, ``best_reward_positions``, then for every item
        (``min_time_0.1``, ``min_time_1``, ``min_time_rest``, ``best_quadratic``, ...):
        ``proven`` (bool), ``bounds`` (a minimum time's lowest ``k`` not proven impossible,
        ``None`` when all are; a reward's proven upper bound, ``None`` when none is known),
        ``methods`` and ``notes`` (proof texts and reasons, where there are any); and
        ``continuous`` and ``timings_s`` when asked for.
    """
    volts, steps = check_problem(params, integrator,
                                 voltage_grid() if voltages is None else voltages, steps)
    carts = reward_carts(params, paper_settings)
    t_all = time.perf_counter()
    out: dict = {"settings": settings(params, integrator, volts, steps, carts,
                                      paper_settings),
                 "min_time_steps": {}, "min_time_voltages": {}, "min_time_positions": {},
                 "best_total_reward": {}, "best_reward_voltages": {},
                 "best_reward_positions": {}, "proven": {}, "bounds": {}, "methods": {},
                 "notes": {}}
    secs: dict = {}

    def record(item: str, res, value_key: str, voltages_key: str, positions_key: str,
               key: str, cart: CartParams, t0: float) -> None:
        seq = None if res.voltages is None else list(res.voltages)
        out[value_key][key] = res.value
        out[voltages_key][key] = seq
        out[positions_key][key] = trajectory(seq, cart, integrator)
        out["proven"][item] = res.proven
        out["bounds"][item] = res.bound
        out["methods"][item] = res.method
        if res.note:
            out["notes"][item] = res.note
        secs[item] = time.perf_counter() - t0

    mt = ("min_time_steps", "min_time_voltages", "min_time_positions")
    for key, band in BANDS.items():
        t0 = time.perf_counter()
        record(f"min_time_{key}", min_time(params, integrator, band, volts, steps), *mt, key,
               params, t0)
    t0 = time.perf_counter()
    record("min_time_rest", rest_time(params, integrator, volts, steps), *mt, "rest", params,
           t0)
    for reward in REWARDS:
        t0 = time.perf_counter()
        res = best_total_reward(carts[reward], integrator, reward, voltages=volts, steps=steps)
        record(f"best_{reward}", res, "best_total_reward", "best_reward_voltages",
               "best_reward_positions", reward, carts[reward], t0)
    if continuous:
        t0 = time.perf_counter()
        out["continuous"] = continuous_optimum(params, integrator, volts, steps,
                                               reward_params=carts)
        secs["continuous"] = time.perf_counter() - t0
    secs["total"] = time.perf_counter() - t_all
    if timings:
        out["timings_s"] = secs
    return out
