"""The report's "Beyond the paper" section: finer voltages, robustness maps, deep agents.

:func:`beyond_the_paper` runs the three studies that answer the paper's open questions,
writes their tables (CSV) and figures (PNG) into one folder, and returns a JSON-ready
summary with a markdown rendering for the report writer (``cartpos reproduce``).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from cartpos.analysis.stats import N_BOOT_PERCENTILE
from cartpos.control import controllers as control
from cartpos.core.dynamics import CartParams
from cartpos.errors import ConfigError
from cartpos.infra.io import check_writable_dir, write_bytes, write_csv
from cartpos.learn.train_config import PAPER_RUNS
from cartpos.report.figstyle import DPI, MIN_WIDTH_PX, cell_edges, outline_cell, png_bytes
from cartpos.report.finer import FINER_STUDY, STEP_SIZES, finer_voltage_study, table_markdown
from cartpos.report.robustness import (
    MAP_METRICS,
    METRIC_WORDS,
    ROBUSTNESS_STUDY,
    grid_axes,
    map_rows,
    nominal_index,
    plot_robustness,
    robustness_map,
    stored_map,
    trained_maps,
)

if TYPE_CHECKING:
    from matplotlib.figure import Figure

DEEP_SETUPS: tuple[tuple[str, str, str, int], ...] = (
    ("dqn", "paper-code", "position", 5_000),
    ("dqn", "euler", "position-velocity", 20_000),
    ("ppo", "euler", "position-velocity", 50_000),
    ("sac", "euler", "position-velocity", 10_000),
    ("td3", "euler", "position-velocity", 10_000),
)
"""Deep runs of the section: (algo, integrator, observation, budget in env steps); each
algorithm's other defaults from :data:`cartpos.deep.ALGO_DEFAULTS`."""

DEEP_SEEDS = 10
"""Seeds per deep setup: every deep result of the report is a median over them, with a 95 %
bootstrap interval."""


def controller_factories(params: CartParams, integrator: str) -> dict[str, object]:
    """The classical controllers to map: the paper's P (kp 0.2, 0.1) and PD/LQR if present.

    PD and LQR come from :func:`cartpos.control.controllers.pd_default` / ``lqr_default`` (designed
    on the nominal cart and ``integrator``) when :mod:`cartpos.control.controllers` provides them.
    """
    out: dict[str, object] = {
        "P kp=0.2": lambda: control.PController(0.2, params.target),
        "P kp=0.1": lambda: control.PController(0.1, params.target),
    }
    for name, attr in (("PD", "pd_default"), ("LQR", "lqr_default")):
        design = getattr(control, attr, None)
        if design is None:
            continue
        ctrl = design(params, integrator)
        out[name] = lambda ctrl=ctrl: ctrl
    return out


ROBUSTNESS_DIR = "robustness"
"""Folder (in the section's own) of the per-metric heatmaps."""

ROBUSTNESS_CELLS = "robustness_cells.csv"
"""Every map cell of every agent, one row each (in the section's folder)."""


def path_link(rel: str) -> str:
    """A markdown link naming the file or folder ``rel`` it points to (relative to the section).

    The report that places the section in a sub-folder prefixes link and name alike
    (:func:`cartpos.report.extra_sections.prefix_links`), so the words give the real path.
    """
    return f"[`{rel}`]({rel})"


def _slug(text: str) -> str:
    return "".join(c if c.isalnum() else "-" for c in text.lower()).strip("-").replace(
        "--", "-")


