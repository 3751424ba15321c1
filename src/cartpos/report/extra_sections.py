"""The report's two computed sections: "Baselines" and "Beyond the paper".

Each is a function ``section(context: dict) -> str`` returning a markdown section. The report
calls :func:`baselines_section` and :func:`beyond_section` (listed in :data:`EXTRA_SECTIONS`) unless
``--no-baselines`` / ``--no-beyond`` is given; each imports what it computes with
(:mod:`cartpos.control.optimal`, :mod:`cartpos.report.beyond`) when called, as both ship with
cartpos.

The ``context`` dict holds:

``study``
    The :class:`~cartpos.report.paper_study.PaperStudy` (settings, controller runs, trained
    groups).
``out_dir``
    The folder being written (a staging folder moved into ``--out`` on success); a hook may
    write files below it (e.g. ``figures/``) and link them relatively from its markdown.
``seeds``, ``integrators``, ``quick``
    The run's seed count, integrators, and whether this is a reduced (test) budget.
``deep``
    Whether to train the deep agents too (``--deep``).
``voltages``, ``steps``
    The agents' voltage set (V) and the round length (steps).
``progress``
    Optional ``progress(fraction, what)``: how far the section is (0-1) and what it is doing,
    for the report's progress bar.
``store_dir``
    The folder of the paper study's store, where a section keeps the stores of its own
    studies (passed on when the provider takes a ``store_dir`` keyword), so that a rerun
    resumes them.

What they call
--------------
Baselines: ``cartpos.control.optimal.optimum_summary(params, integrator, voltages, steps)`` (a dict
like ``cartpos optimal --json``: ``min_time_steps`` keyed by band, ``best_total_reward`` keyed
by reward name) and ``cartpos.control.optimal.baseline_rollouts(params, integrator, steps)``
(``name -> Rollout``).
Beyond the paper: ``cartpos.report.beyond.beyond_the_paper(out_dir, seeds, integrators, quick,
deep=..., store_dir=..., progress=...) -> dict`` with key ``"markdown"``. It is given the
sub-folder :data:`BEYOND_DIR` of the report for its files, and the relative links of its
markdown are prefixed with that folder. It gets at most :data:`BEYOND_MAX_SEEDS` seeds.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from cartpos.analysis.criteria import DEFAULT_BAND
from cartpos.analysis.metrics import rollout_metrics
from cartpos.core.dynamics import CartParams
from cartpos.learn.train_config import PAPER_RUNS
from cartpos.report.number_format import fmt, med_ci_values
from cartpos.report.paper_study import PaperStudy

BEYOND_MAX_SEEDS = 30
"""At most this many seeds are passed to ``beyond_the_paper`` (it trains its own runs)."""

BEYOND_DIR = "beyond"
"""Sub-folder of the report given to ``beyond_the_paper`` for its files."""

_MD_LINK = re.compile(r"(!?\[)([^\]]*)(\]\()([^)\s]+)(\))")


def prefix_links(md: str, prefix: str) -> str:
    """Prefix every relative markdown image/link target in ``md`` with ``prefix/``.

    A link whose text is its own target in backquotes (``[`robustness/`](robustness/)``)
    names the path: its text is prefixed too, so the words say where the file is.

    Examples
    --------
    >>> prefix_links("see [`maps/`](maps/) and ![a](a.png)", "beyond")
    'see [`beyond/maps/`](beyond/maps/) and ![a](beyond/a.png)'
    """
    def fix(m: re.Match) -> str:
        opening, text, middle, target, closing = m.groups()
        if re.match(r"^[a-z][a-z0-9+.-]*:", target, re.I) or target.startswith(("/", "#")):
            return m.group(0)
        if text == f"`{target}`":
            text = f"`{prefix}/{target}`"
        return f"{opening}{text}{middle}{prefix}/{target}{closing}"
    return _MD_LINK.sub(fix, md)


PAPER_TOTALS = {"R1": "R1_total_reward", "R2": "R2_final_reward", "R3": "R3_final_reward"}
"""Keys of :data:`cartpos.report.claims.PAPER` holding each run's published total reward."""


