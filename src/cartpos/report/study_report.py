"""The comparison report of a study, computed from its store alone: per task first, then a verdict.

A *stratum* is a task (the study's ``strata`` keys, e.g. the integrator): raw scores of two
tasks are never pooled. The report (``report.md``, ``report.html``, ``report.json``,
``figures/*.png``) gives

1. **Scorecard: the task** (first; :mod:`cartpos.report.scorecard`): per stratum, every arm
   judged on the task criteria that every run has, whatever its reward (success in
   ``r ± band`` for the last ``hold`` steps, share of the horizon in the band, mean distance to
   ``r`` over the horizon, leaving the track, entering the band, effort), beside the reference
   policies of :mod:`cartpos.study.references`; ranked by the statistic each criterion names,
   with every pair's probability of improvement (Holm-corrected), unless every greedy rollout
   leaves the track (then one sentence, no ranking); arms no better than an open-loop policy
   are flagged in words.
2. **Across strata: normalized task scores** (0 = the uniform random policy, 1 = the best
   reference) and **cross-evaluation** (each arm's greedy policies under every arm's reward).
3. **How well each arm optimizes its own reward**: for the two normalized rewards of
   :data:`VERDICT_CRITERIA`, per stratum and across strata, the arms ranked by IQM and every
   pair's probability of improvement (Agarwal et al. 2021) with an interval corrected for the
   number of pairs by Holm's step-down procedure, the difference of IQMs, "exact: all N runs
   equal" where an arm's runs all score the same, "no detectable difference" where Holm keeps
   ``P = 0.5``, with the seeds per arm that 80% power would need
   (:func:`cartpos.analysis.stats.seeds_for_power`).
4. **Per stratum**: a table of every arm (median and IQM with a 95% bootstrap interval over
   that stratum's runs), the reference policies on each arm's own reward, the probability of
   improvement, and faceted figures (one panel per stratum): learning curves, performance
   profiles.
5. **Across strata, normalized rewards**: each run's reward ``(score - low) / (optimum - low)``,
   where ``optimum`` is the cell's best total from :mod:`cartpos.control.optimal` (proven or
   not, said) and ``low`` the mean total of the uniform random policy on the cell
   (:func:`cartpos.study.optimum.normalizer`), both scored as the cell's runs are (a variant's
   ``reward_of`` and ``bounds_check`` included); medians, IQMs with stratified bootstrap
   intervals and profiles over those. A cell with an unknown optimum is left out, and said.

Criteria come from :mod:`cartpos.analysis.criteria`; statistics from :mod:`cartpos.analysis.stats`.
Nothing meaningless is shown: columns without a value are dropped, a figure whose lines coincide is
replaced by a sentence, profile axes span the values that occur.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from itertools import combinations
from pathlib import Path

import numpy as np

from cartpos.analysis import criteria, stats
from cartpos.infra.io import claim_output, output_dir, write_json, write_text
from cartpos.report import scorecard, study_plots
from cartpos.report.html import markdown_to_html
from cartpos.report.number_format import estimate_text, fmt, share_text
from cartpos.rewards import reward_label
from cartpos.study.optimum import normalize, normalizer
from cartpos.study.references import reference_totals, task_key, task_references
from cartpos.study.results import CellRuns, open_results
from cartpos.study.spec import Study, describe_config, describe_integrators, source_label

ALPHA = 1.0 - stats.CONFIDENCE
"""Family-wise error rate of each family of pairwise comparisons (Holm)."""

POWER = 0.8
"""Power the seed estimate aims at."""


@dataclass(frozen=True)
class Metric:
    """A per-run quantity the report shows: key, words, unit, direction, statistic."""

    key: str
    label: str
    unit: str
    lower_is_better: bool
    stat: str = "median"

    @property
    def normalized(self) -> bool:
        """Whether the quantity is a normalized reward (0 random policy, 1 optimum)."""
        return self.key.endswith("_normalized")


def _from_registry(name: str) -> Metric:
    c = criteria.get(name)
    return Metric(name, c.label, c.unit, c.lower_is_better)


def _normalized(name: str) -> Metric:
    return Metric(f"{name}_normalized", criteria.normalized_label(name), "", False)


def _derived(name: str) -> Metric:
    d = criteria.DERIVED[name]
    return Metric(name, d.label, d.unit, d.lower_is_better, d.stat)


METRICS: tuple[Metric, ...] = (
    _from_registry("final_reward"),
    _normalized("final_reward"),
    _from_registry("total_reward"),
    _normalized("total_reward"),
    _from_registry("steady_time"),
    _derived("has_steady"),
    _from_registry("steady_width"),
    _from_registry("cycle_mean_distance"),
    _derived("gap"),
    _derived("at_optimum"),
)
"""The report's per-arm quantities, in table order (labels: :mod:`cartpos.analysis.criteria`)."""

TASK_METRICS: tuple[Metric, ...] = (
    *(Metric(n, criteria.get(n).label, criteria.get(n).unit, criteria.get(n).lower_is_better,
             "mean" if n in scorecard.SHARES else "iqm") for n in scorecard.RANKED),
    *(_normalized(n) for n in scorecard.NORMALIZED),
)
"""The task criteria the scorecard compares arms on, and their normalized scores."""

BY_KEY: dict[str, Metric] = {m.key: m for m in (*METRICS, *TASK_METRICS)}

VERDICT_CRITERIA: tuple[str, ...] = ("final_reward_normalized", "total_reward_normalized")
"""What the own-reward verdict compares: each arm's own reward, normalized (how well it
optimizes its own reward; the task is judged by the scorecard)."""

TASK_VERDICT: tuple[str, ...] = scorecard.RANKED
"""What the scorecard's pairwise comparisons are on, per stratum."""

AGGREGATE_TASK: tuple[str, ...] = tuple(f"{n}_normalized" for n in scorecard.NORMALIZED)
"""What the across-strata aggregate compares: the normalized task scores."""

PROFILE_CRITERIA: tuple[str, ...] = ("total_reward_normalized",)
"""Criteria with a performance profile, per stratum."""

_VERBS = {
    "final_reward_normalized": "learns a higher normalized final reward than",
    "total_reward_normalized": "scores a higher normalized greedy return than",
    "steady_time": "settles earlier than",
    "steady_width": "has a narrower steady cycle than",
    "cycle_mean_distance": "stays closer to r than",
    "success": "succeeds more often than",
    "band_share": "spends more of the horizon in the band than",
    "task_distance": "stays closer to r over the horizon than",
    "band_share_normalized": "spends more of the horizon in the band (normalized) than",
    "task_distance_normalized": "stays closer to r (normalized) than",
}


def cell_values(runs: CellRuns, norm: dict) -> dict[str, np.ndarray]:
    """The per-run values of every :data:`METRICS` key for one cell (NaN: undefined).

    ``norm`` is the cell's :func:`~cartpos.study.optimum.normalizer`. Time to steady state,
    width and distance are NaN for a run without a steady state (a time that did not happen
    is never a number). ``has_steady``, ``gap``, ``at_optimum`` and the normalized rewards
    are the criteria registry's (:data:`cartpos.analysis.criteria.DERIVED`,
    :func:`~cartpos.analysis.criteria.normalized_score`).
    """
    steady = criteria.has_steady(runs.values("steady_start"))
    has = steady > 0
    total = runs.values("total_reward")
    final = runs.values("final_reward")
    gap = criteria.optimality_gap(total, norm["optimum"].get("value"))
    return {
        "final_reward": final,
        "final_reward_normalized": normalize(final, norm),
        "total_reward": total,
        "total_reward_normalized": normalize(total, norm),
        "steady_time": np.where(has, runs.values("steady_time_s"), np.nan),
        "steady_width": np.where(has, runs.values("steady_width"), np.nan),
        "cycle_mean_distance": np.where(has, runs.values("mean_distance"), np.nan),
        "has_steady": steady,
        "gap": gap,
        "at_optimum": criteria.at_optimum(gap),
    }