def overview_figure(maps_by_agent: dict[str, dict], title: str,
                    nominal: tuple[float, float]) -> Figure:
    """The settle-step map of every agent side by side (grey: never settles), as a figure.

    All panels share one colour scale (0 to the largest settle step of any panel, in time
    steps) and the nominal cart's cell is outlined.
    """
    from matplotlib.figure import Figure
    from matplotlib.ticker import MaxNLocator

    names = list(maps_by_agent)
    ncol = min(4, len(names))
    nrow = -(-len(names) // ncol)
    width = max(2.6 * ncol + 1.2, MIN_WIDTH_PX / DPI)
    fig = Figure(figsize=(width, 2.5 * nrow + 0.5), layout="constrained")
    finite = [m["settle_step"][np.isfinite(m["settle_step"])] for m in maps_by_agent.values()]
    vmax = max([float(f.max()) for f in finite if f.size] or [1.0])
    mesh = None
    for k, name in enumerate(names):
        m = maps_by_agent[name]
        ax = fig.add_subplot(nrow, ncol, k + 1)
        ax.set_facecolor("#d9d9d9")
        ea, eb = cell_edges(m["alphas"]), cell_edges(m["betas"])
        extent = [eb[0], eb[-1], ea[0], ea[-1]]
        mesh = ax.imshow(np.ma.masked_invalid(m["settle_step"]), origin="lower",
                         aspect="auto", extent=extent, vmin=0, vmax=vmax, cmap="viridis",
                         interpolation="nearest")
        outline_cell(ax, m["betas"], m["alphas"], nominal[1], nominal[0])
        ax.set_title(f"{name}: settles on {100 * m['share_settled']:.1f}%", fontsize=8)
        ax.tick_params(labelsize=7)
        if k % ncol == 0:
            ax.set_ylabel("alpha (1/s)", fontsize=8)
        else:
            ax.tick_params(labelleft=False)
        if k + ncol >= len(names):  # no panel below this one
            ax.set_xlabel("beta (m/(s² V))", fontsize=8)
    if mesh is not None:
        bar = fig.colorbar(mesh, ax=fig.axes, shrink=0.8)
        bar.set_label("settle step (time steps); grey: never within ±1 m of r", fontsize=8)
        bar.ax.tick_params(labelsize=7)
        bar.ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    fig.suptitle(title, fontsize=10)
    return fig


def _overview_png(maps_by_agent: dict[str, dict], title: str,
                  nominal: tuple[float, float]) -> bytes:
    """:func:`overview_figure` as PNG bytes."""
    return png_bytes(overview_figure(maps_by_agent, title, nominal), palette=False)


DEEP_STUDY = "deep-agents"

STAGE_COSTS = {"finer voltages": 3.0, "robustness maps": 1.5, "deep agents": 2700.0,
               "figures": 14.0}
"""Seconds each part of :func:`beyond_the_paper` takes in the default run (30 seeds, 2 cores),
the weights of its ``progress`` fractions (``deep agents``: about 45 min with ``--deep``)."""
"""Name of the deep agents' seed study (and of its store in ``store_dir``)."""


def _deep_runs(seeds: int, grid: tuple[np.ndarray, np.ndarray], base: CartParams,
               setups: Sequence[tuple[str, str, str, int]], workers: int = 1,
               store: Path | str | None = None,
               bar: bool = False) -> tuple[list[dict], list[dict], dict]:
    """Train and map every deep setup on ``seeds`` seeds, through the study runner.

    The runs are a deep study (:func:`cartpos.study.deep_runs.deep_study`) whose eval carts are the
    robustness grid, trained into ``store`` (default: a temporary one) by ``workers``
    processes; a rerun trains only the runs the store lacks. ``base`` is the nominal cart of
    the grid (each run rolls on its own config's cart with the grid's alpha and beta).
    ``bar``: show the runner's progress bar (runs done, ETA) on stderr.

    Returns
    -------
    rows, summary, maps
        One row per run; one row per setup (medians and 95 % bootstrap intervals over the
        seeds); ``{(integrator, name): map}`` of every run, the name ending in its seed.
    """
    from cartpos.deep import DeepConfig
    from cartpos.deep.seed_summary import RESULT_KEYS
    from cartpos.study.deep_runs import deep_study
    from cartpos.study.results import study_store
    from cartpos.study.runner import LocalBackend, run_study

    configs = [DeepConfig.for_algo(algo, integrator=integ, observation=obs,
                                   total_timesteps=budget)
               for algo, integ, obs, budget in setups]
    study = deep_study(DEEP_STUDY, configs, range(int(seeds)),
                       [(a, b) for a in grid[0] for b in grid[1]])
    rows: list[dict] = []
    maps: dict[tuple[str, str], dict] = {}
    with study_store(store, "deep.sqlite") as path:
        results = run_study(study, path, backend=LocalBackend(max(1, int(workers))),
                            progress=bar)
        for cell, seed, m, pos in results.runs(("metrics", "eval_positions")):
            cfg = cell.run_config(seed)
            mp = stored_map(cfg, m, pos, *grid)
            row = {"agent": f"{cfg.algo.upper()} {cfg.observation}",
                   **{k: m[k] for k in RESULT_KEYS}, "train_s": m["train_s"],
                   "map_s": m["map_s"], "share_settled": mp["share_settled"]}
            rows.append(row)
            maps[(row["integrator"], f"{row['agent']} seed {row['seed']}")] = mp
    return rows, summarize_deep(rows), maps


def summarize_deep(rows: list[dict], n_boot: int = N_BOOT_PERCENTILE) -> list[dict]:
    """One row per deep setup: medians over seeds with 95 % bootstrap intervals.

    Keys of :func:`cartpos.deep.summarize_study`, plus ``agent`` and
    ``share_settled_median`` / ``share_settled_ci_low`` / ``share_settled_ci_high`` (the
    share of the robustness grid on which the policy settles).
    """
    from cartpos.analysis.stats import summarize
    from cartpos.deep import summarize_study

    out = []
    for s in summarize_study(rows, n_boot=n_boot):
        key = (s["algo"], s["integrator"], s["observation"])
        mine = [r for r in rows if (r["algo"], r["integrator"], r["observation"]) == key]
        grid = summarize([r["share_settled"] for r in mine], n_boot=n_boot)
        out.append({"agent": mine[0]["agent"], **s, "share_settled_median": grid["median"],
                    "share_settled_ci_low": grid["ci_low"],
                    "share_settled_ci_high": grid["ci_high"]})
    return out


def store_paths(store_dir: Path | str, quick: bool = False,
                grid_n: int | None = None) -> dict[str, Path]:
    """The stores :func:`beyond_the_paper` keeps in ``store_dir``, by study name.

    ``finer-voltages.sqlite``, ``robustness.sqlite`` and ``deep-agents.sqlite``; for a grid
    of another size than 21 (``quick``: 11) the last two are ``robustness-11x11.sqlite`` etc.,
    since a store holds one grid.
    """
    n_grid = (11 if quick else 21) if grid_n is None else int(grid_n)
    grid_name = "" if n_grid == 21 else f"-{n_grid}x{n_grid}"
    return {FINER_STUDY: Path(store_dir) / f"{FINER_STUDY}.sqlite",
            ROBUSTNESS_STUDY: Path(store_dir) / f"{ROBUSTNESS_STUDY}{grid_name}.sqlite",
            DEEP_STUDY: Path(store_dir) / f"{DEEP_STUDY}{grid_name}.sqlite"}


def beyond_the_paper(
    out_dir: Path,
    seeds: int,
    integrators: Sequence[str] = ("paper-code", "euler", "exact"),
    quick: bool = False,
    *,
    deep: bool | None = None,
    deep_seeds: int = DEEP_SEEDS,
    deep_setups: Sequence[tuple[str, str, str, int]] = DEEP_SETUPS,
    deep_workers: int | None = None,
    grid_n: int | None = None,
    engine: str = "auto",
    store_dir: Path | str | None = None,
    progress: Callable[..., None] | None = None,
) -> dict:
    """Run the finer-voltage study, the robustness maps and (optionally) the deep agents.

    The tabular runs are the study files ``finer-voltages`` and ``robustness``
    (:func:`cartpos.report.finer.finer_study`, :func:`cartpos.report.robustness.robustness_study`)
    and the deep runs a deep study (:func:`cartpos.study.deep_runs.deep_study`), all trained by the
    study runner into their stores in ``store_dir``, so a rerun trains only the runs the stores
    lack.

    Parameters
    ----------
    out_dir : Path
        Folder for ``finer_runs.csv``, ``finer_table.csv``, ``robustness_shares.csv``,
        ``robustness_cells.csv``, ``robustness/*.png`` (one heatmap per agent, integrator and
        metric), ``robustness_overview_<integrator>.png`` and, with deep agents,
        ``deep_runs.csv`` (one row per run) and ``deep_summary.csv`` (one row per setup).
        Created if missing.
    seeds : int
        Seeds per cell of the finer-voltage study; the robustness maps use the R3 agents of
        the first ``min(seeds, 3)`` seeds.
    integrators : sequence of str
        Integrators of the finer-voltage study and of the controllers' maps. The tabular R3
        agents are mapped on ``paper-code`` (the paper's dynamics), or on the first
        integrator if ``paper-code`` is not listed.
    quick : bool
        Small version (about 10 s): R3 only, the first integrator only, at most 3 seeds, an
        11 x 11 grid, one tabular agent, no deep agents.
    deep : bool, optional
        Train the deep agents of :data:`DEEP_SETUPS` (``deep_seeds`` seeds each) and map
        them; default: when the ``deep`` extra is installed and not ``quick``.
    deep_seeds : int
        Seeds per deep setup (default :data:`DEEP_SEEDS`, 10): the report gives each deep
        result as a median over them with a 95 % bootstrap interval.
    deep_setups : sequence of (algo, integrator, observation, budget)
        The deep runs (default :data:`DEEP_SETUPS`); those whose integrator is not in
        ``integrators`` are skipped.
    deep_workers : int, optional
        Processes the deep runs are spread over (default: the machine's cores); each trains
        on one torch thread, so the results do not depend on it.
    grid_n : int, optional
        Points per axis of the robustness grid (default 21; 11 when ``quick``).
    engine : {"auto", "compiled", "reference"}
        Tabular training engine (``reference``: the plain-Python loop, same bits).
    store_dir : path, optional
        Folder of the stores ``finer-voltages.sqlite``, ``robustness.sqlite`` and
        ``deep-agents.sqlite`` (``robustness-11x11.sqlite`` etc. for another grid size;
        created or resumed; default: temporary stores).
    progress : callable, optional
        ``progress(fraction, what)``, called as each part starts (fractions weighted by
        :data:`STAGE_COSTS`); with it the deep runs also show the runner's bar.

    Returns
    -------
    dict
        JSON-ready: ``finer`` (``table``: rows of medians and intervals, ``engine``,
        ``budget``, ``elapsed_s``), ``robustness`` (``shares``: one row per agent and
        integrator, ``grid``, ``figures`` relative to ``out_dir``, ``elapsed_s``), ``deep``
        (rows, or ``None``), ``files``, ``timings`` and ``markdown`` (the report section).
    """
    t_start = time.perf_counter()
    out = check_writable_dir(Path(out_dir))
    if int(seeds) != seeds or seeds < 1:
        raise ConfigError(f"seeds must be a positive integer, got {seeds!r}")
    integrators = tuple(integrators)
    if not integrators:
        raise ConfigError("beyond_the_paper needs at least one integrator")
    if deep is None:
        from cartpos.deep import deep_available

        deep = (not quick) and deep_available()
    deep = bool(deep) and not quick
    runs = ("R3",) if quick else tuple(PAPER_RUNS)
    f_integrators = integrators[:1] if quick else integrators
    f_seeds = min(int(seeds), 3) if quick else int(seeds)
    n_grid = (11 if quick else 21) if grid_n is None else int(grid_n)
    stage = _Stages(deep, progress)
    stores = {} if store_dir is None else store_paths(store_dir, quick, grid_n)

    stage.starting("finer voltages")
    finer = finer_voltage_study(STEP_SIZES, f_seeds, f_integrators, runs, engine=engine,
                                store=stores.get(FINER_STUDY))
    write_csv(out / "finer_runs.csv", pd.DataFrame(finer["rows"]))
    write_csv(out / "finer_table.csv", pd.DataFrame(finer["table"]))
    files = ["finer_runs.csv", "finer_table.csv"]

    stage.starting("robustness maps")
    t_rob = time.perf_counter()
    agent_integ = "paper-code" if "paper-code" in integrators else integrators[0]
    n_agents = 1 if quick else min(int(seeds), 3)
    rob_study, tab = trained_maps(n_agents, agent_integ, n_grid, engine=engine,
                                  store=stores.get(ROBUSTNESS_STUDY))
    base = rob_study.cells[0].config
    grid = grid_axes(rob_study)
    maps = _controller_maps(tab, agent_integ, (agent_integ,) if quick else integrators,
                            base, grid)
    rob_s = time.perf_counter() - t_rob

    deep_rows = deep_summary = None
    deep_maps: dict[tuple[str, str], dict] = {}
    t_deep = time.perf_counter()
    if deep:
        stage.starting("deep agents")
        deep_rows, deep_summary, deep_maps = _deep_part(
            out, deep_seeds, grid, base.cart, tuple(s for s in deep_setups if s[1] in integrators),
            deep_workers, stores.get(DEEP_STUDY), progress is not None)
        files += ["deep_runs.csv", "deep_summary.csv"]
    deep_s = time.perf_counter() - t_deep

    stage.starting("figures")
    t_fig = time.perf_counter()
    shares, cells = _map_rows(maps, deep_maps, base.cart)
    # figures: every tabular agent and controller, and seed 0 of each deep setup
    maps = {**maps, **{(r["integrator"], f"{r['agent']} seed 0"):
                       deep_maps[(r["integrator"], f"{r['agent']} seed 0")]
                       for r in (deep_rows or []) if r["seed"] == 0}}
    figures, overview = _map_figures(out, maps, base.cart, stage)
    write_csv(out / "robustness_shares.csv", pd.DataFrame(shares))
    write_csv(out / ROBUSTNESS_CELLS, pd.DataFrame(cells))
    files += ["robustness_shares.csv", ROBUSTNESS_CELLS, *overview.values(),
              *figures.values()]
    fig_s = time.perf_counter() - t_fig

    grid_info = {"alphas": grid[0].tolist(), "betas": grid[1].tolist(), "n": n_grid,
                 "steps": base.steps, "band_m": 1.0}
    result = {
        "quick": bool(quick),
        "finer": {"table": finer["table"], "engine": finer["engine"],
                  "budget": finer["budget"], "n_runs": finer["n_runs"],
                  "seeds": f_seeds, "runs": list(runs), "integrators": list(f_integrators),
                  "elapsed_s": finer["elapsed_s"]},
        "robustness": {"shares": shares, "grid": grid_info, "figures": figures,
                       "overview": overview, "agent_integrator": agent_integ,
                       "elapsed_s": rob_s},
        "deep": None if deep_rows is None else {
            "rows": deep_rows, "summary": deep_summary, "seeds": int(deep_seeds),
            "elapsed_s": deep_s, "setups": [list(s) for s in deep_setups]},
        "files": files,
        "timings": {"finer_s": finer["elapsed_s"], "robustness_s": rob_s, "deep_s": deep_s,
                    "figures_s": fig_s, "total_s": time.perf_counter() - t_start},
    }
    result["markdown"] = beyond_markdown(result)
    return result


class _Stages:
    """The progress of :func:`beyond_the_paper`'s parts, weighted by :data:`STAGE_COSTS`."""

    def __init__(self, deep: bool, progress: Callable[..., None] | None) -> None:
        self.parts = {k: (0.0 if k == "deep agents" and not deep else v)
                      for k, v in STAGE_COSTS.items()}
        self.done = 0.0
        self.progress = progress

    def starting(self, part: str, share: float | None = None) -> None:
        """Say ``part`` starts, or (``share``) that this much of it, just started, is done."""
        if share is None:
            at = self.done
            self.done += self.parts[part]
        else:
            at = self.done - self.parts[part] + share * self.parts[part]
        if self.progress is not None:
            self.progress(at / sum(self.parts.values()), part)


def _controller_maps(tab: dict, agent_integ: str, map_integrators: Sequence[str], base,
                     grid) -> dict[tuple[str, str], dict]:
    """The tabular agents' maps (under ``agent_integ``) and every controller's.

    Keyed by ``(integrator, agent)``: the agents first, then each integrator's controllers.
    """
    cart = base.cart
    maps: dict[tuple[str, str], dict] = {
        (agent_integ, f"R3 tabular seed {seed}"): mp for seed, mp in tab.items()}
    for integ in map_integrators:
        for name, factory in controller_factories(cart, integ).items():
            maps[(integ, name)] = robustness_map(factory, cart, integ, *grid,
                                                 steps=base.steps, reward=base.reward)
    return maps


def _deep_part(out: Path, deep_seeds: int, grid, cart, setups: tuple, deep_workers: int | None,
               store: Path | None, bar: bool) -> tuple[list, list, dict]:
    """Train and map the deep agents; write ``deep_runs.csv`` and ``deep_summary.csv``."""
    import os

    workers = (os.cpu_count() or 1) if deep_workers is None else int(deep_workers)
    deep_rows, deep_summary, deep_maps = _deep_runs(deep_seeds, grid, cart, setups, workers,
                                                    store, bar=bar)
    write_csv(out / "deep_runs.csv", pd.DataFrame(deep_rows))
    write_csv(out / "deep_summary.csv", pd.DataFrame(deep_summary))
    return deep_rows, deep_summary, deep_maps


def _map_rows(maps: dict, deep_maps: dict, cart) -> tuple[list[dict], list[dict]]:
    """The shares (one row per tabular agent and controller) and every map's cells."""
    shares, cells = [], []
    for (integ, name), mp in maps.items():  # deep agents: over seeds, in deep_summary
        at = nominal_index(mp, cart)
        shares.append({"agent": name, "integrator": integ,
                       "share_settled": mp["share_settled"],
                       "settles_at_nominal": None if at is None else bool(mp["settles"][at])})
    for (integ, name), mp in {**maps, **deep_maps}.items():
        cells += [{"integrator": integ, **r} for r in map_rows(mp, name)]
    return shares, cells


def _map_figures(out: Path, maps: dict, cart, stage: _Stages) -> tuple[dict, dict]:
    """Every map's heatmaps and one overview per integrator; their paths below ``out``."""
    nominal = (cart.alpha, cart.beta)
    figures = {}
    (out / "robustness").mkdir(exist_ok=True)
    overview_integs = list(dict.fromkeys(i for i, _ in maps))
    n_figs = len(maps) + len(overview_integs)
    for k, ((integ, name), mp) in enumerate(maps.items()):
        stage.starting("figures", k / n_figs)
        for metric in MAP_METRICS:
            rel = f"{ROBUSTNESS_DIR}/{_slug(integ)}_{_slug(name)}_{metric}.png"
            plot_robustness(mp, out / rel, metric,
                            title=f"{name} ({integ}): {METRIC_WORDS[metric]}",
                            nominal=nominal)
            figures[f"{integ}/{name}/{metric}"] = rel
    overview = {}
    for k, integ in enumerate(overview_integs):
        stage.starting("figures", (len(maps) + k) / n_figs)
        by_agent = {n: m for (i, n), m in maps.items() if i == integ}
        rel = f"robustness_overview_{_slug(integ)}.png"
        write_bytes(out / rel, _overview_png(
            by_agent, f"Settle step within ±1 m of r on a grid of carts ({integ})", nominal))
        overview[integ] = rel
    return figures, overview


def _yes(v) -> str:
    return "–" if v is None else ("yes" if v else "no")


def _num(v, digits: int = 3) -> str:
    if v is None or (isinstance(v, float) and not np.isfinite(v)):
        return "–"
    return f"{v:.{digits}g}"


def _num_ci(row: dict, center: str, key: str) -> str:
    return (f"{_num(row[center])} [{_num(row[f'{key}_ci_low'])}, "
            f"{_num(row[f'{key}_ci_high'])}]")


def _pct_ci(row: dict, center: str, key: str) -> str:
    pct = {k: 100 * row[k] for k in (center, f"{key}_ci_low", f"{key}_ci_high")}
    return f"{_num_ci(pct, center, key)} %"


def beyond_markdown(result: dict) -> str:
    """The "Beyond the paper" report section (markdown) of a :func:`beyond_the_paper` result."""
    f, r, d = result["finer"], result["robustness"], result["deep"]
    g = r["grid"]
    lines = [
        "## Beyond the paper",
        "",
        "### Finer voltages",
        "",
        f"Tabular Q-learning with the paper's protocol ({f['budget']['samples']} samples x "
        f"{f['budget']['rounds']} rounds x at most {f['budget']['steps']} steps) and voltage "
        f"steps of 1, 0.5 and 0.1 V over ±5 V (11, 21, 101 actions), {f['seeds']} seeds per "
        f"cell ({f['n_runs']} runs, {f['elapsed_s']:.1f} s with the {f['engine']} engine). "
        "Each criterion of the greedy rollout: median over seeds [95 % bootstrap interval] "
        "(seeds on which it is defined, i.e. that reach an exact steady cycle / all seeds); "
        "'settles': seeds whose greedy rollout ends within ±1 m of r.",
        "",
        table_markdown(f["table"]),
        "",
        "### Robustness maps",
        "",
        f"Each agent or controller, trained or designed on the nominal cart (alpha = -1, "
        f"beta = 10), is rolled for {g['steps']} steps on every cart of a {g['n']} x {g['n']} "
        f"grid, alpha in [{g['alphas'][0]:g}, {g['alphas'][-1]:g}] 1/s and beta in "
        f"[{g['betas'][0]:g}, {g['betas'][-1]:g}] m/(s² V)"
        + ("; the paper's alpha = -1.01 figure is one cell of it" if -1.01 in g["alphas"]
           else "")
        + ". The share is the fraction of the grid on which the rollout ends within ±1 m of "
        "r and stays there from its settle step on.",
        "",
        "| agent | integrator | share of grid that settles | settles at nominal |",
        "|---|---|---|---|",
    ]
    for s in r["shares"]:
        lines.append(f"| {s['agent']} | {s['integrator']} | {100 * s['share_settled']:.1f}% | "
                     f"{_yes(s['settles_at_nominal'])} |")
    lines.append("")
    for integ, rel in r["overview"].items():
        lines += [f"![settle-step maps, {integ}]({rel})", ""]
    lines += ["Per-metric heatmaps (settle step, steady width, distance to r) for every agent "
              f"are in {path_link(ROBUSTNESS_DIR + '/')}; every cell is in "
              f"{path_link(ROBUSTNESS_CELLS)}.", ""]
    if d is not None:
        lines += [
            "### Deep agents",
            "",
            "stable-baselines3 on the Gymnasium environment (`pip install 'cartpos[deep]'`, "
            "CPU torch, one thread per run), trained on the native vector env (PPO on 8 carts "
            "at once, the others on one), same cart, sparse reward (R3), horizon 50, greedy "
            f"(deterministic) policy scored with the same metrics. Each cell: median over "
            f"{d['seeds']} seeds [95 % bootstrap interval]; 'settles': share of seeds whose "
            "greedy rollout ends, and stays, within ±1 m of r; 'grid': share of the "
            "robustness grid above on which the policy settles. The maps in the figures are "
            "those of seed 0.",
            "",
            "| agent | integrator | steps trained | seeds | settles | total reward | "
            "final distance to r (m) | grid that settles | train time (s) |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for row in d["summary"]:
            lines.append(
                f"| {row['agent']} | {row['integrator']} | {row['trained_steps']} | "
                f"{row['seeds']} | {_pct_ci(row, 'settled_share', 'settled_share')} | "
                f"{_num_ci(row, 'total_reward_median', 'total_reward')} | "
                f"{_num_ci(row, 'final_distance_median', 'final_distance')} | "
                f"{_pct_ci(row, 'share_settled_median', 'share_settled')} | "
                f"{row['elapsed_s_median']:.1f} |")
        lines.append("")
    t = result["timings"]
    deep = f", deep agents {t['deep_s']:.1f} s" if result.get("deep") else ""
    lines.append(f"Wall time: finer voltages {t['finer_s']:.1f} s, robustness maps "
                 f"{t['robustness_s']:.1f} s{deep}, figures {t['figures_s']:.1f} s; "
                 f"{t['total_s']:.1f} s in all.")
    return "\n".join(lines) + "\n"
