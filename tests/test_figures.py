"""The figures: units on every axis, the whole episode on every time axis, sharp PNGs."""

from pathlib import Path

import numpy as np
import pytest

from cartpos.report import figures as F
from cartpos.report.beyond import overview_figure
from cartpos.report.figstyle import (
    DPI,
    HEATMAP_TOL_M,
    MIN_WIDTH_PX,
    colour_range,
    png_bytes,
    quantise,
)
from cartpos.report.paper_study import EVAL_ALPHA, SHOWN_SEED, Settings, run_paper_study
from cartpos.report.robustness import render_robustness, robustness_figure
from conftest import load_script

ROOT = Path(__file__).resolve().parents[1]
STEPS = 50


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    store = tmp_path_factory.mktemp("figures") / "paper.sqlite"
    return run_paper_study(Settings(seeds=2, samples=4), store)


def _png_size(data: bytes) -> tuple[int, int]:
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    return int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")


def _plot_axes(fig):
    return [ax for ax in fig.axes if ax.get_label() != "<colorbar>"]


def _colorbar_labels(fig):
    return [ax.get_ylabel() for ax in fig.axes if ax.get_label() == "<colorbar>"]


def _trajectory_drawings(study):
    integ = "euler"
    yield F.draw_control(study, integ, 0.2)
    yield F.draw_control(study, "paper-code", 0.1)
    for run, sample in (("R1", 1), ("R2", 100), ("R3", 100)):
        yield F.draw_sample(study, integ, run, sample)
    yield F.draw_alpha(study, "paper-code")
    yield F.draw_finding(study)


@pytest.mark.slow
def test_every_trajectory_axis_has_units_and_the_whole_episode(study):
    n = 0
    for d in _trajectory_drawings(study):
        axes = _plot_axes(d.figure)
        assert len(axes) == 2, d.title
        for ax in axes:
            n += 1
            assert ax.get_xlim() == (0, STEPS), d.title
            assert ax.get_xlabel().startswith("time step (dt = ")
            assert ax.get_xlabel().endswith(" s)")
            (top,) = ax.child_axes
            assert top.get_xlabel() == "time (s)"
            assert ax.get_ylabel().endswith(("(m)", "(V)")), ax.get_ylabel()
        ylabels = [ax.get_ylabel() for ax in axes]
        assert any(y.endswith("(m)") for y in ylabels)
    assert n == 14


def test_secondary_axis_converts_steps_to_seconds(study):
    d = F.draw_sample(study, "euler", "R2", 1)  # R2 runs at dt = 0.1 s
    d.figure.draw_without_rendering()
    ax = _plot_axes(d.figure)[0]
    assert ax.get_xlabel() == "time step (dt = 0.1 s)"
    top = ax.child_axes[0]
    assert top.get_xlim() == pytest.approx((0.0, 5.0))  # 50 steps of 0.1 s


def test_reward_figure_spans_every_sample(study):
    d = F.draw_reward(study, "exact", "R3")
    (ax,) = _plot_axes(d.figure)
    assert ax.get_xlim() == (1, study.settings.samples)
    assert ax.get_xlabel().startswith("sample") and "0.2 s" in ax.get_xlabel()
    assert ax.get_ylabel() == "average total reward per round"


def test_sample_voltages_are_a_count_heatmap_not_thirty_lines(study):
    g = study.group("paper-code", "R1")
    d = F.draw_sample(study, "paper-code", "R1", 1)
    _, ax_v = _plot_axes(d.figure)
    assert not ax_v.lines  # no overlapping per-round lines
    (mesh,) = ax_v.collections
    vs = g.shown.kept_voltages[0, 0]
    counts = np.asarray(mesh.get_array().filled(0)).reshape(len(g.config.voltages), STEPS)
    # every column holds each running round exactly once
    np.testing.assert_array_equal(counts.sum(axis=0), np.isfinite(vs).sum(axis=0))
    assert counts[:, 0].sum() == g.config.rounds
    (label,) = _colorbar_labels(d.figure)
    assert label == f"rounds applying V at the step (of {g.config.rounds})"


def test_voltage_counts_known_answer():
    v = np.array([[1.0, -1.0, np.nan], [1.0, 0.0, np.nan], [-1.0, 0.0, 0.0]])
    got = F.voltage_counts(v, [1.0, 0.0, -1.0])
    assert got.tolist() == [[1, 1, 0], [0, 2, 1], [2, 0, 0]]  # rows: -1, 0, +1 V


def test_alpha_figure_keeps_the_trained_line_visible(study):
    d = F.draw_alpha(study, "paper-code")
    ax_x, _ = _plot_axes(d.figure)
    lines = {ln.get_label(): ln for ln in ax_x.lines}
    trained = lines["alpha=-1 (trained cart)"]
    moved = lines[f"alpha={EVAL_ALPHA:g}"]
    target = lines["_target"]
    assert list(target.get_ydata()) == [10.0, 10.0]
    # the trained line lies under the target line and the perturbed cart, and is wider
    assert trained.get_zorder() < target.get_zorder() < moved.get_zorder()
    assert trained.get_linewidth() > 2 * max(target.get_linewidth(), moved.get_linewidth())
    ro = study.group("paper-code", "R3").batch.greedy_rollout(SHOWN_SEED)
    np.testing.assert_array_equal(trained.get_ydata(), ro.positions)
    # the legend names the target and, here, where the perturbed cart leaves the track
    legend = [t.get_text() for t in ax_x.get_legend().get_texts()]
    assert "target r = 10 m" in legend
    assert any("leaves the track" in t for t in legend)


