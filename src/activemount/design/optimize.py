"""The design driver: :class:`DesignSettings` and :func:`optimize`.

One objective: ``scipy.optimize.minimize`` (SLSQP or trust-constr) in the unit box of the
design variables (:mod:`.variables`) with the exact gradients of :mod:`.sensitivity`, from
the model's parameters and ``starts - 1`` seeded uniform random points; the best feasible
run wins.  Two or three objectives: a Pareto front by NSGA-II (pymoo, the ``design`` extra),
the design returned being the front's knee (the point nearest the ideal one with every
objective scaled to [0, 1] over the front).

The answer is re-checked independently: the model is rebuilt at the returned parameters and
its modes (:meth:`Model.modes`) and responses (:meth:`Model.frequency_response`) recomputed;
every reported value comes from that model.  A constraint not met or a parameter at a bound
is a warning (``RuntimeWarning``) and is listed in :attr:`DesignResult.warnings`.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from dataclasses import dataclass, field

import numpy as np

from .. import validation as vd
from ..errors import ActivemountError
from ..model.core import Model
from ..rigid_body import kinetic_energy_fractions
from .results import DesignResult, GoalReport
from .sensitivity import ModalSensitivity, design_point
from .static_terms import StaticValue
from .terms import Goal, ResponseRms, parse_goal
from .variables import design_variables, expand_vary, parameter_vector

METHODS = ("SLSQP", "trust-constr")
#: the install line of the optional extra the Pareto front needs
DESIGN_EXTRA = "pip install activemount[design]"
#: a constraint margin (scaled) above -this counts as met; a unit-box coordinate within this
#: of 0 or 1 counts as at the bound
FEASIBLE_TOL = 1e-6
AT_BOUND_TOL = 1e-6
#: largest relative difference allowed between the optimiser's values and the re-check's
RECHECK_TOL = 1e-6


class DesignExtraMissing(ActivemountError):
    """The optional ``design`` extra (pymoo) is not installed (the CLI exits 3)."""


@dataclass(frozen=True)
class DesignSettings:
    """What to design and how.

    Parameters
    ----------
    vary : str or sequence of str
        Parameters to vary: names or fnmatch patterns (``k_em*z``), comma-separated text or
        a sequence.
    objectives : str or sequence of str
        One objective (scipy) or two or three (a Pareto front, pymoo): term specs
        (:mod:`activemount.design.terms`).
    constraints : sequence of str
        Constraint specs (``decoupling:e_roll>=0.9``, ``band:6:18:1-6``).
    bounds : mapping of str to (float, float)
        SI bounds per varied parameter (``activemount.measured.fit.parse_bounds`` reads
        ``NAME=LO:HI`` text).
    starts : int
        Solver starts: the model's parameters and ``starts - 1`` seeded random points.
    seed : int
        Seed of the random starts (and of NSGA-II).
    bound_factor : float
        Default bounds of a positive-kind parameter: p0 / factor .. p0 * factor.
    method : {"SLSQP", "trust-constr"}
    max_iterations : int
        Per start (scipy) or generations (NSGA-II).
    population : int
        NSGA-II population size.
    """

    vary: object
    objectives: object
    constraints: tuple = ()
    bounds: dict = field(default_factory=dict)
    starts: int = 4
    seed: int = 0
    bound_factor: float = 4.0
    method: str = "SLSQP"
    max_iterations: int = 200
    population: int = 40

    def __post_init__(self):
        set_ = object.__setattr__
        objs = self.objectives
        objs = [s.strip() for s in objs.split(",")] if isinstance(objs, str) else list(objs)
        set_(self, "objectives", tuple(s for s in objs if s))
        if not self.objectives:
            raise ActivemountError("objectives: give one objective (or two or three for a "
                                   "Pareto front), e.g. decoupling:e_roll")
        if len(self.objectives) > 3:
            raise ActivemountError(f"objectives: at most three, got {len(self.objectives)}")
        cons = self.constraints
        set_(self, "constraints", tuple([cons] if isinstance(cons, str) else cons))
        set_(self, "bounds", dict(self.bounds or {}))
        set_(self, "starts", vd.integer(self.starts, "starts", 1, 100))
        set_(self, "seed", vd.integer(self.seed, "seed", 0))
        set_(self, "bound_factor", vd.interval(self.bound_factor, "bound_factor", 1.0, 1e6,
                                               "(]"))
        vd.choice(self.method, "method", METHODS)
        set_(self, "max_iterations", vd.integer(self.max_iterations, "max_iterations", 1))
        set_(self, "population", vd.integer(self.population, "population", 4))


class _Problem:
    """The design problem in unit-box coordinates, evaluations cached by point."""

    def __init__(self, model, variables, objectives, constraints):
        self.model = model
        self.k = model.kernels
        self.variables = variables
        self.index = np.array([self.k.PARAM_NAMES.index(v.name) for v in variables])
        self.objectives = objectives
        self.constraints = constraints
        self.evaluations = 0
        self._last = None

    def evaluate(self, u):
        """Per goal (values, d values / du) at u."""
        u = np.clip(np.asarray(u, float), 0.0, 1.0)
        key = u.tobytes()
        if self._last is not None and self._last[0] == key:
            return self._last[1]
        p = parameter_vector(self.model.params, self.variables, u)
        dpdu = np.array([v.derivative(x) for v, x in zip(self.variables, u, strict=True)])
        point = design_point(self.k, p, self.index)
        out = []
        for g in self.objectives + self.constraints:
            vals, jac = g.term.evaluate(point)
            out.append((vals, jac * dpdu[None, :]))
        self.evaluations += 1
        self._last = (key, (point, out))
        return point, out

    def scalar(self, u, scale):
        _, out = self.evaluate(u)
        f, df = self.objectives[0].objective(*out[0])
        return f / scale, df / scale

    def margins(self, u, scales):
        _, out = self.evaluate(u)
        rows = [g.margins(*o) for g, o in zip(self.constraints, out[len(self.objectives):],
                                              strict=True)]
        if not rows:
            return np.zeros(0), np.zeros((0, len(self.variables)))
        return (np.concatenate([r[0] / s for r, s in zip(rows, scales, strict=True)]),
                np.vstack([r[1] / s for r, s in zip(rows, scales, strict=True)]))


def optimize(model: Model, settings: DesignSettings) -> DesignResult:
    """Design ``model``: vary parameters within bounds to meet objectives and constraints.

    Parameters
    ----------
    model : Model
        The starting design (its parameters are the initial values and the first start).
    settings : DesignSettings

    Returns
    -------
    DesignResult
        Re-checked on a model rebuilt at the returned parameters.

    Raises
    ------
    ActivemountError
        Bad settings (an unknown parameter, term or DOF, LO >= HI), a start where the model
        cannot be evaluated, or two objectives without pymoo (:class:`DesignExtraMissing`).

    Warns
    -----
    RuntimeWarning
        A constraint not met, or a parameter at one of its bounds.
    """
    names = expand_vary(settings.vary, model.params)
    variables = design_variables(model.params, names, settings.bounds, settings.bound_factor)
    objectives = [parse_goal(s, model, "objective") for s in settings.objectives]
    constraints = [parse_goal(s, model, "constraint") for s in settings.constraints]
    prob = _Problem(model, variables, objectives, constraints)
    u0 = np.array([v.coordinate(v.initial) for v in variables])
    _, out0 = prob.evaluate(u0)
    scales = [_constraint_scale(g, o) for g, o in zip(constraints, out0[len(objectives):],
                                                      strict=True)]
    if len(objectives) == 1:
        u, iterations, pareto = (*_solve_scipy(prob, u0, out0, scales, settings), None)
    else:
        u, iterations, pareto = _solve_pareto(prob, scales, settings)
    return _result(model, prob, u0, u, iterations, pareto, scales, settings)


def _constraint_scale(goal: Goal, out) -> float:
    """A constraint's margins are divided by this (|bound|, else its values' scale, else 1)."""
    if goal.bound:
        return abs(goal.bound)
    vals = np.abs(out[0])
    return float(vals.max()) if vals.size and vals.max() > 0 and not goal.term.intrinsic \
        else 1.0


def _solve_scipy(prob, u0, out0, scales, settings):
    from scipy.optimize import minimize

    f0, _ = prob.objectives[0].objective(*out0[0])
    scale = abs(f0) if f0 != 0 else 1.0
    rng = np.random.default_rng(settings.seed)
    n = len(prob.variables)
    starts = [u0] + [rng.uniform(size=n) for _ in range(settings.starts - 1)]
    cons = []
    if prob.constraints:
        if settings.method == "SLSQP":
            cons = [{"type": "ineq", "fun": lambda u: prob.margins(u, scales)[0],
                     "jac": lambda u: prob.margins(u, scales)[1]}]
        else:
            from scipy.optimize import NonlinearConstraint

            cons = [NonlinearConstraint(lambda u: prob.margins(u, scales)[0], 0.0, np.inf,
                                        jac=lambda u: prob.margins(u, scales)[1])]
    options = ({"maxiter": settings.max_iterations, "ftol": 1e-10}
               if settings.method == "SLSQP" else {"maxiter": settings.max_iterations,
                                                   "gtol": 1e-9, "xtol": 1e-10})
    best, iterations, errors = None, 0, []
    for s in starts:
        try:
            res = minimize(prob.scalar, s, args=(scale,), jac=True, method=settings.method,
                           bounds=[(0.0, 1.0)] * n, constraints=cons, options=options)
        except ActivemountError as exc:  # a start the model cannot be evaluated at
            errors.append(str(exc))
            continue
        iterations += int(getattr(res, "nit", 0) or 0)
        u = np.clip(res.x, 0.0, 1.0)
        try:
            g = prob.margins(u, scales)[0]
            f = prob.scalar(u, scale)[0]
        except ActivemountError as exc:
            errors.append(str(exc))
            continue
        viol = float(-np.minimum(g, 0.0).sum()) if g.size else 0.0
        key = (viol > FEASIBLE_TOL, viol if viol > FEASIBLE_TOL else f)
        if best is None or key < best[0]:
            best = (key, u)
    if best is None:
        raise ActivemountError(f"starts: no start could be evaluated ({errors[0]})")
    return best[1], iterations


def _solve_pareto(prob, scales, settings):
    try:
        from pymoo.algorithms.moo.nsga2 import NSGA2
        from pymoo.core.problem import Problem
        from pymoo.optimize import minimize
    except ImportError:
        raise DesignExtraMissing(f"objectives: {len(prob.objectives)} objectives make a "
                                 f"Pareto front, which needs pymoo: {DESIGN_EXTRA}") from None
    n = len(prob.variables)
    nobj, ncon = len(prob.objectives), int(prob.margins(np.full(n, 0.5), scales)[0].size)

    class _Front(Problem):
        def __init__(self):
            super().__init__(n_var=n, n_obj=nobj, n_ieq_constr=ncon, xl=0.0, xu=1.0)

        def _evaluate(self, X, out, *args, **kwargs):
            F = np.empty((len(X), nobj))
            G = np.empty((len(X), ncon))
            for i, x in enumerate(X):
                try:
                    _, res = prob.evaluate(x)
                    F[i] = [g.objective(*r)[0] for g, r in zip(prob.objectives, res,
                                                             strict=False)]
                    G[i] = -prob.margins(x, scales)[0]
                except ActivemountError:  # a point the model cannot be evaluated at
                    F[i], G[i] = 1e30, 1e30
            out["F"] = F
            if ncon:
                out["G"] = G

    res = minimize(_Front(), NSGA2(pop_size=settings.population),
                   ("n_gen", settings.max_iterations), seed=settings.seed, verbose=False)
    X = np.atleast_2d(res.X) if res.X is not None else None
    if X is None:
        raise ActivemountError("constraints: NSGA-II found no feasible design; relax "
                               "`constraints` or widen `bounds`")
    F = np.atleast_2d(res.F)
    span = np.ptp(F, axis=0)
    span[span == 0] = 1.0
    knee = int(np.argmin(np.linalg.norm((F - F.min(axis=0)) / span, axis=1)))
    order = np.argsort(F[:, 0])
    front = [(X[i], F[i]) for i in order]
    return X[knee], settings.max_iterations, front


def _modes_table(model: Model) -> tuple[np.ndarray, np.ndarray]:
    modal = model.modal
    shapes = np.array([m.shape for m in modal.modes])
    return np.array([m.freq_hz for m in modal.modes]), kinetic_energy_fractions(model.M, shapes)


def _recheck(prob, point, out, model_after):
    """The optimiser's modal values against the rebuilt model's own modes (scipy eigh via
    :meth:`Model.modes`), its receptance RMS against :meth:`Model.frequency_response` and its
    static values against :func:`activemount.model.static.static_analysis`."""
    freq, ke = _modes_table(model_after)
    ms: ModalSensitivity = point.modes
    if not (np.allclose(ms.freq_hz, freq, rtol=RECHECK_TOL, atol=0)
            and np.allclose(ms.ke, ke, rtol=0, atol=RECHECK_TOL)):
        raise ActivemountError("parameters: the modes of the returned design do not match "
                               "the optimiser's (re-check failed); report this with the "
                               "command line")
    for g, (vals, _) in zip(prob.objectives + prob.constraints, out, strict=True):
        if isinstance(g.term, StaticValue):
            again = g.term.recheck(model_after)
            if not np.allclose(again, vals, rtol=RECHECK_TOL, atol=RECHECK_TOL
                               * max(float(np.abs(vals).max()), 1e-300)):
                raise ActivemountError(f"{g.role}: {g.spec}: the re-check of the returned "
                                       f"design differs ({again} vs {vals})")
            continue
        if not isinstance(g.term, ResponseRms):
            continue
        fr = model_after.frequency_response(omega=g.term.omega, force=0.0,
                                            controls={g.term.input: 1.0})
        H = fr.y1[:, g.term.outputs]
        rms = math.sqrt(float(np.mean(np.abs(H) ** 2)))
        if not math.isclose(rms, float(vals[0]), rel_tol=RECHECK_TOL):
            raise ActivemountError(f"{g.role}: {g.spec}: the re-check of the returned design "
                                   f"differs ({rms:.6g} vs {float(vals[0]):.6g})")


def _result(model, prob, u0, u, iterations, pareto, scales, settings) -> DesignResult:
    values = {v.name: v.value(x) for v, x in zip(prob.variables, u, strict=True)}
    params_after = model.params.replace(values)
    model_after = Model(model.source, params_after)
    point0, out0 = prob.evaluate(u0)
    point1, out1 = prob.evaluate(u)
    _recheck(prob, point1, out1, model_after)
    warn = []
    reports = []
    for i, g in enumerate(prob.objectives + prob.constraints):
        (v0, j0), (v1, j1) = out0[i], out1[i]
        labels = g.term.labels(point1)
        if g.role == "objective":
            reports.append(GoalReport(g.spec, g.role, g.term.unit, g.sense, labels,
                                      v0, v1, g.value(v0, j0), g.value(v1, j1), True))
        else:
            m1 = g.margins(v1, j1)[0] / scales[i - len(prob.objectives)]
            ok = bool(np.all(m1 >= -FEASIBLE_TOL))
            reports.append(GoalReport(g.spec, g.role, g.term.unit, None, labels, v0, v1,
                                      None, None, ok))
            if not ok:
                warn.append(f"constraints: {g.spec} is not met at the returned design "
                            f"({_values_text(labels, v1)}); relax it, widen `bounds` or "
                            f"add `starts`")
    at_bound = {}
    for v, x in zip(prob.variables, u, strict=True):
        side = "lower" if x <= AT_BOUND_TOL else "upper" if x >= 1 - AT_BOUND_TOL else None
        at_bound[v.name] = side
        if side:
            warn.append(f"bounds[{v.name!r}]: ends at its {side} bound "
                        f"({v.value(x):.6g} {v.unit}); the optimum may lie beyond it, widen "
                        f"`bounds`")
    for w in warn:
        warnings.warn(w, RuntimeWarning, stacklevel=3)
    front = None
    if pareto is not None:
        front = [{"parameters": {v.name: v.value(x) for v, x in zip(prob.variables, X,
                                                                      strict=True)},
                  "objectives": {g.spec: (-f if g.sense == "max" else f)
                                 for g, f in zip(prob.objectives, F, strict=True)}}
                 for X, F in pareto]
    f0, ke0 = _modes_table(model)
    f1, ke1 = _modes_table(model_after)
    return DesignResult(model.topology, tuple(model.dofs), prob.variables, values,
                        params_after, reports, (f0, ke0), (f1, ke1), iterations,
                        prob.evaluations, settings.starts, at_bound, front, warn,
                        dataclasses.asdict(_settings_record(settings)), model.topology_file)


def _values_text(labels, values) -> str:
    return ", ".join(f"{a} = {b:.6g}" for a, b in zip(labels, values, strict=False))


@dataclass(frozen=True)
class _SettingsRecord:
    objectives: tuple
    constraints: tuple
    starts: int
    seed: int
    method: str


def _settings_record(s: DesignSettings) -> _SettingsRecord:
    return _SettingsRecord(s.objectives, s.constraints, s.starts, s.seed, s.method)


__all__ = ["DESIGN_EXTRA", "DesignExtraMissing", "DesignSettings", "METHODS", "optimize"]
