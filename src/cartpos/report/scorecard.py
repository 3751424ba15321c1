"""The study report's scorecard: every arm judged on the task, beside reference policies.

The task is the paper's: bring the cart to ``r`` and keep it there. Its criteria
(:data:`cartpos.analysis.criteria.TASK_CRITERIA`) are defined by the task and by no arm's reward, so
every run of every arm has them, stored in its row by :mod:`cartpos.study.measure`. Per
stratum the scorecard gives

- each arm's task criteria with 95% bootstrap intervals: the success share (inside
  ``r ± band`` for the last ``hold`` steps), the IQM of the share of the horizon in the band
  and of the mean distance to ``r`` over the horizon (steps after leaving the track at the
  worst distance), the share that leaves the track and the median step among them, the
  share that enters the band and the median step among them, the share with a steady state
  and its median time among them (a time that may not happen is never a number for the runs
  where it does not: :func:`cartpos.analysis.criteria.censored_summary`), and the median effort;
- the reference policies of :mod:`cartpos.study.references` as rows beside them;
- the arms ranked by the statistic each criterion names (the share for a success, the IQM
  otherwise), unless every greedy rollout of every arm leaves the track: then one sentence
  with the share and the median step, and no ranking;
- a flag for each arm that does not beat the best open-loop policy (a constant voltage) on a
  ranked criterion, in words ("no better than applying +5 V at every step").

Normalized task scores (0 = the uniform random policy's mean, 1 = the best reference on that
criterion) are what the across-strata aggregate compares (:func:`task_normalizer`).
"""

from __future__ import annotations

import numpy as np

from cartpos.analysis import criteria, stats
from cartpos.report.number_format import estimate_text, fmt, pct
from cartpos.study.references import RANDOM

RANKED: tuple[str, ...] = ("success", "band_share", "task_distance")
"""Task criteria the scorecard ranks arms on, in order (a success by its share)."""

NORMALIZED: tuple[str, ...] = ("band_share", "task_distance")
"""Task criteria whose normalized scores the across-strata aggregate compares."""

CENSORED: tuple[str, ...] = ("leave_step", "entry_step", "steady_time")
"""Times that may not happen: reported as the share where they happen and their median."""

SHARES: tuple[str, ...] = ("success", "leaves")
"""0/1 criteria: reported as the share of runs."""


def _stat(name: str) -> str:
    return "share" if name in SHARES else "iqm" if name in RANKED else "median"


def run_values(runs) -> dict[str, np.ndarray]:
    """Per-run values of every task criterion (and the steady state's time) of one cell.

    Parameters
    ----------
    runs : cartpos.study.results.CellRuns

    Returns
    -------
    dict
        Criterion name -> per-run values (NaN: the time did not happen).
    """
    names = (*criteria.TASK_CRITERIA, "steady_time")
    return {n: runs.values(criteria.get(n).metric) for n in names}


def share_estimate(values) -> dict:
    """The share of 1s among 0/1 ``values`` with its 95% Clopper-Pearson interval.

    :func:`cartpos.analysis.stats.binomial_share`, the one interval of every share: 0 of 200
    runs is bounded by about 1.8%, where a bootstrap would say [0%, 0%].
    """
    return stats.binomial_share(np.asarray(values, float)).to_dict()


def arm_card(values: dict[str, np.ndarray], seed: int) -> dict:
    """One arm's scorecard row: estimates (``share``, ``iqm``, ``median``) and censored times."""
    out: dict = {}
    for k, name in enumerate((*criteria.TASK_CRITERIA, "steady_time")):
        v = np.asarray(values[name], float)
        if name in CENSORED:
            out[name] = criteria.censored_summary(v)
        elif name in SHARES:
            out[name] = share_estimate(v)
        else:
            out[name] = stats.stratified_bootstrap([v], _stat(name), seed=seed + k).to_dict()
    return out


def reference_card(ref: dict) -> dict | None:
    """A reference's row: its task metrics by criterion name (``None`` if it has none)."""
    m = ref.get("metrics")
    if m is None:
        return None
    out = {}
    for name in criteria.TASK_CRITERIA:
        v = m[criteria.CRITERIA[name].metric]
        if name in CENSORED and not isinstance(v, dict):  # one rollout: it happened or not
            v = criteria.censored_summary([np.nan if v is None else v])
        out[name] = v
    return out


