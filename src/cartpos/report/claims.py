"""The paper's quantitative claims, and each one measured per integrator over the seeds.

The paper's numbers live in :data:`PAPER` (with the section each comes from) and nowhere else;
:data:`CLAIMS` says, for each of the 16 claims, which per-seed quantity is summarised, when
the statement counts as holding on one seed, and which sub-statements ("parts") are reported
beside it. :func:`evaluate_claims` turns a :class:`~cartpos.report.paper_study.PaperStudy`
into the JSON-ready list written to ``claims.json``.

Definitions used by the claims (also stated in the report)
----------------------------------------------------------
converged after k samples
    :func:`cartpos.analysis.metrics.converged_after` with ``tol = 0``: the smallest ``k`` such that
    every sample after ``k`` has exactly the final sample's average reward and at least 5
    samples end the curve at that level; a run that never converges counts as ``samples``
    (100), i.e. "not before the end".
steady-state motion after k steps
    The validation rollout's ``steady_start`` (:mod:`cartpos.analysis.metrics`): the first index
    from which the positions repeat with a period of at most 10 steps (to 1e-9 m); none (counted as
    the 50-step horizon) if the cart leaves the bounds or never repeats.
closeness to r
    The mean of ``|x - r|`` over one period of the steady cycle (m); the paper's "closest to r".
changes significantly (claim 15)
    The greedy rollout on the cart with ``alpha = -1.01`` differs from the one on the training
    cart by more than :data:`SIGNIFICANT_DEV_M` (1 m) at some step (a rollout that ends earlier
    than the other counts as differing by the track length), or the training cart's rollout
    ends within r +- 1 and the perturbed one does not.

Verdict rule (:func:`verdict`)
------------------------------
``holds`` if the statement holds on at least :data:`HOLD_FRACTION` (50%) of the seeds and,
for a claim with a reference number, that number lies within the 95% bootstrap interval of the
median widened by the claim's tolerance; ``partly`` if it holds on at least
:data:`PARTLY_FRACTION` (10%) of the seeds but not as above; ``does not hold`` otherwise.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from cartpos.analysis.stats import fraction_holding, median_ci
from cartpos.report.paper_study import KPS, same_set
from cartpos.report.paper_study import PaperStudy as Study

HOLD_FRACTION = 0.5
"""Fraction of seeds on which a statement must hold for the verdict "holds"."""

PARTLY_FRACTION = 0.1
"""Fraction of seeds on which a statement must hold for the verdict "partly"."""

REWARD_REL_TOL = 0.05
"""Relative tolerance for the paper's "approximately" reward values (5%)."""

SAMPLES_TOL = 10
"""Tolerance (samples) for the paper's "after about k samples"."""

SIGNIFICANT_DEV_M = 1.0
"""Position difference (m) above which a trajectory "changes significantly" (claim 15)."""


VERDICTS = ("holds", "partly", "does not hold")

# ----------------------------------------------------------------------------- paper data
PAPER: dict[str, tuple[object, str]] = {
    "max_train_steps": (150000, "§3"),
    "n_train": (30000, "§3.1"),
    "kp0.2_steps": (35, "§4"),
    "kp0.2_s": (7.0, "§4"),
    "kp0.1_steps": (23, "§4"),
    "kp0.1_s": (4.6, "§4"),
    "R1_converged": (70, "§5.1"),
    "R1_final_reward": (-468.0, "§5.1"),
    "R1_exit_steps": (10, "§5.1"),
    "R1_steady_start": (5, "§5.1"),
    "R1_steady_s": (1.0, "§5.1"),
    "R1_cycle": ((8.0, 10.0), "§5.1"),
    "R1_cycle_voltages": ((-1.0, 1.0), "§5.1"),
    "R1_width": (2.0, "§5.1"),
    "R1_total_reward": (-468.0, "§5.1"),
    "R2_converged": (40, "§5.2"),
    "R2_final_reward": (86.0, "§5.2"),
    "R2_exit_steps": (40, "§5.2"),
    "R2_steady_start": (10, "§5.2"),
    "R2_steady_s": (1.0, "§5.2"),
    "R2_cycle": ((12.0, 13.0, 17.0), "§5.2"),
    "R2_cycle_voltages": ((1.0, 4.0, -5.0), "§5.2"),
    "R2_width": (5.0, "§5.2"),
    "R3_converged": (85, "§5.3"),
    "R3_final_reward": (230.0, "§5.3"),
    "R3_exit_steps": (10, "§5.3"),
    "R3_steady_start": (4, "§5.3"),
    "R3_steady_s": (0.8, "§5.3"),
    "R3_width": (0.0, "§5.3"),
    "R3_v1": (40.0, "§6"),
    "R3_a1": (200.0, "§6"),
}
"""Every number the paper states that a claim uses: ``key -> (value, section)``."""


