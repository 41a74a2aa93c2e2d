"""Topology files: load and validate the TOML description of a rigid-body mount structure.

A topology file is untrusted input.  Every expression goes through the restricted grammar of
:mod:`derivation.expr` (never ``sympify``/``eval``); every name is an ASCII identifier; every
free text (``description``, ``[labels]``) is a bounded single line without quotes or
backslashes.  All errors are one-line :class:`TopologyError` messages naming the file, the
field and the fix, and quote at most a bounded snippet of the offending text.
"""

from __future__ import annotations

import difflib
import math
import re
import tomllib
import unicodedata
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import sympy as sp

from .expr import RESERVED_NAMES, ExpressionError, parse_expression, snippet, valid_name
from .limits import MAX_DOFS, MAX_FILE_BYTES, MAX_ITEMS, MAX_TEXT

KINDS = ("mass", "inertia", "inertia_product", "stiffness", "damping", "coupling_stiffness",
         "coupling_damping", "length", "angle")
#: SI unit of each kind (the runtime's activemount.params.KIND_UNITS plus the new kinds).
KIND_UNITS = {"mass": "kg", "inertia": "kg*m**2", "inertia_product": "kg*m**2",
              "stiffness": "N/m", "damping": "N*s/m", "coupling_stiffness": "N/m",
              "coupling_damping": "N*s/m", "length": "m", "angle": "rad"}
TRANSLATIONS = {"x": 0, "y": 1, "z": 2}
ROTATIONS = {"roll": 0, "pitch": 1, "yaw": 2}
DOF_AXES = tuple(TRANSLATIONS) + tuple(ROTATIONS)
DIRECTIONS = ("x", "y", "z")
GROUND = "ground"
TENSOR_KEYS = ("xx", "yy", "zz", "xy", "yz", "zx")
STIFFNESS_KEYS = ("kx", "ky", "kz", "kxy", "kyz", "kzx")
DAMPING_KEYS = ("cx", "cy", "cz", "cxy", "cyz", "czx")
ORTHO_TOL = 1e-9
_TOPOLOGY_NAME_RE = re.compile(r"[A-Za-z][A-Za-z0-9_-]{0,63}\Z")
_DEFAULT_RE = re.compile(r"\s*[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d{1,3})?\s*([A-Za-z_][A-Za-z0-9_ */().^]*)?\Z")
#: Seeded random angle sets at which symbolic axes are checked to be orthonormal.
_ANGLE_SAMPLES = np.random.default_rng(20240601).uniform(-np.pi, np.pi, size=(8, 256))


class TopologyError(ValueError):
    """A topology file is malformed; the message names the file, the field and the fix."""


@dataclass(frozen=True)
class Body:
    """A rigid body: ``dofs`` maps an axis (x, y, z, roll, pitch, yaw) to a DOF name.

    ``inertia`` is the 3 x 3 tensor about the centre of gravity in topology axes when the
    file gives a table, else None; ``rotational`` is the block of the mass matrix on the
    body's rotation DOFs (in roll, pitch, yaw order), or None without rotations.
    """

    name: str
    mass: sp.Expr
    inertia: sp.Matrix | None
    rotational: sp.Matrix | None
    dofs: dict[str, str]


@dataclass(frozen=True)
class Point:
    """An attachment point at offset ``r`` (x, y, z) from its body's centre of gravity."""

    name: str
    body: str
    r: tuple

    @property
    def x(self):
        return self.r[0]

    @property
    def y(self):
        return self.r[1]

    @property
    def z(self):
        return self.r[2]


@dataclass(frozen=True)
class Element:
    """A Kelvin-Voigt element between points ``a`` and ``b`` (``b`` may be ground).

    ``k`` and ``c`` are symmetric 3 x 3 matrices in the element's own axes; ``R`` has the
    element's x, y, z directions as rows (None: the topology axes).  Strain energy
    1/2 (R d)^T k (R d) with d = u(a) - u(b).
    """

    name: str
    a: str
    b: str
    k: sp.Matrix
    c: sp.Matrix
    R: sp.Matrix | None


