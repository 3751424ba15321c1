"""The comparison report of a study, computed from its store alone.

Per arm: the median and the IQM of the final reward, the greedy total reward, the paper's three
criteria (time to steady-state motion, its width, its distance to r), the share of runs with a
steady state and the optimality gap, each with a 95% stratified bootstrap interval
(:mod:`cartpos.study.compare`); the probability of improvement for every pair of arms on each
criterion; performance profiles; learning curves with interval bands. Written as ``report.md``,
``report.html`` (self-contained: figures embedded), ``report.json`` and ``figures/*.png``.

Criteria (per run, on the greedy validation rollout)
----------------------------------------------------
``steady_time``
    Time (s) from which the positions repeat (:func:`cartpos.metrics.steady_state`); a run
    without a steady state counts as the horizon, ``steps dt``.
``steady_width``, ``distance``
    Width (m) of the steady cycle and its mean ``|x - r|`` (m), over the runs that have one;
    in the probability of improvement and the profiles a run without one counts as worst.
``gap``
    The optimum's best total reward (:func:`cartpos.study.optimum.best_total`, for the run's
    cart, integrator, voltages, horizon and reward) minus the run's greedy total reward.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cartpos.io import output_dir, write_json, write_text
from cartpos.report.fmt import fmt, pct
from cartpos.report.html import markdown_to_html
from cartpos.rewards import PAPER_NAMES
from cartpos.study import compare, plots
from cartpos.study.optimum import best_total
from cartpos.study.results import CellRuns, load_cells
from cartpos.study.spec import Study, describe_config, describe_integrators
from cartpos.study.store import open_reader

OPT_TOL = 1e-9
"""A run whose gap is at most this is at the optimum (reward units)."""


@dataclass(frozen=True)
class Metric:
    """A per-run quantity the report compares."""

    key: str
    label: str
    unit: str
    lower_is_better: bool
    stat: str = "median"


METRICS: tuple[Metric, ...] = (
    Metric("final_reward", "final reward (mean round total, last sample)", "reward", False),
    Metric("total_reward", "greedy total reward", "reward", False),
    Metric("steady_time", "time to steady state", "s", True),
    Metric("steady_width", "steady width", "m", True),
    Metric("distance", "distance to r", "m", True),
    Metric("has_steady", "share with a steady state", "", False, "mean"),
    Metric("gap", "optimality gap", "reward", True),
    Metric("at_optimum", "share at the optimum", "", False, "mean"),
)
"""The report's per-arm quantities, in table order."""

CRITERIA: tuple[str, ...] = ("steady_time", "steady_width", "distance")
"""The paper's three criteria (probability of improvement, profiles)."""


def reward_label(reward: str) -> str:
    """``R1 (quadratic)``, the expression of an ``expr:`` reward, or the spec itself."""
    if reward in PAPER_NAMES:
        return f"{PAPER_NAMES[reward]} ({reward})"
    return reward[5:] if reward.startswith("expr:") else reward


def cell_values(runs: CellRuns, optimum: dict) -> dict[str, np.ndarray]:
    """The per-run values of every :data:`METRICS` key for one cell (NaN: undefined)."""
    cfg = runs.cell.config
    has = runs.values("steady_start")
    has = ~np.isnan(has)
    total = runs.values("total_reward")
    best = optimum.get("value")
    gap = (best - total) if best is not None else np.full(total.shape, np.nan)
    return {
        "final_reward": runs.values("final_reward"),
        "total_reward": total,
        "steady_time": np.where(has, runs.values("steady_time_s"), cfg.steps * cfg.dt),
        "steady_width": np.where(has, runs.values("steady_width"), np.nan),
        "distance": np.where(has, runs.values("mean_distance"), np.nan),
        "has_steady": has.astype(float),
        "gap": gap,
        "at_optimum": (np.where(np.isnan(gap), np.nan, (gap <= OPT_TOL).astype(float))),
    }


