"""Bode plots of FRFs and plots of sweep datasets (matplotlib, imported lazily).

- :func:`bode_plot`: magnitude (log, or dB) and unwrapped phase over a log frequency axis,
  the model's modes marked and labelled, and for an actuator input (a secondary path) the
  phase band where plain NLMS converges shaded.
- :func:`sweep_plot`: a sweep dataset (``activemount sweep --out``) as lines (one swept
  dimension), colour maps (two), or a scatter (random/LHS samples), with log axes on
  logarithmic grids and labels from the ``long_name``/``units`` attributes.
"""

from __future__ import annotations

import json
import math
import textwrap
from dataclasses import dataclass, field

import numpy as np

from ..errors import ActivemountError
from ..validation import suggest


@dataclass
class BodePlot:
    """A drawn Bode plot: ``figure``, ``axes`` (magnitude[, phase]), per output
    ``lines[name] = (magnitude_line, phase_line or None)``, the mode markers and the shaded
    plain-NLMS phase bands as ``(lo_deg, hi_deg)``."""

    figure: object
    axes: tuple
    lines: dict
    mode_lines: list = field(default_factory=list)
    bands: list = field(default_factory=list)

    def save(self, path):
        from .figures import save_atomic

        return save_atomic(self.figure, path)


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


def bode_plot(frf, ax=None, db: bool = False, modes=None, nlms_band: bool = True,
              title: str | None = None, path=None) -> BodePlot:
    """Bode plot of an :class:`activemount.frf.FRF`.

    Parameters
    ----------
    frf : FRF
    ax : None, a pair of Axes, or one Axes
        None: a new figure with magnitude over phase.  (ax_mag, ax_phase): draw there.  One
        Axes: the magnitude only.
    db : bool
        Magnitude in dB re 1 unit (20 log10 |H|) instead of a log axis.
    modes : None, False or sequence
        None: the model's undamped natural frequencies (dotted lines, labelled "n: f Hz").
        A sequence of Hz (or (number, Hz) pairs) to mark instead; False or [] for none.
    nlms_band : bool
        For an actuator input, shade the phases where plain NLMS converges: the secondary
        path's receptance phase within +-90 deg of 180 deg (mod 360), shifted by the
        quantity's phase (+90 deg for mobility, +180 deg for accelerance).  Not drawn for an
        excitation or a transmissibility.
    title : str, optional
    path : str or Path, optional
        Save the figure there (atomically) and close it.
    """
    from ..model.frf import nlms_phase_band
    from ..units import db20
    from .figures import _plt, save_atomic

    plt = _plt()
    if ax is None:
        fig, (ax_m, ax_p) = plt.subplots(2, 1, figsize=(9, 6.5), sharex=True)
    elif isinstance(ax, tuple | list):
        ax_m, ax_p = ax
        fig = ax_m.figure
    else:
        ax_m, ax_p, fig = ax, None, ax.figure
    axes = (ax_m,) if ax_p is None else (ax_m, ax_p)
    f = frf.freq_hz
    mag = frf.magnitude
    ph = frf.phase_deg
    marker = "o" if f.size == 1 else None
    lines = {}
    for j, name in enumerate(frf.outputs):
        m = mag[:, j]
        y = db20(m) if db else np.where(m > 0, m, np.nan)
        if db:
            y = np.where(np.isfinite(y), y, np.nan)
        (lm,) = ax_m.plot(f, y, lw=1.3, marker=marker, color=f"C{j}", label=name)
        lp = None
        if ax_p is not None:
            (lp,) = ax_p.plot(f, ph[:, j], lw=1.1, marker=marker, color=f"C{j}", label=name)
        lines[name] = (lm, lp)
    lo, hi = (f[0] / 1.5, f[0] * 1.5) if f.size == 1 else (f[0], f[-1])
    from matplotlib.ticker import FuncFormatter, MultipleLocator, NullFormatter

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
    if not db:
        ax_m.set_yscale("log")
    ax_m.set_ylabel(f"|H| [dB re 1 {frf.unit}]" if db else f"|H| [{frf.unit}]")
    mode_lines = []
    for n, fm in _modes_of(frf, modes):
        if fm > 0 and lo <= fm <= hi:
            for a in axes:
                mode_lines.append(a.axvline(fm, color="0.45", ls=":", lw=1.0))
            ax_m.annotate(f"{n}: {fm:.4g} Hz", (fm, 1.0), xycoords=("data", "axes fraction"),
                          xytext=(2, -3), textcoords="offset points", rotation=90,
                          va="top", ha="left", fontsize=7, color="0.3")
    bands, patches = [], []
    if ax_p is not None:
        finite = ph[np.isfinite(ph)]
        p_lo, p_hi = (float(finite.min()), float(finite.max())) if finite.size else (-180, 180)
        pad = max(20.0, 0.05 * (p_hi - p_lo))
        p_lo, p_hi = p_lo - pad, p_hi + pad
        band = nlms_phase_band(frf.quantity) if frf.input_kind == "actuator" else None
        if nlms_band and band:
            b_lo, b_hi = band[0]
            label = "plain NLMS converges (secondary-path receptance phase 180° ± 90°)"
            for kk in range(math.floor((p_lo - 180 - b_hi) / 360),
                            math.ceil((p_hi - 180 - b_lo) / 360) + 1):
                a0, a1 = 180 + 360 * kk + b_lo, 180 + 360 * kk + b_hi
                if a1 > p_lo and a0 < p_hi:
                    patches.append(ax_p.axhspan(a0, a1, color="tab:green", alpha=0.12, lw=0,
                                                label=None if bands else label))
                    bands.append((a0, a1))
        ax_p.set_ylim(p_lo, p_hi)
        span = p_hi - p_lo
        ax_p.yaxis.set_major_locator(MultipleLocator(90 if span <= 900 else
                                                     180 if span <= 1800 else 360))
        ax_p.set_ylabel("phase [deg], unwrapped,\n" + (f"re {frf.reference}" if frf.reference
                                                         else "re the input's cos ωt"))
        ax_p.set_xlabel("frequency [Hz]")
        if patches:
            ax_p.legend(handles=patches[:1], fontsize=7, loc="best")
    else:
        ax_m.set_xlabel("frequency [Hz]")
    ax_m.legend(fontsize=7, loc="best", title=(f"over {frf.reference}" if frf.reference
                                               else None), title_fontsize=7)
    ref = f" over {frf.reference}" if frf.reference else ""
    ax_m.set_title(title if title is not None else
                   f"{frf.topology}: {frf.quantity}{ref}, input {frf.input} ({frf.input_kind})",
                   fontsize=10)
    if ax is None:
        fig.tight_layout()
    result = BodePlot(fig, axes, lines, mode_lines, bands)
    if path is not None:
        save_atomic(fig, path)
        plt.close(fig)
    return result