def paper(key: str):
    """The paper's value of ``key`` (see :data:`PAPER`)."""
    return PAPER[key][0]


# ----------------------------------------------------------------------------- structure
@dataclass
class Part:
    """One measured quantity: per-seed values, per-seed truth of a statement, paper value."""

    label: str
    values: np.ndarray
    holds: np.ndarray
    paper: object = None
    unit: str = ""


@dataclass(frozen=True)
class Claim:
    """A claim of the paper and how to check it.

    Attributes
    ----------
    id : int
    section : str
        Where the paper makes it.
    text : str
        The claim, as the paper makes it (paraphrased, with its numbers).
    quantity : str
        What ``median`` summarises, with its unit.
    paper : object
        The paper's value as it states it (number, list or words).
    reference : float or None
        The number the interval is compared against (None: qualitative claim).
    tol : float
        Tolerance added to both ends of the interval for that comparison, same unit.
    measure : callable
        ``measure(study, integrator) -> (main Part, list of extra Parts)``; the main part's
        ``holds`` is the whole statement.
    """

    id: int
    section: str
    text: str
    quantity: str
    paper: object
    reference: float | None
    tol: float
    measure: Callable[[Study, str], tuple[Part, list[Part]]]


def _eq(values, target, tol: float = 1e-9) -> np.ndarray:
    return np.abs(np.asarray(values, dtype=float) - float(target)) <= tol


def _about(values, target, rel: float = REWARD_REL_TOL) -> np.ndarray:
    return _eq(values, target, abs(float(target)) * rel)


# ----------------------------------------------------------------------------- measures
def _control(kp: float, key: str):
    def measure(study: Study, integ: str):
        c = study.control[integ][kp]
        m = c.metrics
        paper_steps = np.array([np.nan if m["settle_step_paper"] is None
                                else m["settle_step_paper"]], dtype=float)
        ours = np.array([np.nan if m["settle_step"] is None else m["settle_step"]], dtype=float)
        main = Part("last step outside r +- 1 (paper's count)", paper_steps,
                    _eq(paper_steps, paper(f"{key}_steps")), paper(f"{key}_steps"), "steps")
        secs = paper_steps * c.params.dt
        return main, [
            Part("the same in seconds", secs, _eq(secs, paper(f"{key}_s")), paper(f"{key}_s"),
                 "s"),
            Part("first step inside r +- 1 to the end (our count)", ours,
                 _eq(ours, paper(f"{key}_steps") + 1), paper(f"{key}_steps") + 1, "steps"),
        ]
    return measure


def _converged(run: str):
    def measure(study: Study, integ: str):
        p = study.group(integ, run).per_seed
        k = p["converged_after"]
        ok = (p["converged"] > 0) & _eq(k, paper(f"{run}_converged"), SAMPLES_TOL)
        main = Part("converged after k samples", k, ok, paper(f"{run}_converged"), "samples")
        parts = [Part("runs that converge at all", p["converged"], p["converged"] > 0, None, "")]
        return main, parts
    return measure


