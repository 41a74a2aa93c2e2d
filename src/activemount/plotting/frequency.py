"""Plots over frequency: Bode plots of FRFs, receptances of frequency responses,
transmissibility.

- :func:`bode_plot` draws an FRF (``activemount frf``): magnitude (log, or dB re a stated
  reference) and phase (unwrapped or wrapped) over a log frequency axis, the model's modes
  marked and labelled (:func:`mode_label_texts`: never overprinted), and for an actuator input
  (a secondary path) the phase band where plain NLMS converges shaded.
- :func:`frequency_response_plot` draws the receptance y/F of frequency responses (one, or
  several side by side).
- :func:`transmissibility_plot` draws source -> receiver ratios |y_receiver / y_source|.

The results are duck-typed: an FRF has ``freq_hz``, ``outputs``, ``magnitude``,
``phase_deg``, ``unit``, ``modes``, ``nlms_phase_band`` ...; a frequency response has
``freq``, ``outputs``, ``inputs``, ``topology`` and ``response[name]``.  Display labels of the
positions come as ``labels`` (``FrequencyResponse.plot`` passes the topology's).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from ..errors import ActivemountError
from ..units import db20, db_reference, display_unit
from ..validation import choice
from .base import LINESTYLES, Layout, label


def mark_frequencies(ax, modes=None, mark_hz=None, color="0.5", text="natural frequencies",
                     xlim=None):
    """Dotted lines at natural frequencies, a dashed line at one frequency.

    Parameters
    ----------
    ax : matplotlib Axes
    modes : sequence of float, optional
        Natural frequencies [Hz]; those > 0 and inside ``xlim`` are drawn, the first
        labelled ``text``.
    mark_hz : float, optional
        A frequency [Hz] drawn dashed, labelled with its value.
    color : str
        Colour of the mode lines.
    text : str
        Legend label of the mode lines.
    xlim : (float, float), optional
        Frequency range [Hz] of the axis.
    """
    done = False
    for f in np.atleast_1d(modes if modes is not None else []):
        if f > 0 and (xlim is None or xlim[0] <= f <= xlim[1]):
            ax.axvline(f, color=color, ls=":", lw=1.0, label=None if done else text)
            done = True
    if mark_hz is not None:
        ax.axvline(mark_hz, color="k", ls="--", lw=0.9, label=f"{mark_hz:g} Hz")


def wrapped_phase_deg(z):
    """Phase in (-180, 180] with NaN at the wraps (no vertical lines when plotted).

    Parameters
    ----------
    z : array_like of complex
        Over frequency along the first axis ((NW,) or (NW, NOUT)).

    Returns
    -------
    ndarray of float
        Phase [deg].
    """
    ph = np.degrees(np.angle(z))
    jump = np.abs(np.diff(ph, axis=0)) > 180
    ph = ph.astype(float).copy()
    ph[1:][jump] = np.nan
    return ph


def frequency_axis(ax, xlim=None):
    """Frequency axis limits, major and faint minor grid, plain frequency labels (1, 10, 100
    or 20, 50, 200, ...).

    Parameters
    ----------
    ax : matplotlib Axes
    xlim : (float, float), optional
        Limits [Hz].
    """
    from matplotlib.ticker import FixedLocator, FuncFormatter, NullFormatter

    if xlim is not None:
        ax.set_xlim(*xlim)
    ax.grid(alpha=0.3, which="major")
    ax.grid(alpha=0.08, which="minor")
    if ax.get_xscale() == "log":
        lo, hi = ax.get_xlim()
        if hi / lo <= 300:
            ticks = [m * 10.0**e for e in range(-2, 7) for m in (1, 2, 5) if lo <= m * 10.0**e <= hi]
            ax.xaxis.set_major_locator(FixedLocator(ticks))
        ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
        ax.xaxis.set_minor_formatter(NullFormatter())


# --- Bode plots of FRFs -----------------------------------------------------------------------
def _modes_of(frf, modes):
    """(number, freq_hz) pairs to mark: ``None`` -> the FRF's model modes, False/[] -> none."""
    if modes is None:
        modes = frf.modes
    if modes is False:
        return []
    out = []
    for i, m in enumerate(modes, 1):
        n, f = (int(m[0]), float(m[1])) if isinstance(m, tuple | list) else (i, float(m))
        out.append((n, f))
    return out


