"""Design variables: the varied parameters, their bounds and the unit-box coordinates the
solvers work in.

Each varied parameter p maps to u in [0, 1]: ``t = t_lo + u (t_hi - t_lo)`` with
``t = log p`` for a parameter of a positive kind (mass, inertia, stiffness, damping,
frequency) whose lower bound is > 0, else ``t = p`` (lengths, angles, products of inertia,
coupling terms, a bound at 0).  Optimising in log space makes a factor of two the same step
whatever the magnitude; the unit box gives the solvers well-scaled variables.
"""

from __future__ import annotations

import fnmatch
import math
from dataclasses import dataclass

import numpy as np

from ..errors import ActivemountError
from ..params import KIND_UNITS, Parameters
from ..validation import parameter_value, snippet, suggest

#: kinds optimised in log space (when the lower bound is > 0)
LOG_KINDS = frozenset({"mass", "inertia", "stiffness", "damping", "frequency"})


@dataclass(frozen=True)
class Variable:
    """One varied parameter.

    Attributes
    ----------
    name, kind, unit : str
        The parameter, its kind and SI unit.
    initial : float
        Its value in the model given (SI).
    lo, hi : float
        Bounds (SI), lo < hi.
    log : bool
        Whether it is optimised in log space.
    """

    name: str
    kind: str
    unit: str
    initial: float
    lo: float
    hi: float
    log: bool

    @property
    def _t(self) -> tuple[float, float]:
        return (math.log(self.lo), math.log(self.hi)) if self.log else (self.lo, self.hi)

    def value(self, u: float) -> float:
        """The SI value at unit-box coordinate ``u`` in [0, 1].

        Parameters
        ----------
        u : float

        Returns
        -------
        float
        """
        a, b = self._t
        t = a + float(u) * (b - a)
        return math.exp(t) if self.log else t

    def coordinate(self, value: float) -> float:
        """The unit-box coordinate of SI ``value`` (clipped to [0, 1]).

        Parameters
        ----------
        value : float

        Returns
        -------
        float
        """
        a, b = self._t
        t = math.log(value) if self.log else value
        return min(max((t - a) / (b - a), 0.0), 1.0)

    def derivative(self, u: float) -> float:
        """dp/du at ``u``.

        Parameters
        ----------
        u : float

        Returns
        -------
        float
        """
        a, b = self._t
        return (b - a) * (self.value(u) if self.log else 1.0)


def expand_vary(names, params: Parameters) -> list[str]:
    """The parameter names of ``vary`` entries (names or fnmatch patterns such as
    ``k_em*z``), in the order given, each once.

    Parameters
    ----------
    names : str or sequence of str
        Comma-separated text or a sequence of names and patterns.
    params : Parameters

    Returns
    -------
    list of str

    Raises
    ------
    ActivemountError
        Nothing given, an unknown name (the closest suggested) or a pattern that matches
        nothing.
    """
    items = [s.strip() for s in (names.split(",") if isinstance(names, str) else names)]
    items = [s for s in items if s]
    if not items:
        raise ActivemountError(f"vary: give the parameters to design, e.g. "
                               f"{','.join(params.names[:2])} (`Model.params.names` lists them)")
    out: list[str] = []
    for item in items:
        if any(ch in item for ch in "*?["):
            found = [n for n in params.names if fnmatch.fnmatchcase(n, item)]
            if not found:
                raise ActivemountError(f"vary: pattern {snippet(item)} matches no parameter; "
                                       f"`Model.params.names` lists them")
        elif item in params.names:
            found = [item]
        else:
            raise ActivemountError(f"vary: unknown parameter {snippet(item)}"
                                   f"{suggest(item, params.names)}; `Model.params.names` lists "
                                   f"them")
        out += [n for n in found if n not in out]
    return out


def design_variables(params: Parameters, vary, bounds, factor: float) -> list[Variable]:
    """The :class:`Variable` of every varied parameter.

    Parameters
    ----------
    params : Parameters
        The model's parameters (start values, kinds).
    vary : sequence of str
        Parameter names (:func:`expand_vary`).
    bounds : mapping of str to (float, float)
        Explicit SI bounds per name (``parse_bounds``); each must be varied.
    factor : float
        Default bounds of a positive-kind parameter without explicit ones: ``p0 / factor``
        to ``p0 * factor``.  Other kinds (lengths, angles, ...) need explicit bounds.

    Returns
    -------
    list of Variable

    Raises
    ------
    ActivemountError
        A bound of a parameter not varied, LO >= HI, a start value 0 of a positive kind
        without bounds, or a length or angle without bounds.
    """
    for name in bounds:
        if name not in vary:
            raise ActivemountError(f"bounds[{name!r}]: not in `vary`; add it or drop the bound")
    out = []
    for name in vary:
        kind, v0 = params.kinds[name], params[name]
        if name in bounds:
            lo, hi = (float(x) for x in bounds[name])
            if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
                raise ActivemountError(f"bounds[{name!r}]: need LO < HI, got {lo:g}:{hi:g}")
            parameter_value(name, kind, lo, f"bounds[{name!r}]")
        elif kind in LOG_KINDS:
            if v0 <= 0:
                raise ActivemountError(f"bounds[{name!r}]: {name} starts at 0; give "
                                       f"`bounds` {name}=LO:HI")
            lo, hi = v0 / factor, v0 * factor
        else:
            raise ActivemountError(f"bounds[{name!r}]: a {kind} has no default range; give "
                                   f"`bounds` {name}=LO:HI (SI or with units)")
        out.append(Variable(name, kind, KIND_UNITS[kind], v0, lo, hi,
                            kind in LOG_KINDS and lo > 0))
    return out


def parameter_vector(params: Parameters, variables, u) -> np.ndarray:
    """The SI parameter vector with the varied parameters at unit-box point ``u``.

    Parameters
    ----------
    params : Parameters
        The fixed values of everything else.
    variables : sequence of Variable
    u : array_like (NVAR,)

    Returns
    -------
    ndarray (NPARAM,)
    """
    p = params.array()
    for v, x in zip(variables, u, strict=True):
        p[params.names.index(v.name)] = v.value(x)
    return p


__all__ = ["LOG_KINDS", "Variable", "design_variables", "expand_vary", "parameter_vector"]
