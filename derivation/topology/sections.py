"""The sections of a topology file, one reader each: parameters, bodies, points, elements,
loads, outputs, cases and transmissibility pairs.

Each reader checks its section against what the sections before it declared (names,
parameter kinds, defaults) and raises the file's one-line :class:`TopologyError`.
"""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import sympy as sp

from ..expr import OUTPUT_FUNCTIONS, ExpressionError, snippet
from ..limits import MAX_ITEMS
from ..quantities import KIND_UNITS, QuantityError, to_si, validate
from .actuators import read_input_quantity
from .element_models import MODEL_KEYS, read_models
from .reader import FileReader, suggest
from .structure import (
    ACTUATOR_LIMIT_KEYS,
    DAMPING_KEYS,
    DIRECTIONS,
    DOF_AXES,
    EXCITATION_DEFAULT_KEYS,
    GROUND,
    KINDS,
    ORTHO_TOL,
    ROTATIONS,
    STIFFNESS_KEYS,
    TENSOR_KEYS,
    Body,
    Element,
    Load,
    ParameterSet,
    Point,
    TopologyError,
)

_DEFAULT_RE = re.compile(r"\s*[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d{1,3})?\s*([A-Za-z_][A-Za-z0-9_ */().^]*)?\Z")
#: Seeded random angle sets at which symbolic axes are checked to be orthonormal.
_ANGLE_SAMPLES = np.random.default_rng(20240601).uniform(-np.pi, np.pi, size=(8, 256))


def read_parameters(ld: FileReader, table: dict) -> ParameterSet:
    """The ``[parameters]`` table: kinds, SI defaults (checked by kind) and symbols.

    Parameters
    ----------
    ld : FileReader
        The file.
    table : dict
        Its ``parameters`` table: ``name = "kind"`` or ``name = { kind, default }``.

    Returns
    -------
    ParameterSet
    """
    if len(table) > MAX_ITEMS:
        ld.fail(f"parameters has {len(table)} entries (limit {MAX_ITEMS})")
    params, defaults = {}, {}
    for p, spec in table.items():
        ld.name(p, f"parameters.{snippet(p, 30)}", "parameter name")
        where = f"parameters.{p}"
        if isinstance(spec, dict):
            ld.check_keys(spec, {"kind", "default"}, where)
            kind = ld.require(spec, "kind", where)
        else:
            kind = spec
        if kind not in KINDS:
            ld.fail(f"parameters.{p} has kind {snippet(kind)}; use one of {', '.join(KINDS)}")
        params[p] = kind
        if isinstance(spec, dict) and "default" in spec:
            defaults[p] = _default_si(ld, spec["default"], kind, f"{where}.default")
    return ParameterSet(params, defaults, {p: sp.Symbol(p, real=True) for p in params})


def _default_si(ld: FileReader, value, kind: str, where: str) -> float:
    """A default value (SI number or unit string) in SI (:mod:`derivation.quantities`)."""
    unit = KIND_UNITS[kind]
    if isinstance(value, str):
        # Screen the text before pint parses it: a number, then a short unit expression with
        # no numeric powers (pint would compute 9**9**9 exactly).
        if (len(value) > 64 or not _DEFAULT_RE.match(value)
                or re.search(r"\d\s*(\*\*|\^)|\d{2,}", (_DEFAULT_RE.match(value).group(3) or ""))):
            ld.fail(f"{where}: cannot read {snippet(value)}; give a number in {unit} or a value "
                    f"with units such as '1.5 {unit}'")
    elif isinstance(value, bool) or not isinstance(value, int | float):
        ld.fail(f"{where}: expected a number or a string with units, got {snippet(value)}")
    try:
        si = validate(where, kind, to_si(value, kind, where), where)
    except QuantityError as exc:
        raise TopologyError(f"{ld.file}: {exc}") from None
    return si