def bode_plot(frf, ax=None, db=False, modes=None, nlms_band: bool = True,
              title: str | None = None, save=None, phase: str = "unwrapped"):
    """Bode plot of an FRF (:class:`activemount.model.frf.FRF`).

    Parameters
    ----------
    frf : FRF
    ax : None, a pair of Axes, or one Axes
        None: a new figure with magnitude over phase.  (ax_mag, ax_phase): draw there.  One
        Axes: the magnitude only.
    db : bool, float or str
        Magnitude in dB instead of a log axis: True re 1 unit of the FRF (20 log10 |H|), a
        number (that many units) or a quantity such as ``"1 um/N"``
        (:func:`activemount.units.db_reference`); the reference is stated on the axis.
    modes : None, False or sequence
        None: the model's undamped natural frequencies (dotted lines, labelled "n: f Hz";
        labels of close modes are moved apart, never overprinted, and merged into one label
        per group only where the axis cannot hold them side by side).  A sequence of Hz (or
        (number, Hz) pairs) to mark instead; False or [] for none.
    nlms_band : bool
        Shade the FRF's ``nlms_phase_band`` (an actuator input: the phases where plain NLMS
        converges, the secondary path's receptance phase within +-90 deg of 180 deg mod 360,
        shifted by the quantity's phase).  None for an excitation or a transmissibility.
    title : str, optional
        Default: topology, quantity and input.
    save : str or Path, optional
        Write the figure there; a figure created here is then closed.
    phase : {"unwrapped", "wrapped"}
        The phase continuous along frequency, or wrapped to (-180, 180] (a wrap is a gap,
        not a vertical line).

    Returns
    -------
    PlotResult
        ``axes`` (magnitude[, phase]) in one column; ``info["output_lines"][name]`` =
        (magnitude Line2D, phase Line2D or None), ``info["mode_lines"]`` the mode markers,
        ``info["mode_labels"]`` their Text labels, ``info["bands"]`` the shaded bands as
        ``(lo_deg, hi_deg)``, ``info["db_reference"]`` the reference of a dB axis (e.g.
        ``"re 1 m/N"``, None on a log axis).
    """
    from matplotlib.ticker import FuncFormatter, NullFormatter

    choice(phase, "phase", ("unwrapped", "wrapped"))
    db_on = db is not None and db is not False
    ref, ref_text = db_reference(db, frf.unit) if db_on else (1.0, None)
    n_axes = 1 if hasattr(ax, "get_figure") else 2
    lay = Layout(ax, (n_axes, 1), (9, 6.5), "magnitude, phase", sharex=True)
    ax_m = lay.axes[0, 0]
    ax_p = lay.axes[1, 0] if n_axes == 2 else None
    axes = lay.axes[:, 0]
    f = frf.freq_hz
    mag = frf.magnitude
    ph = frf.phase_deg if phase == "unwrapped" else wrapped_phase_deg(frf.values)
    marker = "o" if f.size == 1 else None
    lines = {}
    for j, name in enumerate(frf.outputs):
        m = mag[:, j]
        y = db20(m / ref) if db_on else np.where(m > 0, m, np.nan)
        if db_on:
            y = np.where(np.isfinite(y), y, np.nan)
        (lm,) = ax_m.plot(f, y, lw=1.3, marker=marker, color=f"C{j}", label=name)
        lp = None
        if ax_p is not None:
            (lp,) = ax_p.plot(f, ph[:, j], lw=1.1, marker=marker, color=f"C{j}", label=name)
        lines[name] = (lm, lp)
    lo, hi = (f[0] / 1.5, f[0] * 1.5) if f.size == 1 else (f[0], f[-1])
    for a in axes:
        a.set_xscale("log")
        a.set_xlim(lo, hi)
        a.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
        if hi / lo < 30:  # under ~1.5 decades the minor ticks carry the labels
            a.xaxis.set_minor_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
        else:
            a.xaxis.set_minor_formatter(NullFormatter())
        a.grid(alpha=0.3, which="major")
        a.grid(alpha=0.08, which="minor")
    if not db_on:
        ax_m.set_yscale("log")
    unit = display_unit(frf.unit)
    ax_m.set_ylabel(f"|H| [dB {ref_text}]" if db_on else f"|H| [{unit}]")
    marked = [(n, fm) for n, fm in _modes_of(frf, modes) if fm > 0 and lo <= fm <= hi]
    mode_lines = [a.axvline(fm, color="0.45", ls=":", lw=1.0) for _, fm in marked for a in axes]
    mode_labels = mode_label_texts(ax_m, marked, (lo, hi))
    bands = []
    if ax_p is not None:
        bands = _phase_axis(lay, ax_p, frf, ph, nlms_band, phase)
    else:
        ax_m.set_xlabel("frequency [Hz]")
    # many outputs: the legend beside the axes, clear of the curves and the mode labels
    where = ({"loc": "upper left", "bbox_to_anchor": (1.01, 1.0), "borderaxespad": 0.0}
             if len(frf.outputs) > LEGEND_INSIDE_MAX else {"loc": "best"})
    lay.legend(ax_m, fontsize=7, title=(f"over {frf.reference}" if frf.reference else None),
               title_fontsize=7, **where)
    ref_out = f" over {frf.reference}" if frf.reference else ""
    ax_m.set_title(title if title is not None else
                   f"{frf.topology}: {frf.quantity}{ref_out}, input {frf.input} "
                   f"({frf.input_kind})", fontsize=10)
    return lay.finish(save, {"output_lines": lines, "mode_lines": mode_lines,
                             "mode_labels": mode_labels, "bands": bands,
                             "db_reference": ref_text})