def _ranked(values: np.ndarray, key: str) -> np.ndarray:
    """Values for ranking: an undefined width or distance counts as worst."""
    if key in ("steady_width", "cycle_mean_distance"):
        return criteria.for_ranking(values, criteria.get(key).name)
    return values


def _est(strata: list, stat: str, seed: int) -> dict:
    return stats.stratified_bootstrap(strata, stat, seed=seed).to_dict()


def _summary(strata: list, m: Metric, seed: int) -> dict:
    if m.stat == "mean":  # a share of runs: its Clopper-Pearson interval
        return {"mean": stats.estimate(strata, "share").to_dict()}
    return {"median": _est(strata, "median", seed), "iqm": _est(strata, "iqm", seed + 1)}


def _constant(strata: list) -> float | None:
    """The one value every run of ``strata`` has (None if a run has none, or two differ)."""
    return stats.constant_value(strata)


STATS_THREADS = 2
"""Threads that compute a family's pairwise bootstraps at once (numpy's resampling,
partitions and reductions release the GIL; each pair draws from its own seed, so the
numbers do not depend on the threads)."""


def _in_threads(fn: Callable, items: list) -> list:
    """``[fn(x) for x in items]``, in order, over :data:`STATS_THREADS` threads."""
    workers = min(STATS_THREADS, len(items), _cores())
    if workers <= 1:
        return [fn(x) for x in items]
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(max_workers=workers, thread_name_prefix="cartpos-stats") as pool:
        return list(pool.map(fn, items))


def _cores() -> int:
    from cartpos.infra.resources import usable_cores

    return max(int(usable_cores()), 1)


def compare_arms(groups: dict[str, list], key: str, seed: int,
                 tick: Callable[[int, str], None] | None = None) -> dict:
    """Rank arms and compare every pair on criterion ``key``, Holm-corrected.

    The pairs' bootstraps (each with its own seed) run in :func:`_in_threads`; ``tick``, if
    given, is called once at the end with the family's arms and the criterion's label.

    Parameters
    ----------
    groups : dict
        ``arm -> list of per-stratum value arrays`` (one array for a per-stratum verdict).
    key : str
        A key of :data:`METRICS`.

    Returns
    -------
    dict
        ``ranking`` (arms with their IQM estimate, best first by that IQM; ``exact`` when
        every run has a value and all are equal; ``runs`` and ``defined``, the runs with a
        value) and ``pairs``: per pair ``better``, ``worse``, ``p`` (P(better beats worse),
        an estimate with a Holm-adjusted interval), ``level`` (the Holm level used),
        ``p_value`` (of the stratified rank test, :func:`cartpos.analysis.stats.rank_test`: Holm's
        decision rests on no bootstrap tail), ``detectable``, ``iqm_difference`` (better
        minus worse, in the unit, same level), ``exact`` and ``seeds_for_power``.
    """
    m = BY_KEY[key]
    arms = [a for a, g in groups.items() if sum(np.asarray(x).size for x in g)]
    ranked = {a: [_ranked(np.asarray(x, float), key) for x in groups[a]] for a in arms}
    ests = {a: stats.stratified_bootstrap(groups[a], "iqm", seed=seed + k)
            for k, a in enumerate(arms)}
    ranking = []
    for a in arms:
        ranking.append({"arm": a, "iqm": ests[a].to_dict(),
                        "exact": _constant(groups[a]) is not None,
                        "runs": int(sum(np.asarray(x).size for x in groups[a])),
                        "defined": int(ests[a].n)})
    order = stats.ranking({r["arm"]: r["iqm"]["value"] for r in ranking},
                          lower_is_better=m.lower_is_better)
    ranking.sort(key=lambda r: order.index(r["arm"]))
    raw = []
    for i, (a, b) in enumerate(combinations(arms, 2)):
        test = stats.rank_test(ranked[a], ranked[b], lower_is_better=m.lower_is_better)
        raw.append((a, b, test, i))
    pvals = [t.pvalue if t.value is not None else 1.0 for _, _, t, _ in raw]
    rejected = stats.holm(pvals, ALPHA) if raw else []
    levels = stats.holm_levels(pvals, ALPHA) if raw else []
    kept = [(a, b, test, i, p, rej, lvl)
            for (a, b, test, i), p, rej, lvl in zip(raw, pvals, rejected, levels, strict=True)
            if test.value is not None]

    def bootstraps(item) -> tuple:
        """The pair's two intervals at its Holm level (independent draws: own seeds)."""
        a, b, _, i, _, _, lvl = item
        n_boot = stats.resamples_for(lvl)
        est = stats.probability_of_improvement(ranked[a], ranked[b],
                                               lower_is_better=m.lower_is_better,
                                               seed=seed + 1000 + i, n_boot=n_boot,
                                               confidence=1.0 - lvl)
        better, worse = (b, a) if est.value < 0.5 else (a, b)
        diff = stats.iqm_difference(groups[better], groups[worse], seed=seed + 5000 + i,
                                    confidence=1.0 - lvl, n_boot=n_boot)
        return n_boot, est, diff

    pairs = []
    for (a, b, test, _, p, rej, lvl), (n_boot, est, diff) in zip(
            kept, _in_threads(bootstraps, kept), strict=True):
        v = est.value
        flip = v < 0.5
        better, worse = (b, a) if flip else (a, b)
        pv = 1.0 - v if flip else v
        lo = hi = None
        if est.has_interval:
            lo, hi = (1.0 - est.high, 1.0 - est.low) if flip else (est.low, est.high)
        ca, cb = _constant(groups[a]), _constant(groups[b])
        exact = ca is not None and cb is not None
        if exact:
            lo = hi = pv
        detectable = bool(rej) or (exact and ca != cb)
        pairs.append({
            "better": better, "worse": worse,
            "p": {"value": pv, "low": lo, "high": hi, "n": len(groups[a]), "exact": exact,
                  "method": f"stratified bootstrap, {n_boot} resamples, Holm-adjusted; "
                            "decision by the stratified rank test"},
            "level": float(lvl), "p_value": float(p), "detectable": detectable,
            "exact": exact, "iqm_difference": diff.to_dict(),
            "seeds_for_power": (None if detectable or exact else
                                test.seeds_for_power(alpha=ALPHA / len(raw), power=POWER)),
        })
    if tick is not None:
        tick(len(arms), m.label)
    return {"key": key, "label": m.label, "unit": m.unit, "lower_is_better": m.lower_is_better,
            "ranking": ranking, "pairs": pairs, "family": len(raw)}


def _stratum_scorecard(study: Study, cells_here: list, cells: dict[str, CellRuns],
                       norms: dict, task: dict, seed: int,
                       tick: Callable | None = None) -> dict:
    """The scorecard of one stratum (see :mod:`cartpos.report.scorecard`), JSON-ready."""
    present = [c for c in cells_here if len(cells[c.config_id])]
    cards, vals, fl = {}, {}, {}
    for ai, c in enumerate(present):
        t = task[c.config_id]
        vals[c.arm] = t["values"]
        cards[c.arm] = scorecard.arm_card(t["values"], seed + 100 * ai)
        fl[c.arm] = scorecard.flags(cards[c.arm], t["refs"])
    lv = scorecard.leaving(cards, vals)
    order = sorted(cards, key=lambda a: [scorecard.card_ranking(cards, n).index(a)
                                         for n in scorecard.RANKED])
    tasks: dict[tuple, dict] = {}
    for c in cells_here:
        key = task_key(c.config)
        block = tasks.setdefault(key, {"arms": [], "references": task[c.config_id]["refs"],
                                       "own_reward": {}})
        block["arms"].append(c.arm)
        norm = norms[c.config_id]
        totals = reference_totals(c.config, block["references"])
        block["own_reward"][c.arm] = {
            name: (float(normalize([v], norm)[0]) if norm["usable"] else None)
            for name, v in totals.items()}
    verdict = {}
    if not lv["all"]:
        for k, key in enumerate(TASK_VERDICT):
            groups = {c.arm: [task[c.config_id]["values"][key]] for c in present}
            verdict[key] = compare_arms(groups, key, seed + 5000 + 2000 * k, tick)
    cross = scorecard.cross_evaluation([(c.arm, cells[c.config_id], norms[c.config_id])
                                        for c in present])
    return {"arms": {a: cards[a] for a in order}, "flags": fl, "leaving": lv,
            "tasks": [{"arms": b["arms"],
                       "references": [{k: v for k, v in r.items() if k != "voltages"}
                                      for r in b["references"]],
                       "own_reward_normalized": b["own_reward"]} for b in tasks.values()],
            "verdict": verdict, "cross": cross,
            "task_norm": {c.arm: task[c.config_id]["norm"] for c in present}}


