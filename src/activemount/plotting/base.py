"""What every plot shares: the :class:`PlotResult` it returns, the :class:`Layout` of its Axes
and the one atomic :func:`savefig`.

A plot function ``<thing>_plot(result, ax=None, ...)`` draws on the Axes given as ``ax=``
(one Axes, or an array of them for multi-panel plots) or on a new figure when none is given,
and returns a :class:`PlotResult` holding the figure, the Axes and the artists drawn on each
(cf. python-control's ``bode_plot(...) -> ControlPlot``).  ``save=PATH`` writes the figure
(:func:`savefig`) and closes it when it was created here.  matplotlib is imported on first
use, so importing :mod:`activemount.plotting` costs nothing.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..atomic import atomic_path
from ..errors import ActivemountError

#: line styles cycled over the series of a plot (told apart in print, not by colour only)
LINESTYLES = ("-", "--", "-.", ":")
#: resolution of a saved raster figure [dots per inch]
DPI = 120


def pyplot():
    """``matplotlib.pyplot``, on the non-interactive Agg backend unless ``MPLBACKEND`` is
    set (imported on first use).

    Returns
    -------
    module
    """
    import matplotlib

    if os.environ.get("MPLBACKEND") is None:
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def savefig(figure, path) -> Path:
    """Write ``figure`` atomically (:mod:`activemount.atomic`): a reader never sees a partial
    PNG, PDF or SVG.

    Parameters
    ----------
    figure : matplotlib.figure.Figure
    path : str or Path
        The format follows the suffix (``.png``, ``.pdf``, ``.svg``; none: PNG).

    Returns
    -------
    Path
        ``path``.
    """
    path = Path(path)
    with atomic_path(path) as tmp:
        figure.savefig(tmp, dpi=DPI, format=path.suffix.lstrip(".") or "png")
    return path


@dataclass
class PlotResult:
    """What a plot function drew (cf. python-control's ``ControlPlot``).

    Attributes
    ----------
    figure : matplotlib.figure.Figure
        The figure holding the Axes (the caller's when ``ax=`` was given).
    axes : ndarray of Axes, 2-D
        The Axes in their layout (rows x columns).
    lines : ndarray of list, the shape of ``axes``
        The artists this call drew on each Axes (Line2D, BarContainer, collections, patches).
    legend : list of matplotlib.legend.Legend
    info : dict
        What a plot reports beyond its artists, documented by each plot function (e.g. the
        colour mesh of a Campbell diagram, the lines of each output of a Bode plot, what a
        sweep plot chose to draw); empty for most.
    """

    figure: object
    axes: np.ndarray
    lines: np.ndarray
    legend: list = field(default_factory=list)
    info: dict = field(default_factory=dict)

    @property
    def artists(self) -> list:
        """Every artist drawn, Axes by Axes."""
        return [a for group in self.lines.flat for a in group]

    def savefig(self, path) -> Path:
        """Write the figure atomically (:func:`savefig`; PNG, PDF or SVG by the suffix).

        Parameters
        ----------
        path : str or Path

        Returns
        -------
        Path
        """
        return savefig(self.figure, path)


def _drawn(ax) -> list:
    """The data artists on an Axes: lines, bar containers, collections, other patches."""
    in_bars = {id(p) for c in ax.containers for p in c}
    return [*ax.lines, *ax.containers, *ax.collections, *ax.images,
            *(p for p in ax.patches if id(p) not in in_bars)]


class Layout:
    """The Axes of one plot: the caller's (``ax=``) or those of a new figure.

    Parameters
    ----------
    ax : None, Axes or array_like of Axes
        The caller's Axes, or None for a new figure.
    shape : (int, int)
        Rows and columns of a new figure.
    figsize : (float, float)
        Size of a new figure [in].
    what : str
        What the Axes are for, named in the error when the caller gives the wrong number.
    need : int, optional
        How many Axes the caller gives (default ``rows x columns``); they are arranged as
        ``shape`` when the counts agree, else as one column.
    **subplots
        Passed to ``pyplot.subplots`` for a new figure (``sharex``, ``layout``, ...); a new
        figure without a ``layout`` engine is laid out tightly on :meth:`finish`.

    Attributes
    ----------
    fig : matplotlib.figure.Figure
    axes : ndarray of Axes, 2-D
    created : bool
        Whether the figure was created here.
    """

    def __init__(self, ax, shape, figsize, what: str, need: int | None = None, **subplots):
        need = shape[0] * shape[1] if need is None else need
        if ax is None:
            self.fig, self.axes = pyplot().subplots(*shape, figsize=figsize, squeeze=False,
                                                    **subplots)
            self.created = True
        else:
            given = list(np.ravel(np.asarray(ax, dtype=object)))
            if len(given) != need or not all(hasattr(a, "get_figure") for a in given):
                raise ActivemountError(f"ax: this plot draws on {need} matplotlib Axes "
                                       f"({what}); got {len(given)} object(s)")
            self.axes = np.empty(shape if need == shape[0] * shape[1] else (need, 1), object)
            for i, a in enumerate(given):
                self.axes.flat[i] = a
            self.fig = given[0].figure
            self.created = False
        self._tight = "layout" not in subplots
        self._seen = [{id(a) for a in _drawn(x)} for x in self.axes.flat]
        self.legends = []

    def legend(self, ax, *args, **kw):
        """``ax.legend(*args, **kw)``, recorded in the result's ``legend``.

        Parameters
        ----------
        ax : matplotlib Axes
        *args, **kw
            Passed to ``ax.legend``.

        Returns
        -------
        matplotlib.legend.Legend
        """
        leg = ax.legend(*args, **kw)
        self.legends.append(leg)
        return leg

    def suptitle(self, title, default="", **kw):
        """The figure title: ``title``, else ``default`` on a figure created here only.

        Parameters
        ----------
        title : str
        default : str
        **kw
            Passed to ``Figure.suptitle``.
        """
        text = title or (default if self.created else "")
        if text:
            self.fig.suptitle(text, **kw)

    def finish(self, save=None, info: dict | None = None) -> PlotResult:
        """Lay out a new figure, save when asked (closing a new figure), collect the artists.

        Parameters
        ----------
        save : str or Path, optional
            Write the figure there (:func:`savefig`).
        info : dict, optional
            The result's :attr:`PlotResult.info`.

        Returns
        -------
        PlotResult
        """
        lines = np.empty(self.axes.shape, dtype=object)
        for i, x in enumerate(self.axes.flat):
            lines.flat[i] = [a for a in _drawn(x) if id(a) not in self._seen[i]]
        if self.created and self._tight:
            self.fig.tight_layout()
        if save is not None:
            savefig(self.fig, save)
            if self.created:
                pyplot().close(self.fig)
        return PlotResult(self.fig, self.axes, lines, self.legends, dict(info or {}))


def label(labels, name: str) -> str:
    """The display label of a position.

    Parameters
    ----------
    labels : mapping of str to str or None
        E.g. a model's ``output_labels``; None: every name is its own label.
    name : str

    Returns
    -------
    str
        ``labels[name]``, else ``name``.
    """
    return (labels or {}).get(name, name)


__all__ = ["DPI", "LINESTYLES", "Layout", "PlotResult", "label", "pyplot", "savefig"]