@dataclass(frozen=True)
class Load:
    """An excitation or actuator.

    kind ``dof``: a generalised force on DOF ``dof``; ``point``: a force along ``vector`` at
    point ``a``; ``pair``: +f on ``a`` and -f on ``b`` along ``vector`` (``element`` names
    the element when the pair was given as one); ``moment``: a moment about ``vector`` on
    body ``body``.
    """

    name: str
    kind: str = "dof"
    dof: str | None = None
    a: str | None = None
    b: str | None = None
    body: str | None = None
    element: str | None = None
    direction: str = "z"
    vector: tuple | None = None


@dataclass
class Topology:
    name: str
    description: str
    path: Path
    source_text: str
    parameters: dict[str, str]  # name -> kind, in file order
    bodies: list[Body]
    points: dict[str, Point]
    elements: list[Element]
    excitations: list[Load]
    actuators: list[Load]
    outputs: dict[str, sp.Expr]  # name -> expression with point placeholders
    mount_coordinates: list[str]
    dofs: list[str] = field(default_factory=list)
    #: SI default of every parameter that has one.
    defaults: dict[str, float] = field(default_factory=dict)
    #: Optional one-line description of outputs (and inputs), ``[labels]``.
    labels: dict[str, str] = field(default_factory=dict)
    #: ``free = true``: bodies need no chain of elements to ground (rigid-body modes).
    free: bool = False
    symbols: dict[str, sp.Symbol] = field(default_factory=dict)
    dof_symbols: dict[str, sp.Symbol] = field(default_factory=dict)
    #: Placeholder symbol in ``outputs`` -> (axis 0/1/2, point name).
    output_points: dict = field(default_factory=dict)
    output_text: dict[str, str] = field(default_factory=dict)
    #: ``base = "..."``: a shipped topology this one extends (e.g. by an actuator); its
    #: generated module imports the base module's kernels whose derived code is identical.
    base: str = ""
    #: ``[[cases]]``: named zeroing cases, (target output, actuator or "", label), numbered
    #: 1..N in file order (the force of one actuator that zeroes the target).
    cases: list[tuple[str, str, str]] = field(default_factory=list)
    #: ``[[transmissibility]]``: (source, receiver) output pairs a transmissibility plot shows.
    transmissibility: list[tuple[str, str]] = field(default_factory=list)

    @property
    def inputs(self) -> list[Load]:
        return self.excitations + self.actuators


