"""The paper's figures, redrawn from a study under each integrator, with their data as CSV.

Every trajectory figure is drawn as the paper labels it, "distance from origin" against
"time step" (the paper's ``t / dt``), with the voltage beside it, and with units: metres and
volts on the y axes, the time step along the bottom and the time in seconds along the top.
Every trajectory panel spans the whole episode (time steps 0 to 50), so figures of the same
kind can be laid side by side. Figure numbers follow the paper's order:

==  =========================================================
1   proportional controller, Kp = 0.2
2   proportional controller, Kp = 0.1
3   average reward per sample, R1 (median over seeds, IQR band, the shown seed)
4-6 the 30 trajectories of samples 1, 65 and 100, R1 (the shown seed); their voltages as
    a heatmap: how many of the 30 rounds apply each voltage at each step
7   average reward per sample, R2
8-10 samples 1, 25 and 100, R2 (dt = 0.1 s)
11  average reward per sample, R3
12-14 samples 1, 84 and 100, R3
15  the R3 agent trained at alpha = -1 on a cart with alpha = -1.01
==  =========================================================

Each is written as ``figures/figNN_<name>_<integrator>.png`` with the same name ``.csv``.
Figure 0 (``fig00_dynamics_finding``) is ours: the Kp = 0.2 controller and the R3 agent under
every integrator side by side. The ``draw_*`` functions return the matplotlib figure with its
data (a :class:`Drawing`) without writing anything; the ``*_figure`` functions write both.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib import colormaps
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from cartpos.core.dynamics import off_track
from cartpos.infra.io import write_bytes, write_csv
from cartpos.report.figstyle import cell_edges, png_bytes
from cartpos.report.paper_study import EVAL_ALPHA, KEEP_SAMPLES, KPS, SHOWN_SEED, PaperStudy

SIZE = (9.0, 3.5)
"""Size of every figure (inches): 1800 x 700 px at :data:`cartpos.report.figstyle.DPI`."""

RUN_LABEL = {"R1": "reward function 1", "R2": "reward function 2", "R3": "reward function 3"}

POSITION_LABEL = "distance from origin x (m)"
VOLTAGE_LABEL = "voltage V (V)"
TIME_LABEL = "time (s)"

TRAINED_STYLE = {"color": "0.2", "lw": 3.2, "alpha": 0.55, "solid_capstyle": "butt"}
"""The trained-cart line of figure 15: thick, half-transparent, drawn under the others."""

INTEGRATOR_STYLE = {"paper-code": ("o", "-"), "euler": ("s", "--"), "exact": ("^", ":"),
                    "semi-implicit": ("D", "-.")}
"""Marker and line style per integrator in figure 0, so overlapping lines stay apart."""


@dataclass(frozen=True)
class FigureFile:
    """One written figure: paper number, integrator, title and paths relative to ``out``."""

    number: int
    name: str
    integrator: str
    title: str
    png: str
    csv: str


@dataclass(frozen=True)
class Drawing:
    """A figure before it is written: the matplotlib figure, the data behind it, its title."""

    figure: Figure
    data: pd.DataFrame
    title: str


def _write(d: Drawing, number: int, slug: str, integ: str, figdir: Path) -> FigureFile:
    name = f"fig{number:02d}_{slug}_{integ}" if number else f"fig00_{slug}"
    write_bytes(figdir / f"{name}.png", png_bytes(d.figure))
    write_csv(figdir / f"{name}.csv", d.data)
    return FigureFile(number, slug, integ, d.title, f"figures/{name}.png",
                      f"figures/{name}.csv")


def _figure(title: str, ncols: int = 2) -> tuple[Figure, list[Axes]]:
    fig = Figure(figsize=SIZE, layout="constrained")
    axes = fig.subplots(1, ncols, width_ratios=[3, 2] if ncols == 2 else None)
    fig.suptitle(title, fontsize=10)
    return fig, list(np.atleast_1d(axes))


def time_axis(ax: Axes, steps: int, dt: float) -> None:
    """Label ``ax``'s x axis in time steps (bottom) and seconds (top), over ``0 .. steps``."""
    ax.set_xlim(0, steps)
    ax.set_xlabel(f"time step (dt = {dt:g} s)", fontsize=9)
    top = ax.secondary_xaxis("top", functions=(lambda k: k * dt, lambda t: t / dt))
    top.set_xlabel(TIME_LABEL, fontsize=8)
    top.tick_params(labelsize=7)
    ax.tick_params(labelsize=8)