def _final_reward_claim(study: Study, integ: str):
    p = study.group(integ, "R1").per_seed
    v = p["final_reward"]
    return Part("average reward of sample 100", v, _about(v, paper("R1_final_reward")),
                paper("R1_final_reward"), ""), []


def _exit_claim(study: Study, integ: str):
    parts, fr = [], []
    for run in ("R1", "R2", "R3"):
        g = study.group(integ, run)
        f = g.per_seed["exit_fraction"]
        fr.append(f)
        parts.append(Part(f"{run}: fraction of sample 1's carts out of bounds within "
                          f"{g.exit_within} steps", f, f > 0.5, "most (> 0.5)", ""))
    low = np.min(np.vstack(fr), axis=0)
    return Part("smallest of the three fractions", low, low > 0.5, "> 0.5", ""), parts


def _cycle_claim(run: str, extra_target_out: bool = False):
    def measure(study: Study, integ: str):
        g = study.group(integ, run)
        p = g.per_seed
        cyc = np.array([same_set(m["steady_positions"], paper(f"{run}_cycle"))
                        for m in g.greedy_metrics])
        volts = np.array([same_set(m["cycle_voltages"], paper(f"{run}_cycle_voltages"))
                          for m in g.greedy_metrics])
        start = _eq(p["steady_start"], paper(f"{run}_steady_start")) & (p["has_steady"] > 0)
        width = p["steady_width"]
        parts = [
            Part(f"steady cycle is {list(paper(f'{run}_cycle'))}", cyc.astype(float), cyc,
                 list(paper(f"{run}_cycle")), ""),
            Part(f"its voltages are {list(paper(f'{run}_cycle_voltages'))}",
                 volts.astype(float), volts, list(paper(f"{run}_cycle_voltages")), ""),
            Part("steady-state motion from step", p["steady_start"], start,
                 paper(f"{run}_steady_start"), "steps"),
        ]
        ok = cyc & volts & start
        if run == "R1":
            tot = p["total_reward"]
            tot_ok = _about(tot, paper("R1_total_reward"))
            parts.append(Part("total reward of the trajectory", tot, tot_ok,
                              paper("R1_total_reward"), ""))
            ok = ok & tot_ok
        if extra_target_out:
            out = p["target_in_range"] == 0
            parts.append(Part("r outside the range of the steady positions (1 = yes)",
                              1.0 - p["target_in_range"], out, True, ""))
            ok = ok & out
        main = Part("steady width", width, ok, paper(f"{run}_width"), "m")
        return main, parts
    return measure


def _converged_reward(run: str):
    def measure(study: Study, integ: str):
        p = study.group(integ, run).per_seed
        k = p["converged_after"]
        conv_ok = (p["converged"] > 0) & _eq(k, paper(f"{run}_converged"), SAMPLES_TOL)
        fin = p["final_reward"]
        fin_ok = _about(fin, paper(f"{run}_final_reward"))
        main = Part("converged after k samples", k, conv_ok & fin_ok,
                    paper(f"{run}_converged"), "samples")
        return main, [
            Part("converged within +-10 samples of the paper", k, conv_ok,
                 paper(f"{run}_converged"), "samples"),
            Part("total reward per trajectory at the end", fin, fin_ok,
                 paper(f"{run}_final_reward"), ""),
        ]
    return measure


def _r3_exact_claim(study: Study, integ: str):
    g = study.group(integ, "R3")
    p = g.per_seed
    at_r = np.array([same_set(m["steady_positions"], [g.config.target])
                     for m in g.greedy_metrics])
    start = _eq(p["steady_start"], paper("R3_steady_start")) & (p["has_steady"] > 0)
    main = Part("steady-state motion from step", p["steady_start"], at_r & start,
                paper("R3_steady_start"), "steps")
    return main, [
        Part("steady exactly at r (width 0)", at_r.astype(float), at_r, True, ""),
        Part("from step 4", p["steady_start"], start, paper("R3_steady_start"), "steps"),
        Part("steady width", p["steady_width"], _eq(p["steady_width"], paper("R3_width")),
             paper("R3_width"), "m"),
    ]