def _suggest(name, choices) -> str:
    if not isinstance(name, str):
        return ""
    close = difflib.get_close_matches(name, [str(c) for c in choices], n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


class _Loader:
    """State of one file being read; ``fail`` raises the one-line error."""

    def __init__(self, path: Path):
        self.path = path
        self.file = path.name

    def fail(self, msg: str):
        raise TopologyError(f"{self.file}: {msg}")

    def require(self, table: dict, key: str, where: str, kind=str):
        if key not in table:
            self.fail(f"{where} has no {key!r}; add {key} = ...")
        value = table[key]
        if not isinstance(value, kind) or isinstance(value, bool) and kind is not bool:
            names = kind.__name__ if isinstance(kind, type) else " or ".join(k.__name__ for k in kind)
            self.fail(f"{where}.{key} must be a {names}, got {snippet(value)}")
        return value

    def check_keys(self, table, allowed: set[str], where: str) -> None:
        if not isinstance(table, dict):
            self.fail(f"{where} must be a table, got {snippet(table)}")
        for key in table:
            if key not in allowed:
                self.fail(f"unknown field {where}.{snippet(key, 30)}{_suggest(key, allowed)}; "
                          f"allowed: {', '.join(sorted(allowed))}")

    def name(self, value, where: str, what: str = "name") -> str:
        if not valid_name(value):
            reserved = (" (reserved by the expression grammar)"
                        if isinstance(value, str) and value in RESERVED_NAMES else "")
            self.fail(f"{where}: {what} {snippet(value)}{reserved} must be an ASCII identifier "
                      f"([A-Za-z][A-Za-z0-9_]*, at most 64 characters); rename it")
        return value

    def text(self, value, where: str) -> str:
        if not isinstance(value, str):
            self.fail(f"{where} must be a string, got {snippet(value)}")
        if len(value) > MAX_TEXT:
            self.fail(f"{where} has {len(value)} characters (limit {MAX_TEXT}); shorten it")
        bad = [ch for ch in value if unicodedata.category(ch)[0] == "C" or ch in "\"'\\`"]
        if bad:
            self.fail(f"{where} contains {snippet(bad[0])}; write one line of plain text without "
                      f"quotes, backslashes or control characters")
        return value

    def expr(self, value, names, where: str, point_fn=None) -> sp.Expr:
        try:
            return parse_expression(value, names, point_fn)
        except ExpressionError as exc:
            self.fail(f"{where}: {exc}")

    def items(self, raw, key: str, kind) -> list | dict:
        value = raw.get(key, kind())
        if not isinstance(value, kind):
            self.fail(f"{key} must be a {'table' if kind is dict else 'list of tables'}, got "
                      f"{snippet(value)}")
        if len(value) > MAX_ITEMS:
            self.fail(f"{key} has {len(value)} entries (limit {MAX_ITEMS})")
        return value


def load_topology(path: str | Path) -> Topology:
    """Read and validate a topology TOML file.

    Parameters
    ----------
    path : str or Path
        The ``.toml`` file.

    Returns
    -------
    Topology

    Raises
    ------
    TopologyError
        With a one-line message naming the field and the fix.
    """
    path = Path(path)
    shown = str(path)
    if any(unicodedata.category(ch)[0] == "C" for ch in shown):
        raise TopologyError(f"topology file {snippet(shown, 80)}: the path contains a control "
                            f"character; rename the file")
    if not path.is_file():
        raise TopologyError(f"topology file {snippet(shown, 200)} does not exist")
    ld = _Loader(path)
    if path.stat().st_size > MAX_FILE_BYTES:
        ld.fail(f"file of {path.stat().st_size} bytes is too large (limit {MAX_FILE_BYTES})")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        ld.fail("not UTF-8 text; save the file as UTF-8")
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        ld.fail(f"not valid TOML ({str(exc).splitlines()[0][:120]})")
    ld.check_keys(raw, {"name", "description", "dof_order", "parameters", "bodies", "points",
                        "elements", "excitations", "actuators", "outputs", "labels",
                        "mount_coordinates", "free", "base", "cases", "transmissibility"},
                  "<top>")
    name = ld.require(raw, "name", "<top>")
    if not _TOPOLOGY_NAME_RE.match(name) or name == GROUND:
        ld.fail(f"name {snippet(name)} must be letters, digits, '-' and '_' (starting with a "
                f"letter, at most 64 characters)")
    description = ld.text(raw.get("description", ""), "description")
    base = raw.get("base", "")
    if base != "" and (not isinstance(base, str) or not _TOPOLOGY_NAME_RE.match(base)
                       or base == name):
        ld.fail(f"base {snippet(base)} must name another topology (letters, digits, '-' and "
                f"'_')")
    free = raw.get("free", False)
    if not isinstance(free, bool):
        ld.fail(f"free must be true or false, got {snippet(free)}")

    params, defaults = _parameters(ld, ld.require(raw, "parameters", "<top>", dict))
    symbols = {p: sp.Symbol(p, real=True) for p in params}
    bodies, dof_names = _bodies(ld, raw, symbols)
    for b in bodies:
        _check_inertia(ld, b, symbols, params, defaults)
    for d in dof_names:
        if d in params:
            ld.fail(f"{d!r} is both a parameter and a DOF; rename one")
    if len(dof_names) > MAX_DOFS:
        ld.fail(f"{len(dof_names)} DOFs (limit {MAX_DOFS})")
    if "dof_order" in raw:
        order = raw["dof_order"]
        if (not isinstance(order, list) or len(order) != len(dof_names)
                or sorted(map(str, order)) != sorted(dof_names)):
            unknown = [o for o in order if o not in dof_names] if isinstance(order, list) else []
            hint = (f"; {snippet(unknown[0])} is not a DOF{_suggest(unknown[0], dof_names)}"
                    if unknown else "")
            ld.fail(f"dof_order must list each DOF once{hint}; DOFs: {', '.join(dof_names)}")
        dof_names = list(order)
    dof_symbols = {d: sp.Symbol(d, real=True) for d in dof_names}
    body_names = [b.name for b in bodies]

    points = _points(ld, raw, symbols, body_names)
    elements = _elements(ld, raw, symbols, points, defaults, params)
    element_map = {e.name: e for e in elements}
    loads = []
    for section in ("excitations", "actuators"):
        entries = ld.items(raw, section, list)
        loads.append([_load_entry(ld, e, f"{section}[{i}]", points, dof_names, body_names,
                                  element_map, symbols, defaults, params)
                      for i, e in enumerate(entries)])
    excitations, actuators = loads
    if not excitations:
        ld.fail("no [[excitations]]; add at least one")
    input_names = [ld_.name for ld_ in excitations + actuators]
    if len(set(input_names)) != len(input_names):
        ld.fail("two excitations/actuators share a name; rename one")

    outputs, output_points, output_text = _outputs(ld, raw, symbols, dof_symbols, points)
    for o in outputs:
        if o in dof_names:
            ld.fail(f"outputs.{o}: output name is also a DOF; rename it")
    labels = {}
    for key, value in ld.items(raw, "labels", dict).items():
        if key not in outputs and key not in input_names:
            ld.fail(f"labels.{snippet(key, 30)} is neither an output nor an input"
                    f"{_suggest(key, list(outputs) + input_names)}")
        labels[key] = ld.text(value, f"labels.{key}")

    mc = raw.get("mount_coordinates", {})
    ld.check_keys(mc, {"names"}, "mount_coordinates")
    mount = mc.get("names", [])
    if not isinstance(mount, list) or not all(isinstance(m, str) for m in mount):
        ld.fail("mount_coordinates.names must be a list of output or DOF names")
    for m in mount:
        if m not in outputs and m not in dof_names:
            ld.fail(f"mount_coordinates.names: {snippet(m)} is neither an output nor a DOF"
                    f"{_suggest(m, list(outputs) + dof_names)}")
    if mount and len(mount) != len(dof_names):
        ld.fail(f"mount_coordinates.names has {len(mount)} entries; the model has "
                f"{len(dof_names)} DOFs and needs one coordinate per DOF")

    cases = _cases(ld, raw, list(outputs), [a.name for a in actuators])
    pairs = _transmissibility(ld, raw, list(outputs))
    topo = Topology(name, description, path, text, params, bodies, points, elements,
                    excitations, actuators, outputs, list(mount), dof_names, defaults, labels,
                    free, symbols, dof_symbols, output_points, output_text, base, cases, pairs)
    if not free:
        _check_connected(topo)
    return topo


def _parameters(ld: _Loader, table: dict) -> tuple[dict[str, str], dict[str, float]]:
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
    return params, defaults


def _default_si(ld: _Loader, value, kind: str, where: str) -> float:
    """A default value (SI number or unit string) in SI, via the runtime's pint conversion."""
    from activemount.errors import ActivemountError
    from activemount.params import KIND_UNITS as RUNTIME_UNITS
    from activemount.params import to_si, validate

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
    proxy = kind if kind in RUNTIME_UNITS else {"inertia_product": "inertia"}.get(kind)
    try:
        if proxy is not None:
            si = to_si(value, proxy, where)
        else:
            si = _angle_si(value, where)
        validate(where, kind, si, where)
    except ActivemountError as exc:
        raise TopologyError(f"{ld.file}: {exc}") from None
    return si


def _angle_si(value, where: str) -> float:
    from activemount.errors import ActivemountError

    if isinstance(value, int | float):
        out = float(value)
    else:
        import pint

        try:
            out = float(pint.UnitRegistry().Quantity(value.strip()).to("rad").magnitude)
        except Exception:  # pint raises many types for bad text
            raise ActivemountError(f"{where}: cannot read {snippet(value)} as an angle; give "
                                   f"radians or e.g. '30 deg'") from None
    if not math.isfinite(out):
        raise ActivemountError(f"{where}: value {snippet(value)} is not finite")
    return out


def _bodies(ld: _Loader, raw: dict, symbols) -> tuple[list[Body], list[str]]:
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
                        f"{_suggest(axis, DOF_AXES)}; use {', '.join(DOF_AXES)}")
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