def _strata(study: Study) -> list[str]:
    return list(dict.fromkeys(c.stratum for c in study.cells))


def _stratum_name(s: str) -> str:
    return s if s else "all runs (no strata)"


def _profile(groups: dict[str, np.ndarray], key: str) -> dict | None:
    """A performance profile over the values that occur; None if there are none."""
    m = BY_KEY[key]
    allv = np.concatenate([np.asarray(v, float) for v in groups.values()]) if groups else []
    fin = np.asarray(allv)[np.isfinite(allv)] if len(allv) else np.zeros(0)
    if not fin.size:
        return None
    lo, hi = float(fin.min()), float(fin.max())
    pad = 0.05 * (hi - lo) if hi > lo else max(abs(lo) * 0.05, 0.05)
    lo, hi = lo - pad, hi + pad  # a step at the smallest or largest value stays visible
    taus = np.linspace(lo, hi, 101)
    shares = {a: stats.performance_profile([v], taus, lower_is_better=m.lower_is_better)
              for a, v in groups.items()}
    first = next(iter(shares.values()))
    same = all(np.array_equal(s, first) for s in shares.values())
    return {"taus": taus.tolist(), "arms": {a: s.tolist() for a, s in shares.items()},
            "coincide": bool(same)}


class _Ticks:
    """Progress through :func:`analyse`: each family of pairwise comparisons, by its weight.

    A family of ``a`` arms weighs :func:`family_resamples` ``(a)``; the total is the planned
    families of :func:`planned_families` (a family that finds fewer arms with runs weighs
    less, and the fraction never passes 1).
    """

    def __init__(self, study: Study, progress: Callable[[float, str], None]) -> None:
        self.progress = progress
        self.total = sum(family_resamples(a) for a in planned_families(study)) or 1.0
        self.done = 0.0

    def __call__(self, arms: int, what: str) -> None:
        self.done += family_resamples(arms)
        self.progress(min(self.done / self.total, 1.0), what)


def analyse(study: Study, cells: dict[str, CellRuns], *, seed: int = 0,
            progress: Callable[[float, str], None] | None = None) -> dict:
    """Every number of the report, JSON-ready (see the module docstring).

    ``progress(fraction, what)``, if given, is called after each family of pairwise
    comparisons (the bulk of the work), ``fraction`` weighted by :func:`family_resamples`.
    """
    tick = _Ticks(study, progress) if progress is not None else None
    norms = {cid: normalizer(r.cell.config) for cid, r in cells.items()}
    values = {cid: cell_values(r, norms[cid]) for cid, r in cells.items()}
    task = _task_scores(study, cells, values)
    strata = _strata(study)
    cell_of = {(c.arm, c.stratum): c for c in study.cells}
    per_stratum = [_stratum_entry(study, cells, norms, values, task, cell_of, si, s, seed,
                                  tick)
                   for si, s in enumerate(strata)]
    aggregate = _aggregate_normalized(study, cells, norms, values, len(strata), seed, tick)
    task_agg = _aggregate_task(study, cells, values, task, len(strata), seed, tick)
    done = sum(len(r) for r in cells.values())
    return {"study": study.name, "title": study.title, "source": source_label(study),
            "integrators": list(study.integrators),
            "seeds": [study.seeds.start, study.seeds.stop], "strata": list(study.strata_keys),
            "runs": {"done": done, "total": study.n_runs},
            "metrics": [{"key": m.key, "label": m.label, "unit": m.unit,
                         "lower_is_better": m.lower_is_better, "stat": m.stat,
                         "normalized": m.normalized} for m in METRICS],
            "per_stratum": per_stratum, "aggregate_normalized": aggregate,
            "aggregate_task": task_agg,
            "task": {"band": float(study.band), "hold": int(study.hold),
                     "criteria": {n: {"label": criteria.get(n).label,
                                      "unit": criteria.get(n).unit,
                                      "lower_is_better": criteria.get(n).lower_is_better,
                                      "doc": criteria.get(n).doc}
                                  for n in (*criteria.TASK_CRITERIA, "steady_time")}},
            "n_boot": stats.N_BOOT, "confidence": stats.CONFIDENCE, "alpha": ALPHA,
            "power": POWER, "methods": _METHODS}


_METHODS = {
    "interval": "percentile stratified bootstrap (cartpos.analysis.stats."
                "resample_distribution: the resamples and percentile ends of "
                "scipy.stats.bootstrap, bit for bit); shares: "
                "Clopper-Pearson; across strata the median is the median of the "
                "per-stratum means (rliable's aggregate median)",
    "correction": "Holm (1979) step-down over the pairs' stratified rank-test "
                  "p-values, per criterion and stratum; each pair's interval at "
                  "its Holm level, from cartpos.analysis.stats.resamples_for(level)",
    "power": "Noether (1987) normal approximation for the rank test, equal arms, "
             "stratified tie-corrected variance, at the Bonferroni level "
             "alpha / pairs",
    "normalization": "(score - low) / (optimum - low); low = mean total of the "
                     "uniform random policy (cartpos.study.optimum.random_total), "
                     "optimum = cartpos.control.optimal best total"}
"""How the report's numbers are made, in words (the record's ``methods``)."""


def _task_scores(study: Study, cells: dict[str, CellRuns], values: dict) -> dict:
    """Per cell: its task criteria's values, references and normalizers.

    Adds each cell's normalized task scores (``<criterion>_normalized``) to ``values``.
    """
    task = {}
    for cid, r in cells.items():
        refs = task_references(r.cell.config, study.band, study.hold)
        tn = scorecard.task_normalizer(refs)
        vals = scorecard.run_values(r)
        task[cid] = {"values": vals, "refs": refs, "norm": tn}
        for n in scorecard.NORMALIZED:
            values[cid][f"{n}_normalized"] = scorecard.normalize_task(vals[n], tn[n])
    return task


def _stratum_entry(study: Study, cells: dict[str, CellRuns], norms: dict, values: dict,
                   task: dict, cell_of: dict, si: int, s: str, seed: int,
                   tick: Callable | None = None) -> dict:
    """Stratum ``s`` (the ``si``-th): its arms' rows, verdicts, profiles and scorecard."""
    arms = [a for a in study.arms if (a, s) in cell_of]
    entry = {"stratum": s, "name": _stratum_name(s), "arms": []}
    for ai, a in enumerate(arms):
        c = cell_of[(a, s)]
        entry["arms"].append(_arm_row(c, cells[c.config_id], norms[c.config_id],
                                      values[c.config_id], seed + 10_000 * si + 100 * ai))
    entry["verdict"] = {}
    entry["profiles"] = {}
    for k, key in enumerate(VERDICT_CRITERIA):
        groups = {a: [values[cell_of[(a, s)].config_id][key]] for a in arms
                  if len(cells[cell_of[(a, s)].config_id])}
        entry["verdict"][key] = compare_arms(groups, key, seed + 200_000 + 20_000 * si
                                             + 2000 * k, tick)
    for key in PROFILE_CRITERIA:
        groups = {a: values[cell_of[(a, s)].config_id][key] for a in arms
                  if len(cells[cell_of[(a, s)].config_id])}
        entry["profiles"][key] = _profile(groups, key)
    entry["scorecard"] = _stratum_scorecard(study, [cell_of[(a, s)] for a in arms], cells,
                                            norms, task, seed + 500_000 + 20_000 * si, tick)
    return entry