# --- sweep datasets ---------------------------------------------------------------------------

#: readable names of the sweep variables, until the dataset carries ``long_name`` itself
SWEEP_LONG_NAMES = {
    "rms_m": "steady-state RMS", "response_re_m": "fundamental, real part",
    "response_im_m": "fundamental, imaginary part", "rms_before_m": "RMS before control",
    "rms_after_m": "RMS after control", "force_amplitude_n": "control force amplitude",
    "force_phase_deg": "control force phase", "response_amp_m": "fundamental, amplitude",
    "residual_amp_m": "residual amplitude", "natural_frequency_hz": "natural frequency",
    "phase_deg": "phase", "freq": "frequency", "position": "position", "case": "case",
    "mode": "mode", "sample": "sample",
}
#: default variable of a sweep dataset, first present wins
DEFAULT_VARIABLES = ("rms_m", "rms_after_m", "force_amplitude_n", "natural_frequency_hz",
                     "magnitude", "response_amp_m", "residual_amp_m")
#: a stored phasor pair and the amplitude it gives when no default variable is stored
PHASOR_PAIRS = (("response_re_m", "response_im_m", "response_amp_m"),
                ("residual_re_m", "residual_im_m", "residual_amp_m"),
                ("force_re_n", "force_im_n", "force_amplitude_n"))
#: dimensions that label categories (one line or panel each), never an axis
CATEGORY_DIMS = ("position", "case", "mode", "output", "order", "actuator", "error_sensor")
MAX_PANELS = 12


@dataclass
class SweepPlot:
    """A drawn sweep plot: ``kind`` is ``lines``, ``map``, ``scatter`` or ``bars``."""

    figure: object
    axes: tuple
    kind: str
    variable: str
    x: str | None
    y: str | None
    log_x: bool
    log_y: bool
    panels: list
    selected: dict

    def summary(self) -> dict:
        return {"kind": self.kind, "variable": self.variable, "x": self.x, "y": self.y,
                "log_x": self.log_x, "log_y": self.log_y, "panels": self.panels,
                "selected": self.selected}


