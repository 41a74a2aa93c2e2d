"""Plots of sweeps: sweep datasets (lines, colour maps, scatters) and zeroing sweeps over
frequency (control force, RMS before/after).

- :func:`sweep_plot`: a sweep dataset (``activemount sweep --out``) as lines (one swept
  dimension), colour maps (two), or a scatter (random/LHS samples), with log axes on
  logarithmic grids and labels from the ``long_name``/``units`` attributes.
- :func:`sweep_map_plot`: one 2-D colour map of a DataArray.
- :func:`control_force_sweep_plot`, :func:`controlled_response_sweep_plot`: zeroing sweeps
  (duck-typed: ``freq_hz``, ``force``, ``excitation_n``, ``outputs``, ``rms_before``,
  ``rms_after``, ``target``, ``actuator``).
"""

from __future__ import annotations

import itertools
import json
import math
import textwrap
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from ..errors import ActivemountError
from ..units import db20
from ..validation import suggest
from .base import Layout, label
from .frequency import frequency_axis, mark_frequencies, wrapped_phase_deg

#: readable names of the sweep variables, until the dataset carries ``long_name`` itself
SWEEP_LONG_NAMES = {
    "rms_m": "steady-state RMS", "response_re_m": "fundamental, real part",
    "response_im_m": "fundamental, imaginary part", "rms_before_m": "RMS before control",
    "rms_after_m": "RMS after control", "force_amplitude_n": "control force amplitude",
    "force_phase_deg": "control force phase", "response_amp_m": "fundamental, amplitude",
    "residual_amp_m": "residual amplitude", "natural_frequency_hz": "natural frequency",
    "phase_deg": "phase", "freq_hz": "frequency", "freq": "frequency", "position": "position",
    "case": "case",
    "mode": "mode", "sample": "sample",
}
#: default variable of a sweep dataset, first present wins
DEFAULT_VARIABLES = ("rms_m", "rms_after_m", "force_amplitude_n", "natural_frequency_hz",
                     "magnitude", "response_amp_m", "residual_amp_m")
#: a stored phasor pair and the amplitude it gives when no default variable is stored
PHASOR_PAIRS = (("response_re_m", "response_im_m", "response_amp_m"),
                ("residual_re_m", "residual_im_m", "residual_amp_m"),
                ("force_re_n", "force_im_n", "force_amplitude_n"))
#: the frequency dimension of a sweep dataset (the first present), drawn across by default:
#: ``freq_hz``, or ``freq`` in a dataset of activemount 0.1.0
FREQ_DIMS = ("freq_hz", "freq")
#: dimensions that label categories (one line or panel each), never an axis
CATEGORY_DIMS = ("position", "case", "mode", "output", "order", "actuator", "error_sensor")
MAX_PANELS = 12


def is_log_grid(values, rtol: float = 1e-9) -> bool:
    """Whether a coordinate is a geometric grid: >= 3 positive values with one constant
    ratio != 1 between neighbours (any range, e.g. exactly 20 end to end).

    Parameters
    ----------
    values : array_like
    rtol : float
        Tolerance on the ratios.

    Returns
    -------
    bool
    """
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

    Parameters
    ----------
    obj : xarray.DataArray or coordinate
    name : str
    coordinate : bool

    Returns
    -------
    str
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


def _variable(ds, var):
    """(dataset with a derived amplitude added when needed, variable name)."""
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
    return ds, var