def _arm_row(c, r: CellRuns, n: dict, values: dict, seed: int) -> dict:
    """One arm's row of a stratum: what it is, its normalizer and every metric's summary."""
    row = {"arm": c.arm, "config_id": c.config_id, "runs": len(r),
           "integrator": c.config.integrator,
           "reward": reward_label(c.config.reward, bare_expression=True),
           "config": describe_config(c.config), "optimum": n["optimum"],
           "random_policy": n["low"], "normalized": n["usable"], "why": n["why"],
           "metrics": {}}
    for k, m in enumerate(METRICS):
        row["metrics"][m.key] = _summary([values[m.key]], m, seed + 2 * k)
    return row


def _usable_groups(study: Study, cells: dict[str, CellRuns], values: dict, key: str,
                   usable) -> dict[str, list]:
    """Arm -> the values of ``key`` of its cells that have runs and are ``usable(cell)``."""
    groups = {}
    for a in study.arms:
        g = [values[c.config_id][key] for c in study.arm_cells(a)
             if usable(c) and len(cells[c.config_id])]
        if g:
            groups[a] = g
    return groups


def _aggregate_task(study: Study, cells: dict[str, CellRuns], values: dict, task: dict,
                    n_strata: int, seed: int, tick: Callable | None = None) -> dict:
    """Across strata: the normalized task scores of the usable cells, their verdicts."""
    task_agg = {"arms": {}, "verdict": {}, "left_out": sorted(
        {f"{c.arm} under {_stratum_name(c.stratum)}: no reference beats the random policy on "
         f"{criteria.get(n).label}" for c in study.cells for n in scorecard.NORMALIZED
         if not task[c.config_id]["norm"][n]["usable"]})}
    for k, key in enumerate(AGGREGATE_TASK):
        name = key.removesuffix("_normalized")
        groups = _usable_groups(study, cells, values, key,
                                lambda c, name=name: task[c.config_id]["norm"][name]["usable"])
        for ai, (a, g) in enumerate(groups.items()):
            task_agg["arms"].setdefault(a, {})[key] = _summary(
                g, BY_KEY[key], seed + 800_000 + 1000 * k + 2 * ai)
        complete = {a: g for a, g in groups.items() if len(g) == n_strata}
        task_agg["verdict"][key] = compare_arms(complete, key, seed + 850_000 + 20_000 * k,
                                                tick)
    return task_agg


def _aggregate_normalized(study: Study, cells: dict[str, CellRuns], norms: dict, values: dict,
                          n_strata: int, seed: int, tick: Callable | None = None) -> dict:
    """Across strata: the normalized rewards of the usable cells, verdicts, and a profile."""
    left_out = sorted({f"{c.arm} under {_stratum_name(c.stratum)}: {norms[c.config_id]['why']}"
                       for c in study.cells if not norms[c.config_id]["usable"]})
    aggregate = {"left_out": left_out, "arms": {}, "verdict": {}}
    for k, key in enumerate(("final_reward_normalized", "total_reward_normalized")):
        groups = _usable_groups(study, cells, values, key,
                                lambda c: norms[c.config_id]["usable"])
        for ai, (a, g) in enumerate(groups.items()):
            aggregate["arms"].setdefault(a, {})[key] = _summary(
                g, BY_KEY[key], seed + 900_000 + 1000 * k + 2 * ai)
        complete = {a: g for a, g in groups.items() if len(g) == n_strata}
        aggregate["verdict"][key] = compare_arms(complete, key, seed + 950_000 + 20_000 * k,
                                                 tick)
        if key == "total_reward_normalized" and complete:
            profile = _normalized_profile(complete)
            if profile is not None:
                aggregate["profile_normalized"] = profile
    return aggregate


def _normalized_profile(complete: dict[str, list]) -> dict | None:
    """The performance profile of the arms' pooled normalized totals.

    ``None`` when no value is finite.
    """
    allv = np.concatenate([np.concatenate(g) for g in complete.values()])
    fin = allv[np.isfinite(allv)]
    if not fin.size:
        return None
    lo, hi = float(fin.min()), float(fin.max())
    pad = 0.05 * (hi - lo) if hi > lo else 0.05
    taus = np.linspace(lo - pad, hi + pad, 101)
    shares = {a: stats.performance_profile(g, taus, lower_is_better=False)
              for a, g in complete.items()}
    first = next(iter(shares.values()))
    return {"taus": taus.tolist(), "arms": {a: v.tolist() for a, v in shares.items()},
            "coincide": all(np.array_equal(v, first) for v in shares.values())}


# ---------------------------------------------------------------------- markdown
MAX_COLUMNS = 8
"""Columns of one table at most; a wider one is split into parts that each repeat its first
column (the row's name), so that the HTML page fits a 1400 px window without scrolling."""


def _column_parts(header: list[str], max_cols: int) -> list[list[int]]:
    """Column indices of each part of a split table (column 0 leads every part).

    A column headed "IQM" stays with the one before it (its median).
    """
    units: list[list[int]] = []
    for j in range(1, len(header)):
        if units and header[j] == "IQM":
            units[-1].append(j)
        else:
            units.append([j])
    parts: list[list[int]] = []
    for unit in units:
        if parts and len(parts[-1]) + len(unit) <= max_cols - 1:
            parts[-1] += unit
        else:
            parts.append(list(unit))
    return [[0, *p] for p in parts] or [[0]]


def _table(header: list[str], rows: list[list[str]], max_cols: int = MAX_COLUMNS
           ) -> list[str]:
    """A pipe table; columns whose every cell is a dash are dropped; split past ``max_cols``."""
    keep = [j for j in range(len(header))
            if j == 0 or any(str(r[j]) not in ("–", "") for r in rows)]
    header = [header[j] for j in keep]
    rows = [[r[j] for j in keep] for r in rows]
    out: list[str] = []
    parts = _column_parts(header, max_cols)
    for k, cols in enumerate(parts, start=1):
        if len(parts) > 1:  # a caption, so no table follows another without words between
            out += [f"*Part {k} of {len(parts)} of the table*" + (" (continued)" if k > 1 else "")
                    + ":", ""]
        esc = [header[j].replace("|", "\\|") for j in cols]
        out += ["| " + " | ".join(esc) + " |", "|" + "---|" * len(cols)]
        out += ["| " + " | ".join(str(r[j]).replace("|", "\\|") for j in cols) + " |"
                for r in rows]
        out.append("")
    return out


def _optimum_text(opt: dict) -> str:
    if opt.get("value") is None:
        return f"unknown ({opt.get('note', '')})"
    if opt.get("proven"):
        return f"{fmt(opt['value'])} (proven)"
    bound = opt.get("bound")
    return (f"{fmt(opt['value'])} (not proven"
            + ("" if bound is None else f"; bound {fmt(bound)}") + ")")


def _unit(m: dict) -> str:
    return f" {m['unit']}" if m["unit"] and m["unit"] != "reward" else (
        " (reward units)" if m["unit"] == "reward" else "")


