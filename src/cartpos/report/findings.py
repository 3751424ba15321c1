"""The dynamics finding and the comparison tables, computed from a study.

Which physics produced which of the paper's results? Two kinds of evidence, both computed:

* **From the dynamics** (no learning involved): is the published R1 cycle (10 -> 8 -> 10 under
  V = -1, +1 at dt 0.2 s) or R2 cycle (12 -> 13 -> 17 -> 12 under V = 1, 4, -5 at dt 0.1 s) a
  periodic orbit of the integrator (:func:`periodic_orbit`)? Can any allowed voltage give the
  published 40 m/s after one step from rest (:func:`first_step_velocities`)?
* **From the runs**: the fraction of seeds whose greedy rollout repeats a published cycle, whose
  first-step speed is at least 40 m/s, and whose positions all lie on whole metres as every
  published position does; and the P-controller's band time in the paper's count.
"""

from __future__ import annotations

import numpy as np

from cartpos.analysis.stats import fraction_holding, median_ci
from cartpos.core.dynamics import CartParams, simulate
from cartpos.learn.train_config import PAPER_RUNS
from cartpos.report.claims import criteria, paper
from cartpos.report.paper_study import KPS, PaperStudy, same_set

ORBIT_TOL = 1e-9
"""Tolerance (m) for a published position to count as reproduced by a periodic orbit."""


def periodic_orbit(x_start: float, voltages, params: CartParams, integrator: str):
    """Positions of the periodic orbit through ``x_start`` under a repeated voltage cycle.

    The velocity obeys an affine recursion independent of the position, so after one cycle
    ``v_p = a v_0 + c``; the periodic velocity is ``v_0 = c / (1 - a)``. The orbit is periodic
    only if the cycle's net displacement is zero as well.

    Parameters
    ----------
    x_start : float
        Position (m) at the start of the cycle.
    voltages : sequence of float
        The voltage cycle (V).
    params : CartParams
        The cart (its ``x0``/``v0`` are ignored).
    integrator : str

    Returns
    -------
    (list of float, float)
        The ``p + 1`` positions of one cycle from ``x_start`` and the net displacement over the
        cycle (m); the cycle is periodic when the displacement is 0.
    """
    volts = [float(v) for v in voltages]
    _, v_from0 = simulate(volts, params.replace(x0=0.0, v0=0.0), integrator)
    _, v_from1 = simulate(volts, params.replace(x0=0.0, v0=1.0), integrator)
    c = v_from0[-1]
    a = v_from1[-1] - c
    v0 = c / (1.0 - a)
    xs, _ = simulate(volts, params.replace(x0=float(x_start), v0=v0), integrator)
    return xs, xs[-1] - xs[0]


def orbit_matches(published, voltages, dt: float, integrator: str) -> dict:
    """Whether the published cycle (positions, voltages) is a periodic orbit of ``integrator``."""
    params = CartParams(dt=dt)
    xs, drift = periodic_orbit(published[0], voltages, params, integrator)
    ok = bool(abs(drift) <= ORBIT_TOL and np.all(
        np.abs(np.asarray(xs[:-1]) - np.asarray(published)) <= ORBIT_TOL))
    return {"orbit": [float(x) for x in xs[:-1]], "drift": float(drift), "matches": ok}


def first_step_velocities(integrator: str, voltages, dt: float = 0.2) -> np.ndarray:
    """Velocity (m/s) after one step from rest for every voltage (V)."""
    params = CartParams(dt=dt)
    return np.array([simulate([v], params, integrator)[1][1] for v in voltages])


def _whole_metres(x: np.ndarray) -> bool:
    x = x[~np.isnan(x)]
    return bool(np.all(np.abs(x - np.round(x)) <= 1e-9))


def common_cycles(greedy_metrics: list[dict], top: int = 3) -> list[tuple[str, float]]:
    """The most frequent steady cycles (as position sets) of the validation rollouts.

    Returns
    -------
    list of (str, float)
        Up to ``top`` pairs ``(label, fraction of seeds)``, most frequent first (ties by
        label); the label lists the cycle's positions in m, or "none" for no steady state.
    """
    labels = []
    for m in greedy_metrics:
        cyc = m["steady_positions"]
        if cyc is None:
            labels.append("none")
        else:
            vals = sorted({round(float(x), 6) + 0.0 for x in cyc})
            labels.append("{" + ", ".join(f"{v:g}" for v in vals) + "}")
    if not labels:
        return []
    uniq, counts = np.unique(np.array(labels), return_counts=True)
    order = sorted(range(uniq.size), key=lambda i: (-counts[i], str(uniq[i])))
    return [(str(uniq[i]), float(counts[i] / len(labels))) for i in order[:top]]


# The published cycles, ordered as the paper's trajectories run through them.
R1_ORDER = ((10.0, 8.0), (-1.0, 1.0))
R2_ORDER = ((12.0, 13.0, 17.0), (1.0, 4.0, -5.0))


