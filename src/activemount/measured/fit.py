"""Identify model parameters from measured FRFs: weighted nonlinear least squares.

:func:`fit` minimises ``sum |w (H_model - H_measured)|^2`` (real and imaginary parts) with
``scipy.optimize.least_squares`` (trust-region reflective, bounded, optional robust loss) from
several starts around the topology defaults, over log-parameters for the positive kinds
(masses, inertias, stiffnesses, dampings) and scaled parameters for the others; the Jacobian
is exact (:mod:`.jacobian`: the derived sensitivities).  Standard errors and correlations come
from the Jacobian at the optimum (cov = s^2 (J^T J)^-1); a rank or condition warning flags
parameters the data cannot tell apart, and a parameter the data do not depend on is a
one-line error.  :class:`FitSettings` holds how to fit (bounds, weights, loss, starts, band).
"""

from __future__ import annotations

import math
import os
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import validation as vd
from ..atomic import write_text
from ..errors import ActivemountError
from ..model.core import Model
from ..params import KIND_UNITS, to_si
from ..plotting.measured import fit_plot
from ..topologies import is_topology_file
from ..validation import snippet, suggest
from .jacobian import model_frf
from .measurement import Measurement, band_hz

POSITIVE_KINDS = ("mass", "inertia", "stiffness", "damping")
LOSSES = ("linear", "soft_l1", "huber", "cauchy", "arctan")
WEIGHTINGS = ("relative", "uniform", "coherence")
#: |correlation| above which two parameters are reported as not separable
CORRELATION_WARN = 0.99
#: condition number of the column-scaled Jacobian above which the fit is ill-posed
CONDITION_WARN = 1e8
#: relative column norm below which a parameter "does not influence the data"
INFLUENCE_RTOL = 1e-9
#: a fitted value this close to a bound (a fraction of the bounds' range, in the fit's own
#: coordinate: log for positive kinds) ended there: it is not an estimate
AT_BOUND = 1e-4
#: relative RMS residual above which the fitted model does not match the measurements
RESIDUAL_WARN = 0.2


@dataclass(frozen=True)
class FitSettings:
    """How :func:`fit` identifies the parameters (checked on construction).

    Attributes
    ----------
    bounds : dict
        Parameter name -> (lo, hi) in SI (:func:`parse_bounds` reads ``NAME=LO:HI`` items);
        default [p0/100, 100 p0] for positive kinds, p0 +- 10 |p0| for the others.
    weights : str or None
        ``relative`` (default: each point by 1/|H_meas|, i.e. relative errors), ``uniform``
        (each channel by its RMS), ``coherence`` (relative x sqrt(g^2/(1-g^2))), plus
        ``OUTPUT=FACTOR`` multipliers, comma-separated (:func:`parse_weights`).
    loss : {"linear", "soft_l1", "huber", "cauchy", "arctan"}
        scipy's robust loss.
    loss_scale : float
        Its f_scale (a relative deviation for relative weights), in [1e-12, 1e6].
    starts : int
        Number of starts (1-100): the defaults, then seeded perturbations (x 1/3..3 for
        positive kinds) inside the bounds; the lowest cost wins.
    seed : int
        Seed of the perturbed starts.
    band : tuple of float, optional
        (LO, HI) [Hz]: fit only the frequencies within the band of every measurement.
    max_nfev : int
        Evaluations allowed per start.
    tol : float
        ``ftol``, ``xtol`` and ``gtol`` of ``least_squares``.
    residual_warn : float
        Relative RMS residual above which the result is suspect (default 0.2: 20 %).
    """

    bounds: dict = field(default_factory=dict)
    weights: str | None = None
    loss: str = "linear"
    loss_scale: float = 0.02
    starts: int = 3
    seed: int = 0
    band: tuple | None = None
    max_nfev: int = 200
    tol: float = 1e-10
    residual_warn: float = RESIDUAL_WARN

    def __post_init__(self):
        set_ = object.__setattr__
        set_(self, "bounds", dict(self.bounds or {}))
        vd.choice(self.loss, "loss", LOSSES)
        # residuals are relative (O(1)): a scale outside [1e-12, 1e6] squares past float64
        set_(self, "loss_scale", vd.interval(self.loss_scale, "loss_scale", 1e-12, 1e6, "[]"))
        set_(self, "starts", vd.integer(self.starts, "starts", 1, 100))
        set_(self, "seed", vd.integer(self.seed, "seed", 0))
        set_(self, "band", None if self.band is None else band_hz(self.band))
        set_(self, "max_nfev", vd.integer(self.max_nfev, "max_nfev", 1))
        set_(self, "tol", vd.positive(self.tol, "tol"))
        set_(self, "residual_warn", vd.positive(self.residual_warn, "residual_warn"))
        parse_weights(self.weights)