def _p_text(p: dict, exact: bool = False) -> str:
    """``P(better) = v [lo, hi]``; a zero-width interval is shown unless every run is equal."""
    lo, hi, v = p.get("low"), p.get("high"), p["value"]
    if not exact and lo is not None and lo == hi:
        return f"P(better) = {v:.2f} [{lo:.2f}, {hi:.2f}]"
    return f"P(better) = {estimate_text(p, lambda x: f'{x:.2f}')}"


def _diff_text(d: dict, v: dict) -> str:
    if d.get("value") is None:
        return ""
    unit = "" if not v["unit"] or v["unit"] == "reward" else f" {v['unit']}"
    return f"; IQM difference {estimate_text(d)}{unit}"


def verdict_lines(v: dict, where: str) -> list[str]:
    """The verdict of one criterion in one place (a stratum or across strata), as markdown.

    ``where`` ends each sentence ("under euler"); ``""`` for a study without strata.
    """
    lines = []
    head = where or "over all runs"
    where = f" {where}" if where else ""
    if len(v["ranking"]) < 2:
        return [f"- {head}: fewer than two arms with values; nothing to compare.", ""]
    if all(r["iqm"]["value"] is None for r in v["ranking"]):
        return [f"- {head}: no run of any arm has a value (no steady state); nothing to "
                "compare."]
    vals = {r["iqm"]["value"] for r in v["ranking"]}
    if all(r["exact"] and r["defined"] == r["runs"] for r in v["ranking"]) and len(vals) == 1:
        n = sum(r["runs"] for r in v["ranking"])
        return [f"- {head}: every run of every arm scores {fmt(vals.pop())} (exact: all {n} "
                "runs have a value and are equal); no difference."]
    rank = []
    for r in v["ranking"]:
        e = r["iqm"]
        if e["value"] is None:
            rank.append(f"{r['arm']}: no run has a value (no steady state)")
            continue
        txt = (f"{fmt(e['value'])} (exact: all {r['defined']} runs equal)" if r["exact"]
               else estimate_text(e))
        if r["defined"] < r["runs"]:
            txt += f" ({r['defined']} of {r['runs']} runs have a value)"
        rank.append(f"{r['arm']} {txt}")
    lines.append(f"- {head}, ranked by IQM: " + "; ".join(rank) + ".")
    verb = _VERBS[v["key"]]
    found = [p for p in v["pairs"] if p["detectable"]]
    none = [p for p in v["pairs"] if not p["detectable"]]
    for p in found:
        ex = " (exact: every run of each arm scores the same)" if p["exact"] else ""
        lines.append(f"  - {p['better']} {verb} {p['worse']}{where}: "
                     f"{_p_text(p['p'], p['exact'])}"
                     f"{_diff_text(p['iqm_difference'], v)}{ex}.")
    ties = [f"{p['better']} = {p['worse']}" for p in none if p["exact"]]
    if ties:
        lines.append("  - exactly tied (every run of both arms scores the same): "
                     + "; ".join(ties) + ".")
    none = [p for p in none if not p["exact"]]
    if none:
        parts = []
        for p in none:
            n = p["seeds_for_power"]
            need = ("no difference at all to detect" if n is None
                    else f"about {n} seeds per arm for {POWER:.0%} power")
            parts.append(f"{p['better']} vs {p['worse']} ({_p_text(p['p'])}; {need})")
        lines.append("  - no detectable difference: " + "; ".join(parts) + ".")
    return lines


def _verdict_section(res: dict) -> list[str]:
    lines = ["## How well each arm optimizes its own reward", "",
             "Not the task: each arm's greedy return and final training reward in its own "
             "reward, normalized (0 = the uniform random policy's mean total, 1 = the cell's "
             "optimum), which a reward that ends its penalties by leaving the track can score "
             "well on while the cart crashes (the scorecard above judges the task). "
             "For each criterion, per stratum (a stratum is a task; raw scores of two tasks are "
             "never pooled), the arms ranked by their interquartile mean (IQM) with a 95% "
             "bootstrap interval, then every pair: P(better) is the probability that a run of "
             "the first arm does better than a run of the second (ties count half; Agarwal et "
             "al. 2021). Pairwise intervals are corrected for the number of pairs by Holm's "
             "step-down procedure over the p-values of the stratified rank test (Mann-Whitney "
             "per stratum, ties corrected, averaged over strata); each pair's interval is at "
             "the level Holm tests it at, from enough resamples that each end has at least "
             f"{stats.TAIL_RESAMPLES} beyond it. A pair "
             "Holm does not separate from P = 0.5 is listed as \"no detectable difference\", "
             f"with the seeds per arm that {POWER:.0%} power would need (Noether's normal "
             "approximation for the rank test with the stratified, tie-corrected variance, "
             "at the Bonferroni level; across strata, seeds run in every stratum). \"Exact\" "
             "means every run has a value and all are equal; an interval printed as "
             "[v, v] has zero width without that. The IQM difference "
             "is the better arm's minus the other's, in the criterion's unit, at the same "
             "level as its pair's interval. Normalized rewards: "
             "0 = the uniform random policy's mean total, 1 = the cell's optimum.", ""]
    metrics = {m["key"]: m for m in res["metrics"]}
    agg = res["aggregate_normalized"]
    for key in VERDICT_CRITERIA:
        m = metrics[key]
        lines += [f"### {m['label']} ({'lower' if m['lower_is_better'] else 'higher'} is "
                  f"better{', ' + m['unit'] if m['unit'] else ''})", ""]
        for s in res["per_stratum"]:
            lines += verdict_lines(s["verdict"][key], f"under {s['name']}" if s["stratum"]
                                   else "")
        if key in agg["verdict"] and len(res["per_stratum"]) > 1:
            lines += verdict_lines(agg["verdict"][key], "across strata (normalized)")
        lines.append("")
    return lines


def _scorecard_section(res: dict) -> list[str]:
    """The report's first section: every arm judged on the task, beside the references."""
    t = res["task"]
    crit = t["criteria"]
    lines = ["## Scorecard: the task", "",
             "The task is the paper's: bring the cart to r and keep it there. Every run of "
             "every arm is judged on the same task criteria, whatever reward it learnt from: "
             f"a success is a greedy rollout inside r ± {fmt(t['band'])} m at each of the "
             f"last {t['hold']} steps of the horizon; the share of the horizon in the band "
             "counts the steps after which the cart lies in that band; the mean distance to "
             "r is " + crit["task_distance"]["doc"][0].lower() + crit["task_distance"]["doc"][1:]
             + " A time that may not happen (leaving the track, entering the band, a steady "
             "state) is given as the runs where it happens and its median among them, never "
             "as a number for the others. Shares have 95% Clopper-Pearson intervals, IQMs 95% "
             "bootstrap intervals over the stratum's runs. Beside the arms, the reference "
             "policies on the same cart: the uniform random policy, open-loop constant "
             "voltages, the paper's P-controller and the LQR (both rounded to the action set) "
             "and the fastest voltage sequence into the band (cartpos.control.optimal.min_time); "
             "report.json holds every constant voltage.", ""]
    for s in res["per_stratum"]:
        sc = s["scorecard"]
        where = f"Under {s['name']}" if s["stratum"] else "Over all runs"
        lines += [f"### {where[0].upper() + where[1:]}", ""]
        if not sc["arms"]:
            lines += ["No runs yet.", ""]
            continue
        lv = sc["leaving"]
        if lv["all"]:
            lines += [scorecard.leave_sentence(where, lv), ""]
        else:
            lines += scorecard.ranking_lines(sc["arms"], sc["verdict"])
            if lv["arms_all"]:
                lines.append("- every greedy rollout of " + ", ".join(lv["arms_all"])
                             + " leaves the track.")
        fl = [scorecard.flag_text(a, sc["flags"][a]) for a in sc["arms"]]
        fl = [f for f in fl if f]
        lines += [f"- {f}" for f in fl]
        lines.append("")
        for block in sc["tasks"]:
            if len(sc["tasks"]) > 1:
                lines += [f"References for {', '.join(block['arms'])}:", ""]
            cards = {a: sc["arms"][a] for a in sc["arms"] if a in block["arms"]}
            lines += _table(["policy", *(h for _, h in scorecard.CARD_COLUMNS)],
                            scorecard.table_rows(cards, block["references"]))
    return lines


