"""Finer voltage sets for tabular Q-learning: the paper's first open question.

The paper's agent picks an integer voltage in [-5, 5]. Its discussion suggests adding
smaller magnitudes ("0.1, 0.2") so that the R1 agent need not alternate between -1 and +1 V.
The study file ``studies/finer-voltages.toml`` trains the paper's protocol with voltage steps
of 1, 0.5 and 0.1 V over +-5 V (11, 21 and 101 actions;
:func:`cartpos.learn.train_config.voltage_grid`) over many seeds; this module reports the paper's
three criteria of the greedy rollout (steady-state start, steady-state width, distance of the
steady-state motion from ``r``; see
:mod:`cartpos.analysis.metrics`) as medians with 95 % bootstrap intervals over seeds
(:func:`cartpos.analysis.stats.summarize`).

The runs go through the study runner (:func:`cartpos.study.runner.run_study`) into a store,
so a rerun trains only the runs the store lacks, and ``cartpos study run finer-voltages``
(local or on Ray) fills the same store; the rows here are read from it.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from cartpos.analysis import criteria as _criteria
from cartpos.analysis.stats import N_BOOT_PERCENTILE, summarize
from cartpos.errors import ConfigError, check_choice
from cartpos.learn.single_run import engine_word
from cartpos.learn.train_config import PAPER_RUNS, TrainConfig, voltage_grid
from cartpos.study.results import study_store
from cartpos.study.runner import run_study
from cartpos.study.spec import Study, read_toml, resolve_path, study_from_dict

STEP_SIZES: tuple[float, ...] = (1.0, 0.5, 0.1)
"""Voltage steps studied, in V (11, 21 and 101 actions over +-5 V)."""

TABLE_METRICS: tuple[str, ...] = tuple(_criteria.get(n).metric for n in (
    "steady_start", "steady_width", "cycle_min_distance"))
"""The criteria of the table (:mod:`cartpos.analysis.criteria`), as keys of
:func:`cartpos.analysis.metrics.rollout_metrics`: steps to steady state, width, and the steady
cycle's smallest distance to r."""

FINER_STUDY = "finer-voltages"
"""The shipped study file (``studies/finer-voltages.toml``) of the finer-voltage study."""

VMAX = 5.0
"""Largest voltage magnitude of every voltage set, in V."""


def finer_study(
    step_sizes: Sequence[float] = STEP_SIZES,
    seeds: int = 5,
    integrators: Sequence[str] = ("paper-code",),
    runs: Sequence[str] = ("R1", "R2", "R3"),
    base: dict | None = None,
) -> Study:
    """The study file ``finer-voltages`` with these seeds, step sizes, integrators and runs.

    Every named run (R1-R3: the paper's reward and ``dt``,
    :data:`cartpos.learn.train_config.PAPER_RUNS`) x integrator x voltage step, for seeds ``0 ..
    seeds - 1``; ``base`` holds further ``[base]`` fields of the file (for example a smaller
    protocol for tests).
    """
    for r in runs:
        check_choice("paper run", r, tuple(PAPER_RUNS))
    if isinstance(seeds, bool) or int(seeds) != seeds or seeds < 1:
        raise ConfigError(f"seeds must be a positive integer, got {seeds!r}")
    path = resolve_path(FINER_STUDY)
    data = read_toml(path)
    data["seeds"] = f"0:{int(seeds)}"
    data["grid"] = {"integrator": list(integrators),
                    "voltages": [list(voltage_grid(VMAX, st)) for st in step_sizes]}
    data["arm"] = [a for a in data["arm"] if a["name"] in runs]
    data["base"] = {**data.get("base", {}), **(base or {})}
    return study_from_dict(data, str(path))


def _engine_word(engine: str) -> str:
    """``"reference"`` or ``"compiled"`` for ``engine``.

    The words are :data:`cartpos.learn.single_run.ENGINES`.
    """
    return "reference" if engine_word(engine) == "reference" else "compiled"


def _run_name(c: TrainConfig) -> str:
    for name, spec in PAPER_RUNS.items():
        if c.reward == spec["reward"] and c.dt == spec["dt"]:
            return name
    return c.reward


def stored_row(config: TrainConfig, metrics: dict) -> dict:
    """One JSON-ready row per run: identity, the three criteria and a few more metrics.

    ``metrics`` are the run's stored metrics (:mod:`cartpos.study.measure`: the greedy
    rollout's :func:`cartpos.analysis.metrics.rollout_metrics` within +-1 m, and more).
    """
    c = config
    step = round((max(c.voltages) - min(c.voltages)) / (len(c.voltages) - 1), 12)
    return {
        "run": _run_name(c), "reward": c.reward, "integrator": c.integrator,
        "voltage_step": step, "n_actions": len(c.voltages), "seed": c.seed,
        **{k: metrics[k] for k in TABLE_METRICS},
        "settle_step": metrics["settle_step"], "target_in_range": metrics["target_in_range"],
        "total_reward": metrics["total_reward"], "terminated": metrics["terminated"],
        "converged_after": metrics["converged_after"], "n_states": metrics["n_states"],
    }