# --- the problem ----------------------------------------------------------------------------

@dataclass
class _Par:
    name: str
    kind: str
    initial: float
    lo: float
    hi: float
    log: bool
    scale: float

    def to_theta(self, v):
        return math.log(v) if self.log else v / self.scale

    def from_theta(self, t):
        return math.exp(t) if self.log else t * self.scale

    def dvalue(self, t):
        """dp/dtheta."""
        return math.exp(t) if self.log else self.scale


def parse_bounds(items, params) -> dict:
    """Bounds from ``NAME=LO:HI`` items (SI numbers or unit strings).

    Parameters
    ----------
    items : sequence of str
        ``NAME=LO:HI`` items, e.g. ``k_m1z=1e6:1e7`` or ``k_m1z=1 kN/mm:10 kN/mm``.
    params : Parameters
        The model's parameters (names and kinds).

    Returns
    -------
    dict
        Name -> (lo, hi) in SI, for :attr:`FitSettings.bounds`.
    """
    out = {}
    for item in items or ():
        name, sep, rng = str(item).partition("=")
        name = name.strip()
        lo_s, sep2, hi_s = rng.partition(":")
        if not sep or not sep2 or not name:
            raise ActivemountError(f"bounds: expected NAME=LO:HI, got {snippet(item, 40)}")
        if name not in params.names:
            raise ActivemountError(f"bounds: unknown parameter {snippet(name)}"
                                   f"{suggest(name, params.names)}")
        kind = params.kinds[name]
        lo = to_si(lo_s.strip(), kind, f"bounds[{name!r}] (low)")
        hi = to_si(hi_s.strip(), kind, f"bounds[{name!r}] (high)")
        if not lo < hi:
            raise ActivemountError(f"bounds[{name!r}]: need LO < HI, got {lo:g}:{hi:g}")
        vd.parameter_value(name, kind, lo, f"bounds[{name!r}]")
        out[name] = (lo, hi)
    return out


def _setup_parameters(model, vary, bounds) -> list[_Par]:
    params = model.params
    if not vary:
        raise ActivemountError(f"vary: give the parameters to identify, e.g. "
                               f"{','.join(params.names[:2])} (`Model.params.names` lists "
                               f"them)")
    if len(set(vary)) != len(vary):
        raise ActivemountError("vary: a parameter appears twice")
    for b in bounds:
        if b not in vary:
            raise ActivemountError(f"bounds[{b!r}]: not in `vary`; add it or drop the bound")
    out = []
    for name in vary:
        if name not in params.names:
            raise ActivemountError(f"vary: unknown parameter {snippet(name)}"
                                   f"{suggest(name, params.names)}; `Model.params.names` "
                                   f"lists them")
        kind = params.kinds[name]
        v0 = params[name]
        if name in bounds:
            lo, hi = bounds[name]
        elif kind in POSITIVE_KINDS:
            if v0 <= 0:
                raise ActivemountError(f"vary {name}: its start value is 0; give "
                                       f"`bounds` {name}=LO:HI or a start value")
            lo, hi = v0 / 100, v0 * 100
        else:
            if v0 == 0:
                raise ActivemountError(f"vary {name}: its start value is 0; give "
                                       f"`bounds` {name}=LO:HI")
            lo, hi = v0 - 10 * abs(v0), v0 + 10 * abs(v0)
        if kind in POSITIVE_KINDS and lo > 0:
            start = v0 if lo < v0 < hi else math.sqrt(lo * hi)
            out.append(_Par(name, kind, start, lo, hi, True, 1.0))
        else:
            start = v0 if lo < v0 < hi else 0.5 * (lo + hi)
            scale = max(abs(start), 0.5 * (hi - lo) / 10)
            out.append(_Par(name, kind, start, lo, hi, False, scale))
    return out