#: font size [pt] of the mode labels and the clearance between two of them [pt]
MODE_LABEL_FONTSIZE = 7
MODE_LABEL_GAP_PT = 3.0
#: a Bode plot of more outputs than this has its legend beside the axes, not on them
LEGEND_INSIDE_MAX = 5


def mode_label_texts(ax, marked, xlim) -> list:
    """Labels "n: f Hz" of mode lines at the top of a log-frequency Axes, never overprinted.

    Each label stands upright just right of its line.  Where lines are closer than a label is
    wide, the labels are spread apart (least displacement, a short leader from each moved
    label to its line); where the axis cannot hold them side by side, neighbouring modes
    share one label ("7, 8: 74.08, 75.3 Hz").

    Parameters
    ----------
    ax : matplotlib Axes
        Log frequency axis, its limits set.
    marked : sequence of (int, float)
        (mode number, frequency [Hz]) pairs inside ``xlim``.
    xlim : (float, float)
        Frequency limits [Hz] of the axis.

    Returns
    -------
    list of matplotlib.text.Text
        One per label, left to right.
    """
    if not marked:
        return []
    lo, hi = xlim
    span = math.log10(hi / lo) if hi > lo else 1.0
    marked = sorted(marked, key=lambda m: m[1])
    xs = [(math.log10(fm / lo) / span) for _, fm in marked]
    fig = ax.figure
    width_pt = max(ax.get_position().width * fig.get_figwidth() * 72.0, 1.0)
    # an upright label is one line high across; a margin for the layout changing the width
    step = 1.35 * (1.2 * MODE_LABEL_FONTSIZE + MODE_LABEL_GAP_PT) / width_pt
    groups = [[i] for i in range(len(marked))]
    while True:
        anchors = [xs[g[0]] for g in groups]
        placed = _spread(anchors, step)
        if placed is not None:
            break
        # too many to stand side by side: merge the closest neighbouring groups
        gaps = [xs[groups[k + 1][0]] - xs[groups[k][-1]] for k in range(len(groups) - 1)]
        k = int(np.argmin(gaps))
        groups[k:k + 2] = [groups[k] + groups[k + 1]]
    out = []
    for g, q in zip(groups, placed, strict=True):
        nums = ", ".join(str(marked[i][0]) for i in g)
        freqs = ", ".join(f"{marked[i][1]:.4g}" for i in g)
        text = ax.annotate(f"{nums}: {freqs} Hz", (q, 0.985), xycoords="axes fraction",
                           xytext=(1.5, 0), textcoords="offset points", rotation=90, va="top",
                           ha="left", fontsize=MODE_LABEL_FONTSIZE, color="0.3",
                           bbox={"boxstyle": "square,pad=0.1", "fc": "white", "ec": "none",
                                 "alpha": 0.75})
        x0 = xs[g[0]]
        if abs(q - x0) > 1e-9:  # moved: a leader from the label's foot to its line's top
            ax.plot([x0, q], [1.0, 0.985], transform=ax.transAxes, color="0.55", lw=0.6,
                    clip_on=False)
        out.append(text)
    return out


