"""Robustness maps: a fixed policy rolled on carts whose constants are slightly off.

The paper trains its R3 agent with ``alpha = -1`` and shows one trajectory on a cart with
``alpha = -1.01`` (its last figure). A robustness map generalises that figure: the policy,
designed or trained on the nominal cart, is rolled on every cart of a grid of
``(alpha, beta)`` values around the nominal ones, and each cell records the paper's criteria
(:func:`cartpos.analysis.metrics.rollout_metrics`): the settle step within ``+-band`` of ``r``, the
steady-state width and the distance from ``r`` of the steady-state motion. One number
summarises a map: the share of the grid on which the policy still settles within the band.

Maps are plain ``dict`` s of NumPy arrays indexed ``[i, j]`` = ``(alphas[i], betas[j])``;
undefined values (never settles, no exact steady cycle, cart left the track) are NaN.

A designed controller is mapped by :func:`robustness_map`. Trained tabular agents are the
study file ``studies/robustness.toml`` (:func:`robustness_study`): its grid of carts is the
runs' ``[measure] eval_grid``, so the study runner rolls every greedy policy on every cart as
it trains (resumable, local or on Ray) and :func:`stored_map` reads each run's map from the
store, equal to :func:`robustness_map` of its policy.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from cartpos.analysis import criteria as _criteria
from cartpos.analysis.metrics import rollout_metrics, trajectory_metrics
from cartpos.core.dynamics import CartParams
from cartpos.errors import ParameterError, UnstableStepError
from cartpos.infra.io import write_bytes
from cartpos.learn.single_run import engine_word
from cartpos.learn.trajectory import Policy, rollout
from cartpos.report.figstyle import (
    HEATMAP_TOL_M,
    cell_edges,
    colour_range,
    outline_cell,
    png_bytes,
    quantise,
)
from cartpos.study.spec import Study, read_toml, resolve_path, study_from_dict

if TYPE_CHECKING:
    from matplotlib.figure import Figure

MAP_METRICS: tuple[str, ...] = ("settle_step", "steady_width", "distance_to_target")
"""The per-cell criteria that :func:`plot_robustness` draws by default."""

_UNITS = {m: _criteria.BY_METRIC[m].unit for m in
          ("settle_step", "steady_width", "distance_to_target", "steady_start", "total_reward",
           "final_distance")}
"""Units of the map metrics, from the criteria registry (:mod:`cartpos.analysis.criteria`)."""


def axis_around(value: float, rel: float = 0.1, n: int = 21) -> np.ndarray:
    """``n`` evenly spaced values over ``value * (1 -+ rel)``, holding ``value`` exactly.

    Values are rounded to 12 decimals so that grids read cleanly (``-1.01``, not
    ``-1.0100000000000002``), and the centre entry (``n`` odd) is ``value`` itself.

    Examples
    --------
    >>> axis_around(-1.0, 0.1, 5).tolist()
    [-1.1, -1.05, -1.0, -0.95, -0.9]
    """
    if int(n) != n or n < 1:
        raise ParameterError(f"grid size n must be a positive integer, got {n!r}")
    if not (np.isfinite(rel) and rel >= 0):
        raise ParameterError(f"rel must be a finite number >= 0, got {rel!r}")
    lo, hi = sorted((value * (1 - rel), value * (1 + rel)))
    axis = np.round(np.linspace(lo, hi, int(n)), 12) + 0.0
    if n % 2 == 1:
        axis[n // 2] = value
    return axis


def default_axes(base: CartParams, n: int = 21, rel: float = 0.1) -> tuple[np.ndarray, ...]:
    """``(alphas, betas)``: ``n`` values each within ``+-rel`` (10 %) of the nominal cart.

    For the paper's cart: alpha in [-1.1, -0.9] 1/s and beta in [9, 11] m/(s^2 V), steps of
    0.01 and 0.1 with ``n = 21``, so the paper's ``alpha = -1.01`` is a grid line.
    """
    return axis_around(base.alpha, rel, n), axis_around(base.beta, rel, n)


def robustness_map(
    policy_factory: Callable[[], Policy],
    base_params: CartParams,
    integrator: str,
    alphas: Sequence[float],
    betas: Sequence[float],
    steps: int = 50,
    *,
    band: float = 1.0,
    reward=None,
) -> dict[str, np.ndarray | float]:
    """Roll a fixed policy on every ``(alpha, beta)`` cart of a grid.

    Parameters
    ----------
    policy_factory : callable
        ``policy_factory() -> policy`` with ``policy(x, v, k) -> V``; called once per cell
        so that a stateful policy starts fresh. The policy is *not* told the cell's cart:
        it is the nominal design (or trained table/network) meeting a mis-measured cart.
    base_params : CartParams
        The nominal cart; every cell replaces only ``alpha`` and ``beta``.
    integrator : str
        One of :data:`cartpos.core.dynamics.INTEGRATORS`.
    alphas, betas : sequence of float
        Grid axes, in 1/s and m/(s^2 V).
    steps : int
        Horizon of each rollout (the paper's 50).
    band : float
        Settling band half-width, in m.
    reward : callable or str, optional
        Reward to report each cell's ``total_reward`` with (NaN if omitted).

    Returns
    -------
    dict
        ``alphas``, ``betas`` (the axes); arrays of shape ``(len(alphas), len(betas))``:
        ``settle_step``, ``steady_start``, ``steady_width``, ``distance_to_target``,
        ``total_reward``, ``final_distance`` (``|x_end - r|``, m) as float with NaN for
        undefined, ``settles``, ``terminated``, ``unstable`` (integrator unstable on that
        cart; the other entries are NaN) as bool; and ``share_settled``, the fraction of
        cells that settle within the band (a float in [0, 1]).
    """
    alphas = np.asarray(alphas, dtype=np.float64).ravel()
    betas = np.asarray(betas, dtype=np.float64).ravel()
    if alphas.size == 0 or betas.size == 0:
        raise ParameterError("robustness_map needs at least one alpha and one beta")
    shape = (alphas.size, betas.size)
    out: dict[str, np.ndarray | float] = {"alphas": alphas, "betas": betas}
    floats = ("settle_step", "steady_start", "steady_width", "distance_to_target",
              "total_reward", "final_distance")
    for name in floats:
        out[name] = np.full(shape, np.nan)
    for name in ("settles", "terminated", "unstable"):
        out[name] = np.zeros(shape, dtype=bool)
    for i, a in enumerate(alphas):
        for j, b in enumerate(betas):
            try:
                params = base_params.replace(alpha=float(a), beta=float(b))
                ro = rollout(policy_factory(), params, integrator, steps, reward=reward)
            except UnstableStepError:
                out["unstable"][i, j] = True
                continue
            m = rollout_metrics(ro, params.target, band=band)
            for name in floats[:4]:
                if m[name] is not None:
                    out[name][i, j] = m[name]
            if reward is not None:
                out["total_reward"][i, j] = m["total_reward"]
            out["final_distance"][i, j] = _criteria.final_distance(ro.positions, params.target)
            out["settles"][i, j] = m["settle_step"] is not None
            out["terminated"][i, j] = bool(ro.terminated)
    out["share_settled"] = float(np.mean(out["settles"]))
    return out


def nominal_index(maps: dict, base_params: CartParams) -> tuple[int, int] | None:
    """Grid index of the nominal cart, or ``None`` if it is not a grid point."""
    ia = np.flatnonzero(maps["alphas"] == base_params.alpha)
    ib = np.flatnonzero(maps["betas"] == base_params.beta)
    return (int(ia[0]), int(ib[0])) if ia.size and ib.size else None


def map_rows(maps: dict, agent: str, metrics: Sequence[str] = (*MAP_METRICS, "final_distance")
             ) -> list[dict]:
    """The map in long form: one row ``{agent, alpha, beta, settles, <metrics>}`` per cell."""
    rows = []
    for i, a in enumerate(maps["alphas"]):
        for j, b in enumerate(maps["betas"]):
            row = {"agent": agent, "alpha": float(a), "beta": float(b),
                   "settles": bool(maps["settles"][i, j]),
                   "terminated": bool(maps["terminated"][i, j])}
            for name in metrics:
                value = float(maps[name][i, j])
                row[name] = value if np.isfinite(value) else None
            rows.append(row)
    return rows


METRIC_WORDS: dict[str, str] = {m: _criteria.BY_METRIC[m].label for m in _UNITS}
"""What each per-cell map holds, in words (for titles and colour bars)."""


def metric_label(metric: str) -> str:
    """``"<words> (<unit>)"`` for a map's colour bar, e.g. ``"width of ... (m)"``."""
    words = METRIC_WORDS.get(metric, metric.replace("_", " "))
    unit = _UNITS.get(metric, "")
    return f"{words} ({unit})" if unit else words


def robustness_figure(
    maps: dict,
    metric: str = "settle_step",
    *,
    title: str | None = None,
    nominal: tuple[float, float] | None = None,
    tol: float = HEATMAP_TOL_M,
) -> Figure:
    """Draw one map as a heatmap (a matplotlib figure; nothing is written).

    Alpha runs up the y axis, beta along x. Cells where the metric is undefined (the cart
    never settles, has no exact steady cycle, or left the track) are drawn grey.
    ``nominal = (alpha, beta)`` outlines the training cart's cell. Maps in metres
    are rounded to multiples of ``tol`` (m) first (:func:`cartpos.report.figstyle.quantise`), so
    that floating-point noise of about ``1e-9`` m is drawn as the 0 m it is; the colour bar
    says so. The colour scale spans the defined cells
    (:func:`cartpos.report.figstyle.colour_range`).
    """
    if metric not in maps or np.ndim(maps[metric]) != 2:
        raise ParameterError(f"no map named {metric!r}; have "
                             f"{', '.join(k for k in maps if np.ndim(maps[k]) == 2)}")
    from matplotlib.figure import Figure
    from matplotlib.ticker import MaxNLocator

    z = np.asarray(maps[metric], dtype=float)
    unit = _UNITS.get(metric, "")
    label = metric_label(metric)
    if unit == "m":
        z = quantise(z, tol)
        label = f"{label}, to the nearest {tol:g} m"
    alphas, betas = maps["alphas"], maps["betas"]
    fig = Figure(figsize=(8.0, 6.0), layout="constrained")
    ax = fig.add_subplot(1, 1, 1)
    ax.set_facecolor("#d9d9d9")
    lo, hi = colour_range(z)
    mesh = ax.pcolormesh(cell_edges(betas), cell_edges(alphas), np.ma.masked_invalid(z),
                         cmap="viridis", shading="flat", vmin=lo, vmax=hi)
    finite = z[np.isfinite(z)]
    if finite.size:
        bar = fig.colorbar(mesh, ax=ax, label=label)
        if unit == "time steps":
            bar.ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    if nominal is not None:
        outline_cell(ax, betas, alphas, nominal[1], nominal[0])
    ax.set_xlabel("beta (m s$^{-2}$ V$^{-1}$)")
    ax.set_ylabel("alpha (s$^{-1}$)")
    lines = [title or METRIC_WORDS.get(metric, metric)]
    share = maps.get("share_settled")
    if share is not None:
        lines.append(f"settles within the band on {100 * float(share):.1f}% of the grid")
    if finite.size and np.all(finite == finite[0]):
        lines.append(f"every defined cell: {finite[0]:g} {unit}".rstrip())
    elif not finite.size:
        lines.append("defined on no cell (grey)")
    ax.set_title("\n".join(lines), fontsize=10)
    return fig


def render_robustness(
    maps: dict,
    metric: str = "settle_step",
    *,
    title: str | None = None,
    nominal: tuple[float, float] | None = None,
) -> bytes:
    """Render one map as a PNG heatmap (see :func:`robustness_figure`) and return its bytes."""
    return png_bytes(robustness_figure(maps, metric, title=title, nominal=nominal),
                     palette=False)


def plot_robustness(
    maps: dict,
    path: Path,
    metric: str = "settle_step",
    *,
    title: str | None = None,
    nominal: tuple[float, float] | None = None,
) -> Path:
    """Render a map (see :func:`render_robustness`) and write it atomically to ``path``."""
    data = render_robustness(maps, metric, title=title, nominal=nominal)
    return write_bytes(Path(path), data)


# ---------------------------------------------------------------------- trained agents' maps
ROBUSTNESS_STUDY = "robustness"
"""The shipped study file (``studies/robustness.toml``): R3 agents mapped on a grid of carts."""


def robustness_study(seeds: int = 3, integrator: str = "paper-code", n: int = 21,
                     rel: float = 0.1, base: dict | None = None) -> Study:
    """The study file ``robustness`` with these seeds, integrator and grid.

    Its runs are the R3 agents of seeds ``0 .. seeds - 1``; each one's greedy policy is rolled
    on every cart of the ``n x n`` grid :func:`default_axes` ``(cart, n, rel)`` around the
    nominal cart (the study's ``[measure] eval_grid``, alpha-major), so the map of a run is
    read from its stored eval rollouts (:func:`stored_map`). ``base`` holds further
    ``[base]`` fields (for example a smaller protocol for tests).
    """
    if isinstance(seeds, bool) or int(seeds) != seeds or seeds < 1:
        raise ParameterError(f"seeds must be a positive integer, got {seeds!r}")
    path = resolve_path(ROBUSTNESS_STUDY)
    data = read_toml(path)
    data["seeds"] = f"0:{int(seeds)}"
    data["base"] = {**data.get("base", {}), "integrator": integrator, **(base or {})}
    measure = data.setdefault("measure", {})
    measure.pop("eval_grid", None)
    cart = study_from_dict(data, str(path)).cells[0].config.cart
    alphas, betas = default_axes(cart, n=n, rel=rel)
    measure["eval_grid"] = {"alphas": alphas.tolist(), "betas": betas.tolist()}
    return study_from_dict(data, str(path))


def grid_axes(study: Study) -> tuple[np.ndarray, np.ndarray]:
    """``(alphas, betas)`` of a study whose eval carts are one alpha-major grid."""
    carts = np.asarray(study.eval_carts, dtype=float).reshape(-1, 2)
    alphas = np.asarray(list(dict.fromkeys(carts[:, 0].tolist())))
    betas = np.asarray(list(dict.fromkeys(carts[:, 1].tolist())))
    assert alphas.size * betas.size == carts.shape[0], "eval carts are not one grid"
    return alphas, betas


def stored_map(config, metrics: dict, eval_positions: np.ndarray, alphas: np.ndarray,
               betas: np.ndarray, *, band: float = 1.0) -> dict[str, np.ndarray | float]:
    """The robustness map of one stored run (the same dict as :func:`robustness_map`).

    ``eval_positions`` are the run's stored eval rollouts (``(n_eval, steps + 1)`` values,
    NaN padded) on the carts of ``alphas x betas``, alpha-major; ``metrics`` its stored
    metrics (``eval{j}_terminated``, ``eval{j}_total_reward``, and for deep runs
    ``eval{j}_unstable``). The runner rolls the greedy policy on each cart exactly as
    :func:`robustness_map` does, so the two maps agree. ``config`` gives ``target`` and
    ``dt`` (a tabular or a deep run's config).
    """
    shape = (alphas.size, betas.size)
    pos = np.asarray(eval_positions, dtype=float).reshape(alphas.size * betas.size, -1)
    out: dict[str, np.ndarray | float] = {"alphas": alphas, "betas": betas}
    for name in ("settle_step", "steady_start", "steady_width", "distance_to_target",
                 "total_reward", "final_distance"):
        out[name] = np.full(shape, np.nan)
    for name in ("settles", "terminated", "unstable"):
        out[name] = np.zeros(shape, dtype=bool)
    target = config.target
    for j in range(pos.shape[0]):
        i, k = divmod(j, betas.size)
        if metrics.get(f"eval{j}_unstable"):  # the integrator is unstable on this cart
            out["unstable"][i, k] = True
            continue
        x = pos[j][~np.isnan(pos[j])]
        term = bool(metrics[f"eval{j}_terminated"])
        m = trajectory_metrics(x, target, config.dt, band=band, terminated=term)
        for name in ("settle_step", "steady_start", "steady_width", "distance_to_target"):
            if m[name] is not None:
                out[name][i, k] = m[name]
        out["total_reward"][i, k] = metrics[f"eval{j}_total_reward"]
        out["final_distance"][i, k] = _criteria.final_distance(x, target)
        out["settles"][i, k] = m["settle_step"] is not None
        out["terminated"][i, k] = term
    out["share_settled"] = float(np.mean(out["settles"]))
    return out


def trained_maps(seeds: int = 3, integrator: str = "paper-code", n: int = 21, *,
                 engine: str = "auto", base: dict | None = None,
                 store: Path | str | None = None, progress: bool = False
                 ) -> tuple[Study, dict[int, dict]]:
    """Train the study :func:`robustness_study` through the runner; the map of every seed.

    Parameters
    ----------
    seeds, integrator, n, base
        See :func:`robustness_study`.
    engine : {"auto", "compiled", "reference"}
        ``reference`` trains with the plain-Python loop (same bits).
    store : path, optional
        The study's SQLite store (created or resumed; default: a temporary one).
    progress : bool
        Show the runner's progress bar on stderr.

    Returns
    -------
    Study, dict
        The study, and ``seed -> map`` (:func:`stored_map`).
    """
    from cartpos.study.results import study_store
    from cartpos.study.runner import run_study

    study = robustness_study(seeds, integrator, n, base=base)
    alphas, betas = grid_axes(study)
    with study_store(store, "robust.sqlite") as path:
        results = run_study(study, path, progress=progress, say=lambda text: None,
                            engine=engine_word(engine))
        maps = {seed: stored_map(cell.config, m, pos, alphas, betas)
                for cell, seed, m, pos in results.runs(("metrics", "eval_positions"))}
    return study, maps
