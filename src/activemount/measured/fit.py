"""Identify model parameters from measured FRFs: weighted nonlinear least squares.

The model's receptance of channel (output o, input m) at omega is
``H = L_o x``, ``x = Z^-1 B_m`` with the dynamic stiffness ``Z = K - omega^2 M + i omega C``.
Its derivative with respect to a parameter p is exact::

    dx/dp = Z^-1 (dB_m/dp - dZ/dp x),    dH/dp = dL_o/dp x + L_o dx/dp,
    dZ/dp = dK/dp - omega^2 dM/dp + i omega dC/dp,

where dM/dp, dC/dp, dK/dp, dB/dp, dL/dp are the symbolically derived sensitivities of the
generated ``coefficient_jacobian`` kernel (derivation/sensitivity.py): one LU factorisation
of Z per frequency serves H and every parameter's derivative (:func:`frf_jacobian`).

:func:`fit` minimises ``sum |w (H_model - H_measured)|^2`` (real and imaginary parts) with
``scipy.optimize.least_squares`` (trust-region reflective, bounded, optional robust loss) from
several starts around the topology defaults, over log-parameters for the positive kinds
(masses, inertias, stiffnesses, dampings) and scaled parameters for the others.  Standard
errors and correlations come from the Jacobian at the optimum (cov = s^2 (J^T J)^-1); a
rank or condition warning flags parameters the data cannot tell apart, and a parameter the
data do not depend on is a one-line error.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numba import njit

from .. import validation as vd
from ..atomic import write_text
from ..errors import ActivemountError
from ..params import KIND_UNITS, to_si
from ..plotting.base import Layout
from ..validation import snippet, suggest
from .readers import Measurement

POSITIVE_KINDS = ("mass", "inertia", "stiffness", "damping")
LOSSES = ("linear", "soft_l1", "huber", "cauchy", "arctan")
WEIGHTINGS = ("relative", "uniform", "coherence")
#: |correlation| above which two parameters are reported as not separable
CORRELATION_WARN = 0.99
#: condition number of the column-scaled Jacobian above which the fit is ill-posed
CONDITION_WARN = 1e8
#: relative column norm below which a parameter "does not influence the data"
INFLUENCE_RTOL = 1e-9


# --- kernels --------------------------------------------------------------------------------

@njit(cache=True, error_model="numpy")
def _lu_factor(A, piv):
    """In-place LU with partial pivoting of the complex (n, n) A; piv (n,) int64."""
    n = A.shape[0]
    for k in range(n):
        p = k
        best = abs(A[k, k])
        for i in range(k + 1, n):
            v = abs(A[i, k])
            if v > best:
                best = v
                p = i
        piv[k] = p
        if p != k:
            for j in range(n):
                t = A[k, j]
                A[k, j] = A[p, j]
                A[p, j] = t
        inv = 1.0 / A[k, k]
        for i in range(k + 1, n):
            A[i, k] *= inv
            f = A[i, k]
            for j in range(k + 1, n):
                A[i, j] -= f * A[k, j]


@njit(cache=True, error_model="numpy")
def _lu_solve(A, piv, X):
    """Solve in place for the columns of X (n, m) with the factors of :func:`_lu_factor`."""
    n = A.shape[0]
    m = X.shape[1]
    for k in range(n):
        p = piv[k]
        if p != k:
            for c in range(m):
                t = X[k, c]
                X[k, c] = X[p, c]
                X[p, c] = t
    for c in range(m):
        for i in range(1, n):
            acc = X[i, c]
            for j in range(i):
                acc -= A[i, j] * X[j, c]
            X[i, c] = acc
        for i in range(n - 1, -1, -1):
            acc = X[i, c]
            for j in range(i + 1, n):
                acc -= A[i, j] * X[j, c]
            X[i, c] = acc / A[i, i]


@njit(cache=True, error_model="numpy")
def frf_jacobian(omega, c, dc, n, nin, offs, in_idx, ch_out, ch_in, prm, H, J):
    """Receptances H (NW, NCH) and their derivatives J (NW, NCH, NP) for channels
    (output ``ch_out[j]``, input ``in_idx[ch_in[j]]``) over ``omega`` [rad/s].

    c (NCOEF,) from ``coefficients``; dc (NPARAM, NCOEF) from ``coefficient_jacobian``;
    offs = [OFF_M, OFF_C, OFF_K, OFF_B, OFF_L]; prm (NP,) the parameter rows of dc.
    """
    om, oc, ok, ob, ol = offs[0], offs[1], offs[2], offs[3], offs[4]
    nu = in_idx.shape[0]
    npar = prm.shape[0]
    nch = ch_out.shape[0]
    Z = np.empty((n, n), np.complex128)
    piv = np.empty(n, np.int64)
    X = np.empty((n, nu), np.complex128)
    R = np.empty((n, nu * npar), np.complex128)
    for w in range(omega.shape[0]):
        wv = omega[w]
        w2 = wv * wv
        for i in range(n):
            for j in range(n):
                Z[i, j] = complex(c[ok + i * n + j] - w2 * c[om + i * n + j],
                                  wv * c[oc + i * n + j])
            for m in range(nu):
                X[i, m] = c[ob + i * nin + in_idx[m]]
        _lu_factor(Z, piv)
        _lu_solve(Z, piv, X)
        for a in range(npar):
            q = prm[a]
            for i in range(n):
                for m in range(nu):
                    acc = complex(dc[q, ob + i * nin + in_idx[m]], 0.0)
                    for j in range(n):
                        dz = complex(dc[q, ok + i * n + j] - w2 * dc[q, om + i * n + j],
                                     wv * dc[q, oc + i * n + j])
                        acc -= dz * X[j, m]
                    R[i, m + nu * a] = acc
        _lu_solve(Z, piv, R)
        for ch in range(nch):
            o = ch_out[ch]
            m = ch_in[ch]
            acc = 0j
            for i in range(n):
                acc += c[ol + o * n + i] * X[i, m]
            H[w, ch] = acc
            for a in range(npar):
                q = prm[a]
                acc = 0j
                for i in range(n):
                    acc += dc[q, ol + o * n + i] * X[i, m] + c[ol + o * n + i] * R[i, m + nu * a]
                J[w, ch, a] = acc


def model_frf(model, measurement: Measurement, vary=(), params=None):
    """Model receptances on a measurement's channels and their derivatives.

    Parameters
    ----------
    model : Model
    measurement : Measurement
        Validated against ``model`` (channels and frequencies).
    vary : sequence of str
        Parameters to differentiate with respect to.
    params : ndarray (NPARAM,), optional
        SI parameter vector (default ``model.params``).

    Returns
    -------
    H : ndarray (NW, NCH) complex [m/N]
    J : ndarray (NW, NCH, len(vary)) complex [m/N per SI unit]: dH/dp
    """
    k = model.kernels
    p = model.params.array() if params is None else np.ascontiguousarray(params, float)
    c = np.empty(k.NCOEF)
    k.coefficients(p, c)
    dc = np.empty((k.NPARAM, k.NCOEF))
    k.coefficient_jacobian(p, dc)
    ins = sorted(set(measurement.inputs), key=measurement.inputs.index)
    in_idx = np.array([k.INPUT_NAMES.index(i) for i in ins], np.int64)
    ch_out = np.array([k.OUTPUT_NAMES.index(o) for o in measurement.outputs], np.int64)
    ch_in = np.array([ins.index(i) for i in measurement.inputs], np.int64)
    prm = np.array([k.PARAM_NAMES.index(v) for v in vary], np.int64)
    offs = np.array([k.OFF_M, k.OFF_C, k.OFF_K, k.OFF_B, k.OFF_L], np.int64)
    nw, nch = measurement.freq_hz.size, ch_out.size
    H = np.empty((nw, nch), np.complex128)
    J = np.empty((nw, nch, prm.size), np.complex128)
    frf_jacobian(np.ascontiguousarray(measurement.omega), c, dc, k.NDOF, k.NINPUT, offs,
                 in_idx, ch_out, ch_in, prm, H, J)
    return H, J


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
    """``NAME=LO:HI`` items (SI numbers or unit strings) -> {name: (lo, hi)}."""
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
    if weighting not in WEIGHTINGS:
        raise ActivemountError(f"weights: {snippet(weighting)} is not one of "
                               f"{', '.join(WEIGHTINGS)} (optionally with OUTPUT=FACTOR items)")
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
    """``relative|uniform|coherence[,OUTPUT=FACTOR,...]`` -> (weighting, multipliers)."""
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
        elif item in WEIGHTINGS:
            mode = item
        else:
            raise ActivemountError(f"weights: {snippet(item)} is not one of "
                                   f"{', '.join(WEIGHTINGS)} or OUTPUT=FACTOR"
                                   f"{suggest(item, WEIGHTINGS)}")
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
    warnings : list of str
        Identifiability warnings (also issued as RuntimeWarning).
    params : Parameters
        The full fitted parameter set.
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

    def to_dict(self) -> dict:
        """``{"topology", "parameters": {NAME: {"value", "stderr", "initial"}}, "correlation",
        "residual_rms_rel", "iterations"}`` (SI; an undeterminable stderr is null)."""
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

    def model(self):
        """The fitted Model."""
        from ..model.core import Model

        return Model(self.topology, self.params)

    def write_params(self, path) -> Path:
        """Write every parameter (SI) as a ``--params`` TOML file, atomically."""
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

        ``ax``: None (a new figure, magnitude above phase), a pair (magnitude axes, phase
        axes), or one Axes (magnitude only); ``save``: write the figure (PNG, PDF, SVG).
        Returns a :class:`activemount.plotting.base.PlotResult`.
        """
        n = 1 if hasattr(ax, "get_figure") else 2
        lay = Layout(ax, (n, 1), (8, 3 * n), "magnitude" + (" and phase" if n == 2 else ""),
                     sharex=True)
        am_ = lay.axes[0, 0]
        ap_ = lay.axes[1, 0] if n == 2 else None
        model = self.model()
        for m in self.measurements:
            H, _ = model_frf(model, m, ())
            for j, (o, i) in enumerate(m.channels):
                lab = f"{o}/{i}"
                pts = am_.loglog(m.freq_hz, np.abs(m.frf[:, j]), ".", ms=3,
                                 label=f"measured {lab}")[0]
                am_.loglog(m.freq_hz, np.abs(H[:, j]), "-", color=pts.get_color(),
                           label=f"fitted {lab}")
                if ap_ is not None:
                    ap_.semilogx(m.freq_hz, np.degrees(np.angle(m.frf[:, j])), ".", ms=3,
                                 color=pts.get_color())
                    ap_.semilogx(m.freq_hz, np.degrees(np.angle(H[:, j])), "-",
                                 color=pts.get_color())
        am_.set_ylabel("|H| [m/N]")
        am_.grid(True, which="both", alpha=0.3)
        lay.legend(am_, fontsize=7, ncol=2)
        am_.set_title(title if title is not None else
                      f"{self.topology}: fit of {', '.join(self.names)} "
                      f"(residual {100 * self.residual_rms_rel:.2g} %)")
        if ap_ is not None:
            ap_.set_ylabel("phase [deg]")
            ap_.set_xlabel("frequency [Hz]")
            ap_.set_ylim(-185, 185)
            ap_.grid(True, which="both", alpha=0.3)
        else:
            am_.set_xlabel("frequency [Hz]")
        return lay.finish(save)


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