def _better(name: str, a: float, b: float) -> bool:
    """Whether ``a`` is strictly better than ``b`` on criterion ``name``."""
    return a < b if criteria.get(name).lower_is_better else a > b


def best_reference(refs: list[dict], name: str, kinds: tuple[str, ...]) -> dict | None:
    """The reference of one of ``kinds`` best on criterion ``name`` (first of equals)."""
    best = None
    metric = criteria.get(name).metric
    for r in refs:
        if r["kind"] not in kinds or r.get("metrics") is None:
            continue
        v = r["metrics"][metric]
        if v is None:
            continue
        if best is None or _better(name, v, best[1]):
            best = (r, float(v))
    if best is None:
        return None
    ties = [r for r in refs if r["kind"] in kinds and r.get("metrics") is not None
            and r["metrics"][metric] == best[1]]
    every = len(ties) > 1 and len(ties) == sum(r["kind"] in kinds for r in refs)
    return {"name": best[0]["name"], "value": best[1], "volts": best[0].get("volts"),
            "all_tie": every}


def task_normalizer(refs: list[dict]) -> dict[str, dict]:
    """The normalization of each :data:`NORMALIZED` criterion of one cell's references.

    ``low`` (the random policy's mean), ``best`` (the best deterministic reference, named by
    ``best_name``), ``usable`` (best is better than low).
    """
    random = next(r for r in refs if r["name"] == RANDOM)
    out = {}
    for name in NORMALIZED:
        low = float(random["metrics"][criteria.get(name).metric])
        best = best_reference(refs, name, ("open loop", "controller", "optimum"))
        usable = best is not None and _better(name, best["value"], low)
        out[name] = {"low": low, "best": None if best is None else best["value"],
                     "best_name": None if best is None else best["name"], "usable": usable}
    return out


def normalize_task(values, norm: dict) -> np.ndarray:
    """``(values - low) / (best - low)``: 0 for the random policy, 1 for the best reference.

    :func:`cartpos.analysis.criteria.normalized_score` with the :func:`task_normalizer`'s
    ends (NaN where it is not usable).
    """
    if not norm["usable"]:
        return criteria.normalized_score(values, None, None)
    return criteria.normalized_score(values, norm["low"], norm["best"])


def flags(card: dict, refs: list[dict]) -> list[dict]:
    """The ranked criteria on which an arm does not beat the best open-loop policy.

    "Beats" means the interval of the arm's statistic (its share, or its IQM) lies wholly on
    the better side of the best constant-voltage policy's value; an estimate without an
    interval is compared by its value.
    """
    out = []
    for name in RANKED:
        ref = best_reference(refs, name, ("open loop",))
        e = card[name]
        if ref is None or e.get("value") is None:
            continue
        lower = criteria.get(name).lower_is_better
        edge = e["high"] if lower else e["low"]
        edge = e["value"] if edge is None else edge
        if not _better(name, edge, ref["value"]):
            out.append({"criterion": name, "reference": ref["name"], "volts": ref["volts"],
                        "value": ref["value"], "arm": e, "all_tie": ref["all_tie"]})
    return out


def leaving(cards: dict[str, dict], values: dict[str, dict]) -> dict:
    """How many greedy rollouts of the stratum's arms leave the track, and when (median step)."""
    runs = sum(int(np.asarray(v["leaves"]).size) for v in values.values())
    steps = np.concatenate([np.asarray(v["leave_step"], float) for v in values.values()]
                           ) if values else np.zeros(0)
    s = criteria.censored_summary(steps)
    return {"runs": runs, "left": s["happened"], "median_step": s["median"],
            "all": bool(runs) and s["happened"] == runs,
            "arms_all": [a for a, c in cards.items()
                         if c["leave_step"]["runs"] and
                         c["leave_step"]["happened"] == c["leave_step"]["runs"]]}


def card_ranking(cards: dict[str, dict], name: str) -> list[str]:
    """Arms best first by the statistic criterion ``name`` names (arms without a value last).

    The one ordering, :func:`cartpos.analysis.stats.ranking`, of the cards' values.
    """
    return stats.ranking({a: cards[a][name].get("value") for a in cards},
                         lower_is_better=criteria.get(name).lower_is_better)


# ---------------------------------------------------------------------- markdown
def _share(e: dict) -> str:
    return estimate_text(e, pct)