def _task_aggregate_section(res: dict) -> list[str]:
    agg = res["aggregate_task"]
    if len(res["per_stratum"]) < 2 or not agg["arms"]:
        return []
    lines = ["## Across strata: normalized task scores", "",
             "Each run's task score normalized within its cell: 0 = the uniform random "
             "policy's mean, 1 = the best reference policy on that criterion (the tables "
             "above). Medians and IQMs over every stratum's runs with a stratified bootstrap "
             "interval (each stratum resampled on its own).", ""]
    if agg["left_out"]:
        lines += ["Left out of these aggregates: " + "; ".join(agg["left_out"]) + ".", ""]
    header = ["arm"]
    for key in AGGREGATE_TASK:
        header += [f"{BY_KEY[key].label}: median", "IQM"]
    rows = []
    for a, d in agg["arms"].items():
        row = [a]
        for key in AGGREGATE_TASK:
            e = d.get(key)
            row += [estimate_text(e["median"]), estimate_text(e["iqm"])] if e else ["–", "–"]
        rows.append(row)
    lines += _table(header, rows)
    for key in AGGREGATE_TASK:
        lines += verdict_lines(agg["verdict"][key], "across strata (normalized)")
    lines.append("")
    return lines


def _cross_section(res: dict) -> list[str]:
    lines = ["## Cross-evaluation: each arm's greedy policy under every arm's reward", "",
             "Row: the arm whose greedy policies are scored; column: the reward they are "
             "scored with (as that column's runs are scored), normalized by the column arm's "
             "references (0 = random policy, 1 = its optimum); IQM over the row's runs. The "
             "diagonal is each arm's own normalized greedy return. A dash: another task (the "
             "trajectory would differ) or no usable normalization.", ""]
    shown = False
    for s in res["per_stratum"]:
        cr = s["scorecard"].get("cross")
        if not cr or len(cr["arms"]) < 2:
            continue
        shown = True
        lines += [f"Under {s['name']}:" if s["stratum"] else "Over all runs:", ""]
        rows = []
        for a in cr["arms"]:
            rows.append([a] + [("–" if cr["cells"][a][b] is None
                                else fmt(cr["cells"][a][b]["iqm"])) for b in cr["arms"]])
        lines += _table(["policy of (row), reward of (column)", *cr["arms"]], rows)
    return lines if shown else []


def _reference_reward_lines(s: dict) -> list[str]:
    """The reference policies on each arm's own normalized reward (what crashing can earn)."""
    rows = []
    for block in s["scorecard"]["tasks"]:
        refs = {r["name"]: r for r in block["references"]}
        for arm, own in block["own_reward_normalized"].items():
            if not own or all(v is None for v in own.values()):
                continue
            consts = {n: v for n, v in own.items() if refs[n]["kind"] == "open loop"}
            best = max(consts, key=lambda n: consts[n]) if consts else None
            others = [n for n in own if refs[n]["kind"] in ("controller", "optimum")]
            rows.append([arm, "–" if best is None else f"{best}: {fmt(consts[best])}",
                         *(fmt(own[n]) for n in others)])
            header = ["arm", "best constant voltage", *others]
    if not rows:
        return []
    return ["The reference policies scored on each arm's own reward, normalized as its runs "
            "are (how much of the arm's normalized reward a policy that never learns "
            "earns):", "", *_table(header, rows)]


def _stratum_section(s: dict, res: dict, figures: dict) -> list[str]:
    lines = [f"## Stratum: {s['name']}", ""]
    rows = []
    for a in s["arms"]:
        rows.append([a["arm"], f"`{a['reward']}`", a["integrator"], f"`{a['config']}`",
                     str(a["runs"]),
                     _optimum_text(a["optimum"]), estimate_text(a["random_policy"]),
                     f"`{a['config_id']}`"])
    lines += _table(["arm", "reward", "integrator", "config (vs the paper's defaults)", "runs",
                     "optimum (best greedy total)", "random policy (mean total)", "config id"],
                    rows)
    header = ["arm"]
    for m in res["metrics"]:
        u = f" ({m['unit']})" if m["unit"] else ""
        header += ([f"{m['label']}{u}: median", "IQM"] if m["stat"] == "median"
                   else [m["label"]])
    rows = []
    for a in s["arms"]:
        row = [a["arm"]]
        for m in res["metrics"]:
            e = a["metrics"][m["key"]]
            row += ([estimate_text(e["median"]), estimate_text(e["iqm"])]
                    if m["stat"] == "median" else [share_text(e["mean"])])
        rows.append(row)
    rewards = {a["reward"] for a in s["arms"]}
    lines += ["Median and IQM over this stratum's runs, 95% bootstrap intervals; shares "
              "with 95% Clopper-Pearson intervals. Time to "
              "steady state, width and distance are over the runs that have a steady state "
              "(the share column says how many)."
              + ("" if len(rewards) == 1 else " Raw rewards are each in their arm's own "
                 "reward units and are not compared between arms with different rewards: "
                 "their normalized columns are."), ""]
    lines += _table(header, rows)
    lines += _reference_reward_lines(s)
    lines += ["Probability of improvement (row better than column; Holm-adjusted interval):", ""]
    names = [a["arm"] for a in s["arms"]]
    verdicts = {**s["scorecard"]["verdict"], **s["verdict"]}
    for key in (*TASK_VERDICT, *VERDICT_CRITERIA):
        v = verdicts.get(key)
        if v is None:
            continue
        if not v["pairs"]:
            continue
        cell = {}
        for p in v["pairs"]:
            cell[(p["better"], p["worse"])] = estimate_text(p["p"], lambda x: f"{x:.2f}")
            q = p["p"]
            flip = {"value": 1 - q["value"],
                    "low": None if q["high"] is None else 1 - q["high"],
                    "high": None if q["low"] is None else 1 - q["low"], "n": q["n"]}
            cell[(p["worse"], p["better"])] = estimate_text(flip, lambda x: f"{x:.2f}")
        if all(p["p"]["value"] == 0.5 for p in v["pairs"]):
            lines += [f"- {v['label']}: every pair 0.5 (all arms score alike).", ""]
            continue
        lines += [f"{v['label']} ({'lower' if v['lower_is_better'] else 'higher'} is better):",
                  ""]
        lines += _table(["P(row > column)", *names],
                        [[r] + [cell.get((r, c), "–") if r != c else "" for c in names]
                         for r in names])
    return lines


