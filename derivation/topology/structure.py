"""The data types of a topology: bodies, points, elements, loads, the whole file read.

:func:`~derivation.topology.load_topology` returns a :class:`Topology`; every error of a file
is a one-line :class:`TopologyError`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import sympy as sp

#: the parameter kinds a topology file may declare (units: derivation.quantities.KIND_UNITS)
KINDS = ("mass", "inertia", "inertia_product", "stiffness", "damping", "coupling_stiffness",
         "coupling_damping", "length", "angle", "frequency", "capacitance", "force_per_voltage",
         "loss_factor", "fractional_order", "fractional_damping", "area", "compliance")
#: element models of an axis (``model`` of an element): Kelvin-Voigt k + i w c (the default),
#: hysteretic k (1 + i eta), fractional k + c (i w)^alpha, hydraulic (an inertia track)
ELEMENT_MODELS = ("kelvin-voigt", "hysteretic", "fractional", "hydraulic")
#: code of every frequency-dependent model in the generated FDEP_MODEL
FDEP_CODES = {"hysteretic": 1, "fractional": 2}
TRANSLATIONS = {"x": 0, "y": 1, "z": 2}
ROTATIONS = {"roll": 0, "pitch": 1, "yaw": 2}
DOF_AXES = tuple(TRANSLATIONS) + tuple(ROTATIONS)
DIRECTIONS = ("x", "y", "z")
#: the SI unit of an input by its quantity (a force, or a moment about an axis)
INPUT_UNITS = {"force": "N", "moment": "N*m", "voltage": "V"}
#: the keys an excitation may carry beyond its place: the defaults of a run that drives it
EXCITATION_DEFAULT_KEYS = ("amplitude", "phase_deg", "frequency")
#: keys an ``[[actuators]]`` entry may give for its limits (:mod:`.actuators`)
ACTUATOR_LIMIT_KEYS = ("force_limit", "model", "stiffness", "blocked_force_per_volt",
                       "capacitance", "bandwidth", "voltage_limit")
GROUND = "ground"
#: directions a topology's ``gravity`` key may name (gravity acts along it, topology axes)
GRAVITY_DIRECTIONS = ("-z", "+z", "-y", "+y", "-x", "+x")
TENSOR_KEYS = ("xx", "yy", "zz", "xy", "yz", "zx")
STIFFNESS_KEYS = ("kx", "ky", "kz", "kxy", "kyz", "kzx")
DAMPING_KEYS = ("cx", "cy", "cz", "cxy", "cyz", "czx")
ORTHO_TOL = 1e-9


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
    #: axis index (0, 1, 2) -> (model, second, third) of the frequency-dependent axes:
    #: hysteretic (eta, 0), fractional (c, alpha); the axis's k stays in ``k``, its c is 0
    fdep: dict = field(default_factory=dict)
    #: the inertia-track fluid of a hydraulic axis, or None
    hydraulic: Hydraulic | None = None


@dataclass(frozen=True)
class Hydraulic:
    """A hydraulic mount's inertia track along one axis of its element.

    Fluid coordinates (displacements of the fluid columns [m]): ``track`` and, with a
    decoupler, ``decoupler``.  With the axial deflection d of the element,
    T = 1/2 m_t x_t'^2 (+ 1/2 m_d x_d'^2), V = 1/2 (A_p d - A_t x_t - A_d x_d)^2 / C1
    + 1/2 (A_t x_t + A_d x_d)^2 / C2, dissipation 1/2 R_t x_t'^2 (+ 1/2 R_d x_d'^2).
    """

    axis: int
    track: str
    mass: sp.Expr
    resistance: sp.Expr
    pumping_area: sp.Expr
    track_area: sp.Expr
    upper_compliance: sp.Expr
    lower_compliance: sp.Expr
    decoupler: str | None = None
    decoupler_mass: sp.Expr = sp.S.Zero
    decoupler_resistance: sp.Expr = sp.S.Zero
    decoupler_area: sp.Expr = sp.S.Zero

    @property
    def dofs(self) -> list[str]:
        """The fluid coordinates, track first."""
        return [self.track] + ([self.decoupler] if self.decoupler else [])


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
    quantity: str = "force"
    amplitude: float | None = None
    phase_deg: float = 0.0
    frequency: float | None = None
    force_limit: float | None = None
    #: an actuator's model (:data:`derivation.topology.actuators.ACTUATOR_MODELS`) and its
    #: constants, ``((key, parameter name), ...)``; ``voltage_limit`` of a piezo [V]
    model: str = "ideal"
    constants: tuple = ()
    voltage_limit: float | None = None


@dataclass
class Topology:
    """A topology file read and validated: what :mod:`derivation.model` derives from.

    Expressions are SymPy expressions of the parameter ``symbols`` (and, in ``outputs``, of
    the DOF symbols and point placeholders); ``path`` and ``source_text`` are the file.
    """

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
    #: Placeholder symbol in ``outputs`` -> (function, point or element name) of the output
    #: functions beyond ux/uy/uz (velocities, accelerations, element forces, deflections).
    output_terms: dict = field(default_factory=dict)
    #: ``gravity = "-z"``: the direction gravity acts in topology axes (one of
    #: :data:`GRAVITY_DIRECTIONS`), "" when the file declares none.
    gravity: str = ""

    @property
    def inputs(self) -> list[Load]:
        """Excitations, then actuators: the inputs u in order."""
        return self.excitations + self.actuators


@dataclass(frozen=True)
class ParameterSet:
    """The ``[parameters]`` of a file, as the later sections read them.

    Attributes
    ----------
    kinds : dict
        Parameter name -> kind (one of :data:`KINDS`), in file order.
    defaults : dict
        Parameter name -> SI default, for the parameters that have one.
    symbols : dict
        Parameter name -> real SymPy symbol.
    """

    kinds: dict[str, str]
    defaults: dict[str, float]
    symbols: dict[str, sp.Symbol]