def _weights(m: Measurement, weighting: str, multipliers: dict) -> np.ndarray:
    mag = np.abs(m.frf)
    if weighting == "uniform":
        w = np.broadcast_to(1.0 / np.sqrt(np.mean(mag**2, axis=0)), mag.shape).copy()
    else:
        if np.any(mag == 0):
            raise ActivemountError(f"{m.source}: a measured FRF value is exactly 0; relative "
                                   f"weighting needs non-zero data (use `weights` uniform)")
        w = 1.0 / mag
        if weighting == "coherence":
            if m.coherence is None:
                raise ActivemountError(f"weights coherence: {m.source} has no coherence "
                                       f"(give a time record or <out>_coh columns)")
            g = np.clip(m.coherence, 0.0, 1.0 - 1e-6)
            cw = np.sqrt(g / (1.0 - g))
            w = w * cw / np.mean(cw)
    for j, o in enumerate(m.outputs):
        w[:, j] *= multipliers.get(o, 1.0)
    return w


def parse_weights(text: str | None) -> tuple[str, dict]:
    """The weighting and per-output multipliers of ``relative|uniform|coherence[,OUT=W,...]``.

    Parameters
    ----------
    text : str or None
        Comma-separated items: one weighting (default relative) and ``OUTPUT=FACTOR``
        multipliers (numbers >= 0).

    Returns
    -------
    weighting : str
        One of :data:`WEIGHTINGS`.
    multipliers : dict
        Output -> factor.
    """
    if not text:
        return "relative", {}
    mode, mult = "relative", {}
    for item in str(text).split(","):
        item = item.strip()
        if not item:
            continue
        if "=" in item:
            name, _, v = item.partition("=")
            try:
                f = float(v)
            except ValueError:
                f = float("nan")
            if not (math.isfinite(f) and f >= 0):
                raise ActivemountError(f"weights: {snippet(item)}: the factor must be a "
                                       f"number >= 0")
            mult[name.strip()] = f
        else:
            mode = vd.choice(item, "weights", (*WEIGHTINGS, "OUTPUT=FACTOR"))
    return mode, mult


class _Problem:
    """Residuals and Jacobian in theta, sharing one kernel call per point."""

    def __init__(self, model, measurements, pars, weighting, multipliers):
        self.model = model
        self.meas = measurements
        self.pars = pars
        self.idx = [model.kernels.PARAM_NAMES.index(p.name) for p in pars]
        self.base = model.params.array()
        for o in multipliers:
            if not any(o in m.outputs for m in measurements):
                raise ActivemountError(f"weights: {snippet(o)} is not a measured output")
        self.w = [_weights(m, weighting, multipliers) for m in measurements]
        self._key = None
        self.nfev = 0

    def full(self, theta) -> np.ndarray:
        p = self.base.copy()
        for i, par, t in zip(self.idx, self.pars, theta, strict=True):
            p[i] = par.from_theta(t)
        return p

    def _eval(self, theta):
        key = np.asarray(theta, float).tobytes()
        if key == self._key:
            return self._val
        p = self.full(theta)
        dpdt = np.array([par.dvalue(t) for par, t in zip(self.pars, theta, strict=True)])
        rs, js = [], []
        names = [par.name for par in self.pars]
        for m, w in zip(self.meas, self.w, strict=True):
            H, J = model_frf(self.model, m, names, p)
            d = (H - m.frf) * w
            Jw = J * (w[..., None] * dpdt[None, None, :])
            rs += [d.real.ravel(), d.imag.ravel()]
            js += [Jw.real.reshape(-1, len(names)), Jw.imag.reshape(-1, len(names))]
        r = np.concatenate(rs)
        jac = np.concatenate(js)
        if not (np.all(np.isfinite(r)) and np.all(np.isfinite(jac))):
            r = np.where(np.isfinite(r), r, 1e150)
            jac = np.nan_to_num(jac, nan=0.0, posinf=0.0, neginf=0.0)
        self.nfev += 1
        self._key, self._val = key, (r, jac)
        return r, jac

    def residuals(self, theta):
        return self._eval(theta)[0]

    def jacobian(self, theta):
        return self._eval(theta)[1]

    def relative_rms(self, p) -> float:
        num = den = 0
        for m in self.meas:
            H, _ = model_frf(self.model, m, (), p)
            num += np.sum(np.abs(H - m.frf) ** 2 / np.abs(m.frf) ** 2)
            den += m.frf.size
        return float(math.sqrt(num / den))


# --- results --------------------------------------------------------------------------------