def _r3_slowest_claim(study: Study, integ: str):
    k = {r: study.group(integ, r).per_seed["converged_after"] for r in ("R1", "R2", "R3")}
    diff = k["R3"] - np.maximum(k["R1"], k["R2"])
    gt1, gt2 = k["R3"] > k["R1"], k["R3"] > k["R2"]
    return Part("samples to converge, R3 minus the slower of R1 and R2", diff, gt1 & gt2,
                paper("R3_converged") - paper("R1_converged"), "samples"), [
        Part("R3 needs more than R1", k["R3"] - k["R1"], gt1,
             paper("R3_converged") - paper("R1_converged"), "samples"),
        Part("R3 needs more than R2", k["R3"] - k["R2"], gt2,
             paper("R3_converged") - paper("R2_converged"), "samples"),
    ]


def criteria(study: Study, integ: str) -> dict[str, dict[str, np.ndarray]]:
    """The paper's three criteria per run: steady time (s), width (m), closeness (m).

    A run without a steady state scores the horizon for time and ``+inf`` for width and
    closeness (worst), so that it never ranks best.
    """
    out = {}
    for run in ("R1", "R2", "R3"):
        p = study.group(integ, run).per_seed
        has = p["has_steady"] > 0
        out[run] = {
            "time": p["steady_time_s"],
            "width": np.where(has, p["steady_width"], np.inf),
            "closeness": np.where(has, p["mean_distance"], np.inf),
        }
    return out


def _ranking_claim(study: Study, integ: str):
    c = criteria(study, integ)
    best = {}
    for crit in ("time", "width", "closeness"):
        r3 = c["R3"][crit]
        best[crit] = (np.isfinite(c["R3"]["width"]) & (r3 <= c["R1"][crit] + 1e-12)
                      & (r3 <= c["R2"][crit] + 1e-12))
    r2_worst = (np.isfinite(c["R2"]["closeness"])
                & (c["R2"]["closeness"] > c["R1"]["closeness"] + 1e-12)
                & (c["R2"]["closeness"] > c["R3"]["closeness"] + 1e-12))
    n_best = best["time"].astype(float) + best["width"] + best["closeness"]
    main = Part("criteria (of 3) on which R3 is best", n_best, (n_best == 3) & r2_worst, 3, "")
    return main, [
        Part("R3 reaches steady state earliest (s)", best["time"].astype(float), best["time"],
             True, ""),
        Part("R3 has the smallest width", best["width"].astype(float), best["width"], True, ""),
        Part("R3 is closest to r", best["closeness"].astype(float), best["closeness"], True, ""),
        Part("R2 is farthest from r", r2_worst.astype(float), r2_worst, True, ""),
    ]


def control_times(study: Study, integ: str) -> dict[float, float]:
    """P-controller time (s) in the paper's count to stay within r +- 1 (inf if never)."""
    out = {}
    for kp in KPS:
        c = study.control[integ][kp]
        s = c.metrics["settle_step_paper"]
        out[kp] = np.inf if s is None else s * c.params.dt
    return out


def _q_vs_p_claim(study: Study, integ: str):
    p = study.group(integ, "R3").per_seed
    t = np.where(p["has_steady"] > 0, p["steady_time_s"], np.inf)
    ct = control_times(study, integ)
    fastest_p = min(ct.values())
    margin = fastest_p - t
    margin = np.where(np.isfinite(margin), margin, np.nan)
    ok = (p["has_steady"] > 0) & (t < fastest_p)
    parts = [Part("R3 time to steady state", np.where(p["has_steady"] > 0, t, np.nan),
                  p["has_steady"] > 0, paper("R3_steady_s"), "s")]
    for kp in KPS:
        key = f"kp{kp}_s"
        parts.append(Part(f"P-controller Kp {kp}: time within r +- 1 (paper's count)",
                          np.array([ct[kp]]), np.array([np.isfinite(ct[kp])]), paper(key), "s"))
    return Part("fastest P-controller time minus R3 time to steady state", margin, ok,
                paper("kp0.1_s") - paper("R3_steady_s"), "s"), parts


