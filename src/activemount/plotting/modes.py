"""Plots of a model's modes: the undamped mode shapes over the DOFs.

The modal result is duck-typed: ``dofs`` and ``modes``, each mode with ``shape``,
``freq_hz`` and ``zero_stiffness``.
"""

from __future__ import annotations

import numpy as np

from .base import LINESTYLES, Layout


def mode_shapes_plot(modal, ax=None, title="", save=None):
    """Mode shapes over the DOFs (largest entry +1), one line per mode.

    Parameters
    ----------
    modal : ModalResult
    ax : Axes, optional
    title : str, optional
        Default: "undamped mode shapes".
    save : str or Path, optional
        Write the figure there; a figure created here is then closed.

    Returns
    -------
    PlotResult
    """
    lay = Layout(ax, (1, 1), (8, 3.6), "one")
    a = lay.axes[0, 0]
    x = np.arange(len(modal.dofs))
    for i, m in enumerate(modal.modes, 1):
        note = " (zero stiffness)" if m.zero_stiffness else ""
        a.plot(x, m.shape, marker="o", lw=1.2, ls=LINESTYLES[(i - 1) % len(LINESTYLES)],
               label=f"mode {i}: {m.freq_hz:.4g} Hz{note}")
    a.axhline(0.0, color="0.3", lw=0.8)
    a.set_xticks(x, list(modal.dofs))
    a.set_xlabel("DOF")
    a.set_ylabel("shape [-] (largest entry +1)")
    a.set_title(title or "undamped mode shapes", fontsize=10)
    lay.legend(a, fontsize=7, loc="best")
    a.grid(alpha=0.3)
    return lay.finish(save)


__all__ = ["mode_shapes_plot"]
