"""The ``model`` of an element's axes: Kelvin-Voigt (the default), hysteretic, fractional or
hydraulic, with their parameters (``eta<axis>``, ``alpha<axis>``, a ``hydraulic`` table).

A hysteretic axis has the dynamic stiffness k (1 + i eta), a fractional one k + c (i w)^alpha
(k and c the axis's ``k<axis>`` and ``c<axis>``): both keep k in the stiffness matrix and
leave c out of the damping matrix; the generated module carries what the runtime adds at each
frequency (``FDEP_*``).  A hydraulic axis is rubber (its k and c) in parallel with an inertia
track whose fluid coordinates are DOFs of their own (:class:`~.structure.Hydraulic`).
"""

from __future__ import annotations

import sympy as sp

from ..expr import snippet
from ..quantities import KIND_RULES
from .reader import FileReader
from .structure import DIRECTIONS, ELEMENT_MODELS, Hydraulic, ParameterSet

#: keys of an element beyond its stiffness and damping that this module reads
MODEL_KEYS = ("model", "hydraulic", *(f"eta{a}" for a in DIRECTIONS),
              *(f"alpha{a}" for a in DIRECTIONS))
#: keys of a ``hydraulic`` table: name -> (required, the parameter kind its value must obey)
HYDRAULIC_KEYS = {
    "mass": (True, "mass"), "resistance": (True, "damping"),
    "pumping_area": (True, "area"), "track_area": (True, "area"),
    "upper_compliance": (True, "compliance"), "lower_compliance": (True, "compliance"),
    "decoupler_mass": (False, "mass"), "decoupler_resistance": (False, "damping"),
    "decoupler_area": (False, "area"),
}
#: coupling entries (i, j) of the local 3 x 3 matrices
_COUPLING = ((0, 1), (1, 2), (0, 2))


def read_models(ld: FileReader, e: dict, where: str, mats: list, pset: ParameterSet):
    """The element's axis models: (k, c, fdep, hydraulic) for :class:`~.structure.Element`.

    Parameters
    ----------
    ld : FileReader
        The file.
    e : dict
        The element's table.
    where : str
        Its field path (``elements.NAME``).
    mats : list of Matrix
        Its local stiffness and damping (3 x 3 each).
    pset : ParameterSet
        The file's parameters.

    Returns
    -------
    tuple
        k, c (the damping of fractional axes removed), fdep (axis -> (model, second, third))
        and the Hydraulic or None.
    """
    k, c = mats
    models = _axis_models(ld, e.get("model", "kelvin-voigt"), where, k)
    for key in MODEL_KEYS[2:]:
        axis = DIRECTIONS.index(key[-1])
        wanted = "hysteretic" if key.startswith("eta") else "fractional"
        if key in e and models[axis] != wanted:
            ld.fail(f"{where}.{key}: only a {wanted} axis takes it; set model = "
                    f"{{ {key[-1]} = \"{wanted}\" }} or remove it")
    if "hydraulic" in e and "hydraulic" not in models:
        ld.fail(f"{where}.hydraulic: no axis is hydraulic; set model = {{ z = \"hydraulic\" }} "
                f"(the axis of the inertia track) or remove it")
    fdep, hydraulic = {}, None
    c = sp.Matrix(c)
    for axis, model in enumerate(models):
        if model == "kelvin-voigt":
            continue
        a = DIRECTIONS[axis]
        for i, j in _COUPLING:
            if axis in (i, j) and (k[i, j] != 0 or c[i, j] != 0):
                ld.fail(f"{where}: a {model} axis {a} cannot have coupling terms "
                        f"(k{DIRECTIONS[i]}{DIRECTIONS[j]}, c{DIRECTIONS[i]}{DIRECTIONS[j]}); "
                        f"remove them or make the axis kelvin-voigt")
        if model == "hysteretic":
            eta = _value(ld, e, f"eta{a}", where, pset, "loss_factor")
            fdep[axis] = ("hysteretic", eta, sp.S.Zero)
        elif model == "fractional":
            alpha = _value(ld, e, f"alpha{a}", where, pset, "fractional_order")
            fdep[axis] = ("fractional", c[axis, axis], alpha)
            c[axis, axis] = sp.S.Zero
        elif hydraulic is not None:
            ld.fail(f"{where}.model: one hydraulic axis per element; make the others "
                    f"kelvin-voigt")
        else:
            hydraulic = _hydraulic(ld, e, where, axis, pset)
    return k, c, fdep, hydraulic