def _inertia(ld: _Loader, spec, rot_axes: list[str], symbols, where: str):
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


def _check_inertia(ld: _Loader, body: Body, symbols, params, defaults) -> None:
    """Refuse a mass or inertia no rigid body can have.

    Numerically at the defaults when every symbol involved has one: m > 0, J positive
    definite, J_xx + J_yy >= J_zz (and permutations) for the diagonal and for the principal
    moments (the latter is the exact condition for a real mass distribution).  Otherwise
    symbolically, with masses and inertias taken positive: a value that cannot be positive,
    a triangle sum that is negative whatever the values, a principal minor that is negative.
    """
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


def _points(ld: _Loader, raw, symbols, body_names) -> dict[str, Point]:
    points: dict[str, Point] = {}
    for pname, p in ld.items(raw, "points", dict).items():
        if pname == GROUND:
            ld.fail(f"points.{pname}: 'ground' is reserved; rename the point")
        ld.name(pname, f"points.{snippet(pname, 30)}", "point name")
        where = f"points.{pname}"
        ld.check_keys(p, {"body", "x", "y", "z"}, where)
        body = ld.require(p, "body", where)
        if body not in body_names:
            ld.fail(f"{where}.body {snippet(body)} is not a body{_suggest(body, body_names)}; "
                    f"bodies: {', '.join(body_names)}")
        r = tuple(ld.expr(p.get(k, 0), symbols, f"{where}.{k}") for k in ("x", "y", "z"))
        points[pname] = Point(pname, body, r)
    return points