def read_bodies(ld: FileReader, raw: dict, symbols) -> tuple[list[Body], list[str]]:
    """The ``[[bodies]]``: the bodies and the DOF names in file order.

    Parameters
    ----------
    ld : FileReader
        The file.
    raw : dict
        The whole file.
    symbols : dict
        Parameter name -> symbol (:attr:`ParameterSet.symbols`).

    Returns
    -------
    bodies : list of Body
    dof_names : list of str
    """
    bodies: list[Body] = []
    dof_names: list[str] = []
    entries = ld.require(raw, "bodies", "<top>", list)
    if not entries:
        ld.fail("no [[bodies]]; add at least one")
    for i, b in enumerate(entries):
        where = f"bodies[{i}]"
        ld.check_keys(b, {"name", "mass", "inertia", "dofs"}, where)
        bname = ld.name(ld.require(b, "name", where), f"{where}.name")
        if bname == GROUND:
            ld.fail(f"{where}.name: 'ground' is reserved; rename the body")
        where = f"bodies.{bname}"
        dofs = ld.require(b, "dofs", where, dict)
        if not dofs:
            ld.fail(f"{where}.dofs is empty; give at least one of {', '.join(DOF_AXES)}")
        for axis, sym in dofs.items():
            if axis not in DOF_AXES:
                ld.fail(f"{where}.dofs.{snippet(axis, 20)}: unknown DOF axis"
                        f"{suggest(axis, DOF_AXES)}; use {', '.join(DOF_AXES)}")
            ld.name(sym, f"{where}.dofs.{axis}", "DOF name")
            if sym in dof_names:
                ld.fail(f"{where}.dofs.{axis}: DOF name {sym!r} used twice")
            dof_names.append(sym)
        mass = ld.expr(ld.require(b, "mass", where, (str, int, float)), symbols, f"{where}.mass")
        rot_axes = [a for a in ROTATIONS if a in dofs]
        inertia = rotational = None
        if "inertia" in b:
            inertia, rotational = _inertia(ld, b["inertia"], rot_axes, symbols, where)
        elif rot_axes:
            ld.fail(f"{where} has rotation DOF(s) {', '.join(rot_axes)} but no inertia; add "
                    f"inertia = ...")
        bodies.append(Body(bname, mass, inertia, rotational, dict(dofs)))
    if len({b.name for b in bodies}) != len(bodies):
        ld.fail("two bodies share a name")
    return bodies, dof_names


def _inertia(ld: FileReader, spec, rot_axes: list[str], symbols, where: str):
    if isinstance(spec, dict):
        ld.check_keys(spec, set(TENSOR_KEYS), f"{where}.inertia")
        for key in ("xx", "yy", "zz"):
            if key not in spec:
                ld.fail(f"{where}.inertia has no {key!r}; give xx, yy, zz (and products xy, yz, "
                        f"zx, default 0)")
        v = {k: ld.expr(spec.get(k, 0), symbols, f"{where}.inertia.{k}") for k in TENSOR_KEYS}
        J = sp.Matrix([[v["xx"], v["xy"], v["zx"]],
                       [v["xy"], v["yy"], v["yz"]],
                       [v["zx"], v["yz"], v["zz"]]])
        idx = [ROTATIONS[a] for a in rot_axes]
        return J, (J.extract(idx, idx) if idx else None)
    if isinstance(spec, dict | list) or isinstance(spec, bool):
        ld.fail(f"{where}.inertia must be an expression or a table {{ xx, yy, zz, xy, yz, zx }}")
    if len(rot_axes) != 1:
        ld.fail(f"{where}: a scalar inertia needs exactly one rotation DOF, the body has "
                f"{len(rot_axes)}; give inertia = {{ xx = ..., yy = ..., zz = ..., xy = ..., "
                f"yz = ..., zx = ... }}")
    value = ld.expr(spec, symbols, f"{where}.inertia")
    return None, sp.Matrix([[value]])