def baselines_section(context: dict) -> str:
    """The "Baselines" section: optima per integrator and every agent's gap to them."""
    study: PaperStudy = context["study"]
    voltages, steps = context["voltages"], context["steps"]
    lines = ["## Baselines: the best achievable under each integrator", "",
             "The optimum of the paper's own task and voltage set, computed exactly by "
             "`cartpos.control.optimal`: the fewest steps after which the cart can stay within "
             f"r ± {DEFAULT_BAND:g} to the end, and the best total reward of each reward "
             f"function over {steps} steps. Each agent's gap is its validation rollout's value "
             "minus the optimum, per seed (median [95% bootstrap interval]); \"above "
             "optimum\" counts seeds that beat it (a sanity check: it must be 0). The paper's "
             "own agents' totals are shown beside ours.", ""]
    lines += ["| " + " | ".join(_GAP_HEADER) + " |", "|" + "---|" * len(_GAP_HEADER)]
    times: dict[str, dict] = {}
    progress = context.get("progress") or (lambda fraction, what=None: None)
    n_rows = 3 * len(study.settings.integrators)
    for i, integ in enumerate(study.settings.integrators):
        for j, run in enumerate(("R1", "R2", "R3")):
            progress((3 * i + j) / n_rows, f"{integ} {run}")
            line, opt = _gap_row(study, integ, j, run, voltages, steps)
            lines.append(line)
            if run == "R1" and opt is not None:
                times[integ] = opt
    if times:
        lines += _min_time_table(times)
    lines += _controllers_table(study, steps)
    return "\n".join(lines) + "\n"


_GAP_HEADER = ["integrator", "run", "dt (s)", "fewest steps to r ± 1",
               "agents: steps to r ± 1 (share that get there)", "gap (steps)",
               "best total reward", "paper's agent", "our agents", "gap (reward)",
               "above optimum"]
"""The columns of the Baselines section's first table: each agent's gap to the optimum."""


def _gap_row(study: PaperStudy, integ: str, j: int, run: str, voltages, steps: int
             ) -> tuple[str, dict | None]:
    """The row of run ``run`` (the ``j``-th) under ``integ``, and its optimum.

    The optimum is ``None`` when its provider failed (the row then says so).
    """
    from cartpos.control.optimal import optimum_summary
    from cartpos.report.claims import paper

    g = study.group(integ, run)
    params = CartParams(dt=PAPER_RUNS[run]["dt"])
    try:
        opt = optimum_summary(params, integ, voltages, steps)
    except Exception as exc:  # a provider error must not lose the whole report
        return (f"| {integ} | {run} | {params.dt:g} | error: "
                f"{type(exc).__name__}: {exc} |" + " |" * (len(_GAP_HEADER) - 4)), None
    opt = opt if isinstance(opt, dict) else {}
    tmin = (opt.get("min_time_steps") or {}).get(f"{DEFAULT_BAND:g}")
    best = (opt.get("best_total_reward") or {}).get(g.config.reward)
    p = g.per_seed
    reached = p["settle_step"] < steps
    settle = np.where(reached, p["settle_step"], np.nan)
    nan = np.full(settle.size, np.nan)
    gap_t = settle - tmin if tmin is not None else nan
    gap_r = (best - p["total_reward"]) if best is not None else nan
    above = int(np.sum(p["total_reward"] > best + 1e-9)) if best is not None else None
    return (f"| {integ} | {run} | {params.dt:g} | {fmt(tmin)} | "
            f"{med_ci_values(settle, 3000 + j)} ({np.mean(reached):.0%}) | "
            f"{med_ci_values(gap_t, 3010 + j)} | {fmt(best)} | "
            f"{fmt(paper(PAPER_TOTALS[run]))} | "
            f"{med_ci_values(p['total_reward'], 3020 + j)} | "
            f"{med_ci_values(gap_r, 3030 + j)} | "
            f"{fmt(above)} |"), opt


