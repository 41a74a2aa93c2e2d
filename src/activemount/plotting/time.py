"""Plots of time-domain runs and their summaries: traces, RMS bars, RMS change bars, error
convergence and amplitude spectra.

The results are duck-typed: a simulation has ``timepts``, ``outputs``, ``window(t0, t1)`` and
``result[name]``; a scenario ``before``, ``after``, ``window``, ``switch_on``,
``settling_time``; an adaptive run ``timepts``, ``error``, ``error_before``, ``envelope()``,
``y_before``, ``y_after``, ``fs``, ``window``, ``algorithm`` ...; anything with ``outputs``,
``rms_before`` and ``rms_after`` has RMS bars.  Display labels of the positions come as
``labels`` (the results' ``.plot()`` pass their topology's).
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import ActivemountError
from .base import Layout, label


def time_plot(result, ax=None, after=None, window=None, positions=None, labels=None, title="",
              save=None):
    """Time traces per position, before (and after) control.

    Parameters
    ----------
    result : SimulationResult or ScenarioResult
        A simulation (``after``: optionally the controlled one), or a scenario (its before
        and after runs, over its RMS window unless ``window`` is given; a scenario whose
        control switches on late shows the switch-on transient instead, the switch-on time
        marked).
    ax : Axes or array of Axes, optional
        One per position.
    after : SimulationResult, optional
        The controlled run beside a simulation.
    window : (float, float), optional
        Time window [s]; default the scenario's RMS window (or its transient, see above), or
        the whole simulation.
    positions : sequence of str, optional
        Default: every position.
    labels : mapping of str to str, optional
        Display label of each position; default the names.
    title : str, optional
    save : str or Path, optional
        Write the figure there; a figure created here is then closed.

    Returns
    -------
    PlotResult
    """
    before = result
    t_on = 0.0
    if hasattr(result, "before"):  # a ScenarioResult
        before = result.before
        after = result.after if after is None else after
        t_on = result.switch_on if result.after is not None else 0.0
        if window is None:
            window = _transient_window(result) if t_on > 0 else result.window
    positions = list(positions or before.outputs)
    sl = before.window(*window) if window is not None else slice(None)
    t = before.timepts[sl]
    lay = Layout(ax, (len(positions), 1), (8, 1.9 * len(positions)), "one per position",
                 sharex=True)
    axes = lay.axes
    for a, name in zip(axes[:, 0], positions, strict=True):
        scale = 1e6
        a.plot(t, before[name][sl] * scale, color="0.45", lw=1.2, label="before control")
        if after is not None:
            a.plot(t, after[name][sl] * scale, color="C3", lw=1.2, label="after control")
        a.set_ylabel("[µm]")
        a.set_title(label(labels, name), fontsize=9, loc="left")
        a.grid(alpha=0.3)
        if t_on > 0 and t[0] <= t_on <= t[-1]:
            a.axvline(t_on, color="k", ls="--", lw=0.9, label=f"control on, {t_on:g} s")
    lay.legend(axes[0, 0], loc="upper right", fontsize=8)
    axes[-1, 0].set_xlabel("time [s]")
    if title:
        lay.fig.suptitle(title, fontsize=11)
    return lay.finish(save)


def _transient_window(scenario) -> tuple:
    """From a little before the switch-on to 1.25 x the slowest settling time after it (at
    least 0.1 s; to the end when a position has not settled)."""
    t_on, t_end = scenario.switch_on, float(scenario.before.timepts[-1])
    settle = list((scenario.settling_time or {}).values())
    span = 0.1 if not settle else (t_end - t_on if None in settle else
                                   max(0.1, 1.25 * max(settle)))
    return max(0.0, t_on - 0.02), min(t_end, t_on + span)


def rms_bars_plot(result, ax=None, title="", save=None):
    """Grouped bars of steady-state RMS [µm] before/after control per position, log scale.

    Parameters
    ----------
    result : CaseResult, ScenarioResult or LSControlResult
        Anything with ``outputs``, ``rms_before`` and ``rms_after`` [m].
    ax : Axes, optional
    title : str, optional
    save : str or Path, optional

    Returns
    -------
    PlotResult
    """
    names = list(result.outputs)
    x = np.arange(len(names))
    lay = Layout(ax, (1, 1), (8, 3.5), "one")
    a = lay.axes[0, 0]
    a.bar(x - 0.2, np.asarray(result.rms_before) * 1e6, 0.4, label="before control",
          color="0.6")
    if result.rms_after is not None:
        a.bar(x + 0.2, np.maximum(np.asarray(result.rms_after) * 1e6, 1e-12), 0.4,
              label="after control", color="C3")
    a.set_xticks(x, names)
    a.set_yscale("log")
    a.set_ylabel("steady-state RMS [µm]")
    a.set_xlabel("position")
    a.set_title(title, fontsize=10)
    lay.legend(a, fontsize=8)
    a.grid(alpha=0.3, axis="y")
    return lay.finish(save)


def _change_values(value, names) -> np.ndarray:
    """% change per position of a result (by name) or of an array aligned with ``names``."""
    if hasattr(value, "change_pct"):
        outs = list(value.outputs)
        ch = np.asarray(value.change_pct, float)
        return np.array([ch[outs.index(n)] for n in names])
    return np.asarray(value, float)


def change_bars_plot(panels, ax=None, positions=None, title="", save=None):
    """Grouped bars of the RMS change after control [%] per position, one panel per group.

    Parameters
    ----------
    panels : mapping of str to mapping of str to result or array_like
        Panel title (e.g. ``"Case 1"``) -> series label (e.g. ``"ours"``, ``"reference"``)
        -> a result with ``change_pct`` and ``outputs`` (CaseResult, ScenarioResult,
        AdaptiveResult, LSControlResult), or reference values [%] per position in the order
        of ``positions`` (NaN for no value).
    ax : Axes or array of Axes, optional
        One per panel.
    positions : sequence of str, optional
        Bar groups; default the outputs of the first result in ``panels``.
    title : str, optional
    save : str or Path, optional

    Returns
    -------
    PlotResult
        Symmetric-log y axis: -100 % is a perfect reduction, increases can be large.
    """
    if positions is None:
        found = [v for series in panels.values() for v in series.values()
                 if hasattr(v, "change_pct")]
        if not found:
            raise ActivemountError("positions: give the position names when no panel holds "
                                   "a result object")
        positions = found[0].outputs
    names = list(positions)
    x = np.arange(len(names))
    lay = Layout(ax, (len(panels), 1), (9, 2.4 * len(panels) + 0.6), "one per panel",
                 sharex=True)
    axes = lay.axes
    for a, (ptitle, series) in zip(axes[:, 0], panels.items(), strict=True):
        width = 0.8 / max(len(series), 1)
        for i, (lab, vals) in enumerate(series.items()):
            v = _change_values(vals, names)
            a.bar(x - 0.4 + (i + 0.5) * width, np.nan_to_num(v, nan=0.0), width,
                  color=f"C{i}" if i else "C3", label=lab)
        a.axhline(0, color="k", lw=0.8)
        a.axhline(-100, color="0.4", lw=0.8, ls=":", label="-100 % (zeroed)")
        a.set_yscale("symlog", linthresh=10)
        a.set_ylabel("RMS change [%]")
        a.set_title(ptitle, fontsize=9, loc="left")
        a.grid(alpha=0.3, axis="y")
        lay.legend(a, fontsize=7, loc="upper left", ncol=len(series) + 1)
    axes[-1, 0].set_xticks(x, names)
    axes[-1, 0].set_xlabel("position")
    lay.suptitle(title, "RMS change after control", fontsize=11)
    return lay.finish(save)


def error_convergence_plot(result, ax=None, title="", save=None):
    """Error-sensor signal before/after control and its moving RMS.

    A run the divergence guard stopped is drawn up to where it stopped, that time marked and
    its measured cause (``result.diagnosis().cause``) named.

    Parameters
    ----------
    result : AdaptiveResult
    ax : array of 2 Axes, optional
        Signal, moving RMS.
    title : str, optional
        Default: the algorithm's name.
    save : str or Path, optional

    Returns
    -------
    PlotResult
    """
    t = result.timepts[:result.n_done]
    lay = Layout(ax, (2, 1), (8, 5.5), "signal, moving RMS", sharex=True)
    ax1, ax2 = lay.axes[:, 0]
    ax1.plot(t, result.error_before[:result.n_done] * 1e6, color="0.6", lw=0.6,
             label="without control")
    ax1.plot(t, result.error[:result.n_done] * 1e6, color="C3", lw=0.6, label="with control")
    ax1.set_ylabel(f"error {','.join(result.sensors)} [µm]")
    lay.legend(ax1, loc="upper right", fontsize=8)
    te, b, a = result.envelope()
    ax2.semilogy(te, b * 1e6, color="0.45", label="without control")
    ax2.semilogy(te, np.maximum(a, 1e-30) * 1e6, color="C3", label="with control")
    ax2.set_ylabel("moving RMS, 50 ms [µm]")
    ax2.set_xlabel("time [s]")
    stop = result.diverged_at
    cause = None
    if stop is not None and getattr(result, "secondary_path", None) is not None:
        cause = result.diagnosis().cause
    for x in (ax1, ax2):
        if result.switch_on > 0:
            x.axvline(result.switch_on, color="k", ls="--", lw=0.8)
        if stop is not None:
            x.axvline(stop, color="C3", ls=":", lw=1.5,
                      label=f"diverged at {stop:.4g} s" + (f" ({cause})" if cause else ""))
        x.grid(alpha=0.3)
    lay.legend(ax2, loc="lower left", fontsize=8)
    default = f"{result.algorithm.name}: error convergence"
    if stop is not None:
        title = (title or default) + (f"\ndiverged at {stop:.4g} s (|force| > "
                                      f"{result.algorithm.max_force:g} N)"
                                      + (f", cause: {cause.replace('_', ' ')}" if cause else ""))
    lay.suptitle(title, default, fontsize=11)
    return lay.finish(save)


def spectra_plot(result, ax=None, positions=None, band=(300.0, 500.0), seconds=1.0,
                 labels=None, title="", save=None):
    """Amplitude spectra before/after control per position in dB.

    Each panel is ``20 log10(A / 1 µm)`` of the amplitude spectrum of the last ``seconds``
    before the window end: Hann window, amplitude scaling ``2 |X_k| / sum(w)`` (a tone of
    amplitude A µm reads 20 log10 A dB re 1 µm, between bins up to the window's 1.4 dB
    scalloping).  The reference frequencies of the algorithm are marked; a quadratic position
    (a horizontal trend: its linear part at f, a mean and a second harmonic) is drawn from
    ``band[0]`` to ``2 band[1]``, its 2f lines marked too.

    Parameters
    ----------
    result : AdaptiveResult
        Its ``quadratic`` flags say which positions are quadratic (None: none).
    ax : Axes or array of Axes, optional
        One per position.
    positions : sequence of str, optional
        Default: every position (the quadratic ones at 2f).
    band : (float, float)
        Frequency range [Hz] of the displacement panels.
    seconds : float
        Length [s] of the analysed record.
    labels : mapping of str to str, optional
        Display label of each position; default the names.
    title : str, optional
    save : str or Path, optional

    Returns
    -------
    PlotResult
    """
    flags = getattr(result, "quadratic", None) or (False,) * len(result.outputs)
    quad = dict(zip(result.outputs, flags, strict=True))
    positions = list(positions or result.outputs)
    refs = np.asarray(result.algorithm.frequencies_hz, float)
    t1 = result.window[1]
    i0, i1 = (int(math.ceil(t * result.fs - 1e-9)) for t in (max(t1 - seconds, 0.0), t1))
    sl = slice(i0, i1)
    n = sl.stop - sl.start
    win = np.hanning(n)
    f = np.fft.rfftfreq(n, 1 / result.fs)
    lay = Layout(ax, (len(positions), 1), (8, 1.9 * len(positions)), "one per position")
    axes = lay.axes
    for a, name in zip(axes[:, 0], positions, strict=True):
        j = result.outputs.index(name)
        sel = (f >= band[0]) & (f <= (2.0 if quad[name] else 1.0) * band[1])
        for y, color, text in ((result.y_before, "0.45", "without control"),
                               (result.y_after, "C3", "with control")):
            amp = 2 * np.abs(np.fft.rfft(y[sl, j] * win)) / win.sum()
            a.plot(f[sel], 20 * np.log10(np.maximum(amp[sel] * 1e6, 1e-15)), color=color, lw=1,
                   label=text)
        marks = [(refs, "C0", "reference")] + ([(2 * refs, "C2", "2f")] if quad[name] else [])
        for freqs, color, text in marks:
            for i, fr in enumerate(freqs):
                a.axvline(fr, color=color, ls=":", lw=0.9, label=text if i == 0 else None)
        a.set_ylabel("[dB re 1 µm]")
        a.set_title(label(labels, name) + (" — quadratic: f and its 2f content"
                                           if quad[name] else ""),
                    fontsize=9, loc="left")
        a.grid(alpha=0.3)
        a.set_xlabel("frequency [Hz]", fontsize=8)
        if quad[name] or a is axes[0, 0]:
            lay.legend(a, loc="upper right", fontsize=7)
    lay.suptitle(title, "amplitude spectra", fontsize=11)
    lay.fig.text(0.01, 0.002, f"Hann window over the last {seconds:g} s, amplitude scaling "
                              f"2|X|/sum(w) (a tone of amplitude A reads 20 log10(A / 1 µm))",
                 fontsize=7, color="0.3")
    return lay.finish(save)


__all__ = ["change_bars_plot", "error_convergence_plot", "rms_bars_plot", "spectra_plot",
           "time_plot"]