@pytest.mark.slow
def test_written_pngs_are_sharp_small_and_reproducible(study, tmp_path):
    f = F.alpha_figure(study, "paper-code", 15, tmp_path)
    data = (tmp_path / Path(f.png).name).read_bytes()
    w, h = _png_size(data)
    assert w >= MIN_WIDTH_PX and (w, h) == tuple(round(s * DPI) for s in F.SIZE)
    assert len(data) < 250_000
    assert png_bytes(F.draw_alpha(study, "paper-code").figure) == data
    assert f.png == "figures/fig15_r3_alpha_paper-code.png"
    assert (tmp_path / "fig15_r3_alpha_paper-code.csv").exists()


def _maps(width):
    width = np.asarray(width, dtype=float)
    return {"alphas": np.array([-1.01, -1.0]), "betas": np.array([9.0, 10.0, 11.0]),
            "steady_width": width, "settle_step": np.full(width.shape, 3.0),
            "share_settled": 1.0}


def test_heatmap_draws_float_noise_as_zero_with_a_worded_colour_bar():
    noise = [[1.7e-9, 0.0, 2.1e-9], [np.nan, 3.0e-10, 1.0e-9]]
    fig = robustness_figure(_maps(noise), "steady_width", title="P")
    (ax,) = _plot_axes(fig)
    z = ax.collections[0].get_array()
    assert z.mask.tolist() == [[False, False, False], [True, False, False]]
    assert set(z.compressed().tolist()) == {0.0}
    assert ax.collections[0].get_clim() == (0.0, 1.0)
    (label,) = _colorbar_labels(fig)
    assert label == f"steady-cycle width (m), to the nearest {HEATMAP_TOL_M:g} m"  # criteria
    assert "steady_width" not in label and "every defined cell: 0 m" in ax.get_title()
    assert ax.get_xlabel().endswith("V$^{-1}$)") and ax.get_ylabel() == "alpha (s$^{-1}$)"


def test_heatmap_outlines_the_nominal_cell_without_hiding_it():
    fig = robustness_figure(_maps(np.zeros((2, 3))), "settle_step", nominal=(-1.0, 10.0))
    (ax,) = _plot_axes(fig)
    assert not ax.lines  # no marker drawn over the cell
    boxes = {(tuple(np.round(p.get_xy(), 6)), round(p.get_width(), 6), round(p.get_height(), 6))
             for p in ax.patches}
    assert boxes == {((9.5, -1.005), 1.0, 0.01)}
    assert all(not p.get_fill() for p in ax.patches)


def test_heatmap_keeps_real_offsets():
    fig = robustness_figure(_maps([[0.25, 2e-9, 0.0], [1.5, 0.0, 0.0]]), "steady_width")
    z = _plot_axes(fig)[0].collections[0].get_array()
    assert z.compressed().tolist() == [0.25, 0.0, 0.0, 1.5, 0.0, 0.0]  # 2e-9 m: 0 m
    assert _plot_axes(fig)[0].collections[0].get_clim() == (0.0, 1.5)
    w, _ = _png_size(render_robustness(_maps([[0.25, 0, 0], [0, 0, 0]]), "steady_width"))
    assert w >= MIN_WIDTH_PX


def test_settle_step_map_is_in_time_steps():
    fig = robustness_figure(_maps(np.zeros((2, 3))), "settle_step")
    (label,) = _colorbar_labels(fig)
    assert label == "settle step, from which the cart stays in the band (time steps)"


def test_overview_colour_bar_has_words_and_units():
    m = _maps(np.zeros((2, 3)))
    fig = overview_figure({"A": m, "B": m}, "t", (-1.0, 10.0))
    (label,) = _colorbar_labels(fig)
    assert label.startswith("settle step (time steps)")
    assert fig.get_size_inches()[0] * DPI >= MIN_WIDTH_PX


def test_quantise_and_colour_range():
    assert quantise([2.4e-9, -3e-9, 0.1234567, np.nan], 1e-6)[:3].tolist() == [0.0, 0.0, 0.123457]
    assert str(quantise([-3e-9], 1e-6)[0]) == "0.0"  # no "-0" cells
    assert colour_range(np.array([np.nan, np.nan])) == (0.0, 1.0)
    assert colour_range(np.array([-4.0, np.nan, -2.0])) == (-4.0, -2.0)
    assert colour_range(np.array([7.0, 7.0])) == (7.0, 8.0)


@pytest.mark.slow
def test_docs_script_copies_figures_the_report_writes(study, tmp_path):
    mod = load_script("docs/make_images.py", "make_images")
    written = {F.finding_figure(study, tmp_path).png,
               F.sample_figure(study, "paper-code", "R3", 100, 14, tmp_path).png}
    assert {rel for rel in mod.IMAGES if rel.startswith("figures/")} == written
    for rel in mod.IMAGES:
        assert (ROOT / "docs/img" / Path(rel).name).exists(), rel
    assert mod.png_size((tmp_path / "fig00_dynamics_finding.png").read_bytes())[0] >= 1600