def is_log_grid(values, rtol: float = 1e-9) -> bool:
    """Whether a coordinate is a geometric grid: >= 3 positive values with one constant
    ratio != 1 between neighbours (any range, e.g. exactly 20 end to end)."""
    v = np.asarray(values, dtype=float)
    if v.ndim != 1 or v.size < 3 or not np.all(np.isfinite(v)) or np.any(v <= 0):
        return False
    r = v[1:] / v[:-1]
    if np.all(np.abs(r - 1) <= rtol):
        return False
    return bool(np.all(np.abs(r / r[0] - 1) <= rtol))


def label_of(obj, name: str, coordinate: bool = False) -> str:
    """``"long name [units]"`` from the attributes of a variable or coordinate.

    Without a ``long_name`` the known sweep names are spelled out (``rms_m`` -> "steady-
    state RMS"); another variable's name loses its unit suffix and underscores (never a bare
    ``rms_m``); a coordinate (a parameter symbol such as ``k_m2z``) keeps its name.
    """
    attrs = getattr(obj, "attrs", {}) or {}
    units = attrs.get("units", "")
    long = attrs.get("long_name") or SWEEP_LONG_NAMES.get(name)
    if not long:
        long = name
        if not coordinate:
            suffix = "_" + units.lower().replace("/", "").replace(" ", "")
            if units and long.lower().endswith(suffix):
                long = long[: -len(suffix)]
            long = long.replace("_", " ")
    return f"{long} [{units}]" if units else long


def _varied_log(ds) -> dict:
    try:
        return {k: bool(v[3]) for k, v in json.loads(ds.attrs.get("varied", "{}")).items()}
    except (ValueError, TypeError, IndexError, KeyError):
        return {}


def _axis_log(ds, da, name) -> bool:
    if name not in da.coords:
        return False
    v = np.asarray(da[name].values, dtype=float)
    flag = _varied_log(ds).get(name)
    if flag is not None and v.size >= 2 and np.all(v > 0):
        return flag
    return is_log_grid(v)


def _select(da, select: dict):
    chosen = {}
    for dim, value in (select or {}).items():
        if dim not in da.dims:
            raise ActivemountError(f"select: {dim!r} is not a dimension of {da.name}"
                                   f"{suggest(dim, da.dims)}; dimensions: {', '.join(da.dims)}")
        coord = da[dim].values
        if coord.dtype.kind in "iuf":
            try:
                x = float(value)
            except (TypeError, ValueError):
                raise ActivemountError(f"select: {dim}={value!r} is not a number") from None
            i = int(np.argmin(np.abs(coord.astype(float) - x)))
        else:
            labels = [str(c) for c in coord]
            if str(value) not in labels:
                raise ActivemountError(f"select: {dim}={value!r} unknown{suggest(str(value), labels)}"
                                       f"; values: {', '.join(labels)}")
            i = labels.index(str(value))
        chosen[dim] = coord[i].item() if hasattr(coord[i], "item") else coord[i]
        da = da.isel({dim: i})
    return da, chosen


