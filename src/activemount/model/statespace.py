"""The continuous state space x' = A x + B u, y = C x (+ q^T Q q) of a model (Eq. 33-36)."""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from .. import validation
from .outputs import state_maps


@dataclass
class StateSpace:
    """Continuous state space x' = A x + B u, y = C x + D u with x = [q, q_dot].

    Public as ``activemount.state_space(model)`` (and ``activemount.StateSpace``); for
    python-control or ``scipy.signal`` objects see :meth:`activemount.Model.to_statespace`.

    ``C`` holds the linear part of every output in ``outputs``.  The quadratic outputs (the
    horizontal trends, Eq. 15 and 17; ``quadratic[j]`` True) are not linear in the state:
    their full value is ``C[j] x + q^T Q[j] q`` with ``q = x[:NDOF]``, and their C row alone
    can be all zero (P5_horiz).  Inputs are the topology's excitations and actuators in order.

    Attributes
    ----------
    A : ndarray (2 NDOF, 2 NDOF)
        State matrix ``[[0, I], [-M^-1 K, -M^-1 C]]``.
    B : ndarray (2 NDOF, NINPUT)
        Input matrix ``[[0], [M^-1 B_f]]``, one column per input force [N].
    C : ndarray (NOUT, 2 NDOF)
        Output matrix ``[L, 0]`` for displacement outputs [m]; for an output with a
        velocity, acceleration or input part (a force, :mod:`activemount.model.outputs`)
        ``[L - La M^-1 K, Lv - La M^-1 C]``.
    D : ndarray (NOUT, NINPUT)
        Feedthrough: zero for displacement outputs, ``Du + La M^-1 B`` for the others (an
        actuator's own force in its element's force output, an acceleration).
    Q : ndarray (NOUT, NDOF, NDOF)
        Quadratic part of every output (symmetric; zero for the linear ones).
    inputs, outputs, states : tuple of str
        Names of the inputs, outputs (positions) and states (the DOFs, then ``DOF_dot``).
    quadratic : tuple of bool
        Per output: quadratic in the motion (its value adds ``q^T Q[j] q``).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    Q: np.ndarray
    inputs: tuple
    outputs: tuple
    states: tuple
    #: per output: quadratic in the motion (its value adds q^T Q[j] q)
    quadratic: tuple = ()

    @property
    def quadratic_outputs(self) -> tuple:
        """Names of the outputs whose C row is only their linear part."""
        return tuple(n for n, q in zip(self.outputs, self.quadratic, strict=True) if q)


#: What :func:`state_space` does with the quadratic outputs.
QUADRATIC_MODES = ("linear", "drop")


def state_space(model, quadratic: str | None = None) -> StateSpace:
    """A, B, C, D of Eq. 35-36 (and Q) from the topology's generated ``state_space`` kernel.

    Parameters
    ----------
    model : Model
    quadratic : {None, "linear", "drop"}
        The quadratic outputs (P3, P5_horiz: ``y_j = C_j x + q^T Q_j q``) are not linear.
        ``"linear"``: keep them, C holding their linear part (add ``q^T Q_j q`` for the
        value; the time simulation does); ``"drop"``: only the linear outputs (C, D, Q and
        ``outputs`` without them); None (default): as ``"linear"`` with a ``UserWarning``
        naming them, so a zero C row is never taken silently for the output.

    Returns
    -------
    StateSpace

    Raises
    ------
    ActivemountError
        An unknown ``quadratic``, or a topology with hysteretic or fractional element axes
        (frequency-dependent: no finite state space).
    """
    if quadratic is not None:
        validation.choice(quadratic, "quadratic", QUADRATIC_MODES)
    k = model.kernels
    if getattr(k, "NFDEP", 0):
        axes = ", ".join(f"{a} ({'hysteretic' if m == 1 else 'fractional'})"
                         for a, m in zip(k.FDEP_AXES, k.FDEP_MODEL, strict=True))
        raise validation.fail("topology", f"{model.topology} has frequency-dependent element "
                                          f"axes {axes}, which have no state-space model; "
                                          f"use the frequency-domain commands, or make "
                                          f"those axes kelvin-voigt or hydraulic")
    ns = 2 * k.NDOF
    A = np.empty((ns, ns))
    B = np.empty((ns, k.NINPUT))
    C = np.empty((k.NOUTPUT, ns))
    k.state_space(model.params.array(), A, B, C)
    D = np.zeros((k.NOUTPUT, k.NINPUT))
    if model.rate_maps.rows:
        rows, Cq, Cv, Dr = state_maps(model)
        rows = list(rows)
        C[rows] = np.hstack([Cq, Cv])[rows]
        D[rows] = Dr[rows]
    states = tuple(model.dofs) + tuple(f"{d}_dot" for d in model.dofs)
    quad = tuple(bool(q) for q in k.OUTPUT_IS_QUADRATIC)
    ss = StateSpace(A, B, C, D, model.Q, model.inputs, model.outputs, states, quad)
    if quadratic == "drop":
        keep = [j for j, q in enumerate(quad) if not q]
        return StateSpace(A, B, C[keep], D[keep], ss.Q[keep], model.inputs,
                          tuple(model.outputs[j] for j in keep), states, (False,) * len(keep))
    if quadratic is None and any(quad):
        names = ss.quadratic_outputs
        one = len(names) == 1
        warnings.warn(f"quadratic: {', '.join(names)} {'is' if one else 'are'} quadratic in "
                      f"the motion (y = C x + q^T Q q): {'its' if one else 'their'} C row is "
                      f"the linear part only; pass `quadratic` 'linear' (and add q^T Q q) or "
                      f"'drop'", UserWarning, stacklevel=2)
    return ss