def _first_step_claim(study: Study, integ: str):
    p = study.group(integ, "R3").per_seed
    v1, a1 = p["v1"], p["a1"]
    ok = _eq(v1, paper("R3_v1"), 0.01 * paper("R3_v1"))
    return Part("velocity after the first step", v1, ok, paper("R3_v1"), "m/s"), [
        Part("acceleration over the first step", a1,
             _eq(a1, paper("R3_a1"), 0.01 * paper("R3_a1")), paper("R3_a1"), "m/s^2"),
        Part("first-step speed at least the paper's 40 m/s", np.abs(v1),
             np.abs(v1) >= paper("R3_v1") - 1e-9, paper("R3_v1"), "m/s"),
    ]


def _alpha_claim(study: Study, integ: str):
    p = study.group(integ, "R3").per_seed
    dev = p["eval_max_dev"]
    settled = p["settle_step"] < study.group(integ, "R3").config.steps
    lost = settled & (p["eval_settles"] == 0)
    ok = (dev > SIGNIFICANT_DEV_M) | lost
    return Part("largest position difference, alpha -1.01 vs -1", dev, ok,
                f"significant (> {SIGNIFICANT_DEV_M:g} m)", "m"), [
        Part("perturbed cart still ends within r +- 1", p["eval_settles"], p["eval_settles"] > 0,
             None, ""),
        Part("perturbed cart leaves the bounds", p["eval_terminated"], p["eval_terminated"] > 0,
             None, ""),
    ]


def _budget_claim(study: Study, integ: str):
    steps = np.concatenate([study.group(integ, r).per_seed["total_steps"]
                            for r in ("R1", "R2", "R3")])
    ok = (steps <= paper("max_train_steps")) & (study.epsilon_zero_step == paper("n_train"))
    eps_zero = np.array([float(study.epsilon_zero_step)])
    samples = np.concatenate([study.group(integ, r).per_seed["eps_zero_sample"]
                              for r in ("R1", "R2", "R3")])
    return Part("agent steps observed in training (R1-R3 runs)", steps, ok,
                f"<= {paper('max_train_steps')}", "steps"), [
        Part("first step with epsilon = 0", eps_zero, _eq(eps_zero, paper("n_train")),
             paper("n_train"), "steps"),
        Part("sample in which epsilon reaches 0", samples, np.isfinite(samples), None, ""),
    ]


def _p(key: str) -> str:
    return PAPER[key][1]