def _nan(v) -> float:
    return float("nan") if v is None else float(v)


def summarize_rows(rows: Sequence[dict], n_boot: int = N_BOOT_PERCENTILE,
                   seed: int = 0) -> list[dict]:
    """Aggregate per-run rows over seeds: one row per (run, integrator, voltage step).

    For every criterion: ``<c>_median``, ``<c>_ci_low``, ``<c>_ci_high`` (95 % percentile
    bootstrap of the median over the seeds where it is defined) and ``<c>_n`` (how many
    seeds reached a steady state, for which it is defined); plus ``seeds`` and
    ``settled_share`` (fraction of seeds whose greedy rollout settles within +-1 m).
    """
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault((r["run"], r["integrator"], r["voltage_step"]), []).append(r)
    table = []
    for (run, integ, step), rs in groups.items():
        row = {"run": run, "integrator": integ, "voltage_step": step,
               "n_actions": rs[0]["n_actions"], "seeds": len(rs),
               "settled_share": float(np.mean([r["settle_step"] is not None for r in rs]))}
        for c in TABLE_METRICS:
            s = summarize([_nan(r[c]) for r in rs], n_boot=n_boot, seed=seed)
            row[f"{c}_median"] = s["median"]
            row[f"{c}_ci_low"] = s["ci_low"]
            row[f"{c}_ci_high"] = s["ci_high"]
            row[f"{c}_n"] = s["n"]
        table.append(row)
    return table


def finer_voltage_study(
    step_sizes: Sequence[float] = STEP_SIZES,
    seeds: int = 5,
    integrators: Sequence[str] = ("paper-code",),
    runs: Sequence[str] = ("R1", "R2", "R3"),
    engine: str = "auto",
    base: dict | None = None,
    store: Path | str | None = None,
    progress: bool = False,
    chunk_size: int | None = None,
) -> dict:
    """Run the study (:func:`finer_study`) through the study runner and summarise it.

    Parameters
    ----------
    step_sizes, seeds, integrators, runs, base
        See :func:`finer_study`.
    engine : {"auto", "compiled", "reference"}
        ``reference`` trains with the plain-Python loop (same bits).
    store : path, optional
        The study's SQLite store (created or resumed; default: a temporary one).
    progress : bool
        Show the runner's progress bar on stderr.
    chunk_size : int, optional
        Runs per chunk (default the study file's).

    Returns
    -------
    dict
        ``rows`` (one per run, :func:`stored_row`), ``table`` (:func:`summarize_rows`),
        ``engine`` (``compiled`` or ``reference``), ``n_runs``, ``elapsed_s`` (wall time, s) and
        ``budget`` (agent steps per run: at most ``samples * rounds * steps``).
    """
    t0 = time.perf_counter()
    used = _engine_word(engine)
    study = finer_study(step_sizes, seeds, integrators, runs, base)
    with study_store(store, "finer.sqlite") as path:
        results = run_study(study, path, progress=progress, say=lambda text: None,
                            chunk_size=chunk_size,
                            engine="reference" if used == "reference" else "auto")
        rows = [stored_row(cell.run_config(seed), m) for cell, seed, m in results.runs()]
    c0 = study.cells[0].config
    return {
        "rows": rows,
        "table": summarize_rows(rows),
        "engine": used,
        "n_runs": study.n_runs,
        "budget": {"samples": c0.samples, "rounds": c0.rounds,
                   "steps": c0.steps, "max_steps_per_run": c0.max_steps},
        "elapsed_s": time.perf_counter() - t0,
    }


def _fmt(v, digits: int = 2) -> str:
    if v is None or (isinstance(v, float) and not np.isfinite(v)):
        return "–"
    return f"{v:.{digits}g}" if abs(v) >= 10 ** digits else f"{round(v, digits):g}"


def table_markdown(table: Sequence[dict]) -> str:
    """The summary table as GitHub markdown: median [95 % CI] (n defined / seeds)."""
    head = ("| run | integrator | step (V) | actions | settles | "
            + " | ".join(_criteria.label(c) for c in TABLE_METRICS) + " |")
    lines = [head, "|" + "---|" * 8]
    for r in table:
        cells = []
        for c in TABLE_METRICS:
            if r[f"{c}_n"] == 0:
                cells.append(f"– (0/{r['seeds']})")
                continue
            med, lo, hi = r[f"{c}_median"], r[f"{c}_ci_low"], r[f"{c}_ci_high"]
            cells.append(f"{_fmt(med)} [{_fmt(lo)}, {_fmt(hi)}] ({r[f'{c}_n']}/{r['seeds']})")
        lines.append(f"| {r['run']} | {r['integrator']} | {r['voltage_step']:g} | "
                     f"{r['n_actions']} | {100 * r['settled_share']:.0f}% | "
                     + " | ".join(cells) + " |")
    return "\n".join(lines)
