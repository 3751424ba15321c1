"""Finer voltage sets for tabular Q-learning: the paper's first open question.

The paper's agent picks an integer voltage in [-5, 5]. Its discussion suggests adding
smaller magnitudes ("0.1, 0.2") so that the R1 agent need not alternate between -1 and +1 V.
This module trains the paper's protocol with voltage steps of 1, 0.5 and 0.1 V over +-5 V
(11, 21 and 101 actions; :func:`cartpos.config.voltage_grid`) over many seeds and reports
the paper's three criteria of the greedy rollout (steady-state start, steady-state width,
distance of the steady-state motion from ``r``; see :mod:`cartpos.metrics`) as medians with
95 % bootstrap intervals over seeds (:func:`cartpos.stats.summarize`).

Training uses the compiled :func:`cartpos.engine.train_batch` when it is importable and the
reference loop :func:`cartpos.agents.qlearning.train_reference` otherwise; the two agree to
the bit, so the numbers do not depend on which ran.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from cartpos import criteria as _criteria
from cartpos.agents.qlearning import GreedyPolicy, Rollout
from cartpos.config import PAPER_RUNS, TrainConfig, voltage_grid
from cartpos.errors import ConfigError, check_choice
from cartpos.metrics import converged_after, rollout_metrics
from cartpos.stats import summarize

STEP_SIZES: tuple[float, ...] = (1.0, 0.5, 0.1)
"""Voltage steps studied, in V (11, 21 and 101 actions over +-5 V)."""

CRITERIA: tuple[str, ...] = tuple(_criteria.get(n).metric for n in (
    "steady_start", "steady_width", "cycle_min_distance"))
"""The criteria of the table (:mod:`cartpos.criteria`), as keys of
:func:`cartpos.metrics.rollout_metrics`: steps to steady state, width, and the steady cycle's
smallest distance to r."""

ENGINES: tuple[str, ...] = ("auto", "fast", "reference")


@dataclass
class RunOutcome:
    """What the studies need of one trained tabular run.

    Attributes
    ----------
    config : TrainConfig
        The run.
    greedy : Rollout
        Its validation rollout (epsilon 0, from rest).
    learning_curve : numpy.ndarray
        Mean round total per sample.
    policy : GreedyPolicy or None
        The final greedy policy (when asked for).
    n_states : int
        Rows of the final Q-table.
    """

    config: TrainConfig
    greedy: Rollout
    learning_curve: np.ndarray
    policy: GreedyPolicy | None
    n_states: int


def _batch_engine():
    """``cartpos.engine.train_batch``, or ``None`` if the compiled engine is not importable."""
    try:
        from cartpos.engine import train_batch
    except ImportError:
        return None
    return train_batch


def engine_in_use(engine: str = "auto") -> str:
    """Which engine :func:`train_runs` will use: ``"fast"`` or ``"reference"``."""
    check_choice("engine", engine, ENGINES)
    if engine == "reference":
        return "reference"
    return "fast" if _batch_engine() is not None else "reference"


def train_runs(
    configs: Sequence[TrainConfig],
    engine: str = "auto",
    policies: bool = False,
) -> list[RunOutcome]:
    """Train every config (same protocol) and return their outcomes, in order.

    Parameters
    ----------
    configs : sequence of TrainConfig
        The runs; they must share ``samples``, ``rounds`` and ``steps`` for the fast engine.
    engine : {"auto", "fast", "reference"}
        ``auto``/``fast``: :func:`cartpos.engine.train_batch` if importable, else the
        reference loop; ``reference``: always the reference loop.
    policies : bool
        Also return each run's greedy policy (needs the Q-tables).
    """
    configs = list(configs)
    if not configs:
        raise ConfigError("train_runs needs at least one config")
    train_batch = _batch_engine() if engine_in_use(engine) == "fast" else None
    if train_batch is not None:
        batch = train_batch(configs, return_q=policies)
        out = []
        for i, c in enumerate(configs):
            pol = None
            if policies:
                q, keys = batch.q_tables[i]
                pol = GreedyPolicy(q, keys, c.keying, c.x_min, c.voltages)
            out.append(RunOutcome(c, batch.greedy_rollout(i), batch.learning_curves[i].copy(),
                                  pol, int(batch.n_states[i])))
        return out
    from cartpos.experiment import train

    out = []
    for c in configs:
        res = train(c, engine="reference")
        out.append(RunOutcome(c, res.greedy, res.learning_curve,
                              res.policy() if policies else None, int(res.q.shape[0])))
    return out


def finer_configs(
    step_sizes: Sequence[float] = STEP_SIZES,
    seeds: int = 5,
    integrators: Sequence[str] = ("paper-code",),
    runs: Sequence[str] = ("R1", "R2", "R3"),
    vmax: float = 5.0,
    base: TrainConfig | None = None,
) -> list[TrainConfig]:
    """The configs of the study: every run x integrator x voltage step x seed.

    Each is ``base`` (default: the paper's protocol) with the paper run's reward and ``dt``
    (:data:`cartpos.config.PAPER_RUNS`), the integrator, ``voltage_grid(vmax, step)`` and
    seed ``0 .. seeds - 1``.
    """
    base = TrainConfig() if base is None else base
    for r in runs:
        check_choice("paper run", r, tuple(PAPER_RUNS))
    if int(seeds) != seeds or seeds < 1:
        raise ConfigError(f"seeds must be a positive integer, got {seeds!r}")
    return [base.replace(**PAPER_RUNS[r], integrator=g, voltages=voltage_grid(vmax, st),
                         seed=s)
            for r in runs for g in integrators for st in step_sizes for s in range(int(seeds))]


def _run_name(c: TrainConfig) -> str:
    for name, spec in PAPER_RUNS.items():
        if c.reward == spec["reward"] and c.dt == spec["dt"]:
            return name
    return c.reward


def outcome_row(o: RunOutcome) -> dict:
    """One JSON-ready row per run: identity, the three criteria and a few more metrics."""
    c = o.config
    m = rollout_metrics(o.greedy, c.target, band=1.0)
    step = round((max(c.voltages) - min(c.voltages)) / (len(c.voltages) - 1), 12)
    return {
        "run": _run_name(c), "reward": c.reward, "integrator": c.integrator,
        "voltage_step": step, "n_actions": len(c.voltages), "seed": c.seed,
        **{k: m[k] for k in CRITERIA},
        "settle_step": m["settle_step"], "target_in_range": m["target_in_range"],
        "total_reward": m["total_reward"], "terminated": m["terminated"],
        "converged_after": converged_after(o.learning_curve), "n_states": o.n_states,
    }


def _nan(v) -> float:
    return float("nan") if v is None else float(v)


def summarize_rows(rows: Sequence[dict], n_boot: int = 2000, seed: int = 0) -> list[dict]:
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
        for c in CRITERIA:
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
    base: TrainConfig | None = None,
) -> dict:
    """Train the study (:func:`finer_configs`) and summarise it.

    Returns
    -------
    dict
        ``rows`` (one per run, :func:`outcome_row`), ``table`` (:func:`summarize_rows`),
        ``engine`` (``fast`` or ``reference``), ``n_runs``, ``elapsed_s`` (wall time, s) and
        ``budget`` (agent steps per run: at most ``samples * rounds * steps``).
    """
    t0 = time.perf_counter()
    configs = finer_configs(step_sizes, seeds, integrators, runs, base=base)
    used = engine_in_use(engine)
    outcomes = train_runs(configs, engine=used)
    rows = [outcome_row(o) for o in outcomes]
    return {
        "rows": rows,
        "table": summarize_rows(rows),
        "engine": used,
        "n_runs": len(configs),
        "budget": {"samples": configs[0].samples, "rounds": configs[0].rounds,
                   "steps": configs[0].steps, "max_steps_per_run": configs[0].max_steps},
        "elapsed_s": time.perf_counter() - t0,
    }


def _fmt(v, digits: int = 2) -> str:
    if v is None or (isinstance(v, float) and not np.isfinite(v)):
        return "–"
    return f"{v:.{digits}g}" if abs(v) >= 10 ** digits else f"{round(v, digits):g}"


def table_markdown(table: Sequence[dict]) -> str:
    """The summary table as GitHub markdown: median [95 % CI] (n defined / seeds)."""
    head = ("| run | integrator | step (V) | actions | settles | "
            + " | ".join(_criteria.label(c) for c in CRITERIA) + " |")
    lines = [head, "|" + "---|" * 8]
    for r in table:
        cells = []
        for c in CRITERIA:
            if r[f"{c}_n"] == 0:
                cells.append(f"– (0/{r['seeds']})")
                continue
            med, lo, hi = r[f"{c}_median"], r[f"{c}_ci_low"], r[f"{c}_ci_high"]
            cells.append(f"{_fmt(med)} [{_fmt(lo)}, {_fmt(hi)}] ({r[f'{c}_n']}/{r['seeds']})")
        lines.append(f"| {r['run']} | {r['integrator']} | {r['voltage_step']:g} | "
                     f"{r['n_actions']} | {100 * r['settled_share']:.0f}% | "
                     + " | ".join(cells) + " |")
    return "\n".join(lines)
