"""Topology files: load and validate the TOML description of a planar mount structure."""

from __future__ import annotations

import difflib
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

KINDS = ("mass", "inertia", "stiffness", "damping", "coupling_stiffness", "coupling_damping", "length")
DOF_AXES = ("z", "x", "pitch")
DIRECTIONS = ("z", "x")
GROUND = "ground"


class TopologyError(ValueError):
    """A topology file is malformed; the message names the file, the field and the fix."""


@dataclass(frozen=True)
class Body:
    name: str
    mass: str
    inertia: str | None
    dofs: dict[str, str]  # axis -> DOF symbol name


@dataclass(frozen=True)
class Point:
    name: str
    body: str
    x: str
    z: str


@dataclass(frozen=True)
class Element:
    name: str
    a: str
    b: str
    kz: str
    kx: str
    kzx: str
    cz: str
    cx: str
    czx: str


@dataclass(frozen=True)
class Load:
    """An excitation or actuator: on one DOF, at one point, or across a pair of points."""

    name: str
    dof: str | None = None
    a: str | None = None
    b: str | None = None
    direction: str = "z"


@dataclass
class Topology:
    name: str
    description: str
    path: Path
    source_text: str
    parameters: dict[str, str]
    bodies: list[Body]
    points: dict[str, Point]
    elements: list[Element]
    excitations: list[Load]
    actuators: list[Load]
    outputs: dict[str, str]
    mount_coordinates: list[str]
    dofs: list[str] = field(default_factory=list)

    @property
    def inputs(self) -> list[Load]:
        return self.excitations + self.actuators


