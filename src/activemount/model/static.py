"""Static analysis: the deflection of every body under gravity and constant input loads.

K u = f with f = the weight of every body along the gravity direction (at its centre of
gravity, so a force on its translational DOFs only) plus B times the constant inputs (an
engine torque, a preload); then every element's deflection (b relative to a, its own axes)
and force on its b side (``-k delta`` plus the force of the inputs declared on it), and the
named outputs that have a static value (displacements, deflections, forces).  A singular K
(a body or a DOF no element holds) is a one-line error naming the DOF.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from .. import validation
from ..errors import ActivemountError
from .loads import constant_inputs

#: standard gravity [m/s^2]
STANDARD_GRAVITY = 9.80665
#: gravity directions a caller may name (unit vectors, topology axes)
GRAVITY_DIRECTIONS = {"-z": (0.0, 0.0, -1.0), "+z": (0.0, 0.0, 1.0), "-y": (0.0, -1.0, 0.0),
                      "+y": (0.0, 1.0, 0.0), "-x": (-1.0, 0.0, 0.0), "+x": (1.0, 0.0, 0.0)}
#: a scaled stiffness matrix with a pivot below this (relative to its largest) is singular
SINGULAR_RTOL = 1e-12
_TRANSLATIONS = {"x": 0, "y": 1, "z": 2}
#: gravity's direction when neither the caller nor the topology file (``gravity = ...``)
#: names one: -z, the topology's z axis up
DEFAULT_GRAVITY = "-z"
#: where a resolved gravity direction came from, as the table states it
GRAVITY_SOURCES = {"given": "given", "declared": "declared by the topology file",
                   "default": "the default; the topology file declares no gravity"}


def gravity_direction(model, direction: str | None = None) -> tuple:
    """Gravity's direction for ``model``: ``direction`` when given, else the topology file's
    ``gravity`` key (the generated ``GRAVITY_DIRECTION``), else :data:`DEFAULT_GRAVITY`.

    Parameters
    ----------
    model : Model
        The model.
    direction : str, optional
        A caller's direction (one of :data:`GRAVITY_DIRECTIONS`), which overrides.

    Returns
    -------
    name : str
        The direction (a key of :data:`GRAVITY_DIRECTIONS`).
    source : str
        ``"given"``, ``"declared"`` or ``"default"`` (a key of :data:`GRAVITY_SOURCES`).
    """
    if direction is not None:
        return validation.choice(direction, "direction", tuple(GRAVITY_DIRECTIONS)), "given"
    declared = getattr(model.kernels, "GRAVITY_DIRECTION", "") or ""
    if declared:
        return declared, "declared"
    return DEFAULT_GRAVITY, "default"


@dataclass(frozen=True)
class StaticLoads:
    """The loads of a static analysis.

    Parameters
    ----------
    gravity : bool
        Add every body's weight.
    direction : str or None
        Direction of gravity in topology axes, one of :data:`GRAVITY_DIRECTIONS`; None (the
        default): the topology's declared ``gravity`` key, else :data:`DEFAULT_GRAVITY`
        (``"-z"``: the topology's z axis up), see :func:`gravity_direction`.
    g : float
        Gravitational acceleration [m/s^2], finite and > 0.
    drives : dict
        Input name -> constant value in its SI unit (N for a force, N m for a moment).
    """

    gravity: bool = False
    direction: str | None = None
    g: float = STANDARD_GRAVITY
    drives: dict = field(default_factory=dict)

    def __post_init__(self):
        if self.direction is not None:
            validation.choice(self.direction, "direction", tuple(GRAVITY_DIRECTIONS))
        validation.positive(self.g, "g", "m/s^2")
        for name, value in self.drives.items():
            if not isinstance(value, int | float) or isinstance(value, bool) \
                    or not math.isfinite(value):
                raise ActivemountError(f"drives: {name} = {value!r} is not a finite number; "
                                       f"give the input's constant value in N or N m")


@dataclass(frozen=True)
class StaticResult:
    """The static deflection of a model under :class:`StaticLoads`.

    Attributes
    ----------
    topology : str
    dofs : tuple of str
    dof_axes : tuple of str
        Axis of every DOF (x, y, z: metres; roll, pitch, yaw: radians).
    displacement : ndarray (NDOF,)
        u = K^-1 f [m, rad].
    force : ndarray (NDOF,)
        The generalised load f [N, N m].
    elements : dict
        Element name -> {"deflection_m": (3,), "force_n": (3,)} in its own axes (b relative
        to a; the force on its b side).
    outputs : dict
        Output name -> (value, unit) of the outputs with a static value (not velocities or
        accelerations).
    loads : StaticLoads
        The loads, with gravity's direction resolved (:func:`gravity_direction`).
    gravity_source : str
        Where that direction came from (a key of :data:`GRAVITY_SOURCES`).
    """

    topology: str
    dofs: tuple
    dof_axes: tuple
    dof_bodies: tuple
    displacement: np.ndarray
    force: np.ndarray
    elements: dict
    outputs: dict
    loads: StaticLoads
    gravity_source: str = "given"

    def to_dict(self) -> dict:
        """The result as JSON-ready data.

        Returns
        -------
        dict
        """
        def dof(i):
            rot = self.dof_axes[i] not in _TRANSLATIONS
            entry = {"body": self.dof_bodies[i], "axis": self.dof_axes[i],
                     "value": float(self.displacement[i]), "unit": "rad" if rot else "m",
                     "load": float(self.force[i]), "load_unit": "N*m" if rot else "N"}
            if rot:
                entry["deg"] = float(np.degrees(self.displacement[i]))
            return entry
        ld = self.loads
        return {
            "topology": self.topology,
            "gravity": ({"direction": ld.direction,
                         "vector": list(GRAVITY_DIRECTIONS[ld.direction]), "g_m_s2": ld.g,
                         "source": self.gravity_source} if ld.gravity else None),
            "drives": {n: float(v) for n, v in ld.drives.items()},
            "dofs": {d: dof(i) for i, d in enumerate(self.dofs)},
            "elements": {n: {"deflection_m": [float(x) for x in e["deflection_m"]],
                             "force_n": [float(x) for x in e["force_n"]],
                             "axes": "own (b relative to a; force on the b side)"}
                         for n, e in self.elements.items()},
            "outputs": {n: {"value": float(v), "unit": u} for n, (v, u) in self.outputs.items()},
        }

    def table(self) -> str:
        """A text table: DOFs, element deflections and forces, outputs.

        Returns
        -------
        str
        """
        d = self.to_dict()
        grav = d["gravity"]
        head = [f"topology {self.topology}: static deflection, K u = f",
                "gravity: " + (f"{grav['g_m_s2']:g} m/s^2 along {grav['direction']} (topology "
                               f"axes; {GRAVITY_SOURCES[grav['source']]})" if grav else "off"),
                "drives: " + (", ".join(f"{n} = {v:g}" for n, v in d["drives"].items())
                              or "none")]
        rows = [["DOF", "body", "axis", "value", "unit", "load"]]
        for name, e in d["dofs"].items():
            val = f"{e['value']:.6g}" + (f" ({e['deg']:.4g} deg)" if "deg" in e else "")
            rows.append([name, e["body"], e["axis"], val, e["unit"],
                         f"{e['load']:.6g} {e['load_unit']}"])
        erows = [["element", "deflection x, y, z [mm]", "force x, y, z [N]"]]
        for name, e in d["elements"].items():
            erows.append([name, ", ".join(f"{1e3 * x:.4g}" for x in e["deflection_m"]),
                          ", ".join(f"{x:.5g}" for x in e["force_n"])])
        orows = [["output", "value", "unit"]]
        orows += [[n, f"{o['value']:.6g}", o["unit"]] for n, o in d["outputs"].items()]
        return "\n".join(head + ["", _table(rows), "",
                                 "elements (own axes; deflection b relative to a, force on b)",
                                 _table(erows), "", _table(orows)])


def _table(rows) -> str:
    widths = [max(len(str(r[c])) for r in rows) for c in range(len(rows[0]))]
    return "\n".join("  " + "  ".join(str(v).ljust(w) for v, w in zip(r, widths, strict=True))
                     .rstrip() for r in rows)


def static_load(model, loads: StaticLoads) -> tuple:
    """The generalised load f (NDOF,) [N, N m] of ``loads`` on ``model``.

    Parameters
    ----------
    model : Model
    loads : StaticLoads

    Returns
    -------
    f : ndarray (NDOF,)
        Generalised load.
    u : ndarray (NINPUT,)
        The constant input values.

    Raises
    ------
    ActivemountError
        A drive that names no input.
    """
    k = model.kernels
    f = np.zeros(k.NDOF)
    if loads.gravity:
        gvec = np.asarray(GRAVITY_DIRECTIONS[gravity_direction(model, loads.direction)[0]]) \
            * loads.g
        M = model.M
        for i, axis in enumerate(k.DOF_AXIS):
            if axis in _TRANSLATIONS:
                f[i] += M[i, i] * gvec[_TRANSLATIONS[axis]]  # m I block: the body's mass
    u = np.zeros(k.NINPUT)
    for name, value in constant_inputs(model, loads.drives).items():
        u[k.INPUT_NAMES.index(name)] = value
    return f + model.B @ u, u


def _solve(model, f: np.ndarray) -> np.ndarray:
    """K^-1 f, or a one-line error naming the DOF no element holds."""
    K = model.K
    k = model.kernels
    d = np.sqrt(np.abs(np.diag(K)))
    free = [i for i in range(K.shape[0]) if d[i] == 0]
    if not free:
        Ks = K / d[:, None] / d[None, :]
        lam, vec = np.linalg.eigh(Ks)
        if lam[0] > SINGULAR_RTOL * max(abs(lam[-1]), 1.0):
            return np.linalg.solve(K, f)
        free = [int(np.argmax(np.abs(vec[:, 0])))]
    i = free[0]
    raise ActivemountError(
        f"topology: the stiffness matrix is singular, {k.DOF_NAMES[i]} ({k.DOF_BODY[i]} "
        f"{k.DOF_AXIS[i]}) is unconstrained; give it an element to ground (or a non-zero "
        f"stiffness) for a static deflection")


def static_analysis(model, loads: StaticLoads | None = None) -> StaticResult:
    """The static deflection of every body, element and output of ``model``.

    Parameters
    ----------
    model : Model
        The model (its parameters).
    loads : StaticLoads, optional
        Gravity and constant inputs (default: none, a zero deflection).

    Returns
    -------
    StaticResult

    Raises
    ------
    ActivemountError
        A singular stiffness matrix (naming the unconstrained DOF) or a drive that names no
        input.
    """
    direction, source = gravity_direction(model, (loads or StaticLoads()).direction)
    loads = dataclasses.replace(loads or StaticLoads(), direction=direction)
    k = model.kernels
    f, u_in = static_load(model, loads)
    x = _solve(model, f)
    validation.finite_result(x, f, what="static deflection",
                             cause="the loads or the parameters overflow",
                             fix="give finite, realistic loads and stiffnesses")
    n, nin = k.NDOF, k.NINPUT
    size = getattr(k, "NELEMENT_MAP", 3 * n + 18 + 3 * nin)
    fill = getattr(k.module, "element_maps", None)
    elements = {}
    if fill is not None:
        e = np.empty(len(k.ELEMENT_NAMES) * size)
        fill(model.params.array(), e)
        for i, name in enumerate(k.ELEMENT_NAMES):
            blk = e[i * size:(i + 1) * size]
            D = blk[:3 * n].reshape(3, n)
            kl = blk[3 * n:3 * n + 9].reshape(3, 3)
            A = blk[3 * n + 18:].reshape(3, nin)
            delta = D @ x
            elements[name] = {"deflection_m": delta, "force_n": -kl @ delta + A @ u_in}
    kinds, units = model.output_kinds, model.output_units
    maps = model.rate_maps
    y = model.L @ x + np.einsum("oij,i,j->o", model.Q, x, x) + maps.Du @ u_in
    outputs = {o: (float(y[j]), units[j]) for j, o in enumerate(model.outputs)
               if kinds[j] not in ("velocity", "acceleration")}
    return StaticResult(model.topology, tuple(k.DOF_NAMES), tuple(k.DOF_AXIS),
                        tuple(k.DOF_BODY), x, f, elements, outputs, loads, source)