@dataclass
class FitResult:
    """Identified parameters with uncertainties.

    Attributes
    ----------
    topology : str
    names : tuple of str
        The varied parameters.
    values, initial, stderr : ndarray
        Fitted value, start value (the topology default or ``--params``/``--set``) and
        standard error (SI; nan where the data cannot determine it).
    correlation : ndarray (NP, NP)
    residual_rms_rel : float
        sqrt(mean |H_fit - H_meas|^2 / |H_meas|^2) over every point.
    iterations : int
        Jacobian evaluations (trust-region iterations) of the best start.
    condition : float
        Condition number of the column-scaled Jacobian at the optimum.
    nfev : int
        Residual evaluations over every start.
    starts : int
        Starts tried.
    cost : float
        Half the sum of squared (robust-loss) residuals of the best start.
    params : Parameters
        The full fitted parameter set.
    measurements : list of Measurement
        What was fitted (validated, within the band).
    warnings : list of str
        Identifiability warnings (also issued as RuntimeWarning).
    units : tuple of str
        The SI unit of each varied parameter.
    suspect : list of str
        Why the result is not an estimate (a parameter ended at a bound, the residual
        exceeds :attr:`FitSettings.residual_warn`); also issued as RuntimeWarning, and
        ``activemount fit`` exits 3.
    source : str
        What the model was made from (``Model.source``): the shipped topology name or the
        path of the topology file, which :meth:`model` (and so :meth:`fitted` and
        :meth:`plot`) loads again; empty: :attr:`topology`.
    """

    topology: str
    names: tuple
    values: np.ndarray
    initial: np.ndarray
    stderr: np.ndarray
    correlation: np.ndarray
    residual_rms_rel: float
    iterations: int
    condition: float
    nfev: int
    starts: int
    cost: float
    params: object = field(repr=False)
    measurements: list = field(default_factory=list, repr=False)
    warnings: list = field(default_factory=list)
    units: tuple = ()
    suspect: list = field(default_factory=list)
    source: str = ""

    def to_dict(self) -> dict:
        """The JSON document of ``activemount fit --json``.

        Returns
        -------
        dict
            ``{"topology", "parameters": {NAME: {"value", "stderr", "initial"}},
            "correlation", "residual_rms_rel", "iterations"}`` (SI; an undeterminable
            stderr or correlation is null).
        """
        def num(x):
            return float(x) if math.isfinite(x) else None

        return {
            "topology": self.topology,
            "parameters": {n: {"value": float(v), "stderr": num(s), "initial": float(i)}
                           for n, v, s, i in zip(self.names, self.values, self.stderr,
                                                 self.initial, strict=True)},
            "correlation": {a: {b: num(self.correlation[i, j])
                                for j, b in enumerate(self.names)}
                            for i, a in enumerate(self.names)},
            "residual_rms_rel": self.residual_rms_rel,
            "iterations": int(self.iterations),
        }

    def model(self) -> Model:
        """The fitted Model.

        Returns
        -------
        Model
            The topology (:attr:`source`: its name, or its file loaded again) with
            :attr:`params`.
        """
        return Model(self.source or self.topology, self.params)

    def fitted(self) -> list[np.ndarray]:
        """The fitted model's receptances on the channels of each measurement.

        Returns
        -------
        list of ndarray (NW, NCH) complex
            One per entry of :attr:`measurements` [m/N].
        """
        model = self.model()
        return [model_frf(model, m, ())[0] for m in self.measurements]

    def write_params(self, path) -> Path:
        """Write every parameter (SI) as a ``--params`` TOML file, atomically.

        Parameters
        ----------
        path : str or Path

        Returns
        -------
        Path
            The file written.
        """
        path = Path(path)
        lines = [f"# activemount fit: {self.topology}, fitted {', '.join(self.names)} "
                 f"(residual {self.residual_rms_rel:.3g} relative RMS); values in SI",
                 "# a parameter file for every activemount command (Parameters.with_file)"]
        fitted = dict(zip(self.names, self.values, strict=True))
        for n in self.params.names:
            v = float(self.params[n])
            unit = KIND_UNITS[self.params.kinds[n]]
            mark = "  (fitted)" if n in fitted else ""
            lines.append(f"{n} = {v!r}  # {unit}{mark}")
        path.parent.mkdir(parents=True, exist_ok=True)
        return write_text(path, "\n".join(lines) + "\n")

    def plot(self, ax=None, save=None, title: str | None = None):
        """Measured (markers) and fitted (lines) Bode curves of every channel.

        Drawn by :func:`activemount.plotting.measured.fit_plot`.

        Parameters
        ----------
        ax : matplotlib Axes, pair of Axes, or None
            None (a new figure, magnitude above phase), a pair (magnitude axes, phase
            axes), or one Axes (magnitude only).
        save : str or Path, optional
            Write the figure (PNG, PDF, SVG).
        title : str, optional
            The magnitude axes' title (default: the parameters and the residual).

        Returns
        -------
        PlotResult
        """
        return fit_plot(self, ax, save, title)