def sweep_plot(dataset, ax=None, var: str | None = None, x: str | None = None,
               select: dict | None = None, db: bool = False, title: str | None = None,
               save=None):
    """Plot one variable of a sweep dataset.

    The variable's dimensions decide the picture: category dimensions (position, case,
    mode) give one line (or panel) per value; size-1 dimensions are dropped; one swept
    dimension gives lines over it, two give colour maps (frequency on x when swept, one
    panel and colour bar per category: positions differ by decades), a ``sample`` dimension
    (random/LHS) a scatter over the sampled parameter ``x``.  More swept dimensions need
    ``select`` (``{dim: value}``, nearest value for numbers).  Coordinate axes are
    logarithmic on a geometric grid (:func:`is_log_grid`, or the sweep's recorded ``log``
    flag); the values are on a log axis / log colour scale when positive and spanning more
    than a decade, or in dB re 1 unit with ``db``.

    Parameters
    ----------
    dataset : xarray.Dataset
    ax : Axes or array of Axes, optional
        One (lines, bars, scatter) or one per panel (maps).
    var : str, optional
        Default: the first of :data:`DEFAULT_VARIABLES` present (or derivable).
    x : str, optional
        The horizontal dimension of a map, or the sampled parameter of a scatter.
    select : dict, optional
        Dimension -> value to fix.
    db : bool
    title : str, optional
        Default: the dataset's title, the variable and the fixed values.
    save : str or Path, optional
        Write the figure there; a figure created here is then closed.

    Returns
    -------
    PlotResult
        ``info``: ``kind`` (``lines``, ``map``, ``scatter`` or ``bars``), ``variable``,
        ``x``, ``y``, ``log_x``, ``log_y``, ``panels`` (the category values of each curve or
        panel) and ``selected`` (the fixed dimensions), as ``activemount plot --json``
        prints them.
    """
    ds, var = _variable(dataset, var)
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
    xname = yname = None
    log_x, log_y = False, log_v
    if "sample" in swept:
        kind = "scatter"
        rest = [d for d in swept if d != "sample"]
        if rest:  # a scatter draws one value per sample
            raise ActivemountError(f"select: {var} is sampled over {', '.join(rest)} too; fix "
                                   f"it with `select` {rest[0]}=VALUE")
        xname, log_x = _sampled(ds, da, x)
        lay = Layout(ax, (1, 1), (8, 4.5), "one")
        _curves(lay, da, combos, xname, np.asarray(da[xname].values, dtype=float), log_x,
                log_v, vlabel, scatter=True)
    elif len(swept) == 0:
        kind = "bars"
        lay = Layout(ax, (1, 1), (7, 4), "one")
        a = lay.axes[0, 0]
        labels = [", ".join(str(v) for v in c.values()) or var for c in combos]
        a.bar(labels, [float(da.sel(c).values) if c else float(da.values) for c in combos])
        if log_v:
            a.set_yscale("log")
        a.set_ylabel(vlabel)
    elif len(swept) == 1:
        kind, xname = "lines", swept[0]
        log_x = _axis_log(ds, da, xname)
        lay = Layout(ax, (1, 1), (8, 4.5), "one")
        _curves(lay, da, combos, xname, da[xname].values, log_x, log_y, vlabel,
                legend_title=", ".join(cats))
    elif len(swept) == 2:
        kind = "map"
        xname = x or next((d for d in FREQ_DIMS if d in swept), swept[1])
        yname = next(d for d in swept if d != xname)
        log_x, log_y = _axis_log(ds, da, xname), _axis_log(ds, da, yname)
        n = len(combos)
        cols = min(n, 3)
        rows = math.ceil(n / cols)
        lay = Layout(ax, (rows, cols), (5.2 * cols, 3.6 * rows + 0.6), "one per panel",
                     need=n, sharex=True, sharey=True, layout="constrained")
        _maps(lay, da, combos, (xname, yname), (log_x, log_y, log_v), vlabel)
    else:
        extra = ", ".join(swept)
        raise ActivemountError(f"select: {var} has {len(swept)} swept dimensions ({extra}); "
                               f"fix all but two, e.g. `select` {swept[0]}=VALUE")
    fixed = ", ".join(f"{k}={_fmt(v)}" + (f" {ds[k].attrs['units']}" if k in ds.coords and
                                           ds[k].attrs.get("units") else "")
                      for k, v in chosen.items())
    default = (f"{ds.attrs.get('title', 'sweep')}: {vlabel.split(' [')[0]}"
               + (f" ({fixed})" if fixed else ""))
    if title is not None or lay.created:  # a caller's figure gets a title only when asked
        text = title if title is not None else default
        lay.fig.suptitle(textwrap.fill(text, max(40, int(lay.fig.get_figwidth() * 11))),
                         fontsize=10)
    info = {"kind": kind, "variable": var, "x": xname, "y": yname, "log_x": bool(log_x),
            "log_y": bool(log_y), "panels": [{k: _fmt(v) for k, v in c.items()} for c in combos],
            "selected": chosen}
    return lay.finish(save, info)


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
    if not cats:
        return [{}]
    levels = [list(da[d].values) for d in cats]
    combos = [dict(zip(cats, (v.item() if hasattr(v, "item") else v for v in vals), strict=True))
              for vals in itertools.product(*levels)]
    if len(combos) > MAX_PANELS:
        raise ActivemountError(f"select: {len(combos)} combinations of {', '.join(cats)} is too "
                               f"many to draw; pick one with `select` {cats[0]}=VALUE")
    return combos