def _axis_models(ld: FileReader, spec, where: str, k) -> list[str]:
    """The model of each axis: one string (every axis with a stiffness) or an axis table."""
    if isinstance(spec, str):
        _check_model(ld, spec, f"{where}.model")
        if spec == "hydraulic":
            ld.fail(f"{where}.model: a hydraulic model names its axis; write model = "
                    f"{{ z = \"hydraulic\" }}")
        return [spec if k[i, i] != 0 else "kelvin-voigt" for i in range(3)]
    if not isinstance(spec, dict):
        ld.fail(f"{where}.model must be a model name or a table {{ z = \"hysteretic\" }}, got "
                f"{snippet(spec)}")
    ld.check_keys(spec, set(DIRECTIONS), f"{where}.model")
    out = []
    for a in DIRECTIONS:
        m = spec.get(a, "kelvin-voigt")
        _check_model(ld, m, f"{where}.model.{a}")
        out.append(m)
    return out


def _check_model(ld: FileReader, m, where: str) -> None:
    if m not in ELEMENT_MODELS:
        ld.fail(f"{where}: unknown element model {snippet(m)}; use one of "
                f"{', '.join(ELEMENT_MODELS)}")


def _value(ld: FileReader, table: dict, key: str, where: str, pset: ParameterSet,
           kind: str) -> sp.Expr:
    """A required model parameter: an expression, checked against ``kind``'s rule at the
    defaults (and a lone parameter symbol must be of that kind, so ``--set`` checks it)."""
    if key not in table:
        ld.fail(f"{where}: missing {key}; give a parameter of kind {kind}")
    expr = ld.expr(table[key], pset.symbols, f"{where}.{key}")
    _check_kind(ld, expr, f"{where}.{key}", pset, kind)
    return expr


def _check_kind(ld: FileReader, expr, where: str, pset: ParameterSet, kind: str) -> None:
    if isinstance(expr, sp.Symbol) and pset.kinds.get(expr.name) not in (kind, None):
        ld.fail(f"{where}: {expr.name} is a {pset.kinds[expr.name]}; declare it with kind "
                f"{kind!r}")
    names = {s.name for s in expr.free_symbols}
    if not names <= set(pset.defaults):
        return
    value = float(expr.subs({pset.symbols[n]: pset.defaults[n] for n in names}))
    rule = KIND_RULES[kind]
    bad = {"positive": not value > 0, "nonneg": value < 0,
           "open_unit": not 0 < value < 1}.get(rule, False)
    if bad:
        need = {"positive": "> 0", "nonneg": ">= 0", "open_unit": "in (0, 1)"}[rule]
        ld.fail(f"{where}: a {kind} must be {need}, got {value:g} at the defaults; give a "
                f"value {need}")


def _hydraulic(ld: FileReader, e: dict, where: str, axis: int, pset: ParameterSet
               ) -> Hydraulic:
    """The ``hydraulic`` table of a hydraulic axis."""
    spec = e.get("hydraulic")
    here = f"{where}.hydraulic"
    if not isinstance(spec, dict):
        ld.fail(f"{here}: a hydraulic axis needs a table {{ mass = ..., resistance = ..., "
                f"pumping_area = ..., track_area = ..., upper_compliance = ..., "
                f"lower_compliance = ... }}")
    ld.check_keys(spec, {*HYDRAULIC_KEYS, "track", "decoupler"}, here)
    values = {}
    for key, (required, kind) in HYDRAULIC_KEYS.items():
        if key in spec:
            values[key] = _value(ld, spec, key, here, pset, kind)
        elif required:
            ld.fail(f"{here}: missing {key}; give a parameter of kind {kind}")
    given = [key for key in HYDRAULIC_KEYS if key.startswith("decoupler_") and key in spec]
    if given and len(given) != 3:
        ld.fail(f"{here}: a decoupler needs decoupler_mass, decoupler_resistance and "
                f"decoupler_area; give all three or none")
    name = e["name"]
    track = ld.name(spec.get("track", f"{name}_track"), f"{here}.track", "DOF name")
    decoupler = None
    if given:
        decoupler = ld.name(spec.get("decoupler", f"{name}_decoupler"), f"{here}.decoupler",
                            "DOF name")
    zero = sp.S.Zero
    return Hydraulic(axis, track, values["mass"], values["resistance"], values["pumping_area"],
                     values["track_area"], values["upper_compliance"],
                     values["lower_compliance"], decoupler, values.get("decoupler_mass", zero),
                     values.get("decoupler_resistance", zero),
                     values.get("decoupler_area", zero))