CLAIMS: tuple[Claim, ...] = (
    Claim(1, _p("kp0.2_steps"), "P-controller, Kp = 0.2: the cart is within r +- 1 after 35 "
          "time steps (7 s).", "steps", paper("kp0.2_steps"), paper("kp0.2_steps"), 0.0,
          _control(0.2, "kp0.2")),
    Claim(2, _p("kp0.1_steps"), "P-controller, Kp = 0.1: the cart is within r +- 1 after 23 "
          "time steps (4.6 s).", "steps", paper("kp0.1_steps"), paper("kp0.1_steps"), 0.0,
          _control(0.1, "kp0.1")),
    Claim(3, _p("R1_converged"), "R1: training is complete after about 70 samples.",
          "samples", paper("R1_converged"), paper("R1_converged"), SAMPLES_TOL,
          _converged("R1")),
    Claim(4, _p("R1_final_reward"), "R1: the average reward is then approximately -468.",
          "reward", paper("R1_final_reward"), paper("R1_final_reward"),
          abs(paper("R1_final_reward")) * REWARD_REL_TOL, _final_reward_claim),
    Claim(5, "§5.1, §5.2, §5.3", "Sample 1: most carts leave the bounds within 10 time steps "
          "(R1, R3) and within 40 time steps (R2, dt 0.1 s).", "fraction",
          "most (> 0.5)", None, 0.0, _exit_claim),
    Claim(6, _p("R1_cycle"), "R1, sample 100: steady-state motion after 5 steps (1.0 s), "
          "alternating between x = 10.0 and 8.0 (width 2) under V = -1, +1; total reward -468.",
          "m", paper("R1_width"), paper("R1_width"), 0.0, _cycle_claim("R1")),
    Claim(7, _p("R2_converged"), "R2: after about 40 samples every trajectory has a total "
          "reward of 86.", "samples", paper("R2_converged"), paper("R2_converged"),
          SAMPLES_TOL, _converged_reward("R2")),
    Claim(8, _p("R2_cycle"), "R2, sample 100: steady-state motion after 10 steps (1.0 s) over "
          "x = 12, 13, 17 (width 5) under V = 1, 4, -5; r is not among them.", "m",
          paper("R2_width"), paper("R2_width"), 0.0, _cycle_claim("R2", extra_target_out=True)),
    Claim(9, _p("R3_converged"), "R3: after about 85 samples every trajectory has a total "
          "reward of 230.", "samples", paper("R3_converged"), paper("R3_converged"),
          SAMPLES_TOL, _converged_reward("R3")),
    Claim(10, _p("R3_steady_start"), "R3, sample 100: the cart reaches exactly x = r after 4 "
          "steps (0.8 s) and stays there (width 0).", "steps", paper("R3_steady_start"),
          paper("R3_steady_start"), 0.0, _r3_exact_claim),
    Claim(11, _p("R3_converged"), "R3 needs more samples to train than R1 and R2.", "samples",
          "85 > 70 and 40", None, 0.0, _r3_slowest_claim),
    Claim(12, "§5.3", "On the paper's three criteria (earliest steady state, smallest width, "
          "closest to r) R3 is best, and R2 is the worst on closeness.", "criteria",
          3, 3.0, 0.0, _ranking_claim),
    Claim(13, "§6", "Q-learning with R3 reaches steady state (0.8 s) faster than both "
          "P-controllers reach r +- 1 (7 s and 4.6 s).", "s", "0.8 s < 4.6 s, 7 s", None, 0.0,
          _q_vs_p_claim),
    Claim(14, _p("R3_v1"), "R3 agent's first step: velocity 0 -> 40 m/s, acceleration about "
          "200 m/s^2.", "m/s", paper("R3_v1"), paper("R3_v1"), 0.01 * paper("R3_v1"),
          _first_step_claim),
    Claim(15, "§6", "The R3 agent trained at alpha = -1 and run on a cart with alpha = -1.01 "
          "follows a significantly different trajectory.", "m",
          "significant change", None, 0.0, _alpha_claim),
    Claim(16, _p("max_train_steps"), "Training observes at most 150,000 time steps; epsilon "
          "reaches 0 after n_train = 30,000 steps.", "steps", "<= 150000; 30000", None, 0.0,
          _budget_claim),
)
"""The 16 claims checked by the report, in the order of the issue."""


# ----------------------------------------------------------------------------- evaluation
def verdict(fraction: float, ci: tuple[float, float], reference: float | None,
            tol: float) -> str:
    """Apply the verdict rule of this module's docstring.

    Parameters
    ----------
    fraction : float
        Fraction of seeds on which the statement holds.
    ci : (float, float)
        Bootstrap interval of the median.
    reference : float or None
        The paper's number, or None for a qualitative claim.
    tol : float
        Tolerance widening the interval, in the quantity's unit.
    """
    if not np.isfinite(fraction) or fraction < PARTLY_FRACTION:
        return "does not hold"
    in_ci = True
    if reference is not None:
        lo, hi = ci
        in_ci = bool(np.isfinite(lo) and np.isfinite(hi)
                     and lo - tol - 1e-9 <= reference <= hi + tol + 1e-9)
    if fraction >= HOLD_FRACTION and in_ci:
        return "holds"
    return "partly"


