"""The paper's figures, redrawn from a study under each integrator, with their data as CSV.

Every figure is drawn as the paper labels it: "distance from origin" against "time step" (the
paper's ``t / dt``), with the voltage beside it. Figure numbers follow the paper's order:

==  =========================================================
1   proportional controller, Kp = 0.2
2   proportional controller, Kp = 0.1
3   average reward per sample, R1 (median over seeds, IQR band, the shown seed)
4-6 the 30 trajectories of samples 1, 65 and 100, R1 (the shown seed)
7   average reward per sample, R2
8-10 samples 1, 25 and 100, R2 (dt = 0.1 s)
11  average reward per sample, R3
12-14 samples 1, 84 and 100, R3
15  the R3 agent trained at alpha = -1 on a cart with alpha = -1.01
==  =========================================================

Each is written as ``figures/figNN_<name>_<integrator>.png`` with the same name ``.csv``.
Figure 0 (``fig00_dynamics_finding``) is ours: the Kp = 0.2 controller and the R3 agent under
every integrator side by side.
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from cartpos.io import write_bytes, write_csv
from cartpos.report.study import EVAL_ALPHA, KEEP_SAMPLES, KPS, SHOWN_SEED, Study

DPI = 80
"""Resolution of the PNGs (dots per inch); the figures are 9 x 3.2 inches."""

RUN_LABEL = {"R1": "reward function 1", "R2": "reward function 2", "R3": "reward function 3"}


@dataclass(frozen=True)
class FigureFile:
    """One written figure: paper number, integrator, title and paths relative to ``out``."""

    number: int
    name: str
    integrator: str
    title: str
    png: str
    csv: str


def _save(fig: Figure, path: Path) -> None:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI, metadata={"Software": None})
    write_bytes(path, buf.getvalue())


def _new() -> tuple[Figure, object, object]:
    fig = Figure(figsize=(9, 3.2), layout="constrained")
    ax_x, ax_v = fig.subplots(1, 2, width_ratios=[3, 2])
    return fig, ax_x, ax_v


def _decorate(ax_x, ax_v, target: float, x_min: float, x_max: float) -> None:
    ax_x.axhspan(target - 1, target + 1, color="tab:green", alpha=0.12, lw=0)
    ax_x.axhline(target, color="tab:green", lw=0.8, ls="--")
    ax_x.set_ylim(x_min - 1.5, x_max + 1.5)
    ax_x.set_xlabel("time step")
    ax_x.set_ylabel("distance from origin")
    ax_v.set_xlabel("time step")
    ax_v.set_ylabel("voltage")
    ax_v.set_ylim(-5.8, 5.8)


def _name(number: int, slug: str, integ: str) -> str:
    return f"fig{number:02d}_{slug}_{integ}"


def control_figure(study: Study, integ: str, kp: float, number: int, figdir: Path) -> FigureFile:
    """Figures 1-2: the P-controller trajectory and its voltage."""
    c = study.control[integ][kp]
    ro = c.rollout
    k = np.arange(ro.positions.size)
    name = _name(number, f"p_kp{kp:g}", integ)
    title = f"Trajectory of the cart using the theoretical solution with Kp={kp:g} ({integ})"
    fig, ax_x, ax_v = _new()
    ax_x.plot(k, ro.positions, color="tab:blue", marker=".", ms=3)
    ax_v.step(k[:-1], ro.voltages, where="post", color="tab:red")
    _decorate(ax_x, ax_v, c.params.target, c.params.x_min, c.params.x_max)
    ax_v.set_ylim(min(-5.8, float(np.min(ro.voltages)) - 0.5),
                  max(5.8, float(np.max(ro.voltages)) + 0.5))
    s = c.metrics["settle_step_paper"]
    if s is not None:
        ax_x.axvline(s, color="gray", lw=0.8, ls=":")
    fig.suptitle(title, fontsize=10)
    _save(fig, figdir / f"{name}.png")
    write_csv(figdir / f"{name}.csv", pd.DataFrame({
        "time_step": k, "time_s": k * c.params.dt, "position": ro.positions,
        "velocity": ro.velocities, "voltage": np.append(ro.voltages, np.nan)}))
    return FigureFile(number, f"p_kp{kp:g}", integ, title, f"figures/{name}.png",
                      f"figures/{name}.csv")


def reward_figure(study: Study, integ: str, run: str, number: int, figdir: Path) -> FigureFile:
    """Figures 3, 7, 11: average reward per sample over seeds."""
    g = study.group(integ, run)
    curves = g.batch.learning_curves
    samples = np.arange(1, curves.shape[1] + 1)
    med = np.median(curves, axis=0)
    q1, q3 = np.quantile(curves, [0.25, 0.75], axis=0)
    shown = curves[SHOWN_SEED]
    name = _name(number, f"reward_{run.lower()}", integ)
    title = f"Average reward plot for {RUN_LABEL[run]} ({integ}, {curves.shape[0]} seeds)"
    fig = Figure(figsize=(9, 3.2), layout="constrained")
    ax = fig.subplots()
    ax.fill_between(samples, q1, q3, color="tab:blue", alpha=0.25, lw=0,
                    label="interquartile range")
    ax.plot(samples, med, color="tab:blue", label="median over seeds")
    ax.plot(samples, shown, color="black", lw=0.9, ls="--", label=f"seed {SHOWN_SEED}")
    ax.set_xlabel("sample")
    ax.set_ylabel("average reward")
    ax.legend(loc="lower right", fontsize=8)
    fig.suptitle(title, fontsize=10)
    _save(fig, figdir / f"{name}.png")
    write_csv(figdir / f"{name}.csv", pd.DataFrame({
        "sample": samples, "median": med, "q25": q1, "q75": q3,
        f"seed_{SHOWN_SEED}": shown}))
    return FigureFile(number, f"reward_{run.lower()}", integ, title, f"figures/{name}.png",
                      f"figures/{name}.csv")


def sample_figure(study: Study, integ: str, run: str, paper_sample: int,
                  number: int, figdir: Path) -> FigureFile:
    """Figures 4-6, 8-10, 12-14: the rounds of one sample of the shown seed."""
    g = study.group(integ, run)
    b, cfg = g.shown, g.config
    sample = min(paper_sample, cfg.samples)
    which = [int(s) for s in b.kept_samples].index(sample)
    xs = b.kept_positions[0, which]
    vs = b.kept_voltages[0, which]
    label = f"sample {paper_sample}" + ("" if sample == paper_sample
                                        else f" (run has {cfg.samples}: sample {sample})")
    name = _name(number, f"{run.lower()}_sample{paper_sample}", integ)
    title = (f"Trajectory of each cart at {label} for {RUN_LABEL[run]} "
             f"({integ}, dt {cfg.dt:g} s, seed {SHOWN_SEED})")
    fig, ax_x, ax_v = _new()
    k = np.arange(xs.shape[1])
    for j in range(xs.shape[0]):
        ax_x.plot(k, xs[j], lw=0.8, alpha=0.6)
        ax_v.plot(k[:-1], vs[j], lw=0.6, alpha=0.5, marker=".", ms=2)
    _decorate(ax_x, ax_v, cfg.target, cfg.x_min, cfg.x_max)
    ax_x.axhline(cfg.x_min, color="gray", lw=0.6)
    ax_x.axhline(cfg.x_max, color="gray", lw=0.6)
    fig.suptitle(title, fontsize=10)
    _save(fig, figdir / f"{name}.png")
    rnd, step = np.meshgrid(np.arange(xs.shape[0]), k, indexing="ij")
    vfull = np.concatenate([vs, np.full((vs.shape[0], 1), np.nan)], axis=1)
    keep = ~np.isnan(xs)
    write_csv(figdir / f"{name}.csv", pd.DataFrame({
        "round": rnd[keep] + 1, "time_step": step[keep], "position": xs[keep],
        "voltage": vfull[keep]}))
    return FigureFile(number, f"{run.lower()}_sample{paper_sample}", integ, title,
                      f"figures/{name}.png", f"figures/{name}.csv")


def alpha_figure(study: Study, integ: str, number: int, figdir: Path) -> FigureFile:
    """Figure 15: the shown seed's R3 agent on the training cart and on alpha = -1.01."""
    g = study.group(integ, "R3")
    b, cfg = g.batch, g.config
    ro = b.greedy_rollout(SHOWN_SEED)
    ex = b.eval_positions[SHOWN_SEED, 0]
    ev = b.eval_voltages[SHOWN_SEED, 0]
    name = _name(number, "r3_alpha", integ)
    title = f"Trajectory of a cart with alpha={EVAL_ALPHA:g} ({integ}, R3 agent, seed {SHOWN_SEED})"
    fig, ax_x, ax_v = _new()
    k = np.arange(ex.size)
    ax_x.plot(np.arange(ro.positions.size), ro.positions, color="gray", lw=1, ls="--",
              label=f"alpha={cfg.alpha:g} (trained)")
    ax_x.plot(k, ex, color="tab:blue", marker=".", ms=3, label=f"alpha={EVAL_ALPHA:g}")
    ax_v.step(np.arange(ro.voltages.size), ro.voltages, where="post", color="gray", ls="--")
    ax_v.step(k[:-1], ev, where="post", color="tab:red")
    _decorate(ax_x, ax_v, cfg.target, cfg.x_min, cfg.x_max)
    ax_x.legend(loc="lower right", fontsize=8)
    fig.suptitle(title, fontsize=10)
    _save(fig, figdir / f"{name}.png")
    n = ex.size
    base_x = np.full(n, np.nan)
    base_x[: ro.positions.size] = ro.positions
    base_v = np.full(n, np.nan)
    base_v[: ro.voltages.size] = ro.voltages
    write_csv(figdir / f"{name}.csv", pd.DataFrame({
        "time_step": k, "position_alpha_trained": base_x, "voltage_alpha_trained": base_v,
        "position_alpha_eval": ex, "voltage_alpha_eval": np.append(ev, np.nan)}))
    return FigureFile(number, "r3_alpha", integ, title, f"figures/{name}.png",
                      f"figures/{name}.csv")