def check_inertia(ld: FileReader, body: Body, pset: ParameterSet) -> None:
    """Refuse a mass or inertia no rigid body can have.

    Numerically at the defaults when every symbol involved has one: m > 0, J positive
    definite, J_xx + J_yy >= J_zz (and permutations) for the diagonal and for the principal
    moments (the latter is the exact condition for a real mass distribution).  Otherwise
    symbolically, with masses and inertias taken positive: a value that cannot be positive,
    a triangle sum that is negative whatever the values, a principal minor that is negative.

    Parameters
    ----------
    ld : FileReader
        The file.
    body : Body
        A body read by :func:`read_bodies`.
    pset : ParameterSet
        The file's parameters.
    """
    symbols, params, defaults = pset.symbols, pset.kinds, pset.defaults
    where = f"bodies.{body.name}"
    J = body.inertia if body.inertia is not None else body.rotational
    sub = {symbols[n]: sp.Float(v) for n, v in defaults.items()}
    mass = body.mass.xreplace(sub)
    if mass.is_number:
        if not float(mass) > 0:
            ld.fail(f"{where}.mass is {float(mass):g} at the defaults; a mass must be > 0")
    elif _assume_positive(mass, params).is_positive is False:
        ld.fail(f"{where}.mass cannot be positive; a mass must be > 0")
    if J is None:
        return
    Jd = J.xreplace(sub)
    pairs = ((0, 1, 2), (1, 2, 0), (2, 0, 1))
    axes = ("xx", "yy", "zz")
    if not Jd.free_symbols:
        Jn = np.array(Jd.evalf(), dtype=float)
        if Jn.shape == (1, 1):
            if not Jn[0, 0] > 0:
                ld.fail(f"{where}.inertia is {Jn[0, 0]:g} at the defaults; it must be > 0")
            return
        lam = np.linalg.eigvalsh(Jn)
        scale = float(np.trace(Jn))
        if not lam[0] > 1e-12 * abs(lam[-1]):
            ld.fail(f"{where}.inertia is not positive definite at the defaults (eigenvalues "
                    f"{', '.join(f'{v:.4g}' for v in lam)} kg m^2); check the products of "
                    f"inertia and their signs (J_xy = -integral of x y dm)")
        for i, j, k in pairs:
            if Jn[i, i] + Jn[j, j] < Jn[k, k] - 1e-9 * scale:
                ld.fail(f"{where}.inertia: J_{axes[i]} + J_{axes[j]} = {Jn[i, i] + Jn[j, j]:.4g} "
                        f"< J_{axes[k]} = {Jn[k, k]:.4g} at the defaults; no rigid body has that "
                        f"(J_xx + J_yy >= J_zz and permutations)")
        for i, j, k in pairs:
            if lam[i] + lam[j] < lam[k] - 1e-9 * scale:
                ld.fail(f"{where}.inertia: principal moments {', '.join(f'{v:.4g}' for v in lam)} "
                        f"violate the triangle inequality at the defaults; no rigid body has "
                        f"them")
        return
    Jp = _assume_positive(Jd, params)
    for i in range(Jp.rows):
        if Jp[i, i].is_positive is False:
            ld.fail(f"{where}.inertia: a diagonal entry cannot be positive; inertias must be > 0")
    if Jp.shape != (3, 3):
        return
    for i, j, k in pairs:
        if sp.expand(Jp[i, i] + Jp[j, j] - Jp[k, k]).is_negative:
            ld.fail(f"{where}.inertia: J_{axes[i]} + J_{axes[j]} < J_{axes[k]} for every value; "
                    f"no rigid body has that (J_xx + J_yy >= J_zz and permutations)")
    for i, j in ((0, 1), (1, 2), (0, 2)):
        if sp.expand(Jp[i, i] * Jp[j, j] - Jp[i, j] ** 2).is_negative or \
                sp.expand(Jp.det()).is_negative:
            ld.fail(f"{where}.inertia is not positive definite for any value; check the products "
                    f"of inertia")


def _assume_positive(expr, params):
    """``expr`` with mass and inertia parameters replaced by positive symbols."""
    rep = {s: sp.Symbol(s.name, positive=True) for s in expr.free_symbols
           if params.get(s.name) in ("mass", "inertia")}
    return expr.xreplace(rep)


