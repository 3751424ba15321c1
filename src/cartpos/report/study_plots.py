"""Figures of the comparison report (PNG, axes with units).

Each figure has a builder that returns it (``*_figure``) and a writer that saves it through
:func:`cartpos.report.figstyle.png_bytes`: the project's resolution and minimum width,
nothing clipped.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from cartpos.infra.io import write_bytes
from cartpos.report.figstyle import png_bytes

LINESTYLES = ("-", "--", ":", "-.")
"""Line styles cycled over arms, so that arms whose curves coincide stay visible."""


def save(fig: Figure, path: Path) -> Path:
    """Write ``fig`` as a PNG atomically (:func:`cartpos.report.figstyle.png_bytes`)."""
    return write_bytes(path, png_bytes(fig))


def _colors(n: int):
    from matplotlib import colormaps

    cmap = colormaps["tab10" if n <= 10 else "tab20"]
    return [cmap(i % cmap.N) for i in range(n)]


def learning_curves(panels: dict[str, dict[str, tuple]], path: Path) -> Path:
    """Write :func:`learning_curves_figure` to ``path``."""
    return save(learning_curves_figure(panels), path)


def learning_curves_figure(panels: dict[str, dict[str, tuple]]) -> Figure:
    """One panel per stratum: each arm's median normalized learning curve with its 95% band.

    Parameters
    ----------
    panels : dict
        ``stratum name -> arm label -> (median, low, high)`` arrays over samples, each run's
        curve normalized within its cell (0 = random policy, 1 = optimum).
    """
    n = len(panels)
    cols = min(n, 3)
    fig = Figure(figsize=(4.4 * cols, 3.5 * ((n + 2) // 3)), layout="constrained")
    axes = np.atleast_1d(fig.subplots((n + 2) // 3, cols, squeeze=False)).ravel()
    arms = list(dict.fromkeys(a for p in panels.values() for a in p))
    colors = dict(zip(arms, _colors(len(arms)), strict=True))
    for ax, (stratum, curves) in zip(axes, panels.items(), strict=False):
        for k, (arm, (med, lo, hi)) in enumerate(curves.items()):
            s = np.arange(1, med.size + 1)
            ax.fill_between(s, lo, hi, color=colors[arm], alpha=0.2, lw=0)
            ax.plot(s, med, color=colors[arm], lw=1.2, label=arm,
                    ls=LINESTYLES[k % len(LINESTYLES)])
        ax.set_title(stratum, fontsize=9)
        ax.set_xlabel("sample (30 rounds each)")
        ax.set_ylabel("normalized reward per round")
        ax.legend(fontsize=7, loc="lower right")
    for ax in axes[n:]:
        ax.set_visible(False)
    fig.suptitle("Learning curves per stratum (0 = random policy, 1 = optimum): median over "
                 "runs, 95% bootstrap band", fontsize=10)
    return fig


def profiles(panels: list[tuple[str, str, bool, np.ndarray, dict[str, np.ndarray]]],
             path: Path) -> Path:
    """Write :func:`profiles_figure` to ``path``."""
    return save(profiles_figure(panels), path)


def profiles_figure(panels: list[tuple[str, str, bool, np.ndarray, dict[str, np.ndarray]]]
                    ) -> Figure:
    """Performance profiles, one panel per (criterion, stratum), the stratum named.

    Parameters
    ----------
    panels : list
        ``(stratum name, axis label with unit, lower_is_better, taus, arm -> shares)``; the
        shares are of runs at most ``tau`` (lower is better) or above it.
    """
    n = len(panels)
    cols = min(n, 3)
    rows = (n + cols - 1) // cols
    fig = Figure(figsize=(4.2 * cols, 3.2 * rows), layout="constrained")
    axes = np.atleast_1d(fig.subplots(rows, cols, squeeze=False)).ravel()
    arms = list(dict.fromkeys(a for *_, sh in panels for a in sh))
    colors = dict(zip(arms, _colors(len(arms)), strict=True))
    for ax, (stratum, label, lower, taus, shares) in zip(axes, panels, strict=False):
        for k, (arm, y) in enumerate(shares.items()):
            ax.step(taus, y, where="post", color=colors[arm], lw=1.4, alpha=0.85,
                    label=arm, ls=LINESTYLES[k % len(LINESTYLES)])
        ax.set_xlim(taus[0], taus[-1])
        ax.set_xlabel(f"tau: {label}", fontsize=8)
        ax.set_ylabel("share of runs " + ("at most tau" if lower else "above tau"),
                      fontsize=8)
        ax.set_ylim(-0.02, 1.02)
        ax.set_title(stratum, fontsize=9)
    for ax in axes[n:]:
        ax.set_visible(False)
    axes[0].legend(fontsize=7, loc="best")
    fig.suptitle("Performance profiles per stratum (runs without a steady state count as "
                 "never)", fontsize=10)
    return fig


def intervals(rows: dict[str, tuple[str, dict[str, dict]]], path: Path) -> Path:
    """Write :func:`intervals_figure` to ``path``."""
    return save(intervals_figure(rows), path)


def intervals_figure(rows: dict[str, tuple[str, dict[str, dict]]]) -> Figure:
    """Per criterion, each arm's IQM with its 95% interval (rliable's aggregate plot).

    Parameters
    ----------
    rows : dict
        ``criterion -> (axis label with unit, arm label -> {"value", "low", "high"})``.
    """
    n = len(rows)
    arms = list(next(iter(rows.values()))[1])
    fig = Figure(figsize=(3.6 * n, 0.9 + 0.32 * len(arms)), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, n, sharey=True))
    y = np.arange(len(arms))[::-1]
    for ax, (_, (label, est)) in zip(axes, rows.items(), strict=True):
        for yi, arm in zip(y, arms, strict=True):
            e = est[arm]
            if e["value"] is None:
                continue
            lo = e["low"] if e["low"] is not None else e["value"]
            hi = e["high"] if e["high"] is not None else e["value"]
            ax.plot([lo, hi], [yi, yi], color="tab:blue", lw=4, alpha=0.45,
                    solid_capstyle="butt")
            ax.plot([e["value"]], [yi], "|", color="black", ms=10)
        ax.set_xlabel(label, fontsize=8)
        ax.grid(axis="x", alpha=0.3)
    axes[0].set_yticks(y, arms, fontsize=7)
    fig.suptitle("Normalized IQM per arm, 95% stratified bootstrap intervals", fontsize=10)
    return fig