def sweep_plot(dataset, var: str | None = None, x: str | None = None, select: dict | None = None,
               db: bool = False, title: str | None = None, path=None) -> SweepPlot:
    """Plot one variable of a sweep dataset.

    The variable's dimensions decide the picture: category dimensions (position, case,
    mode) give one line (or panel) per value; size-1 dimensions are dropped; one swept
    dimension gives lines over it, two give colour maps (frequency on x when swept, one
    panel and colour bar per category: positions differ by decades), a ``sample`` dimension (random/LHS) a
    scatter over the sampled parameter ``x``.  More swept dimensions need ``select``
    (``{dim: value}``, nearest value for numbers).  Coordinate axes are logarithmic on a
    geometric grid (:func:`is_log_grid`, or the sweep's recorded ``log`` flag); the values
    are on a log axis / log colour scale when positive and spanning more than a decade, or
    in dB re 1 unit with ``db``.

    Returns
    -------
    SweepPlot
    """
    from ..units import db20
    from .figures import _plt, save_atomic

    ds = dataset
    derivable = _derivable_amplitudes(ds)
    names = list(ds.data_vars)
    if var is None:
        var = next((v for v in DEFAULT_VARIABLES if v in ds.data_vars or v in derivable),
                   names[0] if names else None)
        if var is None:
            raise ActivemountError("the dataset has no data variables to plot")
    if var in derivable:
        ds = ds.assign({var: _amplitude(ds, var, *derivable[var])})
        names.append(var)
    if var not in ds.data_vars:
        raise ActivemountError(f"var: {var!r} is not a variable of the dataset"
                               f"{suggest(var, names)}; variables: {', '.join(names)}")
    da, chosen = _select(ds[var], select)
    for d in list(da.dims):
        if da.sizes[d] == 1:
            chosen.setdefault(d, da[d].values[0].item() if d in da.coords else 0)
            da = da.isel({d: 0})
    cats = [d for d in da.dims if d in CATEGORY_DIMS or
            (d in da.coords and da[d].values.dtype.kind not in "iuf")]
    swept = [d for d in da.dims if d not in cats]
    if x is not None and "sample" not in swept and x not in swept:
        raise ActivemountError(f"x: {x!r} is not a swept dimension of {var}"
                               f"{suggest(x, swept)}; swept: {', '.join(swept) or 'none'}")
    units = da.attrs.get("units", "")
    values = np.asarray(da.values, dtype=float)
    vlabel = label_of(da, var)
    if db:
        if np.any(values < 0):
            raise ActivemountError(f"db: {var} has negative values; dB needs a magnitude")
        values = db20(values)
        values = np.where(np.isfinite(values), values, np.nan)
        vlabel = f"{vlabel.rsplit(' [', 1)[0]} [dB re 1 {units}]"
    positive = values[np.isfinite(values) & (values > 0)]
    log_v = (not db and units != "deg" and positive.size == np.isfinite(values).sum()
             and positive.size > 0 and positive.max() / positive.min() > 10)
    da = da.copy(data=values)
    combos = _combos(da, cats)
    plt = _plt()
    if "sample" in swept:
        kind, fig, axes, xname, yname, log_x, log_y = _scatter(plt, ds, da, combos, x, vlabel,
                                                               log_v)
    elif len(swept) == 0:
        kind, xname, yname, log_x, log_y = "bars", None, None, False, log_v
        fig, ax = plt.subplots(figsize=(7, 4))
        labels = [", ".join(str(v) for v in c.values()) or var for c in combos]
        ax.bar(labels, [float(da.sel(c).values) if c else float(da.values) for c in combos])
        if log_v:
            ax.set_yscale("log")
        ax.set_ylabel(vlabel)
        axes = (ax,)
    elif len(swept) == 1:
        xname = swept[0]
        kind, yname = "lines", None
        log_x, log_y = _axis_log(ds, da, xname), log_v
        fig, axes = _curves(plt, da, combos, xname, da[xname].values, log_x, log_y, vlabel,
                            legend_title=", ".join(cats))
    elif len(swept) == 2:
        kind = "map"
        xname = x or ("freq" if "freq" in swept else swept[1])
        yname = next(d for d in swept if d != xname)
        log_x, log_y = _axis_log(ds, da, xname), _axis_log(ds, da, yname)
        fig, axes = _maps(plt, da, combos, xname, yname, log_x, log_y, log_v, vlabel)
    else:
        extra = ", ".join(swept)
        raise ActivemountError(f"select: {var} has {len(swept)} swept dimensions ({extra}); "
                               f"fix all but two, e.g. `select` {swept[0]}=VALUE")
    fixed = ", ".join(f"{k}={_fmt(v)}" + (f" {ds[k].attrs['units']}" if k in ds.coords and
                                           ds[k].attrs.get("units") else "")
                      for k, v in chosen.items())
    text = title if title is not None else (f"{ds.attrs.get('title', 'sweep')}: "
                                            f"{vlabel.split(' [')[0]}"
                                            + (f" ({fixed})" if fixed else ""))
    fig.suptitle(textwrap.fill(text, max(40, int(fig.get_figwidth() * 11))), fontsize=10)
    if kind != "map":  # maps use the constrained layout (colour bars)
        fig.tight_layout()
    result = SweepPlot(fig, tuple(axes), kind, var, xname, yname, bool(log_x), bool(log_y),
                       [{k: _fmt(v) for k, v in c.items()} for c in combos], chosen)
    if path is not None:
        save_atomic(fig, path)
        plt.close(fig)
    return result


def _derivable_amplitudes(ds) -> dict:
    """{amplitude name: (re name, im name)} of the stored re/im pairs whose amplitude is not
    stored (``response_amp_m`` from ``response_re_m``/``response_im_m``)."""
    return {amp: (re_name, im_name) for re_name, im_name, amp in PHASOR_PAIRS
            if re_name in ds.data_vars and im_name in ds.data_vars and amp not in ds.data_vars}


def _amplitude(ds, amp_name: str, re_name: str, im_name: str):
    """|re + i im| of a stored pair, with the pair's units and a readable name."""
    amp = np.hypot(ds[re_name], ds[im_name])
    amp.attrs = {"units": ds[re_name].attrs.get("units", ""),
                 "long_name": SWEEP_LONG_NAMES.get(amp_name, amp_name)}
    return amp


