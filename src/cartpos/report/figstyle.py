"""What every cartpos figure shares: resolution, width, PNG encoding and heatmap quantisation.

The report's figures (:mod:`cartpos.report.figures`), the study report's
(:mod:`cartpos.report.study_plots`), the robustness heatmaps (:mod:`cartpos.report.robustness`) and
the "Beyond the paper" overview (:mod:`cartpos.report.beyond`) are all written through
:func:`png_bytes`, so they share one resolution (:data:`DPI`), are at least
:data:`MIN_WIDTH_PX` wide, clip nothing (:func:`saved_bbox`) and are byte-for-byte
reproducible (no software or date stamp in the PNG).
"""

from __future__ import annotations

import io
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

DPI = 200
"""Resolution of every PNG (dots per inch): a 9-inch-wide figure is 1800 px wide."""

MIN_WIDTH_PX = 1600
"""Every figure is at least this many pixels wide (sharp on a current screen): a narrower
figure is widened to it before it is saved (:func:`fit_width`)."""

PAD_INCHES = 0.05
"""Margin (inches) kept around any text that reaches past the figure's edge when it is saved."""

HEATMAP_TOL_M = 1e-6
"""Heatmap cells in metres are rounded to multiples of this (m) before they are coloured.

The steady-state test allows ``1e-9`` m per step (:data:`cartpos.analysis.metrics.STEADY_TOL`), so
widths and distances of a few ``1e-9`` m are floating-point noise of a cart that sits exactly at
``r``; rounding at 1 µm draws them as the 0 m they are, while any real offset (a cart that
settles a millimetre away) keeps its colour.
"""


PALETTE_COLOURS = 256
"""Colours of the PNG palette of line plots: they need far fewer, and a palette PNG is about a
third of the size of the full-colour one (30-70 kB for a 1800 x 700 figure)."""


def fit_width(fig: Figure, min_px: int = MIN_WIDTH_PX) -> Figure:
    """Widen ``fig`` (its height kept) to at least ``min_px`` pixels at :data:`DPI`; returns it."""
    w, h = fig.get_size_inches()
    if w * DPI < min_px:
        fig.set_size_inches(min_px / DPI, h)
    return fig


def saved_bbox(fig: Figure):
    """The region of ``fig`` that :func:`png_bytes` saves (a ``Bbox`` in inches).

    The whole figure, grown to hold every artist that reaches past its edge (a long title
    that the layout cannot fit, a legend outside the axes) with :data:`PAD_INCHES` around it:
    nothing is clipped, and a figure whose artists fit keeps its exact size (and bytes).
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.transforms import Bbox

    if not isinstance(fig.canvas, FigureCanvasAgg):
        FigureCanvasAgg(fig)
    fig.draw_without_rendering()  # runs the layout engine, as savefig does
    tight = fig.get_tightbbox(fig.canvas.get_renderer())
    whole = Bbox.from_bounds(0.0, 0.0, *fig.get_size_inches())
    if tight is None or (tight.x0 >= 0 and tight.y0 >= 0 and tight.x1 <= whole.x1
                         and tight.y1 <= whole.y1):
        return whole
    return Bbox.union([whole, tight.padded(PAD_INCHES)])


def png_bytes(fig: Figure, palette: bool = True) -> bytes:
    """Encode ``fig`` as a PNG at :data:`DPI`, without metadata (same figure, same bytes).

    The figure is first widened to :data:`MIN_WIDTH_PX` (:func:`fit_width`) and saved with
    ``bbox_inches`` = :func:`saved_bbox`, so no title or label is clipped. With ``palette``
    (for line plots) the full-colour rendering is reduced to :data:`PALETTE_COLOURS` colours
    (fast octree, no dithering), about a third of the size; without it (for heatmaps, whose
    colour bars are smooth gradients) it stays full colour.
    """
    from PIL import Image

    fit_width(fig)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI, facecolor="white", metadata={"Software": None},
                bbox_inches=saved_bbox(fig), pad_inches=0)
    if not palette:
        return buf.getvalue()
    buf.seek(0)
    with Image.open(buf) as im:
        rgb = im.convert("RGB")
    pal = rgb.quantize(PALETTE_COLOURS, method=Image.Quantize.FASTOCTREE,
                       dither=Image.Dither.NONE)
    out = io.BytesIO()
    pal.save(out, format="png")
    return out.getvalue()


def quantise(values, tol: float) -> np.ndarray:
    """Round ``values`` to the nearest multiple of ``tol`` (NaN stays NaN, -0 becomes 0).

    Examples
    --------
    >>> quantise([2.3e-9, 0.25, float("nan")], 1e-6).tolist()
    [0.0, 0.25, nan]
    """
    assert tol > 0, tol
    z = np.asarray(values, dtype=np.float64)
    return np.round(z / tol) * tol + 0.0


def cell_edges(centres) -> np.ndarray:
    """Cell boundaries of a heatmap axis: midpoints between centres, half a step beyond the ends.

    Examples
    --------
    >>> cell_edges([-1.0, 0.0, 2.0]).tolist(), cell_edges([3.0]).tolist()
    ([-1.5, -0.5, 1.0, 3.0], [2.5, 3.5])
    """
    c = np.asarray(centres, dtype=np.float64)
    if c.size == 1:
        return np.array([c[0] - 0.5, c[0] + 0.5])
    mid = (c[1:] + c[:-1]) / 2
    return np.concatenate([[2 * c[0] - mid[0]], mid, [2 * c[-1] - mid[-1]]])


def outline_cell(ax: Axes, xs, ys, x: float, y: float) -> None:
    """Outline the heatmap cell nearest ``(x, y)`` (white over black), keeping its colour.

    ``xs`` and ``ys`` are the cell centres along the two axes. Used to mark the nominal
    cart without hiding the one cell on which a fragile policy still works.
    """
    from matplotlib.patches import Rectangle

    ex, ey = cell_edges(xs), cell_edges(ys)
    i = int(np.argmin(np.abs(np.asarray(xs, dtype=np.float64) - x)))
    j = int(np.argmin(np.abs(np.asarray(ys, dtype=np.float64) - y)))
    for colour, lw in (("black", 2.6), ("white", 1.2)):
        ax.add_patch(Rectangle((ex[i], ey[j]), ex[i + 1] - ex[i], ey[j + 1] - ey[j],
                               fill=False, ec=colour, lw=lw, zorder=5))


def colour_range(values: np.ndarray) -> tuple[float, float]:
    """Colour limits of a heatmap: its finite range, or ``(v, v + 1)`` if every cell is ``v``.

    A flat map thus shows one colour at the bottom of its scale instead of a degenerate
    colour bar; NaN cells are ignored (``(0, 1)`` if there are no others). Quantise first
    (:func:`quantise`), so that noise below the tolerance cannot make a range.

    Examples
    --------
    >>> colour_range(np.array([3.0, 5.0, np.nan])), colour_range(np.zeros(4))
    ((3.0, 5.0), (0.0, 1.0))
    """
    finite = np.asarray(values, dtype=np.float64)
    finite = finite[np.isfinite(finite)]
    if not finite.size:
        return 0.0, 1.0
    lo, hi = float(finite.min()), float(finite.max())
    return (lo, hi) if hi > lo else (lo, lo + 1.0)
