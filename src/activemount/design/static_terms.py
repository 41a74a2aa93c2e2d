"""The static term of a design: deflections and forces under gravity and constant drives.

``static:NAME[+NAME...][:gravity[=DIR]][:INPUT=VALUE...]`` — the static value of each named
output (a displacement, deflection or force output; not a velocity or acceleration) or DOF
(a body's static translation [m] or rotation [rad], e.g. the engine's roll under a torque)
under the bodies' weight (``gravity``: along the topology file's declared ``gravity``
direction, else -z; ``gravity=+y`` overrides) and constant inputs (``T_eng=150``, SI: N or
N m).  As a constraint each value is compared with the bound (give two constraints for a
band, ``...>=-0.004`` and ``...<=0.004``); as an objective the RMS of the values is
minimised.

Exact derivatives from the derived dK/dp, dM/dp, dB/dp, dL/dp, dQ/dp
(``coefficient_jacobian``)::

    K x = f,  f = g * m (translational DOFs) + B u
    dx/dp = K^-1 (df/dp - dK/dp x)
    dy/dp = dL/dp x + L dx/dp + x^T dQ/dp x + 2 x^T Q dx/dp

(an output with an input part ``Du u`` for a driven input, the force of an actuator on its
own element, is refused: that part's derivative through the element's axes is not derived).
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import ActivemountError
from ..model.loads import constant_inputs
from ..model.static import (
    GRAVITY_DIRECTIONS,
    STANDARD_GRAVITY,
    StaticLoads,
    gravity_direction,
    static_analysis,
)
from ..validation import snippet, suggest
from .terms import Term

_TRANSLATIONS = {"x": 0, "y": 1, "z": 2}
_RATE_KINDS = ("velocity", "acceleration")


class StaticValue(Term):
    """``static:NAME[+NAME...][:gravity[=DIR]][:INPUT=VALUE...]``: static deflections and
    forces (module docstring)."""

    name = "static"
    modal = False
    usage = "static:NAME[+NAME...][:gravity[=DIR]][:INPUT=VALUE...]"

    def objective_value(self, values, jac):
        """RMS of the values and its gradient."""
        rms = math.sqrt(float(np.mean(values**2)))
        if rms == 0:
            return 0.0, np.zeros(jac.shape[1])
        return rms, (values @ jac) / (values.size * rms)

    def __init__(self, model, args, spec, role="objective"):
        super().__init__(model, args, spec, role)
        if not args or not args[0].strip():
            raise ActivemountError(f"{self.role}: {snippet(spec)}: expected {self.usage}")
        k = model.kernels
        self.nout, self.n, self.nin = k.NOUTPUT, k.NDOF, k.NINPUT
        self.offs = (k.OFF_K, k.OFF_L, k.OFF_Q, k.OFF_B, k.OFF_M)
        self.direction, self.u, self.g_dof = None, np.zeros(k.NINPUT), np.zeros(k.NDOF)
        for a in args[1:]:
            self._option(model, a.strip())
        kinds = model.output_kinds
        self.rows = []  # ("dof", i) or ("out", j)
        names = []
        for nm in args[0].split("+"):
            nm = nm.strip()
            names.append(nm)
            if nm in k.DOF_NAMES:
                self.rows.append(("dof", k.DOF_NAMES.index(nm)))
                continue
            if nm not in k.OUTPUT_NAMES:
                choices = tuple(k.OUTPUT_NAMES) + tuple(k.DOF_NAMES)
                raise ActivemountError(f"{self.role}: {snippet(spec)}: unknown output or DOF "
                                       f"{snippet(nm)}{suggest(nm, choices)}")
            j = k.OUTPUT_NAMES.index(nm)
            if kinds[j] in _RATE_KINDS:
                raise ActivemountError(f"{self.role}: {snippet(spec)}: {nm} is a {kinds[j]} "
                                       f"output, zero at rest; choose a displacement, "
                                       f"deflection or force output")
            if np.any(model.rate_maps.Du[j] * self.u != 0):
                raise ActivemountError(f"{self.role}: {snippet(spec)}: {nm} includes the force "
                                       f"of a driven input on its element; drive another input "
                                       f"or choose another output")
            self.rows.append(("out", j))
        if self.direction is None and not np.any(self.u):
            raise ActivemountError(f"{self.role}: {snippet(spec)}: nothing loads the system; "
                                   f"add :gravity or a drive INPUT=VALUE")
        self.names = names
        units = dict.fromkeys(("rad" if model.kernels.DOF_AXIS[i] not in _TRANSLATIONS else "m")
                              if kind == "dof" else model.output_units[i]
                              for kind, i in self.rows)
        self.unit = ", ".join(units)  # one unit, or each in order (values of several kinds)

    def _option(self, model, text: str) -> None:
        k = model.kernels
        head, sep, value = text.partition("=")
        if head == "gravity":
            if sep and value.strip() not in GRAVITY_DIRECTIONS:
                raise ActivemountError(f"{self.role}: {snippet(self.spec)}: gravity={value} "
                                       f"must be one of {', '.join(GRAVITY_DIRECTIONS)}")
            self.direction = gravity_direction(model, value.strip() if sep else None)[0]
            g = np.asarray(GRAVITY_DIRECTIONS[self.direction]) * STANDARD_GRAVITY
            self.g_dof = np.array([g[_TRANSLATIONS[a]] if a in _TRANSLATIONS else 0.0
                                   for a in k.DOF_AXIS])
            return
        if not sep:
            raise ActivemountError(f"{self.role}: {snippet(self.spec)}: {snippet(text)} is "
                                   f"neither gravity nor INPUT=VALUE; expected {self.usage}")
        try:
            values = constant_inputs(model, [text])  # the one loads parser, static rules
        except ActivemountError as exc:
            raise ActivemountError(f"{self.role}: {snippet(self.spec)}: {exc}") from None
        for name, number in values.items():
            self.u[k.INPUT_NAMES.index(name)] = number

    def _blocks(self, c):
        """K, L, Q, B and the gravity mass diagonal from a coefficient vector (or rows)."""
        n, no, ni = self.n, self.nout, self.nin
        oK, oL, oQ, oB, oM = self.offs
        lead = c.shape[:-1]
        return (c[..., oK:oK + n * n].reshape(*lead, n, n),
                c[..., oL:oL + no * n].reshape(*lead, no, n),
                c[..., oQ:oQ + no * n * n].reshape(*lead, no, n, n),
                c[..., oB:oB + n * ni].reshape(*lead, n, ni),
                c[..., oM:oM + n * n].reshape(*lead, n, n))

    def _load(self, M, B):
        """B u plus the weight m g of every translational DOF (linear in M and B, so also
        the load's derivative from dM/dp, dB/dp)."""
        return B @ self.u + np.diagonal(M, axis1=-2, axis2=-1) * self.g_dof

    def evaluate(self, point):
        K, L, Q, B, M = self._blocks(point.c)
        dK, dL, dQ, dB, dM = self._blocks(point.dc[point.index])
        f, df = self._load(M, B), self._load(dM, dB)
        try:
            x = np.linalg.solve(K, f)
            dx = np.linalg.solve(K, (df - dK @ x).T).T  # (NVAR, NDOF)
        except np.linalg.LinAlgError:
            raise ActivemountError(f"{self.role}: {snippet(self.spec)}: the stiffness matrix "
                                   f"is singular at these parameters; narrow `bounds`") from None
        vals, jac = [], []
        for kind, i in self.rows:
            if kind == "dof":
                vals.append(x[i])
                jac.append(dx[:, i])
                continue
            Qi = Q[i]
            vals.append(L[i] @ x + x @ Qi @ x)
            jac.append(dL[:, i] @ x + dx @ L[i] + np.einsum("a,vab,b->v", x, dQ[:, i], x)
                       + dx @ ((Qi + Qi.T) @ x))
        return np.array(vals, float), np.array(jac, float)

    def recheck(self, model) -> np.ndarray:
        """The values from :func:`activemount.model.static.static_analysis` of ``model`` (its
        own solve and output maps), for the result's re-check.

        Parameters
        ----------
        model : Model
            The model at the returned parameters.

        Returns
        -------
        ndarray
        """
        k = model.kernels
        drives = {n: float(v) for n, v in zip(k.INPUT_NAMES, self.u, strict=True) if v}
        st = static_analysis(model, StaticLoads(gravity=self.direction is not None,
                                                direction=self.direction, drives=drives))
        return np.array([st.displacement[i] if kind == "dof"
                         else st.outputs[k.OUTPUT_NAMES[i]][0] for kind, i in self.rows])

    def labels(self, point):
        return [f"static:{n}" for n in self.names]
