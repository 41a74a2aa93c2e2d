"""``load_topology``: read a topology TOML file section by section into a :class:`Topology`.

A topology file is untrusted input (see :mod:`derivation.topology.reader`); all errors are
one-line :class:`TopologyError` messages naming the file, the field and the fix.
"""

from __future__ import annotations

import dataclasses
import re
import tomllib
import unicodedata
from pathlib import Path

import sympy as sp

from ..expr import snippet
from ..limits import MAX_DOFS, MAX_FILE_BYTES
from .actuators import read_actuator_model
from .reader import FileReader, suggest
from .sections import (
    check_inertia,
    load_quantity,
    read_bodies,
    read_cases,
    read_elements,
    read_excitation_defaults,
    read_labels,
    read_load,
    read_mount_coordinates,
    read_outputs,
    read_parameters,
    read_points,
    read_transmissibility,
)
from .structure import GRAVITY_DIRECTIONS, GROUND, Topology, TopologyError

_TOPOLOGY_NAME_RE = re.compile(r"[A-Za-z][A-Za-z0-9_-]{0,63}\Z")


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
    ld = FileReader(path)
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
                        "mount_coordinates", "free", "base", "cases", "transmissibility",
                        "gravity"},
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
    gravity = raw.get("gravity", "")
    if gravity != "" and gravity not in GRAVITY_DIRECTIONS:
        ld.fail(f"gravity {snippet(gravity)} must name the direction gravity acts in topology "
                f"axes, one of {', '.join(GRAVITY_DIRECTIONS)} (e.g. gravity = \"-z\" for z up)")

    pset = read_parameters(ld, ld.require(raw, "parameters", "<top>", dict))
    params, defaults, symbols = pset.kinds, pset.defaults, pset.symbols
    bodies, dof_names = read_bodies(ld, raw, symbols)
    for b in bodies:
        check_inertia(ld, b, pset)
    for d in dof_names:
        if d in params:
            ld.fail(f"{d!r} is both a parameter and a DOF; rename one")
    if len(dof_names) > MAX_DOFS:
        ld.fail(f"{len(dof_names)} DOFs (limit {MAX_DOFS})")
    body_names = [b.name for b in bodies]
    points = read_points(ld, raw, symbols, body_names)
    elements = read_elements(ld, raw, points, pset)
    for e in elements:  # a hydraulic mount's fluid coordinates are DOFs of their own
        for d in e.hydraulic.dofs if e.hydraulic is not None else ():
            if d in dof_names or d in params:
                ld.fail(f"elements.{e.name}.hydraulic: fluid coordinate {d!r} is already a "
                        f"DOF or a parameter; name it with track = / decoupler = ...")
            dof_names.append(d)
    dof_names = _dof_order(ld, raw, dof_names)
    dof_symbols = {d: sp.Symbol(d, real=True) for d in dof_names}
    element_map = {e.name: e for e in elements}
    loads = []
    dof_axis = {dof: axis for b in bodies for axis, dof in b.dofs.items()}
    for section in ("excitations", "actuators"):
        read = []
        for i, e in enumerate(ld.items(raw, section, list)):
            load = read_load(ld, e, f"{section}[{i}]", points, dof_names, body_names,
                             element_map, pset)
            load = dataclasses.replace(load, quantity=load_quantity(load, dof_axis))
            if section == "excitations":
                load = read_excitation_defaults(ld, e, f"{section}.{load.name}", load)
            else:
                load = read_actuator_model(ld, e, f"{section}.{load.name}", load, pset)
            read.append(load)
        loads.append(read)
    excitations, actuators = loads
    if not excitations:
        ld.fail("no [[excitations]]; add at least one")
    input_names = [ld_.name for ld_ in excitations + actuators]
    if len(set(input_names)) != len(input_names):
        ld.fail("two excitations/actuators share a name; rename one")

    outputs, output_points, output_text, output_terms = read_outputs(
        ld, raw, symbols, dof_symbols, points, [e.name for e in elements])
    for o in outputs:
        if o in dof_names:
            ld.fail(f"outputs.{o}: output name is also a DOF; rename it")
    labels = read_labels(ld, raw, list(outputs), input_names)
    mount = read_mount_coordinates(ld, raw, list(outputs), dof_names)
    cases = read_cases(ld, raw, list(outputs), [a.name for a in actuators])
    pairs = read_transmissibility(ld, raw, list(outputs))
    topo = Topology(name, description, path, text, params, bodies, points, elements,
                    excitations, actuators, outputs, mount, dof_names, defaults, labels,
                    free, symbols, dof_symbols, output_points, output_text, base, cases, pairs,
                    output_terms=output_terms, gravity=gravity)
    if not free:
        _check_connected(topo)
    return topo


def _dof_order(ld: FileReader, raw, dof_names: list[str]) -> list[str]:
    """The DOFs in the order of ``dof_order`` when the file gives one, else as declared."""
    if "dof_order" not in raw:
        return dof_names
    order = raw["dof_order"]
    if (not isinstance(order, list) or len(order) != len(dof_names)
            or sorted(map(str, order)) != sorted(dof_names)):
        unknown = [o for o in order if o not in dof_names] if isinstance(order, list) else []
        hint = (f"; {snippet(unknown[0])} is not a DOF{suggest(unknown[0], dof_names)}"
                if unknown else "")
        ld.fail(f"dof_order must list each DOF once{hint}; DOFs: {', '.join(dof_names)}")
    return list(order)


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