def position_axis(ax: Axes, target: float, x_min: float, x_max: float,
                  bounds: bool = False) -> None:
    """The position panel: the band ``r +- 1`` m, the target line, the track's bounds."""
    ax.axhspan(target - 1, target + 1, color="tab:green", alpha=0.12, lw=0)
    ax.axhline(target, color="tab:green", lw=0.9, ls="--", zorder=4, label="_target")
    if bounds:
        for edge in (x_min, x_max):
            ax.axhline(edge, color="gray", lw=0.6)
    ax.set_ylim(x_min - 1.5, x_max + 1.5)
    ax.set_ylabel(POSITION_LABEL, fontsize=9)


def voltage_axis(ax: Axes, voltages=None) -> None:
    """The voltage panel: ``-5.8 .. 5.8`` V, widened to fit ``voltages`` if given."""
    lo, hi = -5.8, 5.8
    if voltages is not None and np.isfinite(voltages).any():
        lo = min(lo, float(np.nanmin(voltages)) - 0.5)
        hi = max(hi, float(np.nanmax(voltages)) + 0.5)
    ax.set_ylim(lo, hi)
    ax.set_ylabel(VOLTAGE_LABEL, fontsize=9)


def _steps(voltages: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(k, V)`` for a ``where="post"`` step plot that holds the last voltage to its end."""
    v = np.asarray(voltages, dtype=float)
    return np.arange(v.size + 1), np.append(v, v[-1] if v.size else np.nan)


def _padded(values: np.ndarray, n: int) -> np.ndarray:
    out = np.full(n, np.nan)
    out[: values.size] = values
    return out


def draw_control(study: PaperStudy, integ: str, kp: float) -> Drawing:
    """Figures 1-2: the P-controller trajectory and its voltage."""
    c = study.control[integ][kp]
    ro = c.rollout
    k = np.arange(ro.positions.size)
    title = f"Trajectory of the cart using the theoretical solution with Kp={kp:g} ({integ})"
    fig, (ax_x, ax_v) = _figure(title)
    ax_x.plot(k, ro.positions, color="tab:blue", marker=".", ms=3)
    ax_v.step(*_steps(ro.voltages), where="post", color="tab:red")
    position_axis(ax_x, c.params.target, c.params.x_min, c.params.x_max)
    voltage_axis(ax_v, ro.voltages)
    s = c.metrics["settle_step_paper"]
    if s is not None:
        ax_x.axvline(s, color="gray", lw=0.8, ls=":")
        ax_x.annotate(f"last step outside r ± 1 m: {s}", (s, c.params.x_min - 1),
                      xytext=(3, 0), textcoords="offset points", fontsize=7, color="gray")
    for ax in (ax_x, ax_v):
        time_axis(ax, study.settings.steps, c.params.dt)
    data = pd.DataFrame({
        "time_step": k, "time_s": k * c.params.dt, "position": ro.positions,
        "velocity": ro.velocities, "voltage": np.append(ro.voltages, np.nan)})
    return Drawing(fig, data, title)


def control_figure(study: PaperStudy, integ: str, kp: float, number: int,
                   figdir: Path) -> FigureFile:
    """Figures 1-2: the P-controller trajectory and its voltage."""
    return _write(draw_control(study, integ, kp), number, f"p_kp{kp:g}", integ, figdir)


def draw_reward(study: PaperStudy, integ: str, run: str) -> Drawing:
    """Figures 3, 7, 11: average reward per sample over seeds."""
    g = study.group(integ, run)
    curves = g.batch.learning_curves
    samples = np.arange(1, curves.shape[1] + 1)
    med = np.median(curves, axis=0)
    q1, q3 = np.quantile(curves, [0.25, 0.75], axis=0)
    shown = curves[SHOWN_SEED]
    title = f"Average reward plot for {RUN_LABEL[run]} ({integ}, {curves.shape[0]} seeds)"
    fig, (ax,) = _figure(title, ncols=1)
    ax.fill_between(samples, q1, q3, color="tab:blue", alpha=0.25, lw=0,
                    label="interquartile range over seeds")
    ax.plot(samples, med, color="tab:blue", label="median over seeds")
    ax.plot(samples, shown, color="black", lw=0.9, ls="--", label=f"seed {SHOWN_SEED}")
    ax.set_xlim(*((1, samples[-1]) if samples.size > 1 else (0.5, 1.5)))
    ax.set_xlabel(f"sample (each {g.config.rounds} rounds of at most {g.config.steps} "
                  f"steps of {g.config.dt:g} s)", fontsize=9)
    ax.set_ylabel("average total reward per round", fontsize=9)
    ax.tick_params(labelsize=8)
    ax.legend(loc="lower right", fontsize=8)
    data = pd.DataFrame({"sample": samples, "median": med, "q25": q1, "q75": q3,
                         f"seed_{SHOWN_SEED}": shown})
    return Drawing(fig, data, title)


def reward_figure(study: PaperStudy, integ: str, run: str, number: int, figdir: Path) -> FigureFile:
    """Figures 3, 7, 11: average reward per sample over seeds."""
    return _write(draw_reward(study, integ, run), number, f"reward_{run.lower()}", integ,
                  figdir)


def voltage_counts(voltages: np.ndarray, levels) -> np.ndarray:
    """How many rounds apply each voltage at each step.

    Parameters
    ----------
    voltages : numpy.ndarray
        ``(rounds, steps)`` voltages (V), NaN once a round has ended.
    levels : sequence of float
        The agent's voltage set (V).

    Returns
    -------
    numpy.ndarray
        ``(len(levels), steps)`` integer counts; ``levels`` in increasing order.

    Examples
    --------
    >>> voltage_counts(np.array([[1.0, -1.0], [1.0, np.nan]]), [1.0, -1.0]).tolist()
    [[0, 1], [2, 0]]
    """
    levels = np.sort(np.asarray(levels, dtype=float))
    v = np.asarray(voltages, dtype=float)
    return np.stack([np.sum(np.isclose(v, lv, rtol=0, atol=1e-9), axis=0)
                     for lv in levels]).astype(np.int64)


def draw_sample(study: PaperStudy, integ: str, run: str, paper_sample: int) -> Drawing:
    """Figures 4-6, 8-10, 12-14: the rounds of one sample of the shown seed.

    Left, every round's positions (a cross where a cart left the track); right, a heatmap of
    how many rounds apply each voltage at each step, which stays readable where 30
    overlapping voltage lines would not.
    """
    g = study.group(integ, run)
    b, cfg = g.shown, g.config
    sample = min(paper_sample, cfg.samples)
    which = [int(s) for s in b.kept_samples].index(sample)
    xs = b.kept_positions[0, which]
    vs = b.kept_voltages[0, which]
    rounds = xs.shape[0]
    label = f"sample {paper_sample}" + ("" if sample == paper_sample
                                        else f" (run has {cfg.samples}: sample {sample})")
    title = (f"Trajectory of each cart at {label} for {RUN_LABEL[run]} "
             f"({integ}, dt {cfg.dt:g} s, seed {SHOWN_SEED})")
    fig, (ax_x, ax_v) = _figure(title)
    k = np.arange(xs.shape[1])
    for j in range(rounds):
        ax_x.plot(k, xs[j], lw=0.8, alpha=0.5, color="tab:blue",
                  label=f"{rounds} rounds" if j == 0 else None)
    last = np.array([np.flatnonzero(np.isfinite(row))[-1] for row in xs])
    end_x = xs[np.arange(rounds), last]
    out = off_track(end_x, cfg.x_min, cfg.x_max)
    if out.any():
        ax_x.plot(last[out], np.clip(end_x[out], cfg.x_min - 1.2, cfg.x_max + 1.2), "x",
                  color="tab:red", ms=5, mew=1.2,
                  label=f"left the track ({int(out.sum())} of {rounds})")
    position_axis(ax_x, cfg.target, cfg.x_min, cfg.x_max, bounds=True)
    ax_x.legend(loc="lower right", fontsize=7, framealpha=0.85)

    levels = np.sort(np.asarray(cfg.voltages, dtype=float))
    counts = voltage_counts(vs, levels)
    mesh = ax_v.pcolormesh(np.arange(vs.shape[1] + 1), cell_edges(levels),
                           np.ma.masked_equal(counts, 0), shading="flat",
                           cmap=colormaps["viridis"].resampled(rounds), vmin=0.5,
                           vmax=rounds + 0.5)
    bar = fig.colorbar(mesh, ax=ax_v, pad=0.01)
    bar.set_label(f"rounds applying V at the step (of {rounds})", fontsize=8)
    bar.ax.tick_params(labelsize=7)
    voltage_axis(ax_v)
    for ax in (ax_x, ax_v):
        time_axis(ax, cfg.steps, cfg.dt)

    rnd, step = np.meshgrid(np.arange(rounds), k, indexing="ij")
    vfull = np.concatenate([vs, np.full((rounds, 1), np.nan)], axis=1)
    keep = ~np.isnan(xs)
    data = pd.DataFrame({"round": rnd[keep] + 1, "time_step": step[keep],
                         "position": xs[keep], "voltage": vfull[keep]})
    return Drawing(fig, data, title)


def sample_figure(study: PaperStudy, integ: str, run: str, paper_sample: int,
                  number: int, figdir: Path) -> FigureFile:
    """Figures 4-6, 8-10, 12-14: the rounds of one sample of the shown seed."""
    return _write(draw_sample(study, integ, run, paper_sample), number,
                  f"{run.lower()}_sample{paper_sample}", integ, figdir)


def draw_alpha(study: PaperStudy, integ: str) -> Drawing:
    """Figure 15: the shown seed's R3 agent on the training cart and on alpha = -1.01.

    The trained cart's line is drawn first, thick and half-transparent, so the target line
    and the perturbed cart's line stay visible on top of it where they coincide.
    """
    g = study.group(integ, "R3")
    b, cfg = g.batch, g.config
    ro = b.greedy_rollout(SHOWN_SEED)
    ex = b.eval_positions[SHOWN_SEED, 0]
    ev = b.eval_voltages[SHOWN_SEED, 0]
    title = f"Trajectory of a cart with alpha={EVAL_ALPHA:g} ({integ}, R3 agent, seed {SHOWN_SEED})"
    fig, (ax_x, ax_v) = _figure(title)
    trained = f"alpha={cfg.alpha:g} (trained cart)"
    ax_x.plot(np.arange(ro.positions.size), ro.positions, label=trained, zorder=2,
              **TRAINED_STYLE)
    k = np.arange(ex.size)
    ax_x.plot(k, ex, color="tab:blue", marker=".", ms=4, lw=1.1, zorder=5,
              label=f"alpha={EVAL_ALPHA:g}")
    ax_x.plot([], [], color="tab:green", lw=0.9, ls="--", label=f"target r = {cfg.target:g} m")
    fin = np.flatnonzero(np.isfinite(ex))
    if fin.size and not cfg.x_min <= ex[fin[-1]] <= cfg.x_max:
        ax_x.plot([fin[-1]], [np.clip(ex[fin[-1]], cfg.x_min - 1.2, cfg.x_max + 1.2)], "x",
                  color="tab:red", ms=6, mew=1.5, zorder=6,
                  label=f"alpha={EVAL_ALPHA:g} leaves the track (step {fin[-1]})")
    position_axis(ax_x, cfg.target, cfg.x_min, cfg.x_max)
    ax_x.legend(loc="lower right", fontsize=7, framealpha=0.85)
    ax_v.step(*_steps(ro.voltages), where="post", zorder=2, **TRAINED_STYLE)
    ev_fin = ev[np.isfinite(ev)]
    ax_v.step(*_steps(ev_fin), where="post", color="tab:blue", lw=1.1, zorder=5)
    voltage_axis(ax_v)
    for ax in (ax_x, ax_v):
        time_axis(ax, cfg.steps, cfg.dt)
    n = ex.size
    data = pd.DataFrame({
        "time_step": k, "position_alpha_trained": _padded(ro.positions, n),
        "voltage_alpha_trained": _padded(ro.voltages, n),
        "position_alpha_eval": ex, "voltage_alpha_eval": np.append(ev, np.nan)})
    return Drawing(fig, data, title)


def alpha_figure(study: PaperStudy, integ: str, number: int, figdir: Path) -> FigureFile:
    """Figure 15: the shown seed's R3 agent on the training cart and on alpha = -1.01."""
    return _write(draw_alpha(study, integ), number, "r3_alpha", integ, figdir)


def draw_finding(study: PaperStudy) -> Drawing:
    """Figure 0 (ours): the P-controller (Kp 0.2) and the R3 agent under every integrator.

    Left, the controller trajectories with the paper's "35 steps" marked; right, the shown
    seed's R3 validation rollouts. One glance shows which physics matches which published
    figure. Each integrator has its own marker and line style, so lines that coincide stay
    visible.
    """
    from cartpos.report.claims import paper

    integs = study.settings.integrators
    kp = KPS[0]
    title = "The same two figures of the paper under each integrator"
    fig, (ax_p, ax_q) = _figure(title, ncols=2)
    cols: dict[str, np.ndarray] = {}
    n = study.settings.steps + 1
    for integ in integs:
        marker, ls = INTEGRATOR_STYLE.get(integ, (".", "-"))
        c = study.control[integ][kp]
        x = c.rollout.positions
        ax_p.plot(np.arange(x.size), x, label=integ, lw=1.2, ls=ls, marker=marker, ms=2.5,
                  markevery=2)
        ro = study.group(integ, "R3").batch.greedy_rollout(SHOWN_SEED)
        ax_q.plot(np.arange(ro.positions.size), ro.positions, label=integ, lw=1.2, ls=ls,
                  marker=marker, ms=3, mfc="none")
        cols[f"p_kp{kp:g}_{integ}"] = _padded(x, n)
        cols[f"r3_seed{SHOWN_SEED}_{integ}"] = _padded(ro.positions, n)
    c0 = study.control[integs[0]][kp]
    target = c0.params.target
    dts = (c0.params.dt, study.group(integs[0], "R3").config.dt)
    for ax, dt in zip((ax_p, ax_q), dts, strict=True):
        ax.axhspan(target - 1, target + 1, color="tab:green", alpha=0.12, lw=0)
        ax.axhline(target, color="tab:green", lw=0.8, ls="--")
        ax.set_ylabel(POSITION_LABEL, fontsize=9)
        ax.set_ylim(-11.5, 21.5)
        ax.legend(fontsize=8, loc="lower right")
        time_axis(ax, study.settings.steps, dt)
    ax_p.axvline(paper("kp0.2_steps"), color="gray", lw=0.8, ls=":")
    ax_p.set_title(f"P-controller Kp={kp:g} (dotted: the paper's {paper('kp0.2_steps')} steps)",
                   fontsize=9)
    ax_q.set_title(f"Q-learning R3, seed {SHOWN_SEED}, validation rollout", fontsize=9)
    return Drawing(fig, pd.DataFrame({"time_step": np.arange(n), **cols}), title)


def finding_figure(study: PaperStudy, figdir: Path) -> FigureFile:
    """Figure 0 (ours): the P-controller (Kp 0.2) and the R3 agent under every integrator."""
    return _write(draw_finding(study), 0, "dynamics_finding", "all", figdir)


PAPER_SAMPLES = KEEP_SAMPLES
"""The sample numbers of the paper's trajectory figures (labels; runs clip to their length)."""


def figure_plan(study: PaperStudy) -> list[tuple]:
    """The figures to draw, in order: ``(callable, args)`` pairs, one per PNG."""
    plan: list[tuple] = [(finding_figure, (study,))]
    for integ in study.settings.integrators:
        number = 1
        for kp in KPS:
            plan.append((control_figure, (study, integ, kp, number)))
            number += 1
        for run in ("R1", "R2", "R3"):
            plan.append((reward_figure, (study, integ, run, number)))
            number += 1
            for s in PAPER_SAMPLES[run]:
                plan.append((sample_figure, (study, integ, run, s, number)))
                number += 1
        plan.append((alpha_figure, (study, integ, number)))
    return plan


def draw_all(study: PaperStudy, out: Path, progress=None) -> list[FigureFile]:
    """Draw every figure of :func:`figure_plan` into ``out / "figures"``."""
    figdir = Path(out) / "figures"
    figdir.mkdir(parents=True, exist_ok=True)
    files = []
    for fn, args in figure_plan(study):
        files.append(fn(*args, figdir))
        if progress is not None:
            progress(1)
    return files