def finding_figure(study: Study, figdir: Path) -> FigureFile:
    """Figure 0 (ours): the P-controller (Kp 0.2) and the R3 agent under every integrator.

    Left, the controller trajectories with the paper's "35 steps" marked; right, the shown
    seed's R3 validation rollouts. One glance shows which physics matches which published
    figure.
    """
    from cartpos.report.claims import paper

    integs = study.settings.integrators
    kp = KPS[0]
    fig = Figure(figsize=(9, 3.4), layout="constrained")
    ax_p, ax_q = fig.subplots(1, 2)
    cols: dict[str, np.ndarray] = {}
    n = study.settings.steps + 1
    for integ in integs:
        c = study.control[integ][kp]
        x = c.rollout.positions
        ax_p.plot(np.arange(x.size), x, label=integ, lw=1.2)
        ro = study.group(integ, "R3").batch.greedy_rollout(SHOWN_SEED)
        ax_q.plot(np.arange(ro.positions.size), ro.positions, label=integ, lw=1.2, marker=".",
                  ms=3)
        pad = np.full(n, np.nan)
        pad[: x.size] = x
        cols[f"p_kp{kp:g}_{integ}"] = pad
        pad = np.full(n, np.nan)
        pad[: ro.positions.size] = ro.positions
        cols[f"r3_seed{SHOWN_SEED}_{integ}"] = pad
    target = study.control[integs[0]][kp].params.target
    for ax in (ax_p, ax_q):
        ax.axhspan(target - 1, target + 1, color="tab:green", alpha=0.12, lw=0)
        ax.axhline(target, color="tab:green", lw=0.8, ls="--")
        ax.set_xlabel("time step")
        ax.set_ylabel("distance from origin")
        ax.set_ylim(-11.5, 21.5)
        ax.legend(fontsize=8, loc="lower right")
    ax_p.axvline(paper("kp0.2_steps"), color="gray", lw=0.8, ls=":")
    ax_p.set_title(f"P-controller Kp={kp:g} (dotted: the paper's {paper('kp0.2_steps')} steps)",
                   fontsize=9)
    ax_q.set_title(f"Q-learning R3, seed {SHOWN_SEED}, validation rollout", fontsize=9)
    title = "The same two figures of the paper under each integrator"
    fig.suptitle(title, fontsize=10)
    name = "fig00_dynamics_finding"
    _save(fig, figdir / f"{name}.png")
    write_csv(figdir / f"{name}.csv", pd.DataFrame({"time_step": np.arange(n), **cols}))
    return FigureFile(0, "dynamics_finding", "all", title, f"figures/{name}.png",
                      f"figures/{name}.csv")


PAPER_SAMPLES = KEEP_SAMPLES
"""The sample numbers of the paper's trajectory figures (labels; runs clip to their length)."""


def figure_plan(study: Study) -> list[tuple]:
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


def draw_all(study: Study, out: Path, progress=None) -> list[FigureFile]:
    """Draw every figure of :func:`figure_plan` into ``out / "figures"``."""
    figdir = Path(out) / "figures"
    figdir.mkdir(parents=True, exist_ok=True)
    files = []
    for fn, args in figure_plan(study):
        files.append(fn(*args, figdir))
        if progress is not None:
            progress(1)
    return files