# --- the fit --------------------------------------------------------------------------------

def _starts(pars, n_starts: int, seed: int) -> list[np.ndarray]:
    t0 = np.array([p.to_theta(p.initial) for p in pars])
    out = [t0]
    rng = np.random.default_rng(seed)
    for _ in range(max(0, n_starts - 1)):
        t = []
        for p in pars:
            if p.log:
                v = p.initial * math.exp(rng.uniform(-1.0, 1.0) * math.log(3.0))
            else:
                v = p.initial + rng.uniform(-0.5, 0.5) * (p.hi - p.lo) / 2
            v = min(max(v, p.lo + 1e-9 * (p.hi - p.lo)), p.hi - 1e-9 * (p.hi - p.lo))
            t.append(p.to_theta(v))
        out.append(np.array(t))
    return out


def fit(model, measurements, vary, settings: FitSettings | None = None) -> FitResult:
    """Fit the parameters ``vary`` to measured FRFs.

    Parameters
    ----------
    model : Model
        Topology and start parameters (defaults, or a ``--params`` file).
    measurements : Measurement or list of Measurement
        Validated against ``model`` here (:func:`activemount.measured.load_measurement`
        reads them).
    vary : sequence of str
        The parameters to identify (``Model.params.names``).
    settings : FitSettings, optional
        Bounds, weights, loss, starts, seed, band and tolerances (default
        ``FitSettings()``).

    Returns
    -------
    FitResult
    """
    from scipy.optimize import least_squares

    s = FitSettings() if settings is None else settings
    if not isinstance(s, FitSettings):
        raise vd.fail("settings", f"must be a FitSettings, got {type(s).__name__}")
    if isinstance(measurements, Measurement):
        measurements = [measurements]
    measurements = [m.validate(model) for m in measurements]
    if s.band is not None:
        measurements = [m.band(*s.band) for m in measurements]
    vary = tuple(vary)
    pars = _setup_parameters(model, vary, s.bounds)
    weighting, mult = parse_weights(s.weights)
    prob = _Problem(model, measurements, pars, weighting, mult)
    npts = sum(2 * m.frf.size for m in measurements)
    if npts <= len(pars):
        raise ActivemountError(f"measurements: {npts // 2} complex points cannot determine "
                               f"{len(pars)} parameters; measure more frequencies")
    t_starts = _starts(pars, s.starts, s.seed)
    _check_influence(prob, t_starts[0])
    lo = np.array([p.to_theta(p.lo) if not (p.log and p.lo <= 0) else -np.inf for p in pars])
    hi = np.array([p.to_theta(p.hi) for p in pars])
    best = None
    total = 0
    for t0 in t_starts:
        t0 = np.clip(t0, lo + 1e-12 * np.abs(lo), hi - 1e-12 * np.abs(hi))
        res = least_squares(prob.residuals, t0, jac=prob.jacobian, bounds=(lo, hi),
                            method="trf", loss=s.loss, f_scale=s.loss_scale, x_scale=1.0,
                            ftol=s.tol, xtol=s.tol, gtol=s.tol, max_nfev=s.max_nfev)
        total += res.nfev
        if best is None or res.cost < best.cost:
            best = res
    theta = best.x
    p_full = prob.full(theta)
    r, jac = prob._eval(theta)
    values = np.array([par.from_theta(t) for par, t in zip(pars, theta, strict=True)])
    stderr, corr, cond, notes = _uncertainty(r, jac, pars, theta, vary)
    for msg in notes:
        warnings.warn(msg, RuntimeWarning, stacklevel=2)
    fitted = model.params.replace(dict(zip(vary, values, strict=True)), source="fit")
    rms = prob.relative_rms(p_full)
    suspect = _suspect(pars, theta, (lo, hi), s, rms)
    for msg in suspect:
        warnings.warn(msg, RuntimeWarning, stacklevel=2)
    return FitResult(model.topology, vary, values, np.array([p.initial for p in pars]),
                     stderr, corr, rms, int(best.njev or best.nfev),
                     cond, total, len(t_starts), float(best.cost), fitted, measurements,
                     notes, tuple(KIND_UNITS[p.kind] for p in pars), suspect, _source(model))