def read_points(ld: FileReader, raw, symbols, body_names) -> dict[str, Point]:
    """The ``[points]``: name -> point on a body.

    Parameters
    ----------
    ld : FileReader
        The file.
    raw : dict
        The whole file.
    symbols : dict
        Parameter name -> symbol.
    body_names : list of str
        The bodies read.

    Returns
    -------
    dict
    """
    points: dict[str, Point] = {}
    for pname, p in ld.items(raw, "points", dict).items():
        if pname == GROUND:
            ld.fail(f"points.{pname}: 'ground' is reserved; rename the point")
        ld.name(pname, f"points.{snippet(pname, 30)}", "point name")
        where = f"points.{pname}"
        ld.check_keys(p, {"body", "x", "y", "z"}, where)
        body = ld.require(p, "body", where)
        if body not in body_names:
            ld.fail(f"{where}.body {snippet(body)} is not a body{suggest(body, body_names)}; "
                    f"bodies: {', '.join(body_names)}")
        r = tuple(ld.expr(p.get(k, 0), symbols, f"{where}.{k}") for k in ("x", "y", "z"))
        points[pname] = Point(pname, body, r)
    return points


def read_elements(ld: FileReader, raw, points, pset: ParameterSet) -> list[Element]:
    """The ``[[elements]]``: elements between points (or ground), Kelvin-Voigt or the
    axis models of :mod:`.element_models`.

    Parameters
    ----------
    ld : FileReader
        The file.
    raw : dict
        The whole file.
    points : dict
        The points read.
    pset : ParameterSet
        The file's parameters.

    Returns
    -------
    list of Element
    """
    symbols = pset.symbols
    elements: list[Element] = []
    for i, e in enumerate(ld.items(raw, "elements", list)):
        where = f"elements[{i}]"
        ld.check_keys(e, {"name", "a", "b", "axes", *STIFFNESS_KEYS, *DAMPING_KEYS, *MODEL_KEYS},
                      where)
        ename = ld.name(ld.require(e, "name", where), f"{where}.name")
        where = f"elements.{ename}"
        for end in ("a", "b"):
            p = ld.require(e, end, where)
            if p != GROUND and p not in points:
                ld.fail(f"{where}.{end} ({ename}) names unknown point {snippet(p)}"
                        f"{suggest(p, list(points) + [GROUND])}")
        if e["a"] == e["b"]:
            ld.fail(f"{where}: a and b are the same point; connect two different points")
        mats = []
        for keys in (STIFFNESS_KEYS, DAMPING_KEYS):
            v = [ld.expr(e.get(k, 0), symbols, f"{where}.{k}") for k in keys]
            mats.append(sp.Matrix([[v[0], v[3], v[5]], [v[3], v[1], v[4]], [v[5], v[4], v[2]]]))
        R = None
        if "axes" in e:
            R = _frame(ld, e["axes"], pset, f"{where}.axes")
        k, c, fdep, hydraulic = read_models(ld, e, where, mats, pset)
        elements.append(Element(ename, e["a"], e["b"], k, c, R, fdep, hydraulic))
    if len({e.name for e in elements}) != len(elements):
        ld.fail("two elements share a name")
    return elements