def dynamics_finding(study: PaperStudy) -> dict:
    """Evidence, per integrator, for which physics produced the paper's figures.

    Returns
    -------
    dict
        ``integrator -> {...}`` with ``r1_orbit``, ``r2_orbit`` (:func:`orbit_matches`),
        ``v1_max`` (largest first-step speed, m/s), ``v1_40_possible``, the run fractions
        ``r1_cycle``, ``r2_cycle``, ``r3_v1_ge_40``, ``whole_metres``, ``cycles`` (run ->
        :func:`common_cycles`), ``kp`` (``kp -> settle_step_paper``), ``kp_matches`` and
        ``trajectories_possible``.
    """
    assert tuple(sorted(R1_ORDER[0])) == tuple(sorted(paper("R1_cycle")))
    assert tuple(sorted(R2_ORDER[0])) == tuple(sorted(paper("R2_cycle")))
    out = {}
    voltages = study.group(study.settings.integrators[0], "R1").config.voltages
    for integ in study.settings.integrators:
        d: dict = {}
        d["r1_orbit"] = orbit_matches(R1_ORDER[0], R1_ORDER[1], PAPER_RUNS["R1"]["dt"], integ)
        d["r2_orbit"] = orbit_matches(R2_ORDER[0], R2_ORDER[1], PAPER_RUNS["R2"]["dt"], integ)
        v1 = first_step_velocities(integ, voltages, PAPER_RUNS["R3"]["dt"])
        d["v1_max"] = float(np.max(np.abs(v1)))
        d["v1_40_possible"] = bool(np.any(np.abs(v1 - paper("R3_v1")) <= 1e-9))
        g1, g2, g3 = (study.group(integ, r) for r in ("R1", "R2", "R3"))
        d["r1_cycle"] = fraction_holding([same_set(m["steady_positions"], paper("R1_cycle"))
                                          for m in g1.greedy_metrics])
        d["r2_cycle"] = fraction_holding([same_set(m["steady_positions"], paper("R2_cycle"))
                                          for m in g2.greedy_metrics])
        d["r3_v1_ge_40"] = fraction_holding(np.abs(g3.per_seed["v1"]) >= paper("R3_v1") - 1e-9)
        whole = [_whole_metres(g.batch.greedy_positions[i])
                 for g in (g1, g2, g3) for i in range(g.batch.greedy_positions.shape[0])]
        d["whole_metres"] = fraction_holding(whole)
        d["cycles"] = {r: common_cycles(study.group(integ, r).greedy_metrics)
                       for r in ("R1", "R2", "R3")}
        d["kp"] = {kp: study.control[integ][kp].metrics["settle_step_paper"] for kp in KPS}
        d["kp_matches"] = all(
            d["kp"][kp] == paper(f"kp{kp:g}_steps") for kp in KPS)
        d["trajectories_possible"] = (d["r1_orbit"]["matches"] and d["r2_orbit"]["matches"]
                                      and d["v1_40_possible"])
        out[integ] = d
    return out


def reward_comparison(study: PaperStudy) -> dict:
    """The paper's three criteria per integrator and run, over the seeds with a steady state.

    Returns
    -------
    dict
        ``integrator -> run -> {"steady": fraction with a steady state, "time": ci_summary
        (s), "width": ci_summary (m), "closeness": ci_summary (m)}``.
    """
    out = {}
    for integ in study.settings.integrators:
        crit = criteria(study, integ)
        out[integ] = {}
        for j, run in enumerate(("R1", "R2", "R3")):
            p = study.group(integ, run).per_seed
            has = p["has_steady"] > 0
            row = {"steady": fraction_holding(has)}
            for k, name in enumerate(("time", "width", "closeness")):
                vals = np.where(has, crit[run][name], np.nan)
                row[name] = median_ci(vals, seed=1000 + 10 * j + k)
            out[integ][run] = row
    return out


def control_vs_q(study: PaperStudy) -> dict:
    """P-controllers and Q-learning agents on the same criteria, per integrator.

    Returns
    -------
    dict
        ``integrator -> rows`` where each row is ``{"who", "dt", "settle" (s, first step from
        which within r +- 1 to the end; never = horizon), "steady" (s, time to a repeating
        motion, over runs that have one), "width" (m), "peak_acc" (m/s^2), "ends_in_band"
        (fraction of runs ending within r +- 1)}``, each numeric entry a :func:`ci_summary`.
    """
    out = {}
    for integ in study.settings.integrators:
        rows = []
        for kp in KPS:
            c = study.control[integ][kp]
            m = c.metrics
            horizon = c.rollout.positions.size - 1
            s = m["settle_step"]
            rows.append({
                "who": f"P-controller Kp {kp:g}", "dt": c.params.dt,
                "settle": median_ci([(horizon if s is None else s) * c.params.dt]),
                "steady": median_ci([np.nan if m["steady_start"] is None
                                      else m["steady_start"] * c.params.dt]),
                "width": median_ci([np.nan if m["steady_width"] is None
                                     else m["steady_width"]]),
                "peak_acc": median_ci([m["peak_acceleration"]]),
                "ends_in_band": float(s is not None),
            })
        for j, run in enumerate(("R1", "R2", "R3")):
            g = study.group(integ, run)
            p = g.per_seed
            has = p["has_steady"] > 0
            rows.append({
                "who": f"Q-learning {run} ({g.config.reward})", "dt": g.config.dt,
                "settle": median_ci(p["settle_time_s"], seed=2000 + j),
                "steady": median_ci(np.where(has, p["steady_time_s"], np.nan), seed=2010 + j),
                "width": median_ci(p["steady_width"], seed=2020 + j),
                "peak_acc": median_ci(p["peak_acceleration"], seed=2030 + j),
                "ends_in_band": fraction_holding(p["settle_step"] < g.config.steps),
            })
        out[integ] = rows
    return out
