"""Figures of measured results: a fit's measured and fitted Bode curves, a mount's k*.

Duck-typed like the rest of :mod:`activemount.plotting` (no import of the result classes): each
``*_plot(result, ax=None, save=None, title=None)`` draws on the caller's Axes or a new figure
and returns a :class:`~activemount.plotting.base.PlotResult`.
"""

from __future__ import annotations

import numpy as np

from .base import Layout


def fit_plot(result, ax=None, save=None, title: str | None = None):
    """Measured (markers) and fitted (lines) Bode curves of every channel of a fit.

    Parameters
    ----------
    result : FitResult
        Uses ``measurements``, ``fitted()``, ``topology``, ``names`` and
        ``residual_rms_rel``.
    ax : matplotlib Axes, pair of Axes, or None
        None (a new figure, magnitude above phase), a pair (magnitude axes, phase axes), or
        one Axes (magnitude only).
    save : str or Path, optional
        Write the figure (PNG, PDF, SVG).
    title : str, optional
        The magnitude axes' title (default: the parameters and the residual).

    Returns
    -------
    PlotResult
    """
    n = 1 if hasattr(ax, "get_figure") else 2
    what = "magnitude" + (" and phase" if n == 2 else "")
    lay = Layout(ax, (n, 1), (8, 3 * n), what, sharex=True)
    am_ = lay.axes[0, 0]
    ap_ = lay.axes[1, 0] if n == 2 else None
    for m, H in zip(result.measurements, result.fitted(), strict=True):
        for j, (o, i) in enumerate(m.channels):
            lab = f"{o}/{i}"
            pts = am_.loglog(m.freq_hz, np.abs(m.frf[:, j]), ".", ms=3, label=f"measured {lab}")[0]
            am_.loglog(m.freq_hz, np.abs(H[:, j]), "-", color=pts.get_color(), label=f"fitted {lab}")
            if ap_ is not None:
                ap_.semilogx(m.freq_hz, np.degrees(np.angle(m.frf[:, j])), ".", ms=3,
                             color=pts.get_color())
                ap_.semilogx(m.freq_hz, np.degrees(np.angle(H[:, j])), "-", color=pts.get_color())
    am_.set_ylabel("|H| [m/N]")
    am_.grid(True, which="both", alpha=0.3)
    lay.legend(am_, fontsize=7, ncol=2)
    am_.set_title(title if title is not None else
                  f"{result.topology}: fit of {', '.join(result.names)} "
                  f"(residual {100 * result.residual_rms_rel:.2g} %)")
    if ap_ is not None:
        ap_.set_ylabel("phase [deg]")
        ap_.set_xlabel("frequency [Hz]")
        ap_.set_ylim(-185, 185)
        ap_.grid(True, which="both", alpha=0.3)
    else:
        am_.set_xlabel("frequency [Hz]")
    return lay.finish(save)


def dynamic_stiffness_plot(result, ax=None, save=None, title: str | None = None):
    """k' and k'' of one mount over its identification band, with the loss factor and the
    coherence below (two Axes, the default).

    Parameters
    ----------
    result : MountIdentification
        Uses ``freq_hz``, ``in_band``, ``dynamic_stiffness``, ``coherence``, ``direct``,
        ``half_power`` and ``source``.
    ax : matplotlib Axes, pair of Axes, or None
        None (a new figure of two rows), a pair, or one Axes (k' and k'' only).
    save : str or Path, optional
        Write the figure (PNG, PDF, SVG).
    title : str, optional
        The first axes' title (default: the file and k* = k' + i k'').

    Returns
    -------
    PlotResult
    """
    n = 1 if hasattr(ax, "get_figure") else 2
    what = "dynamic stiffness" + (", loss factor" if n == 2 else "")
    lay = Layout(ax, (n, 1), (8, 3 * n), what, sharex=True)
    axs = lay.axes[:, 0]
    sel = result.in_band
    f = result.freq_hz[sel]
    ks = result.dynamic_stiffness[sel]
    axs[0].plot(f, ks.real, label="k' (storage)")
    axs[0].plot(f, ks.imag, label="k'' (loss)")
    axs[0].axhline(result.direct["k"], color="0.4", ls="--", lw=0.8, label="direct k")
    if result.half_power:
        axs[0].axhline(result.half_power["k"], color="C3", ls=":", label="half-power k")
    axs[0].set_ylabel("N/m")
    lay.legend(axs[0], fontsize=8)
    axs[0].grid(alpha=0.3)
    axs[0].set_title(title or f"{result.source}: dynamic stiffness k* = k' + i k''")
    if n > 1:
        axs[1].plot(f, ks.imag / ks.real, label="loss factor")
        axs[1].plot(f, result.coherence[sel], label="coherence", alpha=0.6)
        axs[1].set_xlabel("frequency [Hz]")
        lay.legend(axs[1], fontsize=8)
        axs[1].grid(alpha=0.3)
    else:
        axs[0].set_xlabel("frequency [Hz]")
    return lay.finish(save)