def _numeric_samples(ld: FileReader, exprs: list, symbols_used: set, pset: ParameterSet,
                     where: str):
    """Values of ``exprs`` at the defaults and at seeded random angles: list of arrays.

    Expressions that fix a direction may depend on angle parameters only, so that a check at
    random angles proves the property for every value a user can set.
    """
    params, defaults = pset.kinds, pset.defaults
    names = sorted(str(s) for s in symbols_used)
    for n in names:
        if params[n] != "angle":
            ld.fail(f"{where}: depends on {n!r} of kind {params[n]!r}; directions may only use "
                    f"numbers and parameters of kind 'angle'")
    if len(names) > _ANGLE_SAMPLES.shape[1]:
        ld.fail(f"{where}: depends on {len(names)} angles (limit {_ANGLE_SAMPLES.shape[1]})")
    syms = [sp.Symbol(n, real=True) for n in names]
    samples = []
    if all(n in defaults for n in names):
        samples.append([defaults[n] for n in names])
    if names:
        samples += [list(_ANGLE_SAMPLES[k, :len(names)]) for k in range(_ANGLE_SAMPLES.shape[0])]
    out = []
    for s in samples:
        sub = {sym: sp.Float(v) for sym, v in zip(syms, s, strict=True)}
        try:
            values = [complex(e.xreplace(sub).evalf()) for e in exprs]
        except (ValueError, ZeroDivisionError, OverflowError, TypeError):
            values = [complex("nan")]
        if not all(np.isfinite(v) and v.imag == 0 for v in values):
            ld.fail(f"{where}: not a finite real number at angles "
                    f"{', '.join(f'{v:.3g}' for v in s)}; use sin/cos of the angles")
        out.append(np.array([v.real for v in values]))
    return out


def _frame(ld: FileReader, spec, pset: ParameterSet, where: str) -> sp.Matrix:
    if (not isinstance(spec, list) or len(spec) != 3
            or not all(isinstance(r, list) and len(r) == 3 for r in spec)):
        ld.fail(f"{where} must be three rows of three numbers or expressions "
                f"[[x], [y], [z]] (the element's axes in topology coordinates)")
    R = sp.Matrix([[ld.expr(v, pset.symbols, f"{where}[{i}][{j}]") for j, v in enumerate(row)]
                   for i, row in enumerate(spec)])
    for Rn in _numeric_samples(ld, list(R), R.free_symbols, pset, where):
        err = np.abs(Rn.reshape(3, 3) @ Rn.reshape(3, 3).T - np.eye(3)).max()
        if not err <= ORTHO_TOL:
            ld.fail(f"{where}: rows are not orthonormal (|R R^T - I| = {err:.3g} > {ORTHO_TOL:g}); "
                    f"give three perpendicular unit vectors")
    if R == sp.eye(3):
        return None
    return R


def _direction(ld: FileReader, value, pset: ParameterSet, where: str, frame=None):
    """(label, unit 3-vector) of a ``direction`` field, in topology coordinates."""
    if isinstance(value, str) and value in DIRECTIONS:
        k = DIRECTIONS.index(value)
        if frame is not None:
            return value, tuple(frame.row(k))
        return value, tuple(sp.S.One if i == k else sp.S.Zero for i in range(3))
    if frame is not None:
        ld.fail(f"{where}: with element = ..., direction is 'x', 'y' or 'z' of the element's "
                f"axes, got {snippet(value)}")
    if not isinstance(value, list) or len(value) != 3:
        ld.fail(f"{where} must be 'x', 'y', 'z' or a unit 3-vector [vx, vy, vz], got "
                f"{snippet(value)}")
    vec = tuple(ld.expr(v, pset.symbols, f"{where}[{i}]") for i, v in enumerate(value))
    used = set().union(*(v.free_symbols for v in vec))
    for vn in _numeric_samples(ld, list(vec), used, pset, where):
        err = abs(float(np.linalg.norm(vn)) - 1.0)
        if not err <= ORTHO_TOL:
            ld.fail(f"{where}: not a unit vector (| |v| - 1 | = {err:.3g} > {ORTHO_TOL:g}); "
                    f"normalise it")
    return "vector", vec


