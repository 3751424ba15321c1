"""Every figure is at least MIN_WIDTH_PX wide and clips nothing: each text lies in the saved PNG."""

from __future__ import annotations

import io

import numpy as np
import pytest
from matplotlib.figure import Figure
from matplotlib.text import Text
from PIL import Image

from cartpos.report import study_plots
from cartpos.report.beyond import overview_figure
from cartpos.report.figstyle import DPI, MIN_WIDTH_PX, png_bytes, saved_bbox
from cartpos.report.robustness import robustness_figure

ARMS = ("R1 (quadratic), a long arm label", "R2 (absolute)", "R3 (sparse)")


def _curves():
    s = np.linspace(0.0, 1.0, 12)
    return {"integrator paper-code": {a: (s * k / 3, s * k / 4, s * k / 2)
                                      for k, a in enumerate(ARMS, 1)}}


def _profiles():
    taus = np.arange(0.0, 50.0)
    return [("integrator euler", "settle step (time steps)", True, taus,
             {a: np.clip(taus / (10 * k), 0, 1) for k, a in enumerate(ARMS, 1)})]


def _intervals():
    est = {a: {"value": 0.5 * k / 3, "low": 0.4 * k / 3, "high": 0.6 * k / 3}
           for k, a in enumerate(ARMS, 1)}
    return {"total_reward": ("normalized total reward", est),
            "settle_step": ("normalized settle step", est)}


def _maps():
    return {"alphas": np.array([-1.01, -1.0]), "betas": np.array([9.0, 10.0, 11.0]),
            "settle_step": np.full((2, 3), 3.0), "steady_width": np.zeros((2, 3)),
            "share_settled": 1.0}


def _narrow_with_a_long_title():
    fig = Figure(figsize=(3.0, 2.0), layout="constrained")
    fig.subplots().plot([0, 1], [0, 1])
    fig.suptitle("a title far longer than its figure is wide, even once the figure is widened "
                 "to the minimum width, which a figure saved without bbox_inches cuts at both "
                 "ends, so that its first and last words are lost", fontsize=10)
    return fig


FIGURES = {
    "study learning_curves (one stratum)": lambda: study_plots.learning_curves_figure(_curves()),
    "study profiles (one panel)": lambda: study_plots.profiles_figure(_profiles()),
    "study aggregate (two criteria)": lambda: study_plots.intervals_figure(_intervals()),
    "robustness heatmap": lambda: robustness_figure(_maps(), "settle_step", title="R3"),
    "beyond overview (one agent)": lambda: overview_figure({"Q": _maps()}, "t", (-1.0, 10.0)),
    "narrow, long title": _narrow_with_a_long_title,
}


def _texts(fig):
    """The words of ``fig``: its title, each panel's titles, axis labels and legend entries."""
    found = [fig._suptitle] if fig._suptitle is not None else []
    for ax in fig.axes:
        if not ax.get_visible():
            continue
        found += [ax.title, ax._left_title, ax._right_title, ax.xaxis.label, ax.yaxis.label]
        found += [*ax.child_axes]  # secondary axes are walked below
        legend = ax.get_legend()
        if legend is not None:
            found += legend.get_texts()
    return [t for t in found if isinstance(t, Text) and t.get_visible() and t.get_text().strip()]


@pytest.mark.parametrize("name", list(FIGURES))
def test_figure_is_wide_enough_and_clips_no_text(name):
    fig = FIGURES[name]()
    data = png_bytes(fig)
    with Image.open(io.BytesIO(data)) as im:
        width, height = im.size
    assert MIN_WIDTH_PX >= 1200 and width >= MIN_WIDTH_PX, (name, width)
    box = saved_bbox(fig)  # the region png_bytes saved, in inches
    assert abs(width - box.width * DPI) <= 1 and abs(height - box.height * DPI) <= 1
    renderer = fig.canvas.get_renderer()
    to_inches = fig.dpi_scale_trans.inverted()
    eps = 1e-6
    texts = _texts(fig)
    assert fig.get_suptitle() in [t.get_text() for t in texts] or not fig.get_suptitle()
    for t in texts:
        e = t.get_window_extent(renderer).transformed(to_inches)
        assert (box.x0 - eps <= e.x0 and e.x1 <= box.x1 + eps
                and box.y0 - eps <= e.y0 and e.y1 <= box.y1 + eps), (name, t.get_text())


def test_a_title_wider_than_its_figure_widens_the_png():
    fig = _narrow_with_a_long_title()
    width = Image.open(io.BytesIO(png_bytes(fig))).size[0]
    title = fig._suptitle.get_window_extent(fig.canvas.get_renderer()).width / fig.dpi * DPI
    assert width > fig.get_size_inches()[0] * DPI  # grown past the figure
    assert width >= title  # the whole title is in it


def test_a_figure_that_fits_keeps_its_exact_size():
    fig = Figure(figsize=(9.0, 3.5), layout="constrained")
    fig.subplots().plot([0, 1], [0, 1])
    fig.suptitle("short", fontsize=10)
    assert Image.open(io.BytesIO(png_bytes(fig))).size == (1800, 700)


@pytest.mark.slow  # over a CPU-second of its own (DEVELOPERS.md, the quick loop)
def test_study_report_writes_its_figures_through_figstyle(tmp_path):
    path = study_plots.learning_curves(_curves(), tmp_path / "learning_curves.png")
    assert path.read_bytes() == png_bytes(study_plots.learning_curves_figure(_curves()))
    path = study_plots.intervals(_intervals(), tmp_path / "aggregate.png")
    assert Image.open(path).size[0] >= MIN_WIDTH_PX