def fit(model, measurements, vary, bounds: dict | None = None, weights: str | None = None,
        loss: str = "linear", loss_scale: float = 0.02, starts: int = 3, seed: int = 0,
        max_nfev: int = 200, tol: float = 1e-10) -> FitResult:
    """Fit ``vary`` to measured FRFs.

    Parameters
    ----------
    model : Model
        Topology and start parameters (defaults, or a ``--params`` file).
    measurements : Measurement or list of Measurement
        Validated against ``model`` (:func:`activemount.measured.load_measurement`).
    vary : sequence of str
    bounds : dict, optional
        name -> (lo, hi) SI (:func:`parse_bounds`); default [p0/100, 100 p0] for positive
        kinds, p0 +- 10 |p0| for the others.
    weights : str, optional
        ``relative`` (default: each point by 1/|H_meas|, i.e. relative errors), ``uniform``
        (each channel by its RMS), ``coherence`` (relative x sqrt(g^2/(1-g^2))), plus
        ``OUTPUT=FACTOR`` multipliers, comma-separated.
    loss, loss_scale : str, float
        scipy's robust loss and its f_scale (a relative deviation for relative weights).
    starts : int
        Number of starts: the defaults, then seeded perturbations (x 1/3..3 for positive
        kinds) inside the bounds; the lowest cost wins.
    """
    from scipy.optimize import least_squares

    if isinstance(measurements, Measurement):
        measurements = [measurements]
    measurements = [m.validate(model) for m in measurements]
    vd.choice(loss, "loss", LOSSES)
    # residuals are relative (O(1)): a scale outside [1e-12, 1e6] squares past float64
    loss_scale = vd.interval(loss_scale, "loss_scale", 1e-12, 1e6, "[]")
    starts = vd.integer(starts, "starts", 1, 100)
    seed = vd.integer(seed, "seed", 0)
    vary = tuple(vary)
    pars = _setup_parameters(model, vary, bounds or {})
    weighting, mult = parse_weights(weights)
    prob = _Problem(model, measurements, pars, weighting, mult)
    npts = sum(2 * m.frf.size for m in measurements)
    if npts <= len(pars):
        raise ActivemountError(f"measurements: {npts // 2} complex points cannot determine "
                               f"{len(pars)} parameters; measure more frequencies")
    t_starts = _starts(pars, starts, seed)
    _check_influence(prob, t_starts[0])
    lo = np.array([p.to_theta(p.lo) if not (p.log and p.lo <= 0) else -np.inf for p in pars])
    hi = np.array([p.to_theta(p.hi) for p in pars])
    best = None
    total = 0
    for t0 in t_starts:
        t0 = np.clip(t0, lo + 1e-12 * np.abs(lo), hi - 1e-12 * np.abs(hi))
        res = least_squares(prob.residuals, t0, jac=prob.jacobian, bounds=(lo, hi),
                            method="trf", loss=loss, f_scale=loss_scale, x_scale=1.0,
                            ftol=tol, xtol=tol, gtol=tol, max_nfev=max_nfev)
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
    return FitResult(model.topology, vary, values, np.array([p.initial for p in pars]),
                     stderr, corr, prob.relative_rms(p_full), int(best.njev or best.nfev),
                     cond, total, len(t_starts), float(best.cost), fitted, measurements,
                     notes, tuple(KIND_UNITS[p.kind] for p in pars))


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