def read_load(ld: FileReader, entry, where: str, points, dof_names, body_names, elements,
              pset: ParameterSet) -> Load:
    """One entry of ``[[excitations]]`` or ``[[actuators]]``.

    Parameters
    ----------
    ld : FileReader
        The file.
    entry : dict
        The entry.
    where : str
        Its place, e.g. ``"actuators[0]"``.
    points : dict
        The points read.
    dof_names, body_names : list of str
        The DOFs and bodies read.
    elements : dict
        Element name -> element.
    pset : ParameterSet
        The file's parameters.

    Returns
    -------
    Load
    """
    defaults = set(EXCITATION_DEFAULT_KEYS if where.startswith("excitations")
                   else ACTUATOR_LIMIT_KEYS)
    ld.check_keys(entry, {"name", "dof", "point", "a", "b", "body", "element", "direction",
                          *defaults}, where)
    name = ld.name(ld.require(entry, "name", where), f"{where}.name")
    where = f"{where.split('[')[0]}.{name}"
    given = [k for k in ("dof", "point", "a", "body", "element") if k in entry]
    if "b" in entry and "a" not in entry:
        given.append("b")
    if len(given) != 1:
        ld.fail(f"{where} needs exactly one of dof = ..., point = ..., a = ... and b = ..., "
                f"body = ... (a moment) or element = ...")
    if "dof" in entry:
        if "direction" in entry:
            ld.fail(f"{where}: a generalised force on a DOF takes no direction; remove it")
        dof = entry["dof"]
        if dof not in dof_names:
            ld.fail(f"{where}.dof {snippet(dof)} is not a DOF{suggest(dof, dof_names)}; "
                    f"DOFs: {', '.join(dof_names)}")
        return Load(name=name, kind="dof", dof=dof)
    for key in ("dof", "element", "body", "point", "a", "b"):
        if key in entry and not isinstance(entry[key], str):
            ld.fail(f"{where}.{key} must be a name (a string), got {snippet(entry[key])}")
    if "element" in entry:
        el = entry["element"]
        if el not in elements:
            ld.fail(f"{where}.element {snippet(el)} is not an element{suggest(el, elements)}")
        e = elements[el]
        frame = e.R if e.R is not None else sp.eye(3)
        label, vec = _direction(ld, entry.get("direction", "z"), pset, f"{where}.direction",
                                frame)
        b = None if e.b == GROUND else e.b
        a = e.a
        if e.a == GROUND:  # a force from ground onto b alone: -f on b
            a, b, vec = e.b, None, tuple(-v for v in vec)
        return Load(name=name, kind="pair" if b else "point", a=a, b=b, element=el,
                    direction=label, vector=vec)
    label, vec = _direction(ld, entry.get("direction", "z"), pset, f"{where}.direction")
    if "body" in entry:
        body = entry["body"]
        if body not in body_names:
            ld.fail(f"{where}.body {snippet(body)} is not a body{suggest(body, body_names)}")
        return Load(name=name, kind="moment", body=body, direction=label, vector=vec)
    if "point" in entry:
        a, b = entry["point"], None
    else:
        if "b" not in entry:
            ld.fail(f"{where} has a = ... but no b = ...; add b (or use point = ...)")
        a, b = entry["a"], entry["b"]
    for p in (a, b):
        if p is not None and p not in points:
            ld.fail(f"{where} names unknown point {snippet(p)}{suggest(p, points)}")
    if a == b:
        ld.fail(f"{where}: a and b are the same point, so the forces cancel; name two points")
    return Load(name=name, kind="pair" if b else "point", a=a, b=b, direction=label, vector=vec)


def load_quantity(load: Load, dof_axis: dict) -> str:
    """``"moment"`` for a moment on a body or a generalised force on a rotation DOF, else
    ``"force"``.

    Parameters
    ----------
    load : Load
        An input read by :func:`read_load`.
    dof_axis : dict
        DOF name -> its body's axis (x, y, z, roll, pitch, yaw).

    Returns
    -------
    str
        A key of :data:`~derivation.topology.structure.INPUT_UNITS`.
    """
    if load.kind == "moment" or (load.kind == "dof" and dof_axis.get(load.dof) in ROTATIONS):
        return "moment"
    return "force"


