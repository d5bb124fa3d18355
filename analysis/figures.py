"""Shared plotting helpers: headless (Agg), one consistent style, ``save(fig, path)``.

Figures are built on :class:`matplotlib.figure.Figure` with an Agg canvas
directly, never through ``pyplot``: no GUI backend is ever selected, no global
figure registry fills up in long CI runs, and plotting is safe in worker
threads. Use::

    from analysis import figures
    with figures.styled():
        fig, (ax1, ax2) = figures.new_figure(2, 1, sharex=True)
        ...
    figures.save(fig, run.path / "figures" / "name.png")
"""

from __future__ import annotations

import contextlib
from pathlib import Path
from typing import Iterator

import matplotlib
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

__all__ = ["STYLE", "COLORS", "DPI", "styled", "new_figure", "save", "decimate"]

#: Resolution of saved PNGs.
DPI = 110

#: Named colours used across experiments (colour-blind safe, Okabe & Ito 2008).
COLORS = {
    "data": "#0072B2",
    "reference": "#000000",
    "tolerance": "#009E73",
    "limit": "#D55E00",
    "secondary": "#E69F00",
    "muted": "#999999",
    "pass": "#1a7f37",
    "fail": "#cf222e",
}

#: rcParams applied while a figure is built (see :func:`styled`).
STYLE = {
    "figure.figsize": (8.0, 4.5),
    "figure.dpi": DPI,
    "savefig.dpi": DPI,
    "font.size": 9.0,
    "axes.titlesize": 10.0,
    "axes.labelsize": 9.0,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "grid.linewidth": 0.6,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "lines.linewidth": 1.0,
    "legend.fontsize": 8.0,
    "legend.frameon": False,
    "axes.prop_cycle": matplotlib.cycler(
        color=["#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#F0E442", "#000000"]
    ),
}


@contextlib.contextmanager
def styled() -> Iterator[None]:
    """Context in which figures get the benchctl style (rcParams are read at creation)."""
    with matplotlib.rc_context(STYLE):
        yield


def new_figure(
    nrows: int = 1,
    ncols: int = 1,
    *,
    figsize: tuple[float, float] | None = None,
    squeeze: bool = True,
    margins: dict | None = None,
    **subplot_kw,
) -> tuple[Figure, object]:
    """A new Agg-backed figure and its axes (``Figure.subplots`` semantics).

    Parameters
    ----------
    nrows, ncols : int
        Grid of axes.
    figsize : (float, float), optional
        Inches; default from :data:`STYLE`.
    squeeze : bool
        As in :meth:`matplotlib.figure.Figure.subplots`.
    margins : dict, optional
        Fixed subplot parameters (``left``, ``right``, ``bottom``, ``top``, ``hspace``, ``wspace``: fractions
        of the figure) instead of matplotlib's constrained layout. The constrained layout measures every
        label's extent in an extra drawing pass before the real one: a third of the time of saving the
        main job's three figures. A figure whose labels are known (the positioning figures, drawn after
        every run) gives its margins; others keep the layout.
    **subplot_kw
        Passed on to ``Figure.subplots`` (``sharex``, ``gridspec_kw``, ...).
    """
    with styled():
        fig = Figure(figsize=figsize or STYLE["figure.figsize"], dpi=DPI, layout=None if margins else "constrained")
        FigureCanvasAgg(fig)
        axes = fig.subplots(nrows, ncols, squeeze=squeeze, **subplot_kw)
        if margins:
            fig.subplots_adjust(**margins)
    return fig, axes


def save(fig: Figure, path: str | Path) -> Path:
    """Write ``fig`` as PNG to ``path`` (parent folders created) and release it.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure; an Agg canvas is attached if it has none. It is cleared after saving.
    path : str or Path
        The PNG file to write, at :data:`DPI`.

    Returns
    -------
    Path
        The written file.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if fig.canvas is None or not isinstance(fig.canvas, FigureCanvasAgg):
        FigureCanvasAgg(fig)
    with styled():
        fig.savefig(path, format="png", dpi=DPI)
    fig.clear()
    return path


def decimate(a: np.ndarray, step: int) -> np.ndarray:
    """Every ``step``-th sample, always keeping the last one (plotting only, never metrics).

    Parameters
    ----------
    a : array_like
        Samples (flattened order if multidimensional).
    step : int
        Keep every ``step``-th sample; ``step <= 1`` keeps all. Arrays of two samples or fewer are returned whole.

    Returns
    -------
    numpy.ndarray
        The kept samples: indices ``0, step, 2 step, ...`` plus the last one.
    """
    a = np.asarray(a)
    if step <= 1 or a.size <= 2:
        return a
    idx = np.arange(0, a.size, step)
    if idx[-1] != a.size - 1:
        idx = np.append(idx, a.size - 1)
    return a[idx]