def markdown(res: dict, figures: dict[str, str], store: str, notes: dict | None = None) -> str:
    """The report as markdown (figures linked relatively; ``notes``: figures not drawn)."""
    notes = notes or {}
    runs = res["runs"]
    lines = [f"# Study `{res['study']}`: {res['title']}", "",
             f"From `{res['source']}`, store `{store}`: {runs['done']} of {runs['total']} runs "
             f"(seeds {res['seeds'][0]}..{res['seeds'][1] - 1}; "
             f"{describe_integrators(res['integrators'])}; "
             + (f"strata: {', '.join(res['strata'])}" if res["strata"] else "no strata")
             + f"). Every number below comes from the stored runs; intervals are 95% "
             f"bootstrap intervals ({res['n_boot']} resamples drawn by "
             "`cartpos.analysis.stats.resample_distribution`, bit for bit those of "
             "`scipy.stats.bootstrap`; a pair's at its Holm level, with more), shares' are "
             "Clopper-Pearson intervals.", ""]
    if runs["done"] < runs["total"]:
        lines += [f"**Incomplete**: {runs['total'] - runs['done']} runs are missing; "
                  "`cartpos study run` adds them.", ""]
    lines += _scorecard_section(res)
    lines += _task_aggregate_section(res)
    lines += _cross_section(res)
    lines += _verdict_section(res)
    for s in res["per_stratum"]:
        lines += _stratum_section(s, res, figures)
    lines += ["## Figures per stratum", ""]
    for name, title in (("learning_curves", "Learning curves (normalized)"),
                        ("profiles", "Performance profiles")):
        if name in figures:
            lines += [f"![{title}]({figures[name]})", ""]
        if name in notes:
            lines += [f"{title}: {notes[name]}", ""]
    agg = res["aggregate_normalized"]
    lines += ["## Across strata: each arm's own reward, normalized", "",
              "Each run's reward normalized within its cell, `(score - low) / (optimum - low)`: "
              "`low` is the mean total of the uniform random policy on the cell, `optimum` the "
              "best total `cartpos.control.optimal` gives for it (see the tables above for which "
              "are proven). The median is rliable's aggregate median, the median over strata of "
              "each stratum's mean (with two strata: the mean of the two means); the IQM is "
              "over every stratum's runs pooled; both with a stratified bootstrap interval "
              "(each stratum resampled on its own).", ""]
    if agg["left_out"]:
        lines += ["Left out of these aggregates: " + "; ".join(agg["left_out"]) + ".", ""]
    metrics = {m["key"]: m for m in res["metrics"]}
    keys = ("final_reward_normalized", "total_reward_normalized")
    if agg["arms"]:
        header = ["arm"]
        for k in keys:
            header += [f"{metrics[k]['label']}: median of stratum means", "IQM"]
        rows = []
        for a, d in agg["arms"].items():
            row = [a]
            for k in keys:
                e = d.get(k)
                row += ([estimate_text(e["median"]), estimate_text(e["iqm"])] if e
                        else ["–", "–"])
            rows.append(row)
        lines += _table(header, rows)
        if "aggregate" in figures:
            lines += [f"![Normalized IQM per arm]({figures['aggregate']})", ""]
    else:
        lines += ["No cell has a known optimum, so no normalized aggregate is given.", ""]
    lines += ["## Files", "",
              "- `report.json`: every number of this report (normalized values carry "
              "`normalized` in their key).",
              "- `figures/`: the PNGs (150 dpi).",
              f"- the runs themselves: `cartpos study export {res['source']} --format csv`.", ""]
    return "\n".join(lines)


# ---------------------------------------------------------------------- figures
def draw(study: Study, cells: dict[str, CellRuns], res: dict, figdir: Path,
         seed: int = 0) -> tuple[dict[str, str], dict[str, str]]:
    """Draw the report's figures into ``figdir``.

    Returns
    -------
    (dict, dict)
        ``name -> path relative to figdir's parent`` of the figures drawn, and
        ``name -> sentence`` for the figures left out (nothing to show, or lines coincide).
    """
    figdir.mkdir(parents=True, exist_ok=True)
    out: dict[str, str] = {}
    notes: dict[str, str] = {}
    if not res["runs"]["done"]:
        return out, notes
    _draw_learning_curves(cells, res, figdir, seed, out, notes)
    _draw_profiles(res, figdir, out, notes)
    agg = res["aggregate_normalized"]["arms"]
    if agg:
        _draw_aggregate(agg, figdir, out)
    return out, notes


def _draw_learning_curves(cells: dict[str, CellRuns], res: dict, figdir: Path, seed: int,
                          out: dict[str, str], notes: dict[str, str]) -> None:
    """The learning curves, one panel per stratum, normalized within each cell (or a note)."""
    panels: dict[str, dict[str, tuple]] = {}
    coincide = []
    for si, s in enumerate(res["per_stratum"]):
        curves = _stratum_curves(cells, s, seed + 50_000 + 100 * si)
        if curves:
            meds = [c[0] for c in curves.values()]
            same = all(np.array_equal(m, meds[0]) for m in meds)
            if same and len(curves) > 1:
                coincide.append(s["name"])
            panels[s["name"]] = curves
    if panels and len(coincide) < len(panels):
        study_plots.learning_curves(panels, figdir / "learning_curves.png")
        out["learning_curves"] = "figures/learning_curves.png"
        if coincide:
            notes["learning_curves"] = ("every arm's median curve coincides under "
                                        + ", ".join(coincide) + ".")
    elif panels:
        notes["learning_curves"] = "every arm's median curve coincides in every stratum."
    else:
        notes["learning_curves"] = "no cell has a known optimum to normalize by."


def _stratum_curves(cells: dict[str, CellRuns], s: dict, seed: int) -> dict[str, tuple]:
    """Arm -> the band of its normalized learning curves, for a stratum's usable arms."""
    curves = {}
    for ai, a in enumerate(s["arms"]):
        r = cells[a["config_id"]]
        if not len(r) or not a["normalized"]:
            continue
        lc = r.stacked("learning_curve")
        if not lc.size:
            continue
        norm = {"usable": True, "low": a["random_policy"], "optimum": a["optimum"]}
        curves[a["arm"]] = stats.curve_band([normalize(lc, norm)], seed=seed + ai)
    return curves


def _draw_profiles(res: dict, figdir: Path, out: dict[str, str], notes: dict[str, str]) -> None:
    """The performance profiles, one panel per criterion and stratum (and across strata)."""
    grid: list[tuple] = []
    flat = []
    for key in PROFILE_CRITERIA:
        m = BY_KEY[key]
        for s in res["per_stratum"]:
            p = s["profiles"].get(key)
            if p is None:
                continue
            if p["coincide"]:
                flat.append(f"{m.label} under {s['name']}")
                continue
            unit = f" ({m.unit})" if m.unit else ""
            grid.append((s["name"], f"{m.label}{unit}", m.lower_is_better,
                         np.asarray(p["taus"]), {a: np.asarray(v) for a, v in
                                                 p["arms"].items()}))
    agp = res["aggregate_normalized"].get("profile_normalized")
    if agp and len(res["per_stratum"]) > 1:
        m = BY_KEY["total_reward_normalized"]
        if agp["coincide"]:
            flat.append(f"{m.label} across strata")
        else:
            grid.append(("across strata (normalized; strata weigh equally)", m.label, False,
                         np.asarray(agp["taus"]), {a: np.asarray(v) for a, v in
                                                   agp["arms"].items()}))
    if grid:
        study_plots.profiles(grid, figdir / "profiles.png")
        out["profiles"] = "figures/profiles.png"
    if flat:
        notes["profiles"] = "all arms' profiles coincide for " + "; ".join(flat) + "."


def _draw_aggregate(agg: dict, figdir: Path, out: dict[str, str]) -> None:
    """The across-strata IQMs of the normalized rewards, with their intervals."""
    rows = {}
    for key in ("final_reward_normalized", "total_reward_normalized"):
        est = {a: d[key]["iqm"] for a, d in agg.items() if key in d}
        if est:
            short = BY_KEY[key].label.replace(" (mean round total, last sample)", "")
            rows[key] = (short, est)
    study_plots.intervals(rows, figdir / "aggregate.png")
    out["aggregate"] = "figures/aggregate.png"


COST_PER_CELL_S = 0.94
"""CPU seconds of :func:`analyse` per cell beyond its pairwise comparisons (references,
scorecard, summaries). Measured: :func:`analyse` on studies of 3 and 6 arms of 20 seeds (3.4 and
20.2 CPU-s) and on the paper's study at 20 seeds (9 cells: 54.3 CPU-s), 2 cores, CPU time of the
process (the machine's load was 16-28, which a wall time would carry)."""

