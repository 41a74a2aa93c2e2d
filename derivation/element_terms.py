"""What an element's axis models add to the derived model (:mod:`derivation.model`).

- A **hydraulic** axis (:class:`~derivation.topology.structure.Hydraulic`): its fluid
  coordinates x_t (and x_d) are DOFs derived by energy like every other one,
  T = 1/2 m_t x_t'^2 (+ 1/2 m_d x_d'^2), V = 1/2 (A_p d - A_t x_t - A_d x_d)^2 / C1
  + 1/2 (A_t x_t + A_d x_d)^2 / C2, dissipation 1/2 R_t x_t'^2 (+ 1/2 R_d x_d'^2), d the
  element's deflection along the axis: rational, so exact in every domain.  The element's
  force on its b side gains the upper chamber's pressure force A_p p1, p1 = dV/d(A_p d).
- A **hysteretic** or **fractional** axis: its k stays in K (c, for a fractional axis, out of
  C); the runtime adds (k*(w) - k) g g^T to the dynamic stiffness at each frequency, g the
  axis's row of R D (its deflection per DOF), and h_o (k*(w) - k) g.x to every output that
  reads the element's force (``FDEP_*`` of the generated module).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import sympy as sp

from .expr import OUTPUT_FUNCTIONS
from .topology.structure import FDEP_CODES


@dataclass
class FrequencyTerms:
    """The frequency-dependent axes of a model.

    Attributes
    ----------
    axes : list of tuple
        (element, axis 0..2, model code FDEP_CODES, k, second, third) per axis: hysteretic
        (eta, 0), fractional (c, alpha).
    g : list of list
        Per axis, its deflection per DOF (n expressions).
    markers : dict
        (element, axis) -> the placeholder of the axis's extra force in the outputs.
    output_rows : list of list
        Per output, its coefficient h_o of each axis's extra force.
    """

    axes: list = field(default_factory=list)
    g: list = field(default_factory=list)
    markers: dict = field(default_factory=dict)
    output_rows: list = field(default_factory=list)


def fluid_terms(topo, rows: dict, index: dict, M, C, K) -> FrequencyTerms:
    """Add the hydraulic axes' fluid to M, C, K (in place); the frequency-dependent axes.

    Parameters
    ----------
    topo : Topology
        The topology read.
    rows : dict
        Element name -> its 3 rows of R D over all DOFs (expressions).
    index : dict
        DOF name -> index in q.
    M, C, K : sympy.Matrix
        Mass, damping and stiffness (mutated).

    Returns
    -------
    FrequencyTerms
    """
    out = FrequencyTerms()
    n = M.shape[0]
    for e in topo.elements:
        for axis, (model, second, third) in sorted(e.fdep.items()):
            out.axes.append((e.name, axis, FDEP_CODES[model], e.k[axis, axis], second, third))
            out.g.append(list(rows[e.name][axis]))
            out.markers[(e.name, axis)] = sp.Dummy(f"{e.name}_fdep{axis}", real=True)
        h = e.hydraulic
        if h is None:
            continue
        g = rows[e.name][h.axis]
        fluid = [(index[h.track], h.mass, h.resistance, h.track_area)]
        if h.decoupler:
            fluid.append((index[h.decoupler], h.decoupler_mass, h.decoupler_resistance,
                          h.decoupler_area))
        v1 = [h.pumping_area * g[j] for j in range(n)]  # the upper chamber's volume change
        v2 = [sp.S.Zero] * n  # the lower chamber's
        for j, mass, resistance, area in fluid:
            M[j, j] += mass
            C[j, j] += resistance
            v1[j] -= area
            v2[j] += area
        for i in range(n):
            for j in range(n):
                extra = v1[i] * v1[j] / h.upper_compliance + v2[i] * v2[j] / h.lower_compliance
                if extra != 0:
                    K[i, j] = sp.expand(K[i, j] + extra)
    return out


def axis_force_extra(fn: str, e, rows: dict, q: list, markers: dict) -> sp.Expr:
    """What an element-force output function ``fn`` of element ``e`` gains from its axis
    models: the placeholder of each frequency-dependent axis's extra force and a hydraulic
    axis's chamber pressure force A_p p1 (0 for other functions).

    Parameters
    ----------
    fn : str
        The output function (``fz``, ``Fx``, ...).
    e : Element
        The element.
    rows : dict
        Element name -> its rows of R D over all DOFs.
    q : list of Symbol
        The DOFs.
    markers : dict
        (element, axis) -> placeholder (FrequencyTerms.markers).

    Returns
    -------
    sympy.Expr
    """
    kind, axis, _ = OUTPUT_FUNCTIONS[fn]
    if kind not in ("force", "force_global") or not (e.fdep or e.hydraulic):
        return sp.S.Zero
    local = [markers.get((e.name, i), sp.S.Zero) for i in range(3)]
    h = e.hydraulic
    if h is not None:
        d = sum((rows[e.name][h.axis][j] * q[j] for j in range(len(q))), sp.S.Zero)
        volume = h.pumping_area * d
        for dof, area in ((h.track, h.track_area), (h.decoupler, h.decoupler_area)):
            if dof:
                volume -= area * q[[s.name for s in q].index(dof)]
        local[h.axis] += h.pumping_area * volume / h.upper_compliance
    if kind == "force":
        return sp.expand(local[axis])
    R = e.R if e.R is not None else sp.eye(3)
    return sp.expand((R.T * sp.Matrix(local))[axis])