def _elements(ld: _Loader, raw, symbols, points, defaults, params) -> list[Element]:
    elements: list[Element] = []
    for i, e in enumerate(ld.items(raw, "elements", list)):
        where = f"elements[{i}]"
        ld.check_keys(e, {"name", "a", "b", "axes", *STIFFNESS_KEYS, *DAMPING_KEYS}, where)
        ename = ld.name(ld.require(e, "name", where), f"{where}.name")
        where = f"elements.{ename}"
        for end in ("a", "b"):
            p = ld.require(e, end, where)
            if p != GROUND and p not in points:
                ld.fail(f"{where}.{end} ({ename}) names unknown point {snippet(p)}"
                        f"{_suggest(p, list(points) + [GROUND])}")
        if e["a"] == e["b"]:
            ld.fail(f"{where}: a and b are the same point; connect two different points")
        mats = []
        for keys in (STIFFNESS_KEYS, DAMPING_KEYS):
            v = [ld.expr(e.get(k, 0), symbols, f"{where}.{k}") for k in keys]
            mats.append(sp.Matrix([[v[0], v[3], v[5]], [v[3], v[1], v[4]], [v[5], v[4], v[2]]]))
        R = None
        if "axes" in e:
            R = _frame(ld, e["axes"], symbols, defaults, params, f"{where}.axes")
        elements.append(Element(ename, e["a"], e["b"], mats[0], mats[1], R))
    if len({e.name for e in elements}) != len(elements):
        ld.fail("two elements share a name")
    return elements


def _numeric_samples(ld: _Loader, exprs: list, symbols_used: set, defaults, params, where):
    """Values of ``exprs`` at the defaults and at seeded random angles: list of arrays.

    Expressions that fix a direction may depend on angle parameters only, so that a check at
    random angles proves the property for every value a user can set.
    """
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