COST_PER_RUN_S = 4.0e-4
"""CPU seconds of :func:`analyse` per run and metric summarised (medians, IQMs, shares): a
bound, not a fit (the measurements above could not tell it from the per-cell cost)."""

COST_PER_RESAMPLE_S = 2.4e-7
"""CPU seconds of one resample of one pair (its probability of improvement and IQM
difference) beyond its values (:data:`COST_PER_RESAMPLED_VALUE_S`): the per-resample
overhead. Fitted with it to :func:`analyse` on the paper's study (9 arms, one stratum) at 20
and 100 seeds: 16.2 and 38.5 CPU-s on one thread (:data:`STATS_THREADS` = 1), load 5-7 on 2
cores."""

COST_PER_RESAMPLED_VALUE_S = 1.7e-8
"""CPU seconds per value of one resample of one pair: each of its two statistics redraws both
arms' runs (``2 x runs x strata`` values, drawn, gathered and, for the IQM, partitioned), so
a family's cost grows with the runs per arm. Fitted at 20 and 100 seeds (1.4e-8) and raised
to the paper's study at 1000 seeds, where one family of 9 arms took 33.4 CPU-s on one thread
(load 5): its nine families cost about 300 CPU-s, the resampling itself (the draws and
partitions that give scipy's numbers to the bit), not overhead."""

DRAW_PER_CELL_S = 0.2
"""CPU seconds of :func:`draw` per cell, beyond :data:`DRAW_FIXED_S` (measured: 1.4-2.1 CPU-s
for 3 cells, 2.3 for 6, 2.8 for the paper's 9)."""

DRAW_FIXED_S = 1.0
"""CPU seconds of :func:`draw` for any study (its figures' set-up)."""

LOAD_PER_RUN_S = 5.0e-4
"""Seconds to load one stored run's metrics and arrays for the report."""

WRITE_PER_CELL_S = 0.02
"""CPU seconds of the markdown, HTML and JSON per cell."""


def family_resamples(arms: int) -> float:
    """Resamples one :func:`compare_arms` family of ``arms`` arms draws, over its pairs.

    Each of its ``m = arms (arms - 1) / 2`` pairs takes
    :func:`~cartpos.analysis.stats.resamples_for` its Holm level: between ``2 tail / alpha``
    resamples per rank step (every pair rejected: ``tail m (m + 1) / alpha`` in all) and
    ``2 tail m / alpha`` per pair (Holm stops at the first: ``2 tail m^2 / alpha``); the
    estimate is the middle, ``1.5 tail m^2 / alpha``, within 1.4x of either end, and never
    less than :data:`~cartpos.analysis.stats.N_BOOT` per pair.
    """
    m = arms * (arms - 1) / 2
    return max(1.5 * stats.TAIL_RESAMPLES * m * m / ALPHA, stats.N_BOOT * m)


def planned_families(study: Study, *, with_strata: bool = False) -> list:
    """The arms of every family of pairwise comparisons :func:`analyse` plans, in order.

    Per stratum the own-reward and task verdicts over the stratum's arms; across strata
    the aggregates over all the study's arms. ``with_strata``: ``(arms, strata)`` pairs,
    the strata whose runs each family's resamples hold.
    """
    strata = _strata(study)
    out = []
    for s in strata:
        arms = sum(1 for c in study.cells if c.stratum == s)
        out += [(arms, 1)] * (len(VERDICT_CRITERIA) + len(TASK_VERDICT))
    out += [(len(study.arms), max(len(strata), 1))] * (len(AGGREGATE_TASK)
                                                      + len(VERDICT_CRITERIA))
    return out if with_strata else [a for a, _ in out]


def render_costs(study: Study, cells: dict[str, CellRuns] | None = None) -> dict[str, float]:
    """Expected CPU seconds of :func:`render`'s parts: ``statistics``, ``figures``, ``writing``.

    From the study's size: its cells, arms and strata, the runs per cell (of ``cells``, or
    the study's seeds before they are loaded), and the resamples
    of every family of pairwise comparisons (:func:`family_resamples`: per stratum the
    own-reward and task verdicts; across strata the aggregates, over all strata's runs), with
    the constants above, measured on this project's 2-core machine (a loaded machine is
    slower alike in every part: the progress bar scales by the pace of what is done). The
    pairs' part is divided by the threads that run it (:data:`STATS_THREADS`, at most the
    usable cores), an upper bound on what they save.
    """
    if cells is None:
        n_cells, runs = max(len(study.cells), 1), len(study.seeds)
    else:
        n_cells = max(len(cells), 1)
        runs = sum(len(r) for r in cells.values()) / n_cells  # per cell
    pairs = sum(family_resamples(arms) * (COST_PER_RESAMPLE_S
                                          + COST_PER_RESAMPLED_VALUE_S * 2 * runs * strata)
                for arms, strata in planned_families(study, with_strata=True))
    threads = max(min(STATS_THREADS, _cores()), 1)  # the pairs' bootstraps run in threads
    statistics = (COST_PER_CELL_S * n_cells + COST_PER_RUN_S * n_cells * runs * len(METRICS)
                  + pairs / threads)
    return {"statistics": statistics, "figures": DRAW_FIXED_S + DRAW_PER_CELL_S * n_cells,
            "writing": WRITE_PER_CELL_S * n_cells}


def render(study: Study, cells: dict[str, CellRuns], folder: Path, store_label: str, *,
           progress: Callable[..., None] | None = None) -> dict:
    """Analyse ``cells`` and write the report's files into ``folder`` (no staging).

    ``progress(fraction, what)``, if given, is called as each part starts, the fractions
    weighted by :func:`render_costs`.
    """
    say = progress or (lambda fraction, what=None: None)
    costs = render_costs(study, cells)
    total = sum(costs.values())
    share = costs["statistics"] / total
    say(0.0, "statistics")
    res = analyse(study, cells,
                  progress=lambda f, what: say(f * share, f"statistics: {what}"))
    say(costs["statistics"] / total, "figures")
    figures, notes = draw(study, cells, res, folder / "figures")
    say(1.0 - costs["writing"] / total, "writing")
    md = markdown(res, figures, store_label, notes)
    write_text(folder / "report.md", md)
    write_text(folder / "report.html", markdown_to_html(md, folder, title=study.title))
    write_json(folder / "report.json", res)
    return res


REPORT_FILES: tuple[str, ...] = ("report.md", "report.html", "report.json", "figures")
"""What :func:`write_report` writes at the top of its folder."""


def write_report(study: Study, store_path: Path | str, out: Path | str, *,
                 progress: bool = False, force: bool = False) -> dict:
    """Write ``report.md``, ``report.html``, ``report.json`` and ``figures/`` into ``out``.

    All files appear together or not at all (:func:`cartpos.infra.io.output_dir`). ``progress``:
    a bar on stderr over loading the runs and each part of the report. A file of the user's
    where the report writes one is refused before the runs are loaded
    (:class:`cartpos.infra.io.OutputConflictError`), unless ``force``.

    Returns
    -------
    dict
        The analysis (:func:`analyse`).
    """
    from cartpos.report.progress import StageBar

    store_path = Path(store_path)
    bar = StageBar({"loading runs": LOAD_PER_RUN_S * study.n_runs,
                    "report": sum(render_costs(study).values())}, "cartpos study report",
                   disable=not progress)
    try:
        with claim_output(Path(out), REPORT_FILES, force=force):
            with bar.stage("loading runs"):
                cells = open_results(study, store_path).cells(
                    arrays=("learning_curve", "greedy_voltages"), measured=True)
            with output_dir(Path(out), force=force) as stage, bar.stage("report"):
                return render(study, cells, stage, str(store_path), progress=bar.part)
    finally:
        bar.close()


__all__ = ["METRICS", "VERDICT_CRITERIA", "analyse", "compare_arms", "markdown", "render",
           "write_report"]