def read_excitation_defaults(ld: FileReader, entry: dict, where: str, load: Load) -> Load:
    """The run defaults an excitation declares: ``amplitude`` (a value with units, in N for a
    force and N m for a moment), ``phase_deg`` (a number) and ``frequency`` (in Hz).

    Parameters
    ----------
    ld : FileReader
        The file.
    entry : dict
        The ``[[excitations]]`` entry.
    where : str
        Its place, e.g. ``"excitations.W"``.
    load : Load
        The excitation read by :func:`read_load`, its :attr:`~Load.quantity` set.

    Returns
    -------
    Load
        ``load`` with its declared defaults.
    """
    out = {}
    if "amplitude" in entry:
        out["amplitude"] = read_input_quantity(ld, entry["amplitude"], load.quantity,
                                               f"{where}.amplitude")
    if "phase_deg" in entry:
        value = entry["phase_deg"]
        if (isinstance(value, bool) or not isinstance(value, int | float)
                or not np.isfinite(value)):
            ld.fail(f"{where}.phase_deg: expected a finite number of degrees, got "
                    f"{snippet(value)}")
        out["phase_deg"] = float(value)
    if "frequency" in entry:
        out["frequency"] = _default_si(ld, entry["frequency"], "frequency",
                                       f"{where}.frequency")
    return dataclasses.replace(load, **out)


def read_outputs(ld: FileReader, raw, symbols, dof_symbols, points, elements=()):
    """The ``[outputs]``: named expressions of the DOFs, point motions and element forces.

    Parameters
    ----------
    ld : FileReader
        The file.
    raw : dict
        The whole file.
    symbols, dof_symbols : dict
        Parameter and DOF name -> symbol.
    points : dict
        The points read (``uz(p1)`` reads point ``p1``).
    elements : iterable of str
        The element names (``fz(e1)`` reads element ``e1``).

    Returns
    -------
    outputs : dict
        Name -> expression, point displacements as placeholder symbols.
    output_points : dict
        Placeholder symbol -> (axis 0/1/2, point name) of ``ux``, ``uy``, ``uz``.
    output_text : dict
        Name -> the expression's text.
    output_terms : dict
        Placeholder symbol -> (function, point or element name) of the other output
        functions (:data:`derivation.expr.OUTPUT_FUNCTIONS`: ``vz(p1)``, ``fz(e1)``, ...).
    """
    table = ld.require(raw, "outputs", "<top>", dict)
    if not table:
        ld.fail("[outputs] is empty; name at least one position, e.g. P1 = \"uz(p1)\"")
    if len(table) > MAX_ITEMS:
        ld.fail(f"outputs has {len(table)} entries (limit {MAX_ITEMS})")
    names = dict(symbols)
    names.update(dof_symbols)
    element_names = list(elements)
    placeholders: dict = {}

    def point_fn(axis, point: str):
        if isinstance(axis, str):  # an OUTPUT_FUNCTIONS entry
            what = OUTPUT_FUNCTIONS[axis][2]
            known = points if what == "point" else element_names
            if point not in known:
                raise ExpressionError(f"unknown {what} {point!r}{suggest(point, known)}")
        elif point not in points:
            raise ExpressionError(f"unknown point {point!r}{suggest(point, points)}")
        key = (axis, point)
        if key not in placeholders:
            tag = axis if isinstance(axis, str) else f"u{'xyz'[axis]}"
            placeholders[key] = sp.Dummy(f"{tag}_{point}")
        return placeholders[key]

    outputs, text = {}, {}
    for oname, value in table.items():
        ld.name(oname, f"outputs.{snippet(oname, 30)}", "output name")
        outputs[oname] = ld.expr(value, names, f"outputs.{oname}", point_fn)
        text[oname] = value if isinstance(value, str) else repr(value)
    return (outputs, {s: key for key, s in placeholders.items() if isinstance(key[0], int)},
            text, {s: key for key, s in placeholders.items() if isinstance(key[0], str)})


