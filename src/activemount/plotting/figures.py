"""Matplotlib figures shared by the CLI, the reproduction report and the notebooks.

Every function takes result objects (:class:`~activemount.model.FrequencyResponse`,
:class:`~activemount.timesim.SimulationResult`, ...), draws on the Axes given as ``ax=`` (one
Axes, or an array of them for multi-panel plots) or on a new figure when none is given, and
returns a :class:`PlotResult` holding the figure, the Axes and the artists drawn on each
(cf. python-control's ``bode_plot(...) -> ControlPlot``).  ``save=PATH`` writes the figure
atomically (:func:`save_atomic`) and closes it when it was created here.  The result objects'
``.plot(ax=None, **kw)`` methods call these functions.  matplotlib is imported on first use.
"""

from __future__ import annotations

import functools
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import ActivemountError


def _label(topology, name: str) -> str:
    """Display label of a position: :attr:`activemount.model.Model.output_labels`."""
    return _labels(topology).get(name, name) if topology else name


@functools.lru_cache(maxsize=32)
def _labels(topology: str) -> dict:
    from ..model.core import Model, available_topologies

    return Model(topology).output_labels if topology in available_topologies() else {}


def _plt():
    import matplotlib

    if os.environ.get("MPLBACKEND") is None:
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_atomic(fig, path) -> Path:
    """Save a figure atomically (:mod:`activemount.atomic`): a reader never sees a partial
    PNG, PDF or SVG (the format follows the suffix)."""
    from ..atomic import atomic_path

    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=120, format=path.suffix.lstrip(".") or "png")
    return path


@dataclass
class PlotResult:
    """What a plotting function drew (cf. python-control's ``ControlPlot``).

    Attributes
    ----------
    figure : matplotlib.figure.Figure
        The figure holding the Axes (the caller's when ``ax=`` was given).
    axes : ndarray of Axes, 2-D
        The Axes in their layout (rows x columns).
    lines : ndarray of list, the shape of ``axes``
        The artists this call drew on each Axes (Line2D, BarContainer, collections, patches).
    legend : list of matplotlib.legend.Legend
    """

    figure: object
    axes: np.ndarray
    lines: np.ndarray
    legend: list = field(default_factory=list)

    @property
    def artists(self) -> list:
        """Every artist drawn, Axes by Axes."""
        return [a for group in self.lines.flat for a in group]

    def savefig(self, path) -> Path:
        """Write the figure atomically (PNG, PDF or SVG by the suffix)."""
        return save_atomic(self.figure, path)


def _drawn(ax) -> list:
    """The data artists on an Axes: lines, bar containers, collections, other patches."""
    in_bars = {id(p) for c in ax.containers for p in c}
    return [*ax.lines, *ax.containers, *ax.collections, *ax.images,
            *(p for p in ax.patches if id(p) not in in_bars)]


