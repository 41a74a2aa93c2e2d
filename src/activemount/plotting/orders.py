"""Plots of engine run-ups: order cuts over rpm, Campbell diagrams, actuator force per order.

The run-up is duck-typed (:class:`activemount.orders.results.RunupResult`): ``orders``,
``sensors``, ``actuators``, ``outputs``, ``rpm``, ``cut_index()``,
``order_amplitudes(which, order)``, ``force_amplitudes(order)``, ``optimum()``,
``campbell(position, which, nperseg)``, ``force_limit``, ``topology``, ``algorithm``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import validation
from .base import Layout

#: A least-squares residual below this fraction of the uncontrolled response is zero (round-off).
ZERO_RTOL = 1e-9


def _order(o) -> str:
    """An order as the run-up's JSON keys it: ``2.0 -> "2"``, ``1.5 -> "1.5"``."""
    return f"{o:g}"


def _layout(ax) -> Layout:
    return Layout(ax, (1, 1), (7, 4), "one", layout="constrained")


def order_cuts_plot(result, ax=None, position=None, orders=None, bound: bool = True,
                    save=None):
    """Amplitude of each order against rpm before and after control, one panel per position
    (default: every error sensor).

    The first ``result.skip_s`` seconds (the start-up the metrics exclude, the controller
    still converging) are drawn lighter; the largest residual after control that the run's
    JSON reports (``result.largest_residual``, when the result has it) is marked.  A
    least-squares optimum that zeroes the position (as many actuators as sensors) cannot
    show on a log axis: a note in the panel says so instead of a legend entry.

    Parameters
    ----------
    result : RunupResult
    ax : Axes or array of Axes, optional
        One per position.
    position : str or sequence of str, optional
        Default: every error sensor.
    orders : sequence of float, optional
        Default: every order of the run.
    bound : bool
        Also the steady-state least-squares residual per rpm (when the position is an error
        sensor and the run has its model).
    save : str or Path, optional
        Write the figure there; a figure created here is then closed.

    Returns
    -------
    PlotResult
        Its artists are the Line2D of each order (before, after[, optimum]).
    """
    if position is None:
        positions = list(result.sensors)
    elif isinstance(position, str):
        positions = [position]
    else:
        positions = list(position)
    cols = [validation.position(result, p) for p in positions]
    lay = Layout(ax, (len(positions), 1), (7, 4 * len(positions)), "one per position",
                 layout="constrained")
    idx = result.cut_index()
    rpm = result.rpm[idx]
    skip = float(getattr(result, "skip_s", 0.0))
    early = result.timepts[idx] < skip - 1e-12
    opt = result.optimum() if bound and result.model is not None else None
    for a, pos, j in zip(lay.axes[:, 0], positions, cols, strict=True):
        zero = []
        for n, o in enumerate(orders or result.orders):
            lab = _order(o)
            b = np.abs(result.order_amplitudes("before", o)[idx, j]) * 1e6
            af = np.abs(result.order_amplitudes("after", o)[idx, j]) * 1e6
            a.plot(rpm, b, "--", color=f"C{n}", label=f"order {lab} before")
            late = np.where(early, np.nan, af)
            a.plot(rpm, late, "-", color=f"C{n}", label=f"order {lab} after ({result.algorithm})")
            if early.any():
                a.plot(rpm, np.where(early | np.roll(early, 1), af, np.nan), "-",
                       color=f"C{n}", alpha=0.35)
            if opt is not None and pos in result.sensors:
                k = result.orders.index(float(o))
                s = result.sensors.index(pos)
                r = np.abs(opt.residual[:, k, s]) * 1e6
                if r.max() > ZERO_RTOL * np.abs(opt.uncontrolled[:, k, s]).max() * 1e6:
                    a.plot(rpm, r, ":", color=f"C{n}", label=f"order {lab} LS optimum")
                else:
                    zero.append(lab)
            if hasattr(result, "largest_residual") and pos in result.sensors:
                top = result.largest_residual(o)
                if top["sensor"] == pos:
                    a.plot([top["rpm"]], [top["residual_um"]], "x", color=f"C{n}", ms=8,
                           label=f"order {lab} largest residual, {top['residual_um']:.3g} µm "
                                 f"at {top['rpm']:,.0f} rpm")
        notes = []
        if early.any():
            notes.append(f"lighter: the first {skip:g} s (start-up, not in the attenuation)")
        if zero:
            notes.append(f"LS optimum of order {', '.join(zero)}: zero residual at every rpm "
                         f"(not drawn on a log axis)")
        if notes:
            a.text(0.01, 0.01, "\n".join(notes), transform=a.transAxes, fontsize=7,
                   va="bottom", ha="left", color="0.3")
        a.set_yscale("log")
        a.set_xlabel("engine speed [rpm]")
        a.set_ylabel(f"order amplitude at {pos} [µm]")
        a.set_title(f"{result.topology}: order cuts at {pos} (tracked DFT, "
                    f"{result.window_revs:g} rev)")
        a.grid(True, which="both", alpha=0.3)
        lay.legend(a, fontsize=7)
    return lay.finish(save)


