"""Fit each element model of the topology format to a measured dynamic stiffness k*(omega).

The models (``model`` of an element axis, docs/guide/topologies.md):

- ``kelvin-voigt``: k + i omega c (k, c);
- ``hysteretic``: k (1 + i eta) (k, eta);
- ``fractional``: k + c (i omega)^alpha, 0 < alpha < 1 (k, c, alpha).

Each is fitted by nonlinear least squares (scipy) to the relative residuals
(k*_model - k*) / |k*| (real and imaginary parts, optionally weighted, e.g. by the coherence),
every parameter positive (fitted in log space; alpha through a logistic map onto (0, 1)).
Standard errors come from the Jacobian at the optimum, s^2 (J^T J)^-1 with
s^2 = RSS / (2 N - p); the comparison ranks the models by Akaike's information criterion
AIC = 2 N ln(RSS / (2 N)) + 2 p (2 N real residuals), so an engineer can pick one: a model
with one more parameter must lower the RSS by more than a factor e^(-1/N) to win.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import validation as vd
from ..errors import ActivemountError

#: the models fitted, their parameters and SI units
MODELS = {"kelvin-voigt": (("k", "N/m"), ("c", "N*s/m")),
          "hysteretic": (("k", "N/m"), ("eta", "1")),
          "fractional": (("k", "N/m"), ("c", "N*s**alpha/m"), ("alpha", "1"))}


def model_stiffness(model: str, params, omega) -> np.ndarray:
    """k*(omega) of one element model.

    Parameters
    ----------
    model : str
        A key of :data:`MODELS`.
    params : sequence of float
        Its parameters in :data:`MODELS` order (SI).
    omega : array_like
        Angular frequencies [rad/s].

    Returns
    -------
    ndarray complex
    """
    w = np.asarray(omega, dtype=float)
    if model == "kelvin-voigt":
        k, c = params
        return k + 1j * w * c
    if model == "hysteretic":
        k, eta = params
        return k * (1 + 1j * eta) + 0 * w
    k, c, alpha = params
    return k + c * (1j * w) ** alpha


@dataclass(frozen=True)
class ModelFit:
    """One model fitted to k*(omega).

    Attributes
    ----------
    model : str
    params : dict
        Name -> value (SI).
    stderr : dict
        Name -> standard error (SI; nan where the Jacobian is singular).
    rss : float
        Residual sum of squares of the relative residuals.
    aic : float
        Akaike's information criterion.
    n : int
        Frequencies fitted.
    """

    model: str
    params: dict
    stderr: dict
    rss: float
    aic: float
    n: int

    @property
    def rms_relative_error(self) -> float:
        """sqrt(RSS / N): the fit's RMS relative error of k*."""
        return float(np.sqrt(self.rss / self.n))

    def to_dict(self) -> dict:
        """JSON form.

        Returns
        -------
        dict
            ``model``, ``params``, ``stderr``, ``units``, ``n_params``, ``rss``,
            ``rms_relative_error``, ``aic``.
        """
        units = dict(MODELS[self.model])
        return {"model": self.model, "params": dict(self.params),
                "stderr": {k: (None if not np.isfinite(v) else v)
                           for k, v in self.stderr.items()},
                "units": {k: units[k] for k in self.params}, "n_params": len(self.params),
                "rss": self.rss, "rms_relative_error": self.rms_relative_error,
                "aic": self.aic}


def _to_theta(model: str, x) -> np.ndarray:
    """Unconstrained coordinates of the parameters (log; alpha logit)."""
    x = np.asarray(x, float)
    t = np.log(np.maximum(x, 1e-300))
    if model == "fractional":
        t[2] = np.log(x[2] / (1 - x[2]))
    return t


def _from_theta(model: str, t) -> np.ndarray:
    x = np.exp(np.asarray(t, float))
    if model == "fractional":
        x[2] = 1 / (1 + np.exp(-t[2]))
    return x


def _start(model: str, w: np.ndarray, ks: np.ndarray) -> np.ndarray:
    """A start from the data: k' at the lowest frequency, the loss where it is largest."""
    k0 = max(float(np.median(ks.real)), 1e-12)
    eta = max(float(np.median(ks.imag / np.abs(ks))), 1e-4)
    if model == "kelvin-voigt":
        return np.array([k0, max(float(np.median(ks.imag / w)), 1e-12)])
    if model == "hysteretic":
        return np.array([k0, eta])
    alpha = 0.5
    return np.array([k0, max(float(np.median(ks.imag / (w**alpha * np.sin(alpha * np.pi / 2)))),
                             1e-12), alpha])