def _spread(anchors, step):
    """Positions in [0, 1 - step] as close as possible (least squares) to ``anchors`` (sorted,
    axes fraction) with neighbours at least ``step`` apart, or None when they cannot fit."""
    n = len(anchors)
    if n == 0:
        return []
    top = 1.0 - step  # the last label's footprint stays inside the axis
    if (n - 1) * step > top:
        return None
    # q_i = r_i + i step with r non-decreasing: isotonic regression (pool adjacent violators)
    target = [a - i * step for i, a in enumerate(anchors)]
    blocks = []  # [sum, count]
    for t in target:
        blocks.append([t, 1])
        while len(blocks) > 1 and blocks[-2][0] / blocks[-2][1] > blocks[-1][0] / blocks[-1][1]:
            s2, c2 = blocks.pop()
            blocks[-1][0] += s2
            blocks[-1][1] += c2
    r = [s_ / c for s_, c in blocks for _ in range(c)]
    hi_r = top - (n - 1) * step
    r = [min(max(v, 0.0), hi_r) for v in r]  # clipping keeps r non-decreasing
    return [v + i * step for i, v in enumerate(r)]


def _phase_axis(lay, ax_p, frf, ph, nlms_band: bool, phase: str = "unwrapped") -> list:
    """Limits, ticks and labels of the phase Axes, the plain-NLMS bands shaded on it;
    returns the bands as (lo_deg, hi_deg)."""
    from matplotlib.ticker import MultipleLocator

    finite = ph[np.isfinite(ph)]
    if phase == "wrapped":
        p_lo, p_hi = -185.0, 185.0
    else:
        p_lo, p_hi = (float(finite.min()), float(finite.max())) if finite.size else (-180, 180)
        pad = max(20.0, 0.05 * (p_hi - p_lo))
        p_lo, p_hi = p_lo - pad, p_hi + pad
    band = frf.nlms_phase_band
    bands, patches = [], []
    if nlms_band and band:
        b_lo, b_hi = band[0]
        text = "plain NLMS converges (secondary-path receptance phase 180° ± 90°)"
        for kk in range(math.floor((p_lo - 180 - b_hi) / 360),
                        math.ceil((p_hi - 180 - b_lo) / 360) + 1):
            a0, a1 = 180 + 360 * kk + b_lo, 180 + 360 * kk + b_hi
            if a1 > p_lo and a0 < p_hi:
                patches.append(ax_p.axhspan(a0, a1, color="tab:green", alpha=0.12, lw=0,
                                            label=None if bands else text))
                bands.append((a0, a1))
    ax_p.set_ylim(p_lo, p_hi)
    span = p_hi - p_lo
    ax_p.yaxis.set_major_locator(MultipleLocator(90 if span <= 900 else
                                                 180 if span <= 1800 else 360))
    how = "unwrapped" if phase == "unwrapped" else "wrapped to ±180°"
    ax_p.set_ylabel(f"phase [deg], {how},\n" + (f"re {frf.reference}" if frf.reference
                                                  else "re the input's cos ωt"))
    ax_p.set_xlabel("frequency [Hz]")
    if patches:
        lay.legend(ax_p, handles=patches[:1], fontsize=7, loc="best")
    return bands