def _summary(part: Part, seed: int) -> dict:
    """A claim's median [interval] record with its share of runs holding.

    :func:`~cartpos.analysis.stats.median_ci` (the one such record; its defaults are the
    claims' 2000 resamples at 95%), keys in the order ``claims.json`` has always had.
    """
    d = median_ci(part.values, seed=seed)
    return {"median": d["median"], "ci_low": d["ci_low"], "ci_high": d["ci_high"],
            "fraction_holding": fraction_holding(part.holds), "n": d["n"],
            "n_defined": d["n_defined"]}


def _jsonable(x):
    if isinstance(x, tuple):
        return list(x)
    return x


def evaluate_claims(study: Study) -> list[dict]:
    """Measure every claim under every integrator of ``study``.

    Returns
    -------
    list of dict
        One item per claim: ``id``, ``section``, ``text``, ``paper``, ``quantity``,
        ``reference``, ``tolerance``, and ``measured`` keyed by integrator, each with
        ``median``, ``ci_low``, ``ci_high``, ``fraction_holding``, ``verdict``, ``n``,
        ``n_defined`` and ``parts`` (the sub-statements, same keys plus ``label`` and
        ``paper``, without a verdict).
    """
    items = []
    for claim in CLAIMS:
        measured = {}
        for integ in study.settings.integrators:
            main, parts = claim.measure(study, integ)
            s = _summary(main, seed=claim.id)
            s["verdict"] = verdict(s["fraction_holding"], (s["ci_low"], s["ci_high"]),
                                   claim.reference, claim.tol)
            s["parts"] = []
            for j, part in enumerate(parts):
                ps = _summary(part, seed=claim.id * 100 + j + 1)
                ps.update(label=part.label, paper=_jsonable(part.paper), unit=part.unit)
                s["parts"].append(ps)
            s["label"] = main.label
            measured[integ] = s
        items.append({
            "id": claim.id,
            "section": claim.section,
            "text": claim.text,
            "paper": _jsonable(claim.paper),
            "quantity": claim.quantity,
            "reference": claim.reference,
            "tolerance": claim.tol,
            "measured": measured,
        })
    return items


def claims_rows(items: list[dict]) -> list[dict]:
    """Flatten :func:`evaluate_claims` output to CSV rows (one per claim, integrator, part)."""
    rows = []
    for it in items:
        for integ, m in it["measured"].items():
            base = {"id": it["id"], "section": it["section"], "integrator": integ}
            rows.append({**base, "part": "", "label": m["label"], "text": it["text"],
                         "paper": _fmt_paper(it["paper"]), "median": m["median"],
                         "ci_low": m["ci_low"], "ci_high": m["ci_high"],
                         "fraction_holding": m["fraction_holding"], "verdict": m["verdict"],
                         "n": m["n"]})
            for j, p in enumerate(m["parts"], start=1):
                rows.append({**base, "part": str(j), "label": p["label"], "text": "",
                             "paper": _fmt_paper(p["paper"]), "median": p["median"],
                             "ci_low": p["ci_low"], "ci_high": p["ci_high"],
                             "fraction_holding": p["fraction_holding"], "verdict": "",
                             "n": p["n"]})
    return rows


def _fmt_paper(value) -> str:
    if value is None:
        return ""
    if isinstance(value, (list, tuple)):
        return ", ".join(f"{v:g}" if isinstance(v, float) else str(v) for v in value)
    if isinstance(value, float):
        return f"{value:g}"
    return str(value)