def _suggest(name: str, choices) -> str:
    close = difflib.get_close_matches(name, list(choices), n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


def _require(table: dict, key: str, where: str, path: Path, kind=str):
    if key not in table:
        raise TopologyError(f"{path.name}: {where} has no {key!r}; add {key} = ...")
    value = table[key]
    if not isinstance(value, kind):
        raise TopologyError(f"{path.name}: {where}.{key} must be a {kind.__name__}, got {value!r}")
    return value


def _check_keys(table: dict, allowed: set[str], where: str, path: Path) -> None:
    for key in table:
        if key not in allowed:
            raise TopologyError(
                f"{path.name}: unknown field {where}.{key}{_suggest(key, allowed)}; "
                f"allowed: {', '.join(sorted(allowed))}"
            )


def _load_entry(entry: dict, where: str, path: Path, points, dof_names) -> Load:
    _check_keys(entry, {"name", "dof", "point", "a", "b", "direction"}, where, path)
    name = _require(entry, "name", where, path)
    direction = entry.get("direction", "z")
    if direction not in DIRECTIONS:
        raise TopologyError(f"{path.name}: {where}.direction must be 'z' or 'x', got {direction!r}")
    if "dof" in entry:
        if entry["dof"] not in dof_names:
            raise TopologyError(
                f"{path.name}: {where}.dof {entry['dof']!r} is not a DOF"
                f"{_suggest(entry['dof'], dof_names)}; DOFs: {', '.join(dof_names)}"
            )
        return Load(name=name, dof=entry["dof"])
    if "point" in entry:
        a, b = entry["point"], None
    elif "a" in entry and "b" in entry:
        a, b = entry["a"], entry["b"]
    else:
        raise TopologyError(f"{path.name}: {where} needs dof = ..., point = ..., or a = ... and b = ...")
    for p in (a, b):
        if p is not None and p not in points:
            raise TopologyError(f"{path.name}: {where} names unknown point {p!r}{_suggest(p, points)}")
    return Load(name=name, a=a, b=b, direction=direction)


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
    if not path.is_file():
        raise TopologyError(f"topology file {str(path)!r} does not exist")
    text = path.read_text(encoding="utf-8")
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise TopologyError(f"{path.name}: not valid TOML ({exc})") from None
    _check_keys(
        raw,
        {"name", "description", "dof_order", "parameters", "bodies", "points", "elements", "excitations",
         "actuators", "outputs", "mount_coordinates"},
        "<top>", path,
    )
    name = _require(raw, "name", "<top>", path)
    params = _require(raw, "parameters", "<top>", path, dict)
    for p, kind in params.items():
        if kind not in KINDS:
            raise TopologyError(
                f"{path.name}: parameters.{p} has kind {kind!r}; use one of {', '.join(KINDS)}"
            )

    bodies: list[Body] = []
    dof_names: list[str] = []
    for i, b in enumerate(_require(raw, "bodies", "<top>", path, list)):
        where = f"bodies[{i}]"
        _check_keys(b, {"name", "mass", "inertia", "dofs"}, where, path)
        bname = _require(b, "name", where, path)
        dofs = _require(b, "dofs", where, path, dict)
        for axis, sym in dofs.items():
            if axis not in DOF_AXES:
                raise TopologyError(f"{path.name}: {where}.dofs.{axis}: axis must be one of z, x, pitch")
            if sym in dof_names:
                raise TopologyError(f"{path.name}: {where}.dofs.{axis}: DOF name {sym!r} used twice")
            dof_names.append(sym)
        if "pitch" in dofs and "inertia" not in b:
            raise TopologyError(f"{path.name}: {where} has a pitch DOF but no inertia; add inertia = ...")
        bodies.append(Body(bname, _require(b, "mass", where, path), b.get("inertia"), dict(dofs)))
    if "dof_order" in raw:
        order = list(raw["dof_order"])
        if sorted(order) != sorted(dof_names):
            raise TopologyError(
                f"{path.name}: dof_order must list each DOF once; DOFs: {', '.join(dof_names)}"
            )
        dof_names = order
    body_names = [b.name for b in bodies]
    if len(set(body_names)) != len(body_names):
        raise TopologyError(f"{path.name}: two bodies share a name")

    points: dict[str, Point] = {}
    for pname, p in _require(raw, "points", "<top>", path, dict).items():
        where = f"points.{pname}"
        if pname == GROUND:
            raise TopologyError(f"{path.name}: {where}: 'ground' is reserved; rename the point")
        _check_keys(p, {"body", "x", "z"}, where, path)
        body = _require(p, "body", where, path)
        if body not in body_names:
            raise TopologyError(
                f"{path.name}: {where}.body {body!r} is not a body{_suggest(body, body_names)}; "
                f"bodies: {', '.join(body_names)}"
            )
        points[pname] = Point(pname, body, str(p.get("x", "0")), str(p.get("z", "0")))

    elements: list[Element] = []
    for i, e in enumerate(raw.get("elements", [])):
        where = f"elements[{i}]"
        _check_keys(e, {"name", "a", "b", "kz", "kx", "kzx", "cz", "cx", "czx"}, where, path)
        ename = _require(e, "name", where, path)
        for end in ("a", "b"):
            p = _require(e, end, where, path)
            if p != GROUND and p not in points:
                raise TopologyError(
                    f"{path.name}: {where}.{end} ({ename}) names unknown point {p!r}"
                    f"{_suggest(p, list(points) + [GROUND])}"
                )
        elements.append(Element(ename, e["a"], e["b"], *(str(e.get(k, "0")) for k in
                                                          ("kz", "kx", "kzx", "cz", "cx", "czx"))))

    excitations = [_load_entry(e, f"excitations[{i}]", path, points, dof_names)
                   for i, e in enumerate(raw.get("excitations", []))]
    actuators = [_load_entry(e, f"actuators[{i}]", path, points, dof_names)
                 for i, e in enumerate(raw.get("actuators", []))]
    if not excitations:
        raise TopologyError(f"{path.name}: no [[excitations]]; add at least one")

    outputs = dict(_require(raw, "outputs", "<top>", path, dict))
    mc = raw.get("mount_coordinates", {})
    mount = list(mc.get("names", [])) if isinstance(mc, dict) else []
    for m in mount:
        if m not in outputs and m not in dof_names:
            raise TopologyError(
                f"{path.name}: mount_coordinates.names: {m!r} is neither an output nor a DOF"
                f"{_suggest(m, list(outputs) + dof_names)}"
            )
    if mount and len(mount) != len(dof_names):
        raise TopologyError(
            f"{path.name}: mount_coordinates.names has {len(mount)} entries; the model has "
            f"{len(dof_names)} DOFs and needs one coordinate per DOF"
        )

    topo = Topology(name, raw.get("description", ""), path, text, dict(params), bodies, points,
                    elements, excitations, actuators, outputs, mount, dof_names)
    _check_connected(topo)
    return topo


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
                f"ground); add an [[elements]] entry that attaches one of its points"
            )