def _worst(values: np.ndarray, lower_is_better: bool) -> np.ndarray:
    return np.where(np.isnan(values), np.inf if lower_is_better else -np.inf, values)


def analyse(study: Study, cells: dict[str, CellRuns], *, seed: int = 0) -> dict:
    """Every number of the report, JSON-ready (see the module docstring)."""
    optima = {cid: best_total(r.cell.config) for cid, r in cells.items()}
    values = {cid: cell_values(r, optima[cid]) for cid, r in cells.items()}
    arms = []
    for a, arm in enumerate(study.arms):
        acells = study.arm_cells(arm)
        entry = {"label": arm, "cells": [], "metrics": {}}
        for c in acells:
            r = cells[c.config_id]
            entry["cells"].append({
                "stratum": c.stratum, "integrator": c.config.integrator,
                "config_id": c.config_id, "runs": len(r),
                "config": describe_config(c.config), "reward": reward_label(c.config.reward),
                "optimum": optima[c.config_id]})
        for k, m in enumerate(METRICS):
            strata = [values[c.config_id][m.key] for c in acells]
            est = {"median": compare.interval(strata, "median", seed=seed + 100 * a + 2 * k)} \
                if m.stat == "median" else {}
            if m.stat == "median":
                est["iqm"] = compare.interval(strata, "iqm", seed=seed + 100 * a + 2 * k + 1)
            else:
                est["mean"] = compare.interval(strata, "mean", seed=seed + 100 * a + 2 * k)
            entry["metrics"][m.key] = est
        arms.append(entry)

    poi: dict[str, dict] = {}
    pairs_metrics = [*CRITERIA, "total_reward"]
    for k, key in enumerate(pairs_metrics):
        m = next(x for x in METRICS if x.key == key)
        matrix = []
        for i, x in enumerate(study.arms):
            row = []
            for j, y in enumerate(study.arms):
                xc, yc = study.arm_cells(x), study.arm_cells(y)
                same = all(p.config.reward == q.config.reward for p, q in zip(xc, yc,
                                                                              strict=True))
                if i == j or (key == "total_reward" and not same):
                    row.append(None)
                    continue
                row.append(compare.probability_of_improvement(
                    [_worst(values[c.config_id][key], m.lower_is_better) for c in xc],
                    [_worst(values[c.config_id][key], m.lower_is_better) for c in yc],
                    lower_is_better=m.lower_is_better,
                    seed=seed + 10_000 + 1000 * k + len(study.arms) * i + j))
            matrix.append(row)
        poi[key] = {"label": m.label, "unit": m.unit, "lower_is_better": m.lower_is_better,
                    "matrix": matrix}

    def never_as_nan(cid: str, key: str) -> np.ndarray:
        v = values[cid]
        return np.where(v["has_steady"] > 0, v[key], np.nan)

    profiles = {}
    for key in CRITERIA:
        allv = np.concatenate([never_as_nan(c.config_id, key) for c in study.cells])
        finite = allv[np.isfinite(allv)]
        hi = float(finite.max()) if finite.size else 1.0
        taus = np.linspace(0.0, hi if hi > 0 else 1.0, 101)
        profiles[key] = {"taus": taus.tolist(), "arms": {
            arm: compare.profile([never_as_nan(c.config_id, key) for c in study.arm_cells(arm)],
                                 taus).tolist() for arm in study.arms}}
    done = sum(len(r) for r in cells.values())
    return {"study": study.name, "title": study.title, "source": study.source,
            "integrators": list(study.integrators),
            "seeds": [study.seeds.start, study.seeds.stop], "strata": list(study.strata_keys),
            "runs": {"done": done, "total": study.n_runs},
            "metrics": [{"key": m.key, "label": m.label, "unit": m.unit,
                         "lower_is_better": m.lower_is_better, "stat": m.stat}
                        for m in METRICS],
            "arms": arms, "probability_of_improvement": poi, "profiles": profiles,
            "n_boot": compare.N_BOOT, "confidence": compare.CONFIDENCE}