class _Layout:
    """The Axes of one plot: the caller's (``ax=``) or those of a new figure.

    ``shape`` is the layout of a new figure; the caller gives ``need`` Axes (default the
    layout's count), arranged as ``shape`` when the counts agree, else as one column.
    """

    def __init__(self, ax, shape, figsize, what: str, need: int | None = None, **subplots):
        need = shape[0] * shape[1] if need is None else need
        if ax is None:
            self.fig, self.axes = _plt().subplots(*shape, figsize=figsize, squeeze=False,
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
        self._seen = [{id(a) for a in _drawn(x)} for x in self.axes.flat]
        self.legends = []

    def legend(self, ax, *args, **kw):
        leg = ax.legend(*args, **kw)
        self.legends.append(leg)
        return leg

    def suptitle(self, title, default="", **kw):
        """The figure title: ``title``, else ``default`` on a figure created here only."""
        text = title or (default if self.created else "")
        if text:
            self.fig.suptitle(text, **kw)

    def finish(self, save=None) -> PlotResult:
        """Lay out a new figure, save when asked (closing a new figure), collect artists."""
        lines = np.empty(self.axes.shape, dtype=object)
        for i, x in enumerate(self.axes.flat):
            lines.flat[i] = [a for a in _drawn(x) if id(a) not in self._seen[i]]
        if self.created:
            self.fig.tight_layout()
        if save is not None:
            save_atomic(self.fig, save)
            if self.created:
                _plt().close(self.fig)
        return PlotResult(self.fig, self.axes, lines, self.legends)


def time_traces(result, after=None, window=None, positions=None, title="", ax=None,
                save=None):
    """Time traces per position, before (and after) control (Figures 8, 10-13).

    Parameters
    ----------
    result : SimulationResult or ScenarioResult
        A simulation (``after``: optionally the controlled one), or a scenario (its before
        and after runs, over its RMS window unless ``window`` is given; a scenario whose
        control switches on late shows the switch-on transient instead, the switch-on time
        marked).
    window : (float, float), optional
        Time window [s]; default the scenario's RMS window (or its transient, see above), or
        the whole simulation.
    positions : sequence of str, optional
        Default: every position.
    ax : Axes or array of Axes, optional
        One per position.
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
    lay = _Layout(ax, (len(positions), 1), (8, 1.9 * len(positions)), "one per position",
                  sharex=True)
    axes = lay.axes
    for a, name in zip(axes[:, 0], positions, strict=True):
        scale = 1e6
        a.plot(t, before[name][sl] * scale, color="0.45", lw=1.2, label="before control")
        if after is not None:
            a.plot(t, after[name][sl] * scale, color="C3", lw=1.2, label="after control")
        a.set_ylabel("[µm]")
        a.set_title(_label(before.topology, name), fontsize=9, loc="left")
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


def rms_bars(result, title="", ax=None, save=None):
    """Grouped bars of steady-state RMS [µm] before/after control per position, log scale.

    Parameters
    ----------
    result : CaseResult, ScenarioResult or LSControlResult
        Anything with ``outputs``, ``rms_before`` and ``rms_after`` [m].
    """
    names = list(result.outputs)
    x = np.arange(len(names))
    lay = _Layout(ax, (1, 1), (8, 3.5), "one")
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


def error_convergence(result, title="", ax=None, save=None):
    """Error-sensor signal before/after control and its moving RMS (cf. Figures 15-16).

    A run the divergence guard stopped is drawn up to where it stopped, that time marked and
    its measured cause (:meth:`~activemount.adaptive.AdaptiveResult.diagnosis`) named.

    Parameters
    ----------
    result : AdaptiveResult
    ax : array of 2 Axes, optional
        Signal, moving RMS.
    """
    t = result.timepts[:result.n_done]
    lay = _Layout(ax, (2, 1), (8, 5.5), "signal, moving RMS", sharex=True)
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


def spectra(result, positions=None, band=(300.0, 500.0), seconds=1.0, title="", ax=None,
            save=None):
    """Amplitude spectra before/after control per position in dB (cf. Figures 18-21).

    Each panel is ``20 log10(A / 1 µm)`` of the amplitude spectrum of the last ``seconds``
    before the window end: Hann window, amplitude scaling ``2 |X_k| / sum(w)`` (a tone of
    amplitude A µm reads 20 log10 A dB re 1 µm, between bins up to the window's 1.4 dB
    scalloping).  The reference frequencies of the algorithm are marked; a quadratic position
    (P3, P5_horiz: its linear part at f, a mean and a second harmonic) is drawn from
    ``band[0]`` to ``2 band[1]``, its 2f lines marked too.

    Parameters
    ----------
    result : AdaptiveResult
    positions : sequence of str, optional
        Default: every position (the quadratic ones at 2f).
    band : (float, float)
        Frequency range [Hz] of the displacement panels.
    ax : Axes or array of Axes, optional
        One per position.
    """
    quad = dict(zip(result.outputs, result._quadratic(), strict=True))
    positions = list(positions or result.outputs)
    refs = np.asarray(result.algorithm.frequencies_hz, float)
    t1 = result.window[1]
    sl = result._slice(max(t1 - seconds, 0.0), t1)
    n = sl.stop - sl.start
    win = np.hanning(n)
    f = np.fft.rfftfreq(n, 1 / result.fs)
    lay = _Layout(ax, (len(positions), 1), (8, 1.9 * len(positions)), "one per position")
    axes = lay.axes
    for a, name in zip(axes[:, 0], positions, strict=True):
        j = result.outputs.index(name)
        sel = (f >= band[0]) & (f <= (2.0 if quad[name] else 1.0) * band[1])
        for y, color, label in ((result.y_before, "0.45", "without control"),
                                (result.y_after, "C3", "with control")):
            amp = 2 * np.abs(np.fft.rfft(y[sl, j] * win)) / win.sum()
            a.plot(f[sel], 20 * np.log10(np.maximum(amp[sel] * 1e6, 1e-15)), color=color, lw=1,
                   label=label)
        marks = [(refs, "C0", "reference")] + ([(2 * refs, "C2", "2f")] if quad[name] else [])
        for freqs, color, label in marks:
            for i, fr in enumerate(freqs):
                a.axvline(fr, color=color, ls=":", lw=0.9, label=label if i == 0 else None)
        a.set_ylabel("[dB re 1 µm]")
        a.set_title(_label(result.topology, name) + (" — quadratic: f and its 2f content"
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


def mode_shapes(modal, title="", ax=None, save=None):
    """Mode shapes over the DOFs (largest entry +1), one line per mode.

    Parameters
    ----------
    modal : ModalResult
    """
    lay = _Layout(ax, (1, 1), (8, 3.6), "one")
    a = lay.axes[0, 0]
    x = np.arange(len(modal.dofs))
    for i, m in enumerate(modal.modes, 1):
        note = " (zero stiffness)" if m.zero_stiffness else ""
        a.plot(x, m.shape, marker="o", lw=1.2, ls=_LINESTYLES[(i - 1) % len(_LINESTYLES)],
               label=f"mode {i}: {m.freq_hz:.4g} Hz{note}")
    a.axhline(0.0, color="0.3", lw=0.8)
    a.set_xticks(x, list(modal.dofs))
    a.set_xlabel("DOF")
    a.set_ylabel("shape [-] (largest entry +1)")
    a.set_title(title or "undamped mode shapes", fontsize=10)
    lay.legend(a, fontsize=7, loc="best")
    a.grid(alpha=0.3)
    return lay.finish(save)


# --- notebooks: topology sketch, frequency responses, secondary-path cases ----------------------

_ROTATION_AXES = {"roll": 0, "pitch": 1, "yaw": 2}


def _sketch_model(topology):
    """(Model, planar drawing?) of what :func:`topology_sketch` was given: a Model or a name
    draws in three views; a topology file (or a derivation Topology) of a planar topology in
    the planar sketch.  A shipped topology's own file is drawn from its generated module."""
    from collections.abc import Mapping

    from ..model.core import Model, available_topologies

    if hasattr(topology, "kernels"):
        return topology, False
    if isinstance(topology, Mapping):
        raise ActivemountError("topology: give a Model, a topology name or a topology file "
                               "(a parsed TOML is not drawn: the sketch draws from the model)")
    if hasattr(topology, "source_text"):  # derivation.Topology (duck-typed: no import)
        path, data = Path(topology.path), topology.source_text.encode("utf-8")
    elif isinstance(topology, str | os.PathLike) and Path(topology).is_file():
        path = Path(topology)
        data = path.read_bytes()
    else:
        return _model(topology), False
    name = _shipped_name(path, data, available_topologies())
    model = Model(name) if name else Model(str(path))
    planar = {"x", "z", "pitch"}
    return model, set(model.kernels.DOF_AXIS) <= planar


def _shipped_name(path: Path, data: bytes, names) -> str | None:
    """The shipped topology whose file ``data`` is, byte for byte, else None."""
    import importlib.util

    spec = importlib.util.find_spec("derivation")
    if path.stem not in names or spec is None or not spec.submodule_search_locations:
        return None
    for folder in spec.submodule_search_locations:
        shipped = Path(folder) / "topologies" / f"{path.stem}.toml"
        if shipped.is_file() and shipped.read_bytes() == data:
            return path.stem
    return None


def _dof_motion(model, geo_offsets) -> dict:
    """Point -> (3, NDOF) displacement per unit DOF (rotations about the body's centre of
    gravity: u = t + theta x r)."""
    k = model.kernels
    out = {}
    for p, body in zip(k.POINT_NAMES, k.POINT_BODY, strict=True):
        U = np.zeros((3, k.NDOF))
        r = geo_offsets[p]
        for i, (b, axis) in enumerate(zip(k.DOF_BODY, k.DOF_AXIS, strict=True)):
            if b != body:
                continue
            if axis in _ROTATION_AXES:
                e = np.zeros(3)
                e[_ROTATION_AXES[axis]] = 1.0
                U[:, i] = np.cross(e, r)
            else:
                U["xyz".index(axis), i] = 1.0
        out[p] = U
    return out


def _element_matrices(model, offsets, axes) -> list:
    """Per element, its local (3, 3) stiffness and damping at the model's parameters [N/m,
    N s/m], from the generated sensitivities: each stiffness (damping) parameter is
    attributed to the element whose deflection map reproduces its dK/dp (dC/dp) by least
    squares (a parameter several elements share: to all of them, fitted together).  A
    stiffness no DOF deflects leaves K unchanged and so reads as 0 here."""
    k = model.kernels
    n = k.NDOF
    p = model.params.array()
    dc = k.jacobian_matrix(p)
    motion = _dof_motion(model, offsets)
    zero = np.zeros((3, n))
    pairs = [(r, s) for r in range(3) for s in range(r, 3)]
    bases = []
    for i, (a, b) in enumerate(k.ELEMENT_POINTS):
        G = axes[i] @ (motion.get(a, zero) - motion.get(b, zero))  # local deflection per DOF
        bases.append(np.column_stack([(np.outer(G[r], G[s]) + np.outer(G[s], G[r])).ravel()
                                      / (1.0 if r != s else 2.0) for r, s in pairs]))
    out = [np.zeros((2, 3, 3)) for _ in k.ELEMENT_NAMES]
    for which, off, kinds in ((0, k.OFF_K, ("stiffness", "coupling_stiffness")),
                              (1, k.OFF_C, ("damping", "coupling_damping"))):
        for j, kind in enumerate(k.PARAM_KINDS):
            D = dc[j, off:off + n * n]
            if kind not in kinds or not np.any(D):
                continue
            fits = [(e, _fit(B, D)) for e, B in enumerate(bases)]
            fits = [(e, c) for e, c in fits if c is not None]
            if len(fits) != 1:  # shared by several elements (or none alone): all together
                coef = _fit(np.hstack(bases), D)
                if coef is None:
                    continue
                fits = list(enumerate(coef.reshape(len(bases), len(pairs))))
            for e, coef in fits:
                for (r, s), c in zip(pairs, coef, strict=True):
                    out[e][which, r, s] += p[j] * c
                    if r != s:
                        out[e][which, s, r] += p[j] * c
    return out


def _fit(B, D):
    """Least-squares coefficients of D in the columns of B when they reproduce it (relative
    residual <= 1e-9), else None."""
    coef = np.linalg.lstsq(B, D, rcond=None)[0]
    return coef if np.linalg.norm(B @ coef - D) <= 1e-9 * np.linalg.norm(D) else None


def _body_parameters(model) -> dict:
    """Body -> (mass parameter, inertia parameter or "") names: those of kind mass (inertia)
    whose dM/dp has a diagonal entry at the body's translation (rotation) DOF."""
    k = model.kernels
    n = k.NDOF
    dc = k.jacobian_matrix(model.params.array())
    diag = dc[:, k.OFF_M:k.OFF_M + n * n][:, ::n + 1]  # (NPARAM, NDOF) of dM/dp
    out = {}
    for body in k.BODY_NAMES:
        found = {}
        for kind, rotation in (("mass", False), ("inertia", True)):
            dofs = [i for i, (b, ax) in enumerate(zip(k.DOF_BODY, k.DOF_AXIS, strict=True))
                    if b == body and (ax in _ROTATION_AXES) == rotation]
            found[kind] = next((nm for j, (nm, kd) in enumerate(zip(k.PARAM_NAMES, k.PARAM_KINDS,
                                                                   strict=True))
                                if kd == kind and any(diag[j, i] != 0 for i in dofs)), "")
        out[body] = (found["mass"], found["inertia"])
    return out


@dataclass
class SketchGeometry:
    """Where everything of a topology is, in topology axes [m], from its generated module.

    Bodies are placed so that the elements between them are as short as possible (least
    squares; the first body's centre of gravity at the origin): the file gives offsets from
    each body's centre of gravity only, and a mount joins coincident points.
    """

    origin: dict  # body -> (3,) centre of gravity
    points: dict  # point -> (3,) position
    point_body: dict
    elements: list  # (name, a, b, axes (3, 3), active)
    loads: list  # (name, kind "excitation"/"actuator", point or None, direction (3,), dof)
    outputs: dict  # point -> [output names]


def geometry_arrays(model) -> tuple[dict, np.ndarray, np.ndarray]:
    """The generated ``geometry`` kernel at the model's parameters: point -> (3,) offset from
    its body's centre of gravity [m], the element axes (NELEMENT, 3, 3) (rows x, y, z) and
    the load directions (NINPUT, 3) (0 for a generalised force)."""
    k = model.kernels
    g = np.zeros(k.NGEOMETRY)
    k.geometry(model.params.array(), g)
    npt, nel = len(k.POINT_NAMES), len(k.ELEMENT_NAMES)
    offsets = dict(zip(k.POINT_NAMES, g[:3 * npt].reshape(npt, 3), strict=True))
    return (offsets, g[3 * npt:3 * npt + 9 * nel].reshape(nel, 3, 3),
            g[3 * npt + 9 * nel:].reshape(-1, 3))


def sketch_geometry(model) -> SketchGeometry:
    """The :class:`SketchGeometry` of ``model`` (its ``geometry`` kernel at its parameters)."""
    k = model.kernels
    if not hasattr(k, "geometry"):
        raise ActivemountError(f"topology {model.topology}: its generated module has no "
                               f"geometry; regenerate it (`make derive`, or delete the cached "
                               f"module of a topology file)")
    off, axes, dirs = geometry_arrays(model)
    body = dict(zip(k.POINT_NAMES, k.POINT_BODY, strict=True))
    names = list(k.BODY_NAMES)
    rows, rhs = [], []
    for a, b in k.ELEMENT_POINTS:
        if "ground" in (a, b) or body[a] == body[b]:
            continue
        for j in range(3):
            row = np.zeros(3 * len(names))
            row[3 * names.index(body[a]) + j] += 1.0
            row[3 * names.index(body[b]) + j] -= 1.0
            rows.append(row)
            rhs.append(off[b][j] - off[a][j])
    for i in range(3 * len(names)):
        row = np.zeros(3 * len(names))
        row[i] = 1.0 if i < 3 else 1e-6
        rows.append(row)
        rhs.append(0.0)
    sol = np.linalg.lstsq(np.array(rows), np.array(rhs), rcond=None)[0].reshape(-1, 3)
    origin = {n: sol[i] for i, n in enumerate(names)}
    points = {p: origin[body[p]] + off[p] for p in k.POINT_NAMES}
    active = {(a, b) for kind, a, b, _, _ in k.INPUT_AT if kind == "pair"}
    elements = [(n, a, b, axes[i], (a, b) in active)
                for i, (n, (a, b)) in enumerate(zip(k.ELEMENT_NAMES, k.ELEMENT_POINTS,
                                                    strict=True))]
    loads = [(n, kind, at[1] or None, dirs[i], at[3] or None)
             for i, (n, kind, at) in enumerate(zip(k.INPUT_NAMES, k.INPUT_KINDS, k.INPUT_AT,
                                                   strict=True))]
    outputs: dict = {}
    for name, used in zip(k.OUTPUT_NAMES, k.OUTPUT_POINTS, strict=True):
        for p in used:
            outputs.setdefault(p, []).append(name)
    return SketchGeometry(origin, points, body, elements, loads, outputs)


_VIEW_AXES = {"xz": (0, 2), "yz": (1, 2), "xy": (0, 1), "zx": (2, 0), "zy": (2, 1),
              "yx": (1, 0)}
_VIEW_NAMES = {"xz": "side (x-z)", "yz": "front (y-z)", "xy": "top (x-y)"}


def topology_views(topology, params=None, title="", ax=None, save=None,
                   views=("xz", "yz", "xy")):
    """Three orthographic views (side x-z, front y-z, top x-y) of any topology, to scale.

    Three views rather than a 3-D Axes: each is to scale with equal aspect, nothing hides
    behind a perspective, and coordinates read off as on a drawing.  Geometry from the
    generated module (:func:`sketch_geometry`; no TOML expression is evaluated here, no SymPy).
    Drawn per view: each body's centre of gravity (circle) joined to its points (dots, one
    colour per body), every element's own z axis through its point (4 cm; green where an
    actuator acts along the element, blue otherwise) and elements to ground as grey stubs,
    loads as arrows along their direction (excitations red, actuators green; a generalised
    force is labelled at its body's centre), and the points read by named positions as
    diamonds.

    Parameters
    ----------
    topology : Model, str or Path
        A Model, a shipped name or a topology file (derived on first use).
    params : mapping, optional
        Parameter overrides (SI) on the model's.
    ax : matplotlib Axes or sequence of them, optional
        One Axes per view.
    views : sequence of {"xz", "yz", "xy", ...}
        Horizontal then vertical axis of each view.

    Returns
    -------
    PlotResult
        One row of Axes in mm; each point Line2D has gid ``points:<body>``.
    """
    model = topology if hasattr(topology, "kernels") else _model(topology)
    if params:
        model = model.with_params(**dict(params))
    views = tuple(views)
    bad = [v for v in views if v not in _VIEW_AXES]
    if bad or not views:
        raise ActivemountError(f"views: each view is two of x, y, z such as xz, yz, xy; got "
                               f"{', '.join(map(str, bad)) or 'none'}")
    geo = sketch_geometry(model)
    mm = 1e3
    lay = _Layout(ax, (1, len(views)), (4.6 * len(views), 4.6), f"{len(views)} views")
    span = np.ptp(np.array(list(geo.points.values()) + list(geo.origin.values())), axis=0)
    stub = 0.1 * max(float(span.max()), 0.1)
    colors = {b: f"C{i + 1}" for i, b in enumerate(geo.origin)}
    for v, axv in zip(views, lay.axes.flat, strict=True):
        h, w = _VIEW_AXES[v]
        for b, o in geo.origin.items():
            own = [p for p, pb in geo.point_body.items() if pb == b]
            for p in own:
                axv.plot([o[h] * mm, geo.points[p][h] * mm], [o[w] * mm, geo.points[p][w] * mm],
                         color=colors[b], lw=0.6, alpha=0.5, zorder=1)
            xy = np.array([geo.points[p] for p in own]).reshape(-1, 3)
            line, = axv.plot(xy[:, h] * mm, xy[:, w] * mm, "o", ms=4, color=colors[b],
                             zorder=4, label=f"{b} points")
            line.set_gid(f"points:{b}")
            cg, = axv.plot(o[h] * mm, o[w] * mm, "o", ms=10, mfc="white", mec=colors[b],
                           mew=1.5, zorder=5, label=f"{b} centre of gravity")
            cg.set_gid(f"cg:{b}")
            axv.text(o[h] * mm, o[w] * mm, f" {b}", fontsize=7, color=colors[b], va="bottom")
        for name, a, b, R, active in geo.elements:
            pa = geo.points[a] if a != "ground" else geo.points[b]
            if "ground" in (a, b):
                end = pa - np.array([0.0, 0.0, stub]) if w == 2 or h == 2 else pa
                axv.plot([pa[h] * mm, end[h] * mm], [pa[w] * mm, end[w] * mm], color="0.45",
                         lw=2.0, zorder=2)
                axv.plot(end[h] * mm, end[w] * mm, marker="_" if w == 2 else "x", ms=10,
                         color="0.45", zorder=2)
                continue
            zax = R[2] * 0.5 * stub
            axv.plot([(pa[h] - zax[h]) * mm, (pa[h] + zax[h]) * mm],
                     [(pa[w] - zax[w]) * mm, (pa[w] + zax[w]) * mm],
                     color="C2" if active else "C0", lw=3.0, alpha=0.8, zorder=3)
            pb = geo.points[b]
            axv.plot([pa[h] * mm, pb[h] * mm], [pa[w] * mm, pb[w] * mm], color="C0", lw=1.0,
                     zorder=3)
            axv.text(pa[h] * mm, pa[w] * mm, f"  {name}", fontsize=7, color="C0", va="top")
        for name, kind, at, d, dof in geo.loads:
            color = "C3" if kind == "excitation" else "C2"
            if at is None:
                o = geo.origin[model.kernels.DOF_BODY[model.dofs.index(dof)]] if dof else None
                if o is not None:
                    axv.text(o[h] * mm, o[w] * mm, f"\n{name} ({dof})", fontsize=7,
                             color=color, va="top", ha="center")
                continue
            p, q = geo.points[at], geo.points[at] + d * stub
            if np.hypot(d[h], d[w]) > 1e-6:
                axv.annotate("", xy=(q[h] * mm, q[w] * mm), xytext=(p[h] * mm, p[w] * mm),
                             arrowprops={"arrowstyle": "-|>", "color": color, "lw": 1.6},
                             zorder=6)
            axv.text(q[h] * mm, q[w] * mm, name, fontsize=7, color=color, fontweight="bold")
        out = np.array([geo.points[p] for p in geo.outputs]).reshape(-1, 3)
        axv.plot(out[:, h] * mm, out[:, w] * mm, "D", ms=7, mfc="none", mec="C3", mew=1.0,
                 zorder=6, label="point of a named position")
        axv.set_aspect("equal", adjustable="datalim")
        axv.set_xlabel(f"{'xyz'[h]} [mm]")
        axv.set_ylabel(f"{'xyz'[w]} [mm]")
        axv.set_title(_VIEW_NAMES.get(v, v), fontsize=9)
        axv.grid(alpha=0.2)
    lay.legend(lay.axes.flat[0], fontsize=7, loc="best")
    lay.suptitle(title, f"Topology {model.topology}: offsets from the centres of gravity "
                        f"to scale; element z axes and ground stubs {stub * mm:.0f} mm",
                 fontsize=10)
    return lay.finish(save)


def _model(topology):
    from ..model.core import Model

    return Model(str(topology))


def _spring_xy(a, b, coils=5, width=0.006):
    """Polyline of a zigzag spring-damper symbol from a to b (coordinates [m])."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    d = b - a
    length = float(np.hypot(*d)) or 1.0
    t = d / length
    n = np.array([-t[1], t[0]])
    s = np.concatenate([[0.0, 0.3], np.linspace(0.3, 0.7, 2 * coils + 1)[1:-1], [0.7, 1.0]])
    off = np.zeros_like(s)
    off[2:-2] = width * np.where(np.arange(s.size - 4) % 2 == 0, 1.0, -1.0)
    pts = a[None, :] + s[:, None] * d[None, :] + off[:, None] * n[None, :]
    return pts[:, 0], pts[:, 1]



def topology_sketch(topology, params=None, title="", ax=None, save=None,
                    views=("xz", "yz", "xy")):
    """Sketch of a topology: bodies, attachment points, elements, loads and positions.

    A :class:`activemount.Model`, a shipped topology's name, or a file whose bodies move out
    of the x-z plane (y, roll or yaw DOFs, e.g. ``powertrain-3d``) is drawn in three
    orthographic views (:func:`topology_views`).  A planar topology given as a file or a
    derivation Topology is drawn in the planar sketch below.  Both draw from the model: the
    generated module's ``geometry`` kernel and constants (a shipped topology's own file is
    its shipped module; another file is derived on first use), no expression of the file is
    evaluated here.

    Rigid bodies (with a pitch DOF) are rectangles around their points with the centre of
    gravity marked; point masses are squares at their CG.  Attachment points sit at their
    offsets from the CG evaluated at ``params`` (to scale).  The file gives no offsets between
    bodies, so bodies are stacked by their distance from ground (point masses between the
    bodies they connect) and shifted sideways so that the elements are as vertical as
    possible (least squares).  Bodies are labelled with their mass (and inertia) parameters,
    elements with the directions in which their stiffness or damping acts on the model (both
    read off the generated sensitivities dM/dp, dK/dp, dC/dp; a stiffness that no DOF
    deflects is not shown); excitations (red) and actuators
    (green) are arrows in their positive direction with the tail at the point of application
    (an actuator across two points: +f on ``a``, -f on ``b``); named positions are red
    diamonds at the point whose displacement they measure.

    Parameters
    ----------
    topology : Model, str, Path or derivation.Topology
        A Model, a shipped name, a topology TOML file or a derivation Topology (its file).
    params : mapping, optional
        Parameter overrides, name -> SI value [kg, kg m^2, N/m, N s/m, m], on the model's
        (default :func:`activemount.params.default_parameters`).
    title : str, optional
    ax : matplotlib Axes, optional
        Draw there; default a new figure.
    save : str or Path, optional
        Write the figure there (PNG/PDF/SVG); a figure created here is then closed.

    Returns
    -------
    PlotResult
        One Axes in mm: x to the right, z up.
    """
    import textwrap

    from matplotlib.lines import Line2D
    from matplotlib.patches import FancyArrowPatch, Patch, Rectangle

    model, planar = _sketch_model(topology)
    if not planar:
        return topology_views(model, params, title, ax, save, views)
    if params:
        model = model.with_params(**dict(params))
    k = model.kernels
    offsets, el_axes, load_dirs = geometry_arrays(model)
    load_dirs = load_dirs[:, [0, 2]]  # (x, z) of every input
    body_params = _body_parameters(model)
    bodies = dict.fromkeys(k.BODY_NAMES)
    dof_owner = {d: (b, ax) for d, b, ax in zip(k.DOF_NAMES, k.DOF_BODY, k.DOF_AXIS,
                                                 strict=True)}
    rigid = {n: any(o == (n, "pitch") for o in dof_owner.values()) for n in bodies}
    pts = {n: (b, float(offsets[n][0]), float(offsets[n][2]))
           for n, b in zip(k.POINT_NAMES, k.POINT_BODY, strict=True)}
    elements = [{"name": n, "a": a, "b": b, "k": m}
                for n, (a, b), m in zip(k.ELEMENT_NAMES, k.ELEMENT_POINTS,
                                        _element_matrices(model, offsets, el_axes), strict=True)]

    def owner(point):
        return "ground" if point == "ground" else pts[point][0]

    # vertical order: graph distance from ground; point masses between their neighbours
    adj = {n: set() for n in [*bodies, "ground"]}
    for e in elements:
        a, b = owner(e["a"]), owner(e["b"])
        if a != b:
            adj[a].add(b)
            adj[b].add(a)
    dist, todo = {"ground": 0}, ["ground"]
    while todo:
        cur = todo.pop(0)
        for nxt in sorted(adj[cur]):
            if nxt not in dist:
                dist[nxt] = dist[cur] + 1
                todo.append(nxt)
    level = {n: float(dist.get(n, max(dist.values()) + 1)) for n in bodies}
    level["ground"] = 0.0
    for _ in range(50):
        for n in bodies:
            if not rigid[n] and adj[n]:
                level[n] = float(np.mean([level[m] for m in adj[n]]))
    rows = sorted({round(v, 6) for v in level.values()})
    half = {n: (max([abs(z) for b, _, z in pts.values() if b == n] + [0.0]) + 0.016
                if rigid[n] else 0.008) for n in bodies}
    row_half = {r: max([half[n] for n in bodies if round(level[n], 6) == r] + [0.0]) for r in rows}
    row_z, z = {}, 0.0
    for i, r in enumerate(rows):
        z = 0.0 if i == 0 else z + row_half[rows[i - 1]] + 0.07 + row_half[r]
        row_z[r] = z
    body_z = {n: row_z[round(level[n], 6)] for n in bodies}
    # sideways: elements between bodies as vertical as possible (the first body pinned)
    names = list(bodies)
    eqs, rhs = [], []
    for e in elements:
        if "ground" in (e["a"], e["b"]) or owner(e["a"]) == owner(e["b"]):
            continue
        row = np.zeros(len(names))
        row[names.index(owner(e["a"]))] += 1.0
        row[names.index(owner(e["b"]))] -= 1.0
        eqs.append(row)
        rhs.append(pts[e["b"]][1] - pts[e["a"]][1])
    for i in range(len(names)):
        row = np.zeros(len(names))
        row[i] = 1.0 if i == 0 else 1e-3
        eqs.append(row)
        rhs.append(0.0)
    body_x = dict(zip(names, np.linalg.lstsq(np.array(eqs), np.array(rhs), rcond=None)[0],
                      strict=True))

    def xy(point):
        b, ox, oz = pts[point]
        return np.array([body_x[b] + ox, body_z[b] + oz])

    mm = 1e3
    lay = _Layout(ax, (1, 1), (10, 6.5), "one")
    ax = lay.axes[0, 0]
    all_x = [xy(p)[0] for p in pts] + list(body_x.values())
    x0, x1 = min(all_x) - 0.04, max(all_x) + 0.04
    # ground
    ax.fill_between([x0 * mm, x1 * mm], -12, 0, facecolor="none", hatch="////", edgecolor="0.5",
                    lw=0)
    ax.plot([x0 * mm, x1 * mm], [0, 0], color="0.3", lw=1.2)
    # bodies
    for n in bodies:
        X, Z = body_x[n], body_z[n]
        mass, inertia = body_params[n]
        if rigid[n]:
            xs = [X] + [xy(p)[0] for p, v in pts.items() if v[0] == n]
            left, right = min(xs) - 0.02, max(xs) + 0.02
            ax.add_patch(Rectangle((left * mm, (Z - half[n]) * mm), (right - left) * mm,
                                   2 * half[n] * mm, facecolor="0.92", edgecolor="0.2", lw=1.0,
                                   zorder=1))
            ax.plot(X * mm, Z * mm, marker="o", ms=9, mfc="white", mec="k", zorder=4)
            ax.plot(X * mm, Z * mm, marker="+", ms=9, color="k", zorder=5)
            ax.text((left + 0.04) * mm, (Z + half[n] - 0.002) * mm,
                    f"{n} ({mass}, {inertia})", fontsize=7, ha="left",
                    va="top", zorder=6)
        else:
            ax.plot(X * mm, Z * mm, marker="s", ms=11, color="0.35", zorder=4)
            ax.text((X - 0.012) * mm, Z * mm, f"{n}\n{mass}", fontsize=7, ha="right",
                    va="center", zorder=6)
    # elements
    for e in elements:
        a = xy(e["a"])
        b = np.array([a[0], 0.0]) if e["b"] == "ground" else xy(e["b"])
        ax.plot(*(c * mm for c in _spring_xy(a, b)), color="C0", lw=1.3, zorder=2)
        dirs = [lab for lab, (r, c) in (("z", (2, 2)), ("x", (0, 0)), ("zx", (2, 0)))
                if np.any(e["k"][:, r, c] != 0)]
        mid = (a + b) / 2
        ax.text((mid[0] + 0.012) * mm, mid[1] * mm, f"{e['name']} ({', '.join(dirs) or '-'})",
                fontsize=7, color="C0", va="center", zorder=6)
    # attachment points
    for p in pts:
        ax.plot(*(xy(p) * mm), marker="o", ms=3.5, color="k", zorder=5)
    # loads: arrows in the positive direction, tail at the point of application
    arrow_len = 0.045
    unit = {"z": np.array([0.0, 1.0]), "x": np.array([1.0, 0.0])}

    def arrow(p, d, color, label):
        q = p + arrow_len * d
        ax.annotate("", xy=q * mm, xytext=p * mm, zorder=7,
                    arrowprops={"arrowstyle": "-|>", "color": color, "lw": 1.8})
        ax.text(*((q + 0.006 * d + np.array([0.004, 0.0])) * mm), label, color=color,
                fontsize=8, fontweight="bold", zorder=7)

    for kind, color in (("excitation", "C3"), ("actuator", "C2")):
        for i, (name, (how, pa, pb, dof, _)) in enumerate(zip(k.INPUT_NAMES, k.INPUT_AT,
                                                               strict=True)):
            if k.INPUT_KINDS[i] != kind:
                continue
            d = load_dirs[i]
            if how == "dof":
                bname, axis = dof_owner[dof]
                p = np.array([body_x[bname], body_z[bname]])
                if axis == "pitch":
                    ax.add_patch(FancyArrowPatch(((p[0] + 0.02) * mm, p[1] * mm),
                                                 (p[0] * mm, (p[1] + 0.02) * mm),
                                                 connectionstyle="arc3,rad=0.5",
                                                 arrowstyle="-|>", color=color, lw=1.8,
                                                 mutation_scale=10, zorder=7))
                    ax.text((p[0] + 0.02) * mm, (p[1] + 0.02) * mm, name, color=color,
                            fontsize=8, fontweight="bold")
                else:
                    arrow(p, unit[axis], color, name)
            elif how == "point":
                arrow(xy(pa), d, color, name)
            else:
                arrow(xy(pa), d, color, f"+{name}")
                arrow(xy(pb), -d, color, f"-{name}")
    # named positions: at the first point each reads, else at the body of its first DOF
    at: dict = {}
    L, Q = model.L, model.Q
    for o, (name, used) in enumerate(zip(k.OUTPUT_NAMES, k.OUTPUT_POINTS, strict=True)):
        dofs = np.flatnonzero((L[o] != 0) | np.any(Q[o] != 0, axis=0))
        key = ("point", used[0]) if used else \
            ("body", k.DOF_BODY[dofs[0]]) if dofs.size else None
        if key is not None:
            at.setdefault(key, []).append(name)
    for (kind, ref), labels in at.items():
        p = xy(ref) if kind == "point" else np.array([body_x[ref], body_z[ref]])
        ax.plot(*(p * mm), marker="D", ms=6, mfc="none", mec="C3", mew=1.5, zorder=6)
        ax.text((p[0] - 0.006) * mm, (p[1] - 0.006) * mm, ", ".join(labels), color="C3",
                fontsize=8, ha="right", va="top", zorder=7)
    handles = [
        Patch(facecolor="0.92", edgecolor="0.2", label="rigid body (mass, inertia)"),
        Line2D([], [], marker="o", mfc="white", mec="k", ls="none", ms=8,
               label="centre of gravity"),
        Line2D([], [], marker="s", color="0.35", ls="none", ms=8, label="point mass"),
        Line2D([], [], marker="o", color="k", ls="none", ms=4, label="attachment point"),
        Line2D([], [], color="C0", lw=1.3, label="element (spring-damper)"),
        Line2D([], [], color="C3", lw=1.8, marker=">", label="excitation (+ direction)"),
        Line2D([], [], color="C2", lw=1.8, marker=">", label="actuator (+ direction)"),
        Line2D([], [], marker="D", mfc="none", mec="C3", ls="none", ms=6,
               label="named position"),
        Patch(facecolor="none", edgecolor="0.5", hatch="////", label="ground"),
    ]
    lay.legend(ax, handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0),
               fontsize=8)
    ax.set_aspect("equal")
    ax.set_xlim(x0 * mm, x1 * mm)
    ax.set_xlabel("x [mm] (offsets from the centres of gravity, to scale)")
    ax.set_ylabel("z [mm] (bodies stacked, gaps not to scale)")
    ax.set_title(title or "\n".join(textwrap.wrap(
        f"Topology {k.TOPOLOGY}: {k.DESCRIPTION}", 90)), fontsize=10)
    ax.grid(alpha=0.2)
    return lay.finish(save)


_LINESTYLES = ("-", "--", "-.", ":")


def _as_series(responses) -> dict:
    from collections.abc import Mapping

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


def _mark(ax, modes=None, mark_hz=None, color="0.5", label="natural frequencies",
          xlim=None):
    """Dotted lines at natural frequencies [Hz] (> 0, inside xlim), dashed at mark_hz."""
    done = False
    for f in np.atleast_1d(modes if modes is not None else []):
        if f > 0 and (xlim is None or xlim[0] <= f <= xlim[1]):
            ax.axvline(f, color=color, ls=":", lw=1.0, label=None if done else label)
            done = True
    if mark_hz is not None:
        ax.axvline(mark_hz, color="k", ls="--", lw=0.9, label=f"{mark_hz:g} Hz")


def _phase_deg(z):
    """Phase [deg] in (-180, 180] with NaN at the wraps (no vertical lines when plotted)."""
    ph = np.degrees(np.angle(z))
    jump = np.abs(np.diff(ph)) > 180
    ph = ph.astype(float).copy()
    ph[1:][jump] = np.nan
    return ph


def _grid(ax, xlim=None):
    """Frequency axis limits [Hz], major and faint minor grid, plain frequency labels
    (1, 10, 100 or 20, 50, 200, ...)."""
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



def frf(responses, positions=None, modes=None, mark_hz=400.0, title="", ax=None, save=None):
    """Magnitude [µm/N] and phase [deg] of the fundamental of named positions over frequency.

    Each response is divided by its single non-zero input (the excitation W, or one actuator
    with ``force=0``), so the curves are receptances y/F on log-log (magnitude) and log-linear
    (phase) axes.

    Parameters
    ----------
    responses : FrequencyResponse or mapping of str to FrequencyResponse
        One response: all positions on one magnitude and one phase axis.  Several (label ->
        response, e.g. one per topology): one row per position, one curve per response.
    positions : sequence of str, optional
        Default: every position with a non-zero fundamental (P5_horiz, a pure product of
        displacements, has none).
    modes : sequence of float or mapping of str to sequence of float, optional
        Undamped natural frequencies [Hz] to mark with dotted lines (per response label when
        a mapping; zero-stiffness modes at 0 Hz are left out of the log axis).
    mark_hz : float or None
        A frequency [Hz] to mark with a dashed line (default 400 Hz).
    title : str, optional
    ax : array of Axes, optional
        One response: 2 (magnitude, phase); several: 2 per position (rows of magnitude,
        phase).
    save : str or Path, optional
        Write the figure there; a figure created here is then closed.

    Returns
    -------
    PlotResult
    """
    series = _as_series(responses)
    first = next(iter(series.values()))
    if positions is None:
        positions = [p for p in first.outputs if np.any(np.abs(first[p]) > 0)]
    positions = list(positions)
    multi = len(series) > 1
    mode_map = modes if isinstance(modes, dict) else {lab: modes for lab in series}
    colors = {lab: f"C{i}" for i, lab in enumerate(series)}
    styles = {lab: _LINESTYLES[i % len(_LINESTYLES)] for i, lab in enumerate(series)}
    if multi:
        lay = _Layout(ax, (len(positions), 2), (11, 2.3 * len(positions) + 0.6),
                      "magnitude and phase per position", sharex=True)
        axes = lay.axes
        pairs = [(axes[i, 0], axes[i, 1], [p]) for i, p in enumerate(positions)]
    else:
        lay = _Layout(ax, (2, 1), (9, 6.5), "magnitude, phase", sharex=True)
        axes = lay.axes
        pairs = [(axes[0, 0], axes[1, 0], positions)]
    for ax_m, ax_p, names in pairs:
        for lab, fr in series.items():
            f = fr.freq
            drive = _drive(fr)
            for k, name in enumerate(names):
                h = fr[name] / drive
                color = colors[lab] if multi else f"C{k}"
                label = lab if multi else _label(fr.topology, name)
                ls = styles[lab] if multi else "-"
                ax_m.loglog(f, np.abs(h) * 1e6, color=color, ls=ls, lw=1.2, label=label)
                ax_p.semilogx(f, _phase_deg(h), color=color, ls=ls, lw=1.0, label=label)
        xlim = (first.freq.min(), first.freq.max())
        for a in (ax_m, ax_p):
            for i, lab in enumerate(series):
                _mark(a, mode_map.get(lab), mark_hz if i == 0 else None,
                      color=colors[lab] if multi else "0.5",
                      label=f"natural frequencies ({lab})" if multi else "natural frequencies",
                      xlim=xlim)
            _grid(a, xlim)
        ax_m.set_ylabel("|y / F| [µm/N]")
        ax_p.set_ylabel("phase [deg]")
        ax_p.set_yticks([-180, -90, 0, 90, 180])
        if multi:
            ax_m.set_title(f"{_label(first.topology, names[0])}: magnitude", fontsize=9, loc="left")
            ax_p.set_title("phase", fontsize=9, loc="left")
        else:
            ax_m.set_title("magnitude", fontsize=9, loc="left")
            ax_p.set_title("phase (relative to the input force)", fontsize=9, loc="left")
    for a in axes[-1]:
        a.set_xlabel("frequency [Hz]")
    lay.legend(axes[0, 0], fontsize=7, loc="lower left")
    lay.suptitle(title, "frequency response", fontsize=11)
    return lay.finish(save)


def transmissibility(responses, pairs=None, modes=None,
                     mark_hz=400.0, title="", ax=None, save=None):
    """Source -> receiver transmissibility |y_receiver / y_source| [m/m] over frequency.

    Parameters
    ----------
    responses : FrequencyResponse or mapping of str to FrequencyResponse
        One curve per response (e.g. per topology), all driven by the same single input.
    pairs : sequence of (str, str), optional
        (source position, receiver position); one panel each.  Default: the pairs of the
        study that covers the responses' topology (:func:`activemount.studies.
        transmissibility_pairs`); other topologies need them given.
    modes : sequence of float or mapping of str to sequence of float, optional
        Natural frequencies [Hz] to mark (as in :func:`frf`).
    mark_hz : float or None
        Frequency [Hz] marked with a dashed line.
    title : str, optional
    ax : Axes or array of Axes, optional
        One per pair.
    save : str or Path, optional

    Returns
    -------
    PlotResult
    """
    series = _as_series(responses)
    if pairs is None:
        from ..studies import transmissibility_pairs

        topology = next(iter(series.values())).topology
        pairs = transmissibility_pairs(topology)
        if pairs is None:
            raise ActivemountError(f"pairs: topology {topology} has no default source -> "
                                   f"receiver pairs; give (source, receiver) positions")
    pairs = tuple(pairs)
    mode_map = modes if isinstance(modes, dict) else {lab: modes for lab in series}
    lay = _Layout(ax, (1, len(pairs)), (5.5 * len(pairs), 4.2), "one per pair")
    for a, (src, rcv) in zip(lay.axes[0], pairs, strict=True):
        for i, (lab, fr) in enumerate(series.items()):
            ratio = np.abs(fr[rcv]) / np.abs(fr[src])
            a.loglog(fr.freq, ratio, color=f"C{i}", ls=_LINESTYLES[i % len(_LINESTYLES)], lw=1.3,
                     label=lab)
            xlim = (fr.freq.min(), fr.freq.max())
            _mark(a, mode_map.get(lab), mark_hz if i == 0 else None, color=f"C{i}",
                  label=f"natural frequencies ({lab})", xlim=xlim)
        a.axhline(1.0, color="0.3", lw=0.8, label="receiver = source")
        a.set_xlabel("frequency [Hz]")
        a.set_ylabel(f"|{rcv} / {src}| [m/m]")
        a.set_title(f"{rcv} / {src}", fontsize=10)
        _grid(a, xlim)
        lay.legend(a, fontsize=7, loc="lower left")
    lay.suptitle(title, "transmissibility, source -> receiver", fontsize=11)
    return lay.finish(save)


def _sweeps(sweeps) -> dict:
    """Label -> ZeroingSweep from one sweep or a mapping."""
    from collections.abc import Mapping

    if isinstance(sweeps, Mapping):
        return dict(sweeps)
    return {f"zero {sweeps.target} with {sweeps.actuator}": sweeps}


def control_force_sweep(sweeps, excitation=True, mark_hz=400.0, title="", ax=None,
                        save=None):
    """Amplitude [N] and phase [deg] of the zeroing control force vs frequency.

    Parameters
    ----------
    sweeps : ZeroingSweep or mapping of str to ZeroingSweep
        From :func:`activemount.control.zeroing_sweep`; label (e.g. ``"Case 1: zero P1"``)
        -> sweep.  Gaps where the target is not controllable.
    excitation : bool
        Draw the (first sweep's) excitation amplitude as a reference line.
    mark_hz : float or None
        Frequency [Hz] marked with a dashed line.
    title : str, optional
    ax : array of 2 Axes, optional
        Amplitude, phase.
    save : str or Path, optional

    Returns
    -------
    PlotResult
    """
    series = _sweeps(sweeps)
    lay = _Layout(ax, (2, 1), (9, 6.5), "amplitude, phase", sharex=True)
    ax1, ax2 = lay.axes[:, 0]
    lo, hi = np.inf, -np.inf
    for i, (lab, sw) in enumerate(series.items()):
        f, F = np.asarray(sw.freq_hz, float), np.asarray(sw.force, complex)
        lo, hi = min(lo, f.min()), max(hi, f.max())
        ax1.loglog(f, np.abs(F), color=f"C{i}", lw=1.3, label=lab)
        ax2.semilogx(f, _phase_deg(F), color=f"C{i}", lw=1.0, label=lab)
    w = next(iter(series.values())).excitation_n
    if excitation and w is not None:
        ax1.axhline(abs(w), color="0.3", lw=0.9, ls="-.",
                    label=f"excitation amplitude {abs(w):g} N")
    for a in (ax1, ax2):
        _mark(a, None, mark_hz)
        _grid(a, (lo, hi))
    ax1.set_ylabel("|f_ac| [N]")
    ax2.set_ylabel("phase of f_ac [deg]")
    ax2.set_yticks([-180, -90, 0, 90, 180])
    ax2.set_xlabel("frequency [Hz]")
    lay.legend(ax1, fontsize=7, loc="best")
    ax1.set_title("amplitude", fontsize=9, loc="left")
    ax2.set_title("phase (relative to the excitation W cos ωt)", fontsize=9, loc="left")
    lay.suptitle(title, "control force that zeroes each target", fontsize=11)
    return lay.finish(save)


def controlled_response_sweep(sweeps, positions=None, mark_hz=400.0, floor=1e-9, title="",
                              ax=None, save=None):
    """Steady-state RMS [µm] of every position before and after control, vs frequency.

    Parameters
    ----------
    sweeps : ZeroingSweep or mapping of str to ZeroingSweep
        Label (e.g. a case) -> sweep; "before control" is the first sweep's.
    positions : sequence of str, optional
        Panels to draw (default every output).
    mark_hz : float or None
        Frequency [Hz] marked with a dashed line.
    floor : float
        Values below ``floor`` times the uncontrolled RMS (a zeroed target: round-off) are
        left out of the log axis.
    title : str, optional
    ax : Axes or array of Axes, optional
        One per position (a new figure lays them out in two columns).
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
    lay = _Layout(ax, (nrow, ncol), (11, 2.6 * nrow + 0.8), "one per position",
                  need=len(positions), sharex=True)
    axes = lay.axes
    for a, name in zip(axes.flat, positions, strict=False):
        j = outputs.index(name)
        a.loglog(f, before[:, j] * 1e6, color="k", lw=1.6, label="before control")
        for i, (lab, sw) in enumerate(series.items()):
            y = np.asarray(sw.rms_after, float)[:, j].copy()
            y[y < floor * before[:, j]] = np.nan
            a.loglog(np.asarray(sw.freq_hz, float), y * 1e6, color=f"C{i}", lw=1.0, label=lab)
        _mark(a, None, mark_hz)
        a.set_title(_label(sw.topology, name), fontsize=9, loc="left")
        a.set_ylabel("RMS [µm]")
        _grid(a, (f.min(), f.max()))
    for a in axes.flat[len(positions):]:
        a.set_visible(False)
    for a in axes[-1]:
        a.set_xlabel("frequency [Hz]")
    lay.legend(axes[0, 0], fontsize=7, loc="lower left")
    lay.suptitle(title, "steady-state RMS before and after control", fontsize=11)
    return lay.finish(save)


def _change_values(value, names) -> np.ndarray:
    """% change per position of a result (by name) or of an array aligned with ``names``."""
    if hasattr(value, "change_pct"):
        outs = list(value.outputs)
        ch = np.asarray(value.change_pct, float)
        return np.array([ch[outs.index(n)] for n in names])
    return np.asarray(value, float)


def change_bars(panels, positions=None, title="", ax=None, save=None):
    """Grouped bars of the RMS change after control [%] per position, one panel per group.

    Parameters
    ----------
    panels : mapping of str to mapping of str to result or array_like
        Panel title (e.g. ``"Case 1"``) -> series label (e.g. ``"ours"``, ``"paper"``) ->
        a result with ``change_pct`` and ``outputs`` (CaseResult, ScenarioResult,
        AdaptiveResult, LSControlResult), or reference values [%] per position in the order
        of ``positions`` (NaN for no value).
    positions : sequence of str, optional
        Bar groups; default the outputs of the first result in ``panels``.
    title : str, optional
    ax : Axes or array of Axes, optional
        One per panel.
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
    lay = _Layout(ax, (len(panels), 1), (9, 2.4 * len(panels) + 0.6), "one per panel",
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


def sweep_map(da, x, y, title="", cbar_label="", log_color=True, contour=None, ax=None,
              save=None):
    """2-D colour map of a swept quantity (an xarray DataArray with dims ``x`` and ``y``).

    Parameters
    ----------
    da : xarray.DataArray
        E.g. a variable of :func:`activemount.sweep.sweep`'s dataset.
    x, y : str
        Dimension names for the horizontal and vertical axes (e.g. "freq", "k_m2z").
    contour : float, optional
        Draw the iso-line of this value (e.g. the feasibility limit).
    """
    from matplotlib.colors import LogNorm

    d = da.transpose(y, x)
    lay = _Layout(ax, (1, 1), (7.5, 4.2), "one")
    a = lay.axes[0, 0]
    vals = np.asarray(d.values, dtype=float)
    norm = LogNorm(vmin=np.nanmin(vals[vals > 0]), vmax=np.nanmax(vals)) if log_color else None
    mesh = a.pcolormesh(d[x].values, d[y].values, vals, shading="auto", norm=norm,
                        cmap="viridis")
    if contour is not None:
        cs = a.contour(d[x].values, d[y].values, vals, levels=[contour], colors="w",
                       linewidths=1.5)
        a.clabel(cs, fmt=lambda v: f"{v:g}", fontsize=8)
    from .bode import is_log_grid, label_of

    cb = lay.fig.colorbar(mesh, ax=a)
    cb.set_label(cbar_label or label_of(da, str(da.name or "")))  # long_name [units]
    a.set_xlabel(label_of(d[x], x, coordinate=True))
    a.set_ylabel(label_of(d[y], y, coordinate=True))
    for name in (x, y):  # a geometric grid is drawn log, whatever its range ratio
        if is_log_grid(d[name].values):
            (a.set_xscale if name == x else a.set_yscale)("log")
    a.set_title(title, fontsize=10)
    return lay.finish(save)