def _fmt(v):
    return f"{v:.6g}" if isinstance(v, float) else (v if isinstance(v, int | str) else str(v))


def _combos(da, cats) -> list:
    import itertools

    if not cats:
        return [{}]
    levels = [list(da[d].values) for d in cats]
    combos = [dict(zip(cats, (v.item() if hasattr(v, "item") else v for v in vals), strict=True))
              for vals in itertools.product(*levels)]
    if len(combos) > MAX_PANELS:
        raise ActivemountError(f"select: {len(combos)} combinations of {', '.join(cats)} is too "
                               f"many to draw; pick one with `select` {cats[0]}=VALUE")
    return combos


def _maps(plt, da, combos, xname, yname, log_x, log_y, log_v, vlabel):
    """One colour map per category combination, each with its own labelled colour bar
    (positions differ by orders of magnitude)."""
    from matplotlib.colors import LogNorm, Normalize

    n = len(combos)
    cols = min(n, 3)
    rows = math.ceil(n / cols)
    fig, axs = plt.subplots(rows, cols, figsize=(5.2 * cols, 3.6 * rows + 0.6), squeeze=False,
                            sharex=True, sharey=True, layout="constrained")
    for i, c in enumerate(combos):
        ax = axs[i // cols, i % cols]
        d = (da.sel(c) if c else da).transpose(yname, xname)
        vals = np.asarray(d.values, dtype=float)
        fin = vals[np.isfinite(vals)]
        if log_v and fin.size and fin.min() > 0:
            norm = LogNorm(vmin=fin.min(), vmax=fin.max())
        else:
            norm = Normalize(vmin=fin.min() if fin.size else 0, vmax=fin.max() if fin.size else 1)
        mesh = ax.pcolormesh(d[xname].values, d[yname].values, vals, shading="auto", norm=norm,
                             cmap="viridis")
        ax.set_xscale("log" if log_x else "linear")
        ax.set_yscale("log" if log_y else "linear")
        if c:
            ax.set_title(", ".join(f"{k} {_fmt(v)}" for k, v in c.items()), fontsize=9)
        if i // cols == rows - 1 or i + cols >= n:
            ax.set_xlabel(label_of(da[xname], xname, True))
        if i % cols == 0:
            ax.set_ylabel(label_of(da[yname], yname, True))
        fig.colorbar(mesh, ax=ax).set_label(vlabel, fontsize=8)
    for j in range(n, rows * cols):
        axs[j // cols, j % cols].set_visible(False)
    return fig, tuple(axs.ravel()[:n])


def _scatter(plt, ds, da, combos, x, vlabel, log_v):
    params = [c for c in da.coords if c != "sample" and da[c].dims == ("sample",)]
    if not params:
        raise ActivemountError("the sampled dataset has no parameter coordinates on 'sample'")
    xname = x or params[0]
    if xname not in params:
        raise ActivemountError(f"x: {xname!r} is not a sampled parameter{suggest(xname, params)};"
                               f" choose from {', '.join(params)}")
    log_x = False
    xv = np.asarray(da[xname].values, dtype=float)
    flag = _varied_log(ds).get(xname)
    if flag is not None:
        log_x = flag and bool(np.all(xv > 0))
    fig, axes = _curves(plt, da, combos, xname, xv, log_x, log_v, vlabel, scatter=True)
    return "scatter", fig, axes, xname, None, log_x, log_v


def _curves(plt, da, combos, xname, xs, log_x, log_y, vlabel, scatter=False, legend_title=""):
    """One curve (or scatter) per category combination over ``xs``, on one axis."""
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for i, c in enumerate(combos):
        ys = da.sel(c).values if c else da.values
        label = ", ".join(map(str, c.values())) or None
        if scatter:
            ax.scatter(xs, ys, s=10, color=f"C{i % 10}", label=label)
        else:
            ax.plot(xs, ys, lw=1.3, color=f"C{i % 10}", marker="o" if xs.size < 12 else None,
                    label=label)
    ax.set_xscale("log" if log_x else "linear")
    ax.set_yscale("log" if log_y else "linear")
    ax.set_xlabel(label_of(da[xname], xname, True))
    ax.set_ylabel(vlabel)
    ax.grid(alpha=0.3, which="both")
    if len(combos) > 1:
        ax.legend(fontsize=7, title=legend_title or None, title_fontsize=7)
    return fig, (ax,)