def _maps(lay, da, combos, names, logs, vlabel):
    """One colour map per category combination, each with its own labelled colour bar
    (positions differ by orders of magnitude)."""
    from matplotlib.colors import LogNorm, Normalize

    (xname, yname), (log_x, log_y, log_v) = names, logs
    n = len(combos)
    rows, cols = lay.axes.shape
    for i, c in enumerate(combos):
        ax = lay.axes.flat[i]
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
        lay.fig.colorbar(mesh, ax=ax).set_label(vlabel, fontsize=8)
    for j in range(n, rows * cols):
        lay.axes.flat[j].set_visible(False)


def _sampled(ds, da, x) -> tuple:
    """(sampled parameter on the horizontal axis, whether it is drawn log) of a scatter."""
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
    return xname, log_x


def _curves(lay, da, combos, xname, xs, log_x, log_y, vlabel, scatter=False, legend_title=""):
    """One curve (or scatter) per category combination over ``xs``, on one axis."""
    ax = lay.axes[0, 0]
    for i, c in enumerate(combos):
        ys = da.sel(c).values if c else da.values
        text = ", ".join(map(str, c.values())) or None
        if scatter:
            ax.scatter(xs, ys, s=10, color=f"C{i % 10}", label=text)
        else:
            ax.plot(xs, ys, lw=1.3, color=f"C{i % 10}", marker="o" if xs.size < 12 else None,
                    label=text)
    ax.set_xscale("log" if log_x else "linear")
    ax.set_yscale("log" if log_y else "linear")
    ax.set_xlabel(label_of(da[xname], xname, True))
    ax.set_ylabel(vlabel)
    ax.grid(alpha=0.3, which="both")
    if len(combos) > 1:
        lay.legend(ax, fontsize=7, title=legend_title or None, title_fontsize=7)


# --- one colour map ---------------------------------------------------------------------------
@dataclass(frozen=True)
class ColorScale:
    """The colour scale of :func:`sweep_map_plot`.

    Parameters
    ----------
    label : str
        Colour-bar label; default ``long_name [units]`` of the DataArray.
    log : bool
        Logarithmic colours (from the smallest positive value).
    """

    label: str = ""
    log: bool = True