# ---------------------------------------------------------------------- markdown
def _est(e: dict | None, form=fmt) -> str:
    """``value [low, high]`` of an estimate, each number through ``form``; a dash if none."""
    if not e or e.get("value") is None:
        return "–"
    v, lo, hi = e["value"], e.get("low"), e.get("high")
    if lo is None or hi is None or lo == hi == v:
        return form(v)
    return f"{form(v)} [{form(lo)}, {form(hi)}]"


def _table(header: list[str], rows: list[list[str]]) -> list[str]:
    esc = [h.replace("|", "\\|") for h in header]
    out = ["| " + " | ".join(esc) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(str(c).replace("|", "\\|") for c in r) + " |" for r in rows]
    return [*out, ""]


def _optimum_text(opt: dict) -> str:
    if opt.get("value") is None:
        return f"unknown ({opt.get('note', '')})"
    if opt.get("proven"):
        return f"{fmt(opt['value'])} (proven)"
    bound = opt.get("bound")
    return (f"{fmt(opt['value'])} (not proven"
            + ("" if bound is None else f"; bound {fmt(bound)}") + ")")


def markdown(res: dict, figures: dict[str, str], store: str) -> str:
    """The report as markdown (figures linked relatively)."""
    runs = res["runs"]
    lines = [f"# Study `{res['study']}`: {res['title']}", "",
             f"From `{res['source']}`, store `{store}`: {runs['done']} of {runs['total']} runs "
             f"(seeds {res['seeds'][0]}..{res['seeds'][1] - 1}; "
             f"{describe_integrators(res['integrators'])}). Every number below comes from "
             "the stored runs; intervals are 95% stratified bootstrap intervals "
             f"({res['n_boot']} resamples"
             + (f", strata: {', '.join(res['strata'])}" if res["strata"] else
                ", one stratum per arm") + ").", ""]
    if runs["done"] < runs["total"]:
        lines += [f"**Incomplete**: {runs['total'] - runs['done']} runs are missing; "
                  "`cartpos study run` adds them.", ""]
    lines += ["## Arms", ""]
    rows = []
    for a in res["arms"]:
        for c in a["cells"]:
            rows.append([a["label"], c["stratum"] or "–", c["reward"], c["integrator"],
                         c["config"], str(c["runs"]), _optimum_text(c["optimum"]),
                         f"`{c['config_id']}`"])
    lines += _table(["arm", "stratum", "reward", "integrator", "config (vs the paper's defaults)",
                     "runs", "optimum (best greedy total)", "config id"], rows)
    lines += ["## Per arm: median and IQM", "",
              "Rewards are in each arm's own reward units: compare them only between arms "
              "with the same reward. The criteria and the shares compare across rewards. "
              "Time to steady state counts a run without one as the horizon; width and "
              "distance are over the runs that have one.", ""]
    metrics = res["metrics"]
    header = ["arm"]
    for m in metrics:
        unit = f" ({m['unit']})" if m["unit"] else ""
        if m["stat"] == "median":
            header += [f"{m['label']}{unit}: median", "IQM"]
        else:
            header += [m["label"]]
    rows = []
    for a in res["arms"]:
        row = [a["label"]]
        for m in metrics:
            est = a["metrics"][m["key"]]
            if m["stat"] == "median":
                row += [_est(est["median"]), _est(est["iqm"])]
            else:
                row += [_est(est["mean"], pct)]
        rows.append(row)
    lines += _table(header, rows)
    if "intervals" in figures:
        lines += [f"![IQM per arm]({figures['intervals']})", ""]
    lines += ["## Probability of improvement", "",
              "Each cell: the probability that a run of the row's arm does better than a run of "
              "the column's arm (ties count half; averaged over strata), with its 95% interval. "
              "0.5 means no difference. Greedy total reward is compared only between arms "
              "with the same reward.", ""]
    names = [a["label"] for a in res["arms"]]
    for p in res["probability_of_improvement"].values():
        better = "lower" if p["lower_is_better"] else "higher"
        unit = f", {p['unit']}" if p["unit"] else ""
        lines += [f"### {p['label']} ({better} is better{unit})", ""]
        rows = [[names[i]] + ["–" if e is None else _est(e) for e in row]
                for i, row in enumerate(p["matrix"])]
        lines += _table(["P(row better than column)", *names], rows)
    if "profiles" in figures:
        lines += ["## Performance profiles", "",
                  f"![Performance profiles]({figures['profiles']})", ""]
    if "learning_curves" in figures:
        lines += ["## Learning curves", "",
                  f"![Learning curves]({figures['learning_curves']})", ""]
    lines += ["## Files", "",
              "- `report.json`: every number of this report.",
              "- `figures/`: the PNGs (150 dpi).",
              f"- the runs themselves: `cartpos study export {res['source']} --format csv`.", ""]
    return "\n".join(lines)