# --- frequency responses ----------------------------------------------------------------------
def _as_series(responses) -> dict:
    if isinstance(responses, Mapping):
        return dict(responses)
    return {getattr(responses, "topology", ""): responses}


def _drive(fr) -> complex:
    """Amplitude [N] of the single non-zero input of a frequency response."""
    live = [(n, a) for n, a in fr.inputs.items() if a != 0]
    if len(live) != 1:
        raise ValueError(f"an FRF needs exactly one non-zero input, got "
                         f"{', '.join(n for n, _ in live) or 'none'}")
    return complex(live[0][1])


def frequency_response_plot(responses, ax=None, positions=None, modes=None, mark_hz=None,
                            labels=None, title="", save=None):
    """Magnitude [µm/N] and phase [deg] of the fundamental of named positions over frequency.

    Each response is divided by its single non-zero input (the excitation, or one actuator
    with ``force=0``), so the curves are receptances y/F on log-log (magnitude) and
    log-linear (phase) axes.

    Parameters
    ----------
    responses : FrequencyResponse or mapping of str to FrequencyResponse
        One response: all positions on one magnitude and one phase axis.  Several (label ->
        response, e.g. one per topology): one row per position, one curve per response.
    ax : array of Axes, optional
        One response: 2 (magnitude, phase); several: 2 per position (rows of magnitude,
        phase).
    positions : sequence of str, optional
        Default: every position with a non-zero fundamental (a pure product of
        displacements has none).
    modes : sequence of float or mapping of str to sequence of float, optional
        Undamped natural frequencies [Hz] to mark with dotted lines (per response label when
        a mapping; zero-stiffness modes at 0 Hz are left out of the log axis).
    mark_hz : float or None
        A frequency [Hz] to mark with a dashed line (default None: no mark; a run's or a
        study's excitation frequency is passed by the caller).
    labels : mapping of str to str, optional
        Display label of each position (e.g. ``Model.output_labels``); default the names.
    title : str, optional
    save : str or Path, optional
        Write the figure there; a figure created here is then closed.

    Returns
    -------
    PlotResult
    """
    series = _as_series(responses)
    first = next(iter(series.values()))
    kinds = dict(zip(first.outputs, getattr(first, "output_kinds", ()) or
                     ("displacement",) * len(first.outputs), strict=True))
    if positions is None:  # the displacements (one unit on the axis)
        positions = [p for p in first.outputs if np.any(np.abs(first[p]) > 0)
                     and kinds[p] == "displacement"]
    positions = list(positions)
    shown = {kinds[p] for p in positions}
    if len(shown) > 1:
        raise ActivemountError(f"positions: {', '.join(positions)} mix "
                               f"{' and '.join(sorted(shown))} outputs; one axis has one unit, "
                               f"plot one kind at a time")
    kind = shown.pop() if shown else "displacement"
    scale, axis_unit = (1e6, "µm/N") if kind == "displacement" else \
        (1.0, f"{dict(zip(first.outputs, first.output_units, strict=True))[positions[0]]}/N")
    multi = len(series) > 1
    mode_map = modes if isinstance(modes, dict) else {lab: modes for lab in series}
    colors = {lab: f"C{i}" for i, lab in enumerate(series)}
    styles = {lab: LINESTYLES[i % len(LINESTYLES)] for i, lab in enumerate(series)}
    if multi:
        lay = Layout(ax, (len(positions), 2), (11, 2.3 * len(positions) + 0.6),
                     "magnitude and phase per position", sharex=True)
        axes = lay.axes
        pairs = [(axes[i, 0], axes[i, 1], [p]) for i, p in enumerate(positions)]
    else:
        lay = Layout(ax, (2, 1), (9, 6.5), "magnitude, phase", sharex=True)
        axes = lay.axes
        pairs = [(axes[0, 0], axes[1, 0], positions)]
    for ax_m, ax_p, names in pairs:
        for lab, fr in series.items():
            f = fr.freq
            drive = _drive(fr)
            for k, name in enumerate(names):
                h = fr[name] / drive
                color = colors[lab] if multi else f"C{k}"
                text = lab if multi else label(labels, name)
                ls = styles[lab] if multi else "-"
                ax_m.loglog(f, np.abs(h) * scale, color=color, ls=ls, lw=1.2, label=text)
                ax_p.semilogx(f, wrapped_phase_deg(h), color=color, ls=ls, lw=1.0, label=text)
        xlim = (first.freq.min(), first.freq.max())
        for a in (ax_m, ax_p):
            for i, lab in enumerate(series):
                mark_frequencies(a, mode_map.get(lab), mark_hz if i == 0 else None,
                                 color=colors[lab] if multi else "0.5",
                                 text=f"natural frequencies ({lab})" if multi
                                 else "natural frequencies", xlim=xlim)
            frequency_axis(a, xlim)
        ax_m.set_ylabel(f"|y / F| [{axis_unit}]")
        ax_p.set_ylabel("phase [deg]")
        ax_p.set_yticks([-180, -90, 0, 90, 180])
        if multi:
            ax_m.set_title(f"{label(labels, names[0])}: magnitude", fontsize=9, loc="left")
            ax_p.set_title("phase", fontsize=9, loc="left")
        else:
            ax_m.set_title("magnitude", fontsize=9, loc="left")
            ax_p.set_title("phase (relative to the input force)", fontsize=9, loc="left")
    for a in axes[-1]:
        a.set_xlabel("frequency [Hz]")
    lay.legend(axes[0, 0], fontsize=7, loc="lower left")
    lay.suptitle(title, "frequency response", fontsize=11)
    return lay.finish(save)