def _censored(s: dict, unit: str = "") -> str:
    if not s or not s["runs"]:
        return "–"
    if s["runs"] == 1:  # one rollout (a reference): when, or never
        if s["happened"] == 0:
            return "never"
        return f"at {fmt(s['median'])}{unit}" if unit else f"step {fmt(s['median'])}"
    if s["happened"] == 0:
        return f"never (0 of {s['runs']})"
    return f"{s['happened']} of {s['runs']}; median {fmt(s['median'])}{unit}"


def _value(name: str, v) -> str:
    if v is None:
        return "–"
    if isinstance(v, dict):
        if "runs" in v:
            return _censored(v, " s" if name == "steady_time" else "")
        return _share(v) if name in SHARES or name == "band_share" else estimate_text(v)
    return pct(v) if name in SHARES or name == "band_share" else fmt(v)


CARD_COLUMNS: tuple[tuple[str, str], ...] = (
    ("success", "success (in the band for the last steps): share"),
    ("band_share", "share of the horizon inside the band: IQM"),
    ("task_distance", "mean distance to r over the horizon (m): IQM"),
    ("leave_step", "leaves the track: runs; median step"),
    ("entry_step", "enters the band: runs; median step"),
    ("steady_time", "steady state: runs; median time"),
    ("control_effort", "control effort (V² s): median"),
)
"""The scorecard table's columns (criterion, header)."""


def table_rows(cards: dict[str, dict], refs: list[dict]) -> list[list[str]]:
    """Rows of the scorecard table: the arms (ranked) first, then the references shown."""
    rows = []
    for arm, card in cards.items():
        rows.append([arm, *(_value(n, card.get(n)) for n, _ in CARD_COLUMNS)])
    for r in shown_references(refs):
        card = reference_card(r)
        name = r["name"] + ("" if r["kind"] != "optimum" else
                            (" (proven)" if r.get("proven") else " (not proven)"))
        if r["kind"] == "random":
            name += f" (mean of {r['episodes']} episodes)"
        if card is None:
            rows.append([name, *(["–"] * len(CARD_COLUMNS))])
            continue
        row = [name]
        for n, _ in CARD_COLUMNS:
            if n == "steady_time":
                row.append("–")
            else:
                row.append(_value(n, card[n]))
        rows.append(row)
    return rows


def shown_references(refs: list[dict]) -> list[dict]:
    """The references the table shows (every reference is in ``report.json``).

    The random policy, the largest constant voltage (the open loop that hits hardest), the
    best open-loop policy on each ranked criterion, the controllers and the optimum.
    """
    names = {RANDOM}
    consts = [r for r in refs if r["kind"] == "open loop"]
    if consts:
        names.add(max(consts, key=lambda r: r["volts"])["name"])
    for n in RANKED:
        b = best_reference(refs, n, ("open loop",))
        if b is not None:
            names.add(b["name"])
    return [r for r in refs if r["name"] in names or r["kind"] in ("controller", "optimum")]


def flag_text(arm: str, fl: list[dict]) -> str | None:
    """``"X is no better than applying +5 V at every step on ..."``, or None."""
    if not fl:
        return None
    parts = []
    for f in fl:
        c = criteria.get(f["criterion"])
        stat = "share" if f["criterion"] in SHARES else "IQM"
        what = ("any constant voltage" if f.get("all_tie")
                else f"{f['volts']:+g} V")
        parts.append(f"on {c.label}, than applying {what} at every step "
                     f"({stat} {_value(f['criterion'], f['arm'])} against "
                     f"{_value(f['criterion'], f['value'])})")
    return f"{arm} is no better than an open-loop policy: " + "; ".join(parts) + "."


def leave_sentence(where: str, lv: dict) -> str:
    """The one sentence for a stratum whose every greedy rollout leaves the track."""
    return (f"{where}, every greedy rollout of every arm leaves the track ({lv['left']} of "
            f"{lv['runs']}, 100%), at a median step of {fmt(lv['median_step'])}: no arm "
            "controls the cart, so none is ranked on the task here.")


def best_group(cards: dict[str, dict], name: str, verdict: dict | None) -> tuple[list, list]:
    """The arms no arm beats detectably on ``name``, and those detectably behind the best.

    The first are the first-ranked arm and those Holm does not separate from it; both lists
    are in ranking order.
    """
    order = [a for a in card_ranking(cards, name) if cards[a][name].get("value") is not None]
    if not order or verdict is None:
        return order, []
    top = order[0]
    behind = {p["worse"] for p in verdict["pairs"] if p["better"] == top and p["detectable"]}
    return [a for a in order if a not in behind], [a for a in order if a in behind]