def draw(study: Study, cells: dict[str, CellRuns], res: dict, figdir: Path,
         seed: int = 0) -> dict[str, str]:
    """Draw the report's figures into ``figdir``; return name -> path relative to its parent."""
    figdir.mkdir(parents=True, exist_ok=True)
    out: dict[str, str] = {}
    arms = res["arms"]
    if not any(c["runs"] for a in arms for c in a["cells"]):
        return out
    units = {m.key: m for m in METRICS}
    rows = {}
    for key in CRITERIA:
        m = units[key]
        rows[key] = (f"{m.label} ({m.unit})", {a["label"]: a["metrics"][key]["iqm"]
                                               for a in arms})
    plots.intervals(rows, figdir / "intervals.png")
    out["intervals"] = "figures/intervals.png"
    prof = {key: (f"{units[key].label} tau ({units[key].unit})",
                  np.asarray(p["taus"]), {a: np.asarray(v) for a, v in p["arms"].items()})
            for key, p in res["profiles"].items()}
    plots.profiles(prof, figdir / "profiles.png")
    out["profiles"] = "figures/profiles.png"
    panels: dict[str, dict[str, tuple]] = {}
    for a, arm in enumerate(study.arms):
        acells = [c for c in study.arm_cells(arm) if len(cells[c.config_id])]
        if not acells:
            continue
        label = " / ".join(sorted({reward_label(c.config.reward) for c in acells}))
        strata = [cells[c.config_id].stacked("learning_curve") for c in acells]
        if len({s.shape[1] for s in strata}) != 1:
            continue
        panels.setdefault(label, {})[arm] = compare.curve_band(strata, seed=seed + 50_000 + a)
    if panels:
        plots.learning_curves(panels, figdir / "learning_curves.png")
        out["learning_curves"] = "figures/learning_curves.png"
    return out


def render(study: Study, cells: dict[str, CellRuns], folder: Path, store_label: str) -> dict:
    """Analyse ``cells`` and write the report's files into ``folder`` (no staging)."""
    res = analyse(study, cells)
    figures = draw(study, cells, res, folder / "figures")
    md = markdown(res, figures, store_label)
    write_text(folder / "report.md", md)
    write_text(folder / "report.html", markdown_to_html(md, folder, title=study.title))
    write_json(folder / "report.json", res)
    return res


def write_report(study: Study, store_path: Path | str, out: Path | str) -> dict:
    """Write ``report.md``, ``report.html``, ``report.json`` and ``figures/`` into ``out``.

    All files appear together or not at all (:func:`cartpos.io.output_dir`).

    Returns
    -------
    dict
        The analysis (:func:`analyse`).
    """
    store_path = Path(store_path)
    store = open_reader(store_path)
    try:
        cells = load_cells(study, store, arrays=("learning_curve",))
    finally:
        if store is not None:
            store.close()
    with output_dir(Path(out)) as stage:
        return render(study, cells, stage, str(store_path))


__all__ = ["METRICS", "analyse", "markdown", "render", "write_report"]