def transmissibility_plot(responses, ax=None, pairs=None, modes=None, mark_hz=None, title="",
                          save=None):
    """Source -> receiver transmissibility |y_receiver / y_source| [m/m] over frequency.

    Parameters
    ----------
    responses : FrequencyResponse or mapping of str to FrequencyResponse
        One curve per response (e.g. per topology), all driven by the same single input.
    ax : Axes or array of Axes, optional
        One per pair.
    pairs : sequence of (str, str)
        (source position, receiver position); one panel each.  ``FrequencyResponse.plot(
        kind="transmissibility")`` gives those its topology declares (``[[transmissibility]]``).
    modes : sequence of float or mapping of str to sequence of float, optional
        Natural frequencies [Hz] to mark (as in :func:`frequency_response_plot`).
    mark_hz : float or None
        Frequency [Hz] marked with a dashed line (default none).
    title : str, optional
    save : str or Path, optional

    Returns
    -------
    PlotResult
    """
    series = _as_series(responses)
    if not pairs:
        raise ActivemountError("pairs: give the (source, receiver) positions to draw")
    pairs = tuple(pairs)
    mode_map = modes if isinstance(modes, dict) else {lab: modes for lab in series}
    lay = Layout(ax, (1, len(pairs)), (5.5 * len(pairs), 4.2), "one per pair")
    for a, (src, rcv) in zip(lay.axes[0], pairs, strict=True):
        for i, (lab, fr) in enumerate(series.items()):
            ratio = np.abs(fr[rcv]) / np.abs(fr[src])
            a.loglog(fr.freq, ratio, color=f"C{i}", ls=LINESTYLES[i % len(LINESTYLES)], lw=1.3,
                     label=lab)
            xlim = (fr.freq.min(), fr.freq.max())
            mark_frequencies(a, mode_map.get(lab), mark_hz if i == 0 else None, color=f"C{i}",
                             text=f"natural frequencies ({lab})", xlim=xlim)
        a.axhline(1.0, color="0.3", lw=0.8, label="receiver = source")
        a.set_xlabel("frequency [Hz]")
        a.set_ylabel(f"|{rcv} / {src}| [m/m]")
        a.set_title(f"{rcv} / {src}", fontsize=10)
        frequency_axis(a, xlim)
        lay.legend(a, fontsize=7, loc="lower left")
    lay.suptitle(title, "transmissibility, source -> receiver", fontsize=11)
    return lay.finish(save)


__all__ = ["bode_plot", "frequency_axis", "frequency_response_plot", "mark_frequencies",
           "mode_label_texts", "transmissibility_plot", "wrapped_phase_deg"]