def ranking_lines(cards: dict[str, dict], verdicts: dict | None = None) -> list[str]:
    """One line per ranked criterion: the arms by the statistic it names, best group first.

    ``verdicts``: the pairwise comparisons per criterion (``study_report.compare_arms``);
    with them each line says which arms no arm beats detectably (Holm-corrected) and which
    are detectably behind; every pair is in ``report.json`` and the stratum's tables.
    """
    lines = []
    for name in RANKED:
        c = criteria.get(name)
        stat = "share" if name in SHARES else "IQM"
        best, behind = best_group(cards, name, (verdicts or {}).get(name))
        rest = [a for a in card_ranking(cards, name) if a not in best and a not in behind]

        def items(arms, name=name):
            return "; ".join(f"{a} {_value(name, cards[a][name])}" for a in arms)
        text = (f"- {c.label}{' (' + c.unit + ')' if c.unit else ''}, by {stat}, "
                f"{'lower' if c.lower_is_better else 'higher'} is better: ")
        if verdicts is None or not behind:
            word = "ranked" if verdicts is None else "no arm detectably behind the best"
            text += f"{word}: {items(best + behind)}"
        else:
            text += (f"best {items(best)}; detectably behind the best (Holm-corrected): "
                     f"{items(behind)}")
        if rest:
            text += f"; no value: {', '.join(rest)}"
        lines.append(text + ".")
    return lines


__all__ = [
    "CARD_COLUMNS",
    "CENSORED",
    "NORMALIZED",
    "RANKED",
    "arm_card",
    "best_group",
    "best_reference",
    "card_ranking",
    "flag_text",
    "flags",
    "leave_sentence",
    "leaving",
    "normalize_task",
    "ranking_lines",
    "reference_card",
    "run_values",
    "share_estimate",
    "shown_references",
    "table_rows",
    "task_normalizer",
]


# ---------------------------------------------------------------------- cross-evaluation
def cross_evaluation(entries: list[tuple[str, object, dict]]) -> dict:
    """Each arm's greedy policy scored under every arm's reward, normalized (one stratum).

    Parameters
    ----------
    entries : list of (str, CellRuns, dict)
        ``(arm, runs, normalizer)`` of each arm of the stratum; ``runs`` holds the array
        ``greedy_voltages`` and ``normalizer`` is the cell's
        :func:`cartpos.study.optimum.normalizer`.

    Returns
    -------
    dict
        ``arms`` (in order) and ``cells``: ``cells[trained][judge]`` is ``{"iqm", "median",
        "n"}`` of the trained arm's greedy totals under the judging arm's reward, scored as
        the judging arm's runs are (:func:`cartpos.learn.qlearning.rollout_reward`: the
        stored greedy voltages replayed by :func:`cartpos.control.optimal.score_sequence`) and
        normalized by the judging arm's references; ``None`` where the two cells are not
        the same task (another cart, integrator, voltage set or horizon: the trajectory would
        differ) or the judge's normalization is unusable. The diagonal is each arm's own
        normalized greedy return.
    """
    from cartpos.control.optimal import score_sequence
    from cartpos.learn.qlearning import rollout_reward
    from cartpos.study.optimum import normalize as normalize_reward
    from cartpos.study.references import task_key

    arms = [a for a, _, _ in entries]
    cells: dict[str, dict] = {a: {} for a in arms}
    for a, runs, _ in entries:
        ca = runs.cell.config
        seqs = [tuple(float(v) for v in s) for s in runs.arrays.get("greedy_voltages", [])]
        for b, other, norm in entries:
            cb = other.cell.config
            if task_key(ca) != task_key(cb) or not norm["usable"] or not seqs:
                cells[a][b] = None
                continue
            score = rollout_reward(cb)
            memo: dict[tuple, float] = {}
            totals = np.empty(len(seqs))
            for i, s in enumerate(seqs):
                if s not in memo:
                    memo[s] = score_sequence(s, cb.cart, cb.integrator, score) if s else 0.0
                totals[i] = memo[s]
            z = normalize_reward(totals, norm)
            cells[a][b] = {"iqm": float(stats.iqm(z)), "median": float(np.median(z)),
                           "n": int(z.size)}
    return {"arms": arms, "cells": cells}
