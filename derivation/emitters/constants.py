"""The module constants of a generated module: identity, parameters, names and labels,
sizes and the layout of the coefficient vector.
"""

from __future__ import annotations

import math

from .. import lanes
from ..model import CLOSED_FORM_MAX_DOF, SymbolicModel
from ..spec import Constant, Section, comment_text, tuple_code
from ..topology import TopologyError
from ..topology.structure import INPUT_UNITS
from .layout import BLOCK_ORDER, Layout


def constant_sections(model: SymbolicModel, layout: Layout, columns, nnz: int
                      ) -> tuple[Section, ...]:
    """The constants of the module: identity, parameters, names and labels, sizes and the
    offsets of the blocks of c.

    Parameters
    ----------
    model : SymbolicModel
        The derived model.
    layout : Layout
        The layout of c.
    columns : list of int
        FORCE_COLUMNS.
    nnz : int
        Non-zero entries of dc/dp.

    Returns
    -------
    tuple of Section

    Raises
    ------
    TopologyError
        A zeroing case whose target output is quadratic in the motion.
    """
    topo = model.topology
    names = list(topo.parameters)
    defaults = getattr(topo, "defaults", {}) or {}
    default_values = tuple(float(defaults[p]) if p in defaults else math.nan for p in names)
    n_in = model.B.shape[1]
    off = layout.off
    quadratic = tuple(any(x != 0 for x in Q) for Q in model.Q)
    for number, (target, _, _) in enumerate(topo.cases, 1):
        if quadratic[model.output_names.index(target)]:
            raise TopologyError(f"{topo.path.name}: cases[{number - 1}].target: {target} is "
                                f"quadratic in the motion, so no force at the fundamental "
                                f"zeroes it; choose a linear output")

    def lit(v) -> str:
        if isinstance(v, tuple):
            return tuple_code(["nan" if isinstance(x, float) and math.isnan(x) else repr(x)
                           for x in v], indent=4) if v else "()"
        return repr(v)

    def const(name, value, comment=""):
        return Constant(name, lit(value), comment_text(comment))

    return (
        Section("identity", (const("TOPOLOGY", topo.name), const("DESCRIPTION", topo.description),
                             const("DERIVATION_HASH", ""))),
        Section("parameters p, in this order (SI); defaults from the topology file, nan where "
                "it gives none", (
                    const("PARAM_NAMES", tuple(names)),
                    const("PARAM_KINDS", tuple(topo.parameters.values())),
                    const("PARAM_DEFAULTS", default_values))),
        Section("coordinates, inputs u (excitations, then actuators) and named outputs y", (
            const("DOF_NAMES", tuple(topo.dofs)),
            const("INPUT_NAMES", tuple(ld.name for ld in topo.inputs)),
            const("INPUT_KINDS", tuple(["excitation"] * len(topo.excitations)
                                       + ["actuator"] * len(topo.actuators))),
            const("INPUT_QUANTITIES", tuple(ld.quantity for ld in topo.inputs),
                  "force [N] or moment [N*m] (a torque, a generalised force on a rotation)"),
            const("INPUT_UNITS", tuple(INPUT_UNITS[ld.quantity] for ld in topo.inputs)),
            const("INPUT_AMPLITUDES", tuple(_declared(ld.amplitude) for ld in topo.inputs),
                  "declared amplitude of an excitation (SI, its INPUT_UNITS), nan where none"),
            const("INPUT_PHASES_DEG", tuple(float(ld.phase_deg) for ld in topo.inputs),
                  "declared phase of an excitation [deg]"),
            const("INPUT_FREQUENCIES_HZ", tuple(_declared(ld.frequency) for ld in topo.inputs),
                  "declared frequency of an excitation [Hz], nan where none"),
            const("INPUT_LIMITS", tuple(_declared(ld.voltage_limit if ld.model == "piezo"
                                                  else ld.force_limit) for ld in topo.inputs),
                  "an actuator's limit on its command (force_limit, a piezo's voltage_limit; "
                  "SI, its INPUT_UNITS), nan where none"),
            const("INPUT_MODELS", tuple(ld.model for ld in topo.inputs),
                  "actuator model of every input (ideal; piezo: the input is its command "
                  "voltage)"),
            const("OUTPUT_NAMES", tuple(model.output_names)),
            const("OUTPUT_IS_QUADRATIC", quadratic),
            const("OUTPUT_LABELS", tuple(topo.labels.get(o, o) for o in model.output_names),
                  "display label of every output ([labels], else its name)"),
            const("INPUT_LABELS", tuple(topo.labels.get(ld.name, ld.name) for ld in topo.inputs),
                  "display label of every input ([labels], else its name)"),
            const("CASES", tuple(topo.cases),
                  "[[cases]]: (target, actuator or '' for the run's, label), case 1..N"),
            const("TRANSMISSIBILITY_PAIRS", tuple(topo.transmissibility),
                  "[[transmissibility]]: (source, receiver) outputs"),
            const("GRAVITY_DIRECTION", topo.gravity,
                  "gravity = ...: the direction gravity acts in topology axes ('' undeclared)"),
            const("MOUNT_NAMES", tuple(model.mount_names) if model.mount_names
                  else tuple(topo.dofs)),
            const("DOF_BODY", tuple(model.dof_body), "body of every DOF"),
            const("DOF_AXIS", tuple(model.dof_axis), "axis of every DOF (rotations about x, y, z)"),
            const("FORCE_COLUMNS", tuple(columns),
                  "CG equations (columns of the compliance matrix) that some input loads"),
            const("HAS_CLOSED_FORM", model.closed_form_feasible,
                  f"closed forms rendered (NDOF <= {CLOSED_FORM_MAX_DOF}, no frequency-"
                  f"dependent element); else the runtime eliminates numerically"),
            const("FDEP_MODEL", tuple(a[2] for a in model.fdep.axes),
                  "frequency-dependent axes (rows of F): 1 hysteretic, 2 fractional"),
            const("FDEP_AXES", tuple(f"{a[0]}.{'xyz'[a[1]]}" for a in model.fdep.axes),
                  "element.axis of every frequency-dependent axis"),
            const("HYDRAULIC_AXES", tuple((f"{e.name}.{'xyz'[e.hydraulic.axis]}",
                                           tuple(e.hydraulic.dofs))
                                          for e in topo.elements if e.hydraulic is not None),
                  "(element.axis, fluid DOFs) of every hydraulic axis (rows of Y)"))),
        Section("sizes", (
            const("NPARAM", len(names)), const("NDOF", model.n), const("NINPUT", n_in),
            const("NOUTPUT", len(model.output_names)), const("NCOLUMN", len(columns)),
            const("NSTATE", 2 * model.n, "x = [q, q_dot]"),
            const("NFDEP", len(model.fdep.axes), "frequency-dependent axes (F, H)"),
            const("SENSITIVITY_NNZ", nnz, "non-zero entries of dc/dp (coefficient_jacobian)"))),
        Section("layout of the coefficient vector c (dense row-major blocks)", (
            *(const(f"OFF_{key.upper()}", off[key], "Q[o] is (NDOF, NDOF)" if key == "Q" else
                    "last: no other offset depends on NINPUT" if key == "B" else "")
              for key in BLOCK_ORDER), const("NCOEF", off["end"]))),
    )


def _declared(value) -> float:
    """A declared default as a float, nan where the file gives none."""
    return math.nan if value is None else float(value)


def sweep_block_section(model: SymbolicModel) -> Section:
    """The constants of the frequency sweep's block array (derivation/lanes.py).

    Parameters
    ----------
    model : SymbolicModel
        The derived model.

    Returns
    -------
    Section
    """
    return Section(
        "frequency sweep: the block array of sweep_solve_lane / output_phasors_lane, "
        "blk[r WBLOCK + t] is row r of lane t", (
            Constant("WBLOCK", repr(lanes.WBLOCK), "lanes (frequencies) per block"),
            Constant("BLOCK_HEAD", repr(lanes.BLOCK_HEAD),
                     "rows before the outputs': 0 the frequencies, 1 the growth"),
            Constant("BLOCK_STRIDE", repr(lanes.BLOCK_STRIDE),
                     "rows per output o from row BLOCK_HEAD + BLOCK_STRIDE o: Re y1, "
                     "Im y1, y0, Re y2, Im y2"),
            Constant("NBLOCK", repr((lanes.BLOCK_HEAD + lanes.BLOCK_STRIDE
                                     * len(model.output_names)) * lanes.WBLOCK),
                     "length of the block array")))