def fit_model(model: str, freq_hz, kstar, weights=None) -> ModelFit:
    """Fit one element model to k*(omega) (see the module).

    Parameters
    ----------
    model : str
        A key of :data:`MODELS`.
    freq_hz : array_like (N,)
        Frequencies [Hz], finite and > 0.
    kstar : array_like (N,) complex
        Measured dynamic stiffness [N/m].
    weights : array_like (N,), optional
        Non-negative weight of each frequency (e.g. the coherence); default 1.

    Returns
    -------
    ModelFit

    Raises
    ------
    ActivemountError
        An unknown model, fewer frequencies than twice its parameters, or bad data.
    """
    from scipy.optimize import least_squares

    vd.choice(model, "model", tuple(MODELS))
    f = np.asarray(freq_hz, float)
    ks = np.asarray(kstar, complex)
    if f.ndim != 1 or f.shape != ks.shape:
        raise vd.fail("kstar", f"must have one value per frequency ({f.size}), got shape "
                               f"{ks.shape}")
    if not (np.all(np.isfinite(f)) and np.all(f > 0) and np.all(np.isfinite(ks))):
        raise vd.fail("kstar", "frequencies must be finite and > 0 and k* finite")
    wt = np.ones(f.size) if weights is None else np.asarray(weights, float)
    if wt.shape != f.shape or not np.all(np.isfinite(wt)) or np.any(wt < 0):
        raise vd.fail("weights", "must be one finite value >= 0 per frequency")
    names = [n for n, _ in MODELS[model]]
    if 2 * f.size < len(names) + 1:
        raise vd.fail("kstar", f"{f.size} frequencies cannot fit the {len(names)} parameters "
                               f"of {model}; give at least {len(names)}")
    w = 2 * np.pi * f
    scale = np.sqrt(wt) / np.abs(ks)

    def residuals(t):
        r = (model_stiffness(model, _from_theta(model, t), w) - ks) * scale
        return np.concatenate([r.real, r.imag])

    sol = least_squares(residuals, _to_theta(model, _start(model, w, ks)), method="lm",
                        xtol=1e-14, ftol=1e-14, gtol=1e-14, max_nfev=4000)
    x = _from_theta(model, sol.x)
    rss = float(np.sum(sol.fun**2))
    m = 2 * f.size
    dof = max(m - len(names), 1)
    # the Jacobian in the parameters themselves: d/dx = d/dt dt/dx
    dtdx = 1 / x
    if model == "fractional":
        dtdx[2] = 1 / (x[2] * (1 - x[2]))
    J = sol.jac * dtdx[None, :]
    try:
        cov = np.linalg.inv(J.T @ J) * rss / dof
        se = np.sqrt(np.maximum(np.diag(cov), 0.0))
    except np.linalg.LinAlgError:
        se = np.full(len(names), np.nan)
    aic = float(m * np.log(max(rss, 1e-300) / m) + 2 * len(names))
    return ModelFit(model, dict(zip(names, map(float, x), strict=True)),
                    dict(zip(names, map(float, se), strict=True)), rss, aic, int(f.size))


def compare_models(freq_hz, kstar, weights=None, models=tuple(MODELS)) -> list:
    """Fit every model of ``models`` and rank them by AIC (best first).

    Parameters
    ----------
    freq_hz : array_like (N,)
        Frequencies [Hz].
    kstar : array_like (N,) complex
        Measured dynamic stiffness [N/m].
    weights : array_like (N,), optional
        Per-frequency weights (default 1).
    models : sequence of str
        Keys of :data:`MODELS` (default all).

    Returns
    -------
    list of ModelFit
        Sorted by ``aic``, lowest first.

    Raises
    ------
    ActivemountError
        As :func:`fit_model`.
    """
    fits = [fit_model(m, freq_hz, kstar, weights) for m in models]
    if not fits:
        raise ActivemountError("models: give at least one element model to fit")
    return sorted(fits, key=lambda r: r.aic)


def comparison_table(fits) -> str:
    """The comparison as text: one line a model (parameters +- standard errors, RMS
    relative error, parameter count, AIC), best first.

    Parameters
    ----------
    fits : list of ModelFit
        :func:`compare_models`' result.

    Returns
    -------
    str
    """
    best = fits[0].aic
    lines = [f"  {'model':<13} {'params':>6} {'rms rel. err':>12} {'AIC':>10} {'dAIC':>8}  "
             f"parameters (+- standard error)"]
    for r in fits:
        pars = ", ".join(f"{n} = {v:.5g} +- {r.stderr[n]:.2g}" for n, v in r.params.items())
        lines.append(f"  {r.model:<13} {len(r.params):>6} {r.rms_relative_error:>12.4g} "
                     f"{r.aic:>10.2f} {r.aic - best:>8.2f}  {pars}")
    return "\n".join(lines)