def _min_time_table(times: dict[str, dict]) -> list[str]:
    """The fewest steps to r ± 0.1, r ± 1 and rest under each integrator, and what is proven."""
    lines = ["", "The fewest steps after which the cart can stay within r ± 0.1 m, within "
             "r ± 1 m, or rest exactly at r (v = 0), at dt 0.2 s (`cartpos optimal "
             "--integrator I`); \"proven\" says whether a method proved each number "
             "(the tests check the methods against an exhaustive search in exact "
             "arithmetic):", "",
             "| integrator | within r ± 0.1 m | within r ± 1 m | at rest at r | proven |",
             "|---|---|---|---|---|"]
    for integ, opt in times.items():
        steps_ = opt.get("min_time_steps") or {}
        proven = opt.get("proven") or {}
        keys = [k for k in proven if k.startswith("min_time_")]
        flag = "all" if keys and all(proven[k] for k in keys) else \
            ", ".join(k.removeprefix("min_time_") for k in keys if proven[k]) or "none"
        cells = [fmt(steps_.get(k)) if steps_.get(k) is not None else
                 "impossible" if proven.get(f"min_time_{k}") else "none found"
                 for k in ("0.1", "1", "rest")]
        lines.append(f"| {integ} | {' | '.join(cells)} | {flag} |")
    return lines


def _controllers_table(study: PaperStudy, steps: int) -> list[str]:
    """The classical controllers under each integrator, and the R3 agents beside the best."""
    from cartpos.control.optimal import baseline_rollouts

    lines = ["", "Classical controllers on the paper's cart (dt 0.2 s), each under the "
             f"integrator it runs on; settle step = first step from which the cart stays "
             f"within r ± {DEFAULT_BAND:g} (our count):", "",
             "| integrator | controller | settle step | steady start | width (m) | "
             "peak acceleration (m/s²) |", "|---|---|---|---|---|---|"]
    verdicts = []
    for integ in study.settings.integrators:
        params = CartParams()
        try:
            ros = dict(baseline_rollouts(params, integ, steps))
        except Exception as exc:
            lines.append(f"| {integ} | error: {type(exc).__name__}: {exc} | | | | |")
            continue
        best_name, best_step = None, None
        for name, ro in ros.items():
            m = rollout_metrics(ro, params.target, band=DEFAULT_BAND)
            s = m["settle_step"]
            if s is not None and (best_step is None or s < best_step):
                best_name, best_step = name, s
            lines.append(f"| {integ} | {name} | {fmt(s)} | "
                         f"{fmt(m['steady_start'])} | {fmt(m['steady_width'])} | "
                         f"{fmt(m['peak_acceleration'])} |")
        if best_name is not None:
            verdicts.append(_controller_verdict(study, integ, steps, best_name, best_step))
    if verdicts:
        lines += ["", "\"Q-learning outperforms the theoretical solutions\", re-examined "
                  "against the best classical controller under the same physics:", "",
                  *verdicts]
    return lines


def _controller_verdict(study: PaperStudy, integ: str, steps: int, best_name: str,
                        best_step: int) -> str:
    """One line: the fastest controller under ``integ`` against the R3 agents' median."""
    p3 = study.group(integ, "R3").per_seed
    reached = p3["settle_step"] < steps
    med = float(np.median(p3["settle_step"][reached])) if reached.any() else None
    if med is None:
        tail = "while no R3 agent gets there"
    elif med < best_step:
        tail = (f"while the R3 agents get there after {fmt(med)} (median of the "
                f"{np.mean(reached):.0%} that do): learning is faster")
    else:
        tail = (f"while the R3 agents need {fmt(med)} (median of the "
                f"{np.mean(reached):.0%} that get there): the controller is at "
                "least as fast")
    return (f"- Under `{integ}` the fastest classical controller "
            f"(`{best_name}`) stays within r ± {DEFAULT_BAND:g} from step "
            f"{best_step}, {tail}.")


def beyond_section(context: dict) -> str | None:
    """The "Beyond the paper" section (:func:`cartpos.report.beyond.beyond_the_paper`).

    None if it gave no markdown. Its runs are kept in stores in ``context["store_dir"]``.
    """
    from cartpos.report.beyond import beyond_the_paper

    out = Path(context["out_dir"]) / BEYOND_DIR
    seeds = min(int(context["seeds"]), BEYOND_MAX_SEEDS)
    res = beyond_the_paper(out, seeds, context["integrators"], context["quick"],
                           deep=bool(context.get("deep", False)),
                           store_dir=context.get("store_dir"), progress=context.get("progress"))
    md = res.get("markdown") if isinstance(res, dict) else None
    if not md:
        return None
    md = prefix_links(md.strip(), BEYOND_DIR)
    if not md.startswith("#"):
        md = "## Beyond the paper\n\n" + md
    return md + "\n"


EXTRA_SECTIONS = {"baselines": baselines_section, "beyond": beyond_section}
"""Section name -> hook, in the order the report places them."""