def read_labels(ld: FileReader, raw, outputs: list[str], inputs: list[str]) -> dict[str, str]:
    """The ``[labels]``: output or input name -> one line of display text.

    Parameters
    ----------
    ld : FileReader
        The file.
    raw : dict
        The whole file.
    outputs, inputs : list of str
        The names read.

    Returns
    -------
    dict
    """
    labels = {}
    for key, value in ld.items(raw, "labels", dict).items():
        if key not in outputs and key not in inputs:
            ld.fail(f"labels.{snippet(key, 30)} is neither an output nor an input"
                    f"{suggest(key, outputs + inputs)}")
        labels[key] = ld.text(value, f"labels.{key}")
    return labels


def read_mount_coordinates(ld: FileReader, raw, outputs: list[str], dof_names: list[str]
                           ) -> list[str]:
    """The ``[mount_coordinates]``: one output or DOF name per DOF (or none).

    Parameters
    ----------
    ld : FileReader
        The file.
    raw : dict
        The whole file.
    outputs, dof_names : list of str
        The names read.

    Returns
    -------
    list of str
    """
    mc = raw.get("mount_coordinates", {})
    ld.check_keys(mc, {"names"}, "mount_coordinates")
    mount = mc.get("names", [])
    if not isinstance(mount, list) or not all(isinstance(m, str) for m in mount):
        ld.fail("mount_coordinates.names must be a list of output or DOF names")
    for m in mount:
        if m not in outputs and m not in dof_names:
            ld.fail(f"mount_coordinates.names: {snippet(m)} is neither an output nor a DOF"
                    f"{suggest(m, outputs + dof_names)}")
    if mount and len(mount) != len(dof_names):
        ld.fail(f"mount_coordinates.names has {len(mount)} entries; the model has "
                f"{len(dof_names)} DOFs and needs one coordinate per DOF")
    return list(mount)


def _output_name(ld: FileReader, value, where: str, outputs: list[str]) -> str:
    if not isinstance(value, str) or value not in outputs:
        ld.fail(f"{where}: {snippet(value)} is not an output{suggest(value, outputs)}; "
                f"outputs: {', '.join(outputs)}")
    return value


def read_cases(ld: FileReader, raw, outputs: list[str], actuators: list[str]) -> list:
    """The ``[[cases]]``: ``{target = OUTPUT, actuator = ACTUATOR (optional), label = TEXT}``.

    Parameters
    ----------
    ld : FileReader
        The file.
    raw : dict
        The whole file.
    outputs, actuators : list of str
        The names read.

    Returns
    -------
    list of (target, actuator or "", label)
    """
    cases = []
    for i, entry in enumerate(ld.items(raw, "cases", list)):
        where = f"cases[{i}]"
        ld.check_keys(entry, {"target", "actuator", "label"}, where)
        target = _output_name(ld, ld.require(entry, "target", where), f"{where}.target",
                              outputs)
        actuator = entry.get("actuator", "")
        if actuator != "" and actuator not in actuators:
            ld.fail(f"{where}.actuator: {snippet(actuator)} is not an actuator"
                    f"{suggest(actuator, actuators)}; actuators: "
                    f"{', '.join(actuators) or 'none'}")
        if not actuators:
            ld.fail(f"{where}: a zeroing case needs an actuator; add [[actuators]] or remove "
                    f"[[cases]]")
        cases.append((target, actuator, ld.text(entry.get("label", ""), f"{where}.label")))
    return cases


def read_transmissibility(ld: FileReader, raw, outputs: list[str]) -> list:
    """The ``[[transmissibility]]``: ``{source = OUTPUT, receiver = OUTPUT}``.

    Parameters
    ----------
    ld : FileReader
        The file.
    raw : dict
        The whole file.
    outputs : list of str
        The outputs read.

    Returns
    -------
    list of (source, receiver)
    """
    pairs = []
    for i, entry in enumerate(ld.items(raw, "transmissibility", list)):
        where = f"transmissibility[{i}]"
        ld.check_keys(entry, {"source", "receiver"}, where)
        pairs.append(tuple(_output_name(ld, ld.require(entry, key, where), f"{where}.{key}",
                                        outputs) for key in ("source", "receiver")))
    return pairs