def _frame(ld: _Loader, spec, symbols, defaults, params, where: str) -> sp.Matrix:
    if (not isinstance(spec, list) or len(spec) != 3
            or not all(isinstance(r, list) and len(r) == 3 for r in spec)):
        ld.fail(f"{where} must be three rows of three numbers or expressions "
                f"[[x], [y], [z]] (the element's axes in topology coordinates)")
    R = sp.Matrix([[ld.expr(v, symbols, f"{where}[{i}][{j}]") for j, v in enumerate(row)]
                   for i, row in enumerate(spec)])
    for Rn in _numeric_samples(ld, list(R), R.free_symbols, defaults, params, where):
        err = np.abs(Rn.reshape(3, 3) @ Rn.reshape(3, 3).T - np.eye(3)).max()
        if not err <= ORTHO_TOL:
            ld.fail(f"{where}: rows are not orthonormal (|R R^T - I| = {err:.3g} > {ORTHO_TOL:g}); "
                    f"give three perpendicular unit vectors")
    if R == sp.eye(3):
        return None
    return R


def _direction(ld: _Loader, value, symbols, defaults, params, where: str, frame=None):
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
    vec = tuple(ld.expr(v, symbols, f"{where}[{i}]") for i, v in enumerate(value))
    used = set().union(*(v.free_symbols for v in vec))
    for vn in _numeric_samples(ld, list(vec), used, defaults, params, where):
        err = abs(float(np.linalg.norm(vn)) - 1.0)
        if not err <= ORTHO_TOL:
            ld.fail(f"{where}: not a unit vector (| |v| - 1 | = {err:.3g} > {ORTHO_TOL:g}); "
                    f"normalise it")
    return "vector", vec


def _load_entry(ld: _Loader, entry, where, points, dof_names, body_names, elements, symbols,
                defaults, params) -> Load:
    ld.check_keys(entry, {"name", "dof", "point", "a", "b", "body", "element", "direction"},
                  where)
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
            ld.fail(f"{where}.dof {snippet(dof)} is not a DOF{_suggest(dof, dof_names)}; "
                    f"DOFs: {', '.join(dof_names)}")
        return Load(name=name, kind="dof", dof=dof)
    for key in ("dof", "element", "body", "point", "a", "b"):
        if key in entry and not isinstance(entry[key], str):
            ld.fail(f"{where}.{key} must be a name (a string), got {snippet(entry[key])}")
    if "element" in entry:
        el = entry["element"]
        if el not in elements:
            ld.fail(f"{where}.element {snippet(el)} is not an element{_suggest(el, elements)}")
        e = elements[el]
        frame = e.R if e.R is not None else sp.eye(3)
        label, vec = _direction(ld, entry.get("direction", "z"), symbols, defaults, params,
                                f"{where}.direction", frame)
        b = None if e.b == GROUND else e.b
        a = e.a
        if e.a == GROUND:  # a force from ground onto b alone: -f on b
            a, b, vec = e.b, None, tuple(-v for v in vec)
        return Load(name=name, kind="pair" if b else "point", a=a, b=b, element=el,
                    direction=label, vector=vec)
    label, vec = _direction(ld, entry.get("direction", "z"), symbols, defaults, params,
                            f"{where}.direction")
    if "body" in entry:
        body = entry["body"]
        if body not in body_names:
            ld.fail(f"{where}.body {snippet(body)} is not a body{_suggest(body, body_names)}")
        return Load(name=name, kind="moment", body=body, direction=label, vector=vec)
    if "point" in entry:
        a, b = entry["point"], None
    else:
        if "b" not in entry:
            ld.fail(f"{where} has a = ... but no b = ...; add b (or use point = ...)")
        a, b = entry["a"], entry["b"]
    for p in (a, b):
        if p is not None and p not in points:
            ld.fail(f"{where} names unknown point {snippet(p)}{_suggest(p, points)}")
    if a == b:
        ld.fail(f"{where}: a and b are the same point, so the forces cancel; name two points")
    return Load(name=name, kind="pair" if b else "point", a=a, b=b, direction=label, vector=vec)