def _suspect(pars, theta, limits, s: FitSettings, rms: float) -> list[str]:
    """Why a fit is not an estimate: a parameter at a bound, a residual above the limit."""
    out = []
    for par, t, lo, hi in zip(pars, theta, *limits, strict=True):
        span = hi - lo if math.isfinite(hi - lo) else max(abs(t), 1.0)
        for side, b, v in (("lower", lo, par.lo), ("upper", hi, par.hi)):
            if math.isfinite(b) and abs(t - b) <= AT_BOUND * span:
                given = ("`bounds`" if par.name in s.bounds else
                         "the default bound p0/100..100 p0" if par.kind in POSITIVE_KINDS
                         else "the default bound p0 +- 10 |p0|")
                out.append(f"fit: {par.name} ended at its {side} bound {v:.6g} "
                           f"{KIND_UNITS[par.kind]} ({given}): the data want a value outside "
                           f"the bounds, or the model cannot match them; not an estimate — "
                           f"widen `bounds` {par.name}=LO:HI or check the data")
    if rms > s.residual_warn:
        out.append(f"fit: the residual {100 * rms:.3g} % relative RMS exceeds "
                   f"{100 * s.residual_warn:.3g} % (FitSettings.residual_warn): the fitted "
                   f"model does not match the measurements")
    return out


def _source(model) -> str:
    """``model.source`` as a result keeps it: a topology file by its absolute path (so the
    result's views load it again from any working directory), a shipped name as it is."""
    src = model.source
    return os.fspath(Path(src).resolve()) if is_topology_file(src) else str(src)


def _check_influence(prob: _Problem, theta) -> None:
    _, jac = prob._eval(theta)
    norms = np.linalg.norm(jac, axis=0)
    top = norms.max() if norms.size else 0.0
    for par, nv in zip(prob.pars, norms, strict=True):
        if not nv > INFLUENCE_RTOL * top or top == 0:
            outs = sorted({o for m in prob.meas for o in m.outputs})
            raise ActivemountError(
                f"vary {par.name}: does not influence the measured FRFs ({', '.join(outs)} "
                f"over the measured band); remove it from `vary` or measure where it acts")


def _uncertainty(r, jac, pars, theta, names):
    """Standard errors (SI), correlation, condition number and identifiability notes."""
    m, n = jac.shape
    dof = max(m - n, 1)
    s2 = float(r @ r) / dof
    col = np.linalg.norm(jac, axis=0)
    col = np.where(col > 0, col, 1.0)
    Js = jac / col
    U, S, Vt = np.linalg.svd(Js, full_matrices=False)
    cond = float(S[0] / S[-1]) if S[-1] > 0 else float("inf")
    notes = []
    rank_tol = S[0] * max(m, n) * np.finfo(float).eps * 1e3
    keep = S > rank_tol
    inv = np.where(keep, 1.0 / np.where(keep, S, 1.0) ** 2, 0.0)
    cov_s = (Vt.T * inv) @ Vt
    cov = cov_s / np.outer(col, col) * s2
    dpdt = np.array([p.dvalue(t) for p, t in zip(pars, theta, strict=True)])
    var = np.diag(cov)
    stderr = np.sqrt(np.maximum(var, 0)) * dpdt
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.sqrt(np.outer(var, var))
    if not keep.all():
        v = Vt[-1]
        involved = [names[i] for i in np.argsort(-np.abs(v))[:2]]
        notes.append(f"fit: the Jacobian is rank-deficient (rank {int(keep.sum())} of {n}): "
                     f"{' and '.join(involved)} cannot be told apart from these data; fix one "
                     f"or measure another output")
        stderr[:] = np.nan
        corr[:] = np.nan
    elif cond > CONDITION_WARN:
        notes.append(f"fit: ill-conditioned (condition number {cond:.2g}); the standard errors "
                     f"are large — parameters are nearly indistinguishable")
    if keep.all():
        for i in range(n):
            for j in range(i + 1, n):
                if abs(corr[i, j]) > CORRELATION_WARN:
                    notes.append(f"fit: {names[i]} and {names[j]} are correlated "
                                 f"{corr[i, j]:+.4f}: the data can hardly tell them apart")
    np.fill_diagonal(corr, 1.0)
    return stderr, corr, cond, notes