def sweep_map_plot(da, ax=None, x: str | None = None, y: str | None = None, contour=None,
                   color: ColorScale | None = None, title="", save=None):
    """2-D colour map of a swept quantity (an xarray DataArray with dims ``x`` and ``y``).

    Parameters
    ----------
    da : xarray.DataArray
        E.g. a variable of :func:`activemount.sweep.sweep`'s dataset.
    ax : Axes, optional
    x, y : str, optional
        Dimension names for the horizontal and vertical axes (e.g. "freq_hz", "k_m2z");
        default the frequency (``freq_hz``; ``freq`` in datasets of activemount 0.1.0), else
        the last dimension, across, the other one up.
    contour : float, optional
        Draw the iso-line of this value (e.g. the feasibility limit).
    color : ColorScale, optional
        Colour-bar label and log colours (default: the DataArray's label, log).
    title : str, optional
    save : str or Path, optional

    Returns
    -------
    PlotResult
        A geometric grid is drawn on a log axis, whatever its range ratio.
    """
    from matplotlib.colors import LogNorm

    color = color or ColorScale()
    x = x or next((d for d in FREQ_DIMS if d in da.dims), da.dims[-1])
    y = y or next(d for d in da.dims if d != x)
    d = da.transpose(y, x)
    lay = Layout(ax, (1, 1), (7.5, 4.2), "one")
    a = lay.axes[0, 0]
    vals = np.asarray(d.values, dtype=float)
    norm = LogNorm(vmin=np.nanmin(vals[vals > 0]), vmax=np.nanmax(vals)) if color.log else None
    mesh = a.pcolormesh(d[x].values, d[y].values, vals, shading="auto", norm=norm,
                        cmap="viridis")
    if contour is not None:
        cs = a.contour(d[x].values, d[y].values, vals, levels=[contour], colors="w",
                       linewidths=1.5)
        a.clabel(cs, fmt=lambda v: f"{v:g}", fontsize=8)
    cb = lay.fig.colorbar(mesh, ax=a)
    cb.set_label(color.label or label_of(da, str(da.name or "")))  # long_name [units]
    a.set_xlabel(label_of(d[x], x, coordinate=True))
    a.set_ylabel(label_of(d[y], y, coordinate=True))
    for name in (x, y):  # a geometric grid is drawn log, whatever its range ratio
        if is_log_grid(d[name].values):
            (a.set_xscale if name == x else a.set_yscale)("log")
    a.set_title(title, fontsize=10)
    return lay.finish(save)


# --- zeroing sweeps over frequency ------------------------------------------------------------
def _sweeps(sweeps) -> dict:
    """Label -> ZeroingSweep from one sweep or a mapping."""
    if isinstance(sweeps, Mapping):
        return dict(sweeps)
    return {f"zero {sweeps.target} with {sweeps.actuator}": sweeps}


def control_force_sweep_plot(sweeps, ax=None, excitation=True, mark_hz=None, title="",
                             save=None):
    """Amplitude [N] and phase [deg] of the zeroing control force vs frequency.

    Parameters
    ----------
    sweeps : ZeroingSweep or mapping of str to ZeroingSweep
        From :func:`activemount.control.zeroing.zeroing_sweep`; label (e.g. ``"Case 1:
        zero P1"``) -> sweep.  Gaps where the target is not controllable.
    ax : array of 2 Axes, optional
        Amplitude, phase.
    excitation : bool
        Draw the (first sweep's) excitation amplitude as a reference line.
    mark_hz : float or None
        Frequency [Hz] marked with a dashed line (default none).
    title : str, optional
    save : str or Path, optional

    Returns
    -------
    PlotResult
    """
    series = _sweeps(sweeps)
    lay = Layout(ax, (2, 1), (9, 6.5), "amplitude, phase", sharex=True)
    ax1, ax2 = lay.axes[:, 0]
    lo, hi = np.inf, -np.inf
    for i, (lab, sw) in enumerate(series.items()):
        f, F = np.asarray(sw.freq_hz, float), np.asarray(sw.force, complex)
        lo, hi = min(lo, f.min()), max(hi, f.max())
        ax1.loglog(f, np.abs(F), color=f"C{i}", lw=1.3, label=lab)
        ax2.semilogx(f, wrapped_phase_deg(F), color=f"C{i}", lw=1.0, label=lab)
    w = next(iter(series.values())).excitation_n
    if excitation and w is not None:
        ax1.axhline(abs(w), color="0.3", lw=0.9, ls="-.",
                    label=f"excitation amplitude {abs(w):g} N")
    for a in (ax1, ax2):
        mark_frequencies(a, None, mark_hz)
        frequency_axis(a, (lo, hi))
    acts = sorted({str(getattr(sw, "actuator", "")) for sw in series.values()} - {""})
    act = acts[0] if len(acts) == 1 else "actuator force"
    ax1.set_ylabel(f"|{act}| [N]")
    ax2.set_ylabel(f"phase of {act} [deg]")
    ax2.set_yticks([-180, -90, 0, 90, 180])
    ax2.set_xlabel("frequency [Hz]")
    lay.legend(ax1, fontsize=7, loc="best")
    ax1.set_title("amplitude", fontsize=9, loc="left")
    ax2.set_title("phase (relative to the excitation W cos ωt)", fontsize=9, loc="left")
    lay.suptitle(title, "control force that zeroes each target", fontsize=11)
    return lay.finish(save)