def _outputs(ld: _Loader, raw, symbols, dof_symbols, points):
    table = ld.require(raw, "outputs", "<top>", dict)
    if not table:
        ld.fail("[outputs] is empty; name at least one position, e.g. P1 = \"uz(p1)\"")
    if len(table) > MAX_ITEMS:
        ld.fail(f"outputs has {len(table)} entries (limit {MAX_ITEMS})")
    names = dict(symbols)
    names.update(dof_symbols)
    placeholders: dict = {}

    def point_fn(axis: int, point: str):
        if point not in points:
            raise ExpressionError(f"unknown point {point!r}{_suggest(point, points)}")
        key = (axis, point)
        if key not in placeholders:
            placeholders[key] = sp.Dummy(f"u{'xyz'[axis]}_{point}")
        return placeholders[key]

    outputs, text = {}, {}
    for oname, value in table.items():
        ld.name(oname, f"outputs.{snippet(oname, 30)}", "output name")
        outputs[oname] = ld.expr(value, names, f"outputs.{oname}", point_fn)
        text[oname] = value if isinstance(value, str) else repr(value)
    return outputs, {s: key for key, s in placeholders.items()}, text


def _output_name(ld: _Loader, value, where: str, outputs: list[str]) -> str:
    if not isinstance(value, str) or value not in outputs:
        ld.fail(f"{where}: {snippet(value)} is not an output{_suggest(value, outputs)}; "
                f"outputs: {', '.join(outputs)}")
    return value


def _cases(ld: _Loader, raw, outputs: list[str], actuators: list[str]) -> list:
    """``[[cases]]``: ``{target = OUTPUT, actuator = ACTUATOR (optional), label = TEXT}``."""
    cases = []
    for i, entry in enumerate(ld.items(raw, "cases", list)):
        where = f"cases[{i}]"
        ld.check_keys(entry, {"target", "actuator", "label"}, where)
        target = _output_name(ld, ld.require(entry, "target", where), f"{where}.target",
                              outputs)
        actuator = entry.get("actuator", "")
        if actuator != "" and actuator not in actuators:
            ld.fail(f"{where}.actuator: {snippet(actuator)} is not an actuator"
                    f"{_suggest(actuator, actuators)}; actuators: "
                    f"{', '.join(actuators) or 'none'}")
        if not actuators:
            ld.fail(f"{where}: a zeroing case needs an actuator; add [[actuators]] or remove "
                    f"[[cases]]")
        cases.append((target, actuator, ld.text(entry.get("label", ""), f"{where}.label")))
    return cases


def _transmissibility(ld: _Loader, raw, outputs: list[str]) -> list:
    """``[[transmissibility]]``: ``{source = OUTPUT, receiver = OUTPUT}``."""
    pairs = []
    for i, entry in enumerate(ld.items(raw, "transmissibility", list)):
        where = f"transmissibility[{i}]"
        ld.check_keys(entry, {"source", "receiver"}, where)
        pairs.append(tuple(_output_name(ld, ld.require(entry, key, where), f"{where}.{key}",
                                        outputs) for key in ("source", "receiver")))
    return pairs


def _check_connected(topo: Topology) -> None:
    """Every body must be tied to ground through elements, else the model has no statics."""
    body_of = {p.name: p.body for p in topo.points.values()}
    adj: dict[str, set[str]] = {b.name: set() for b in topo.bodies}
    adj[GROUND] = set()
    for e in topo.elements:
        ba = GROUND if e.a == GROUND else body_of[e.a]
        bb = GROUND if e.b == GROUND else body_of[e.b]
        adj[ba].add(bb)
        adj[bb].add(ba)
    seen, todo = {GROUND}, [GROUND]
    while todo:
        for nxt in adj[todo.pop()]:
            if nxt not in seen:
                seen.add(nxt)
                todo.append(nxt)
    for b in topo.bodies:
        if b.name not in seen:
            raise TopologyError(
                f"{topo.path.name}: body {b.name!r} is disconnected (no chain of elements to "
                f"ground); add an [[elements]] entry that attaches one of its points, or set "
                f"free = true for a free-floating structure"
            )