@dataclass(frozen=True)
class CampbellOptions:
    """How :func:`campbell_plot` computes and colours the diagram.

    Parameters
    ----------
    nperseg : int, optional
        STFT segment length [samples] (default about 0.2 s, a power of two).
    fmax : float, optional
        Highest frequency drawn [Hz] (default 1.5 x the highest order frequency, at most
        fs / 2).
    order_lines : bool
        Draw the order lines f = o rpm / 60.
    vmax : float, optional
        Top of the colour scale [dB re 1 um] (default the largest value; give the same to
        compare before with after).
    span_db : float
        The colour scale spans this far below ``vmax`` [dB].
    colorbar : bool
    """

    nperseg: int | None = None
    fmax: float | None = None
    order_lines: bool = True
    vmax: float | None = None
    span_db: float = 80.0
    colorbar: bool = True

    def __post_init__(self):
        if self.nperseg is not None:
            validation.integer(self.nperseg, "nperseg", minimum=2)
        if self.fmax is not None:
            validation.positive(self.fmax, "fmax", "Hz")
        if self.vmax is not None:
            validation.finite(self.vmax, "vmax", "dB")
        validation.positive(self.span_db, "span_db", "dB")


def campbell_plot(result, ax=None, position: str | None = None, which: str = "before",
                  options: CampbellOptions | None = None, save=None):
    """Campbell / waterfall diagram (STFT in dB re 1 um) of ``position`` with the order lines.

    The x axis is the rpm when it is monotonic, else the time; the colour scale spans
    ``options.span_db`` below ``options.vmax``.

    Parameters
    ----------
    result : RunupResult
    ax : Axes, optional
    position : str, optional
        Default: the first error sensor.
    which : {"before", "after"}
        The run without or with control.
    options : CampbellOptions, optional
    save : str or Path, optional
        Write the figure there; a figure created here is then closed.

    Returns
    -------
    PlotResult
        ``info["mesh"]`` is the QuadMesh (its ``get_clim()`` the colour range),
        ``info["order_lines"]`` the Line2D of the orders.
    """
    opts = options or CampbellOptions()
    position = position or result.sensors[0]
    c = result.campbell(position, which, opts.nperseg)
    lay = _layout(ax)
    ax = lay.axes[0, 0]
    d = np.diff(c["rpm"])
    by_rpm = c["rpm"].size > 1 and (np.all(d > 0) or np.all(d < 0))
    x = c["rpm"] if by_rpm else c["t"]
    fmax = opts.fmax or min(result.fs / 2, 1.5 * result.excitation.max_freq_hz)
    sel = c["f"] <= fmax
    db = c["db"][sel]
    top = float(np.nanmax(db)) if opts.vmax is None else float(opts.vmax)
    mesh = ax.pcolormesh(x, c["f"][sel], db, shading="nearest", vmin=top - opts.span_db,
                         vmax=top, cmap="viridis")
    lines = []
    if opts.order_lines:
        for o in result.orders:
            (ln,) = ax.plot(x, o * c["rpm"] / 60, "w--", lw=0.8)
            ax.annotate(_order(o), (x[-1], o * c["rpm"][-1] / 60), color="w",
                        fontsize=8, ha="right", va="bottom")
            lines.append(ln)
    ax.set_ylim(0, fmax)
    ax.set_xlabel("engine speed [rpm]" if by_rpm else "time [s]")
    ax.set_ylabel("frequency [Hz]")
    ax.set_title(f"{result.topology}: {position} {which} control, dB re 1 µm")
    if opts.colorbar:
        ax.figure.colorbar(mesh, ax=ax, label="amplitude [dB re 1 µm]")
    return lay.finish(save, {"mesh": mesh, "order_lines": lines})


def force_orders_plot(result, ax=None, bound: bool = True, save=None):
    """Actuator force of each order against rpm (tracked DFT of the force), with the force
    limit and (``bound``) the least-squares force per rpm.

    Parameters
    ----------
    result : RunupResult
    ax : Axes, optional
    bound : bool
        Also the least-squares force per rpm (when the run has its model).
    save : str or Path, optional

    Returns
    -------
    PlotResult
        Its last artist is the force-limit line.
    """
    lay = _layout(ax)
    ax = lay.axes[0, 0]
    idx = result.cut_index()
    rpm = result.rpm[idx]
    n = 0
    opt = result.optimum() if bound and result.model is not None else None
    for k, o in enumerate(result.orders):
        F = np.abs(result.force_amplitudes(o)[idx])
        for a, act in enumerate(result.actuators):
            ax.plot(rpm, F[:, a], "-", color=f"C{n}", label=f"{act} order {_order(o)}")
            if opt is not None:
                ax.plot(rpm, np.abs(opt.forces[:, k, a]), ":", color=f"C{n}",
                        label=f"{act} order {_order(o)} LS optimum")
            n += 1
    ax.axhline(result.force_limit, color="k", lw=1.2, ls="-.",
               label=f"force limit {result.force_limit:g} N")
    ax.set_yscale("log")
    ax.set_xlabel("engine speed [rpm]")
    ax.set_ylabel("actuator force amplitude [N]")
    ax.set_title(f"{result.topology}: actuator force per order ({result.algorithm})")
    ax.grid(True, which="both", alpha=0.3)
    lay.legend(ax, fontsize=7)
    return lay.finish(save)


__all__ = ["CampbellOptions", "campbell_plot", "force_orders_plot", "order_cuts_plot"]