def controlled_response_sweep_plot(sweeps, ax=None, positions=None, mark_hz=None, floor=1e-9,
                                   labels=None, title="", save=None):
    """Steady-state RMS [µm] of every position before and after control, vs frequency.

    Parameters
    ----------
    sweeps : ZeroingSweep or mapping of str to ZeroingSweep
        Label (e.g. a case) -> sweep; "before control" is the first sweep's.
    ax : Axes or array of Axes, optional
        One per position (a new figure lays them out in two columns).
    positions : sequence of str, optional
        Panels to draw (default every output).
    mark_hz : float or None
        Frequency [Hz] marked with a dashed line (default none).
    floor : float
        Values below ``floor`` times the uncontrolled RMS (a zeroed target: round-off) are
        left out of the log axis.
    labels : mapping of str to str, optional
        Display label of each position; default the names.
    title : str, optional
    save : str or Path, optional

    Returns
    -------
    PlotResult
    """
    series = _sweeps(sweeps)
    first = next(iter(series.values()))
    f = np.asarray(first.freq_hz, float)
    outputs = list(first.outputs)
    positions = list(positions or outputs)
    before = np.asarray(first.rms_before, float)
    ncol = 2
    nrow = -(-len(positions) // ncol)
    lay = Layout(ax, (nrow, ncol), (11, 2.6 * nrow + 0.8), "one per position",
                 need=len(positions), sharex=True)
    axes = lay.axes
    for a, name in zip(axes.flat, positions, strict=False):
        j = outputs.index(name)
        a.loglog(f, before[:, j] * 1e6, color="k", lw=1.6, label="before control")
        for i, (lab, sw) in enumerate(series.items()):
            y = np.asarray(sw.rms_after, float)[:, j].copy()
            y[y < floor * before[:, j]] = np.nan
            a.loglog(np.asarray(sw.freq_hz, float), y * 1e6, color=f"C{i}", lw=1.0, label=lab)
        mark_frequencies(a, None, mark_hz)
        a.set_title(label(labels, name), fontsize=9, loc="left")
        a.set_ylabel("RMS [µm]")
        frequency_axis(a, (f.min(), f.max()))
    for a in axes.flat[len(positions):]:
        a.set_visible(False)
    for a in axes[-1]:
        a.set_xlabel("frequency [Hz]")
    lay.legend(axes[0, 0], fontsize=7, loc="lower left")
    lay.suptitle(title, "steady-state RMS before and after control", fontsize=11)
    return lay.finish(save)


__all__ = ["CATEGORY_DIMS", "DEFAULT_VARIABLES", "ColorScale", "SWEEP_LONG_NAMES",
           "control_force_sweep_plot", "controlled_response_sweep_plot", "is_log_grid",
           "label_of", "sweep_map_plot", "sweep_plot"]
