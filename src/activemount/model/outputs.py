"""Output kinds, units and the parts of the output map beyond the displacements.

Every named output is ``y = L q + Lv q_dot + La q_ddot + Du u (+ q^T Q q)`` (the generated
module's ``coefficients`` gives L and Q, its ``output_rates`` Lv, La and Du).  Displacement
outputs have Lv = La = Du = 0: the kernels that read L and Q alone are exact for them, and
their numbers are what they were.  For the others (velocities, accelerations, element forces
with damping or an actuator) this module gives the frequency-domain part
``(i w Lv - w^2 La) x + Du u`` and the time-domain maps from the state: with
``q_ddot = M^-1 (B u - C q_dot - K q)`` (the equations of motion, exact at every sample),
``y = (L - La M^-1 K) q + (Lv - La M^-1 C) q_dot + (Du + La M^-1 B) u``.
"""

from __future__ import annotations

import cmath
import types
from dataclasses import dataclass

import numpy as np

from ..errors import ActivemountError
from .elements import dynamic_stiffness_grid, output_extra, output_extra_rows

#: dB reference of every output kind: (value in the kind's SI unit, how a label states it).
#: Displacement and deflection re 1 m, velocity re 1 nm/s and acceleration re 1 um/s^2
#: (ISO 1683), force re 1 N.
DB_REFERENCES = {"displacement": (1.0, "1 m"), "deflection": (1.0, "1 m"),
                 "velocity": (1e-9, "1 nm/s"), "acceleration": (1e-6, "1 um/s^2"),
                 "force": (1.0, "1 N")}
#: SI unit of every output kind
KIND_UNITS = {"displacement": "m", "deflection": "m", "velocity": "m/s",
              "acceleration": "m/s^2", "force": "N"}


@dataclass(frozen=True)
class RateMaps:
    """Lv, La (NOUTPUT, NDOF) and Du (NOUTPUT, NINPUT) of a model's outputs.

    Attributes
    ----------
    Lv, La, Du : ndarray
        Velocity, acceleration and input (feedthrough) parts.
    rows : tuple of int
        The outputs with a non-zero part (the others are displacement-only).
    """

    Lv: np.ndarray
    La: np.ndarray
    Du: np.ndarray
    rows: tuple


def output_kinds(kernels) -> tuple:
    """Kind of every output of a kernel set (``displacement`` for modules without kinds).

    Parameters
    ----------
    kernels : KernelSet
        A topology's kernels.

    Returns
    -------
    tuple of str
    """
    return tuple(getattr(kernels, "OUTPUT_KINDS", None)
                 or ("displacement",) * kernels.NOUTPUT)


def output_units(kernels) -> tuple:
    """SI unit of every output of a kernel set (``m`` for modules without kinds).

    Parameters
    ----------
    kernels : KernelSet
        A topology's kernels.

    Returns
    -------
    tuple of str
    """
    return tuple(KIND_UNITS[k] for k in output_kinds(kernels))


#: the output kinds that can have a velocity, acceleration or input part
RATE_KINDS = ("velocity", "acceleration", "force")


def rate_rows(kernels) -> tuple:
    """The outputs whose kind can carry a rate part (velocities, accelerations, forces), at
    any parameters: by kind, not by the values of Lv, La, Du at one parameter vector (a
    force's damping part is zero where its damping is).

    Parameters
    ----------
    kernels : KernelSet
        The kernel set whose ``OUTPUT_KINDS`` are read.

    Returns
    -------
    tuple of int
        Output indices, ascending.
    """
    return tuple(j for j, kind in enumerate(output_kinds(kernels)) if kind in RATE_KINDS)


def db_reference(kind: str) -> tuple:
    """(reference value, label) of the dB scale of an output kind.

    Parameters
    ----------
    kind : str
        An output kind (a key of :data:`DB_REFERENCES`).

    Returns
    -------
    tuple of (float, str)
    """
    return DB_REFERENCES[kind]


def rate_maps(kernels, p: np.ndarray) -> RateMaps:
    """Lv, La, Du of a kernel set at the parameter vector ``p`` (zeros without rate outputs).

    Parameters
    ----------
    kernels : KernelSet
        A topology's kernels.
    p : ndarray (NPARAM,)
        Parameters, SI.

    Returns
    -------
    RateMaps
    """
    n, n_out, n_in = kernels.NDOF, kernels.NOUTPUT, kernels.NINPUT
    fill = getattr(kernels.module, "output_rates", None)
    if fill is None or not getattr(kernels, "HAS_RATE_OUTPUTS", False):
        z = np.zeros((n_out, n))
        rows = tuple(int(o) for o in np.flatnonzero(output_extra_rows(kernels, p)))
        return RateMaps(z, z.copy(), np.zeros((n_out, n_in)), rows)
    r = np.empty(2 * n_out * n + n_out * n_in)
    fill(np.ascontiguousarray(p, dtype=float), r)
    Lv = r[:n_out * n].reshape(n_out, n).copy()
    La = r[n_out * n:2 * n_out * n].reshape(n_out, n).copy()
    Du = r[2 * n_out * n:].reshape(n_out, n_in).copy()
    extra = output_extra_rows(kernels, p)
    rows = tuple(int(o) for o in np.flatnonzero(np.abs(Lv).sum(1) + np.abs(La).sum(1)
                                                 + np.abs(Du).sum(1) + extra))
    return RateMaps(Lv, La, Du, rows)


def frequency_part(model, omega: np.ndarray, u: np.ndarray) -> np.ndarray:
    """``(i w Lv - w^2 La) x(w) + Du u`` of every output, (NW, NOUTPUT) complex.

    x(w) = kappa(w)^-1 B u is solved with numpy (partial pivoting), one solve a frequency.

    Parameters
    ----------
    model : Model
        The model.
    omega : ndarray (NW,)
        Angular frequencies [rad/s].
    u : ndarray (NINPUT,) complex
        Input amplitudes.

    Returns
    -------
    ndarray (NW, NOUTPUT) complex
    """
    maps = model.rate_maps
    out = np.zeros((omega.size, model.kernels.NOUTPUT), dtype=np.complex128)
    if not maps.rows:
        return out
    w = np.asarray(omega, dtype=float)
    return out + rate_part(model, w, dof_phasors(model, w, u), u)


def dof_phasors(model, omega: np.ndarray, u: np.ndarray) -> np.ndarray:
    """x(w) = kappa(w)^-1 B u, (NW, NDOF) complex: one numpy solve (partial pivoting) a
    frequency.

    Parameters
    ----------
    model : Model
        The model.
    omega : ndarray (NW,)
        Angular frequencies [rad/s].
    u : ndarray (NINPUT,) complex
        Input amplitudes.

    Returns
    -------
    ndarray (NW, NDOF) complex
    """
    w = np.asarray(omega, dtype=float)
    Z = dynamic_stiffness_grid(model, w)  # K - w^2 M + i w C + the frequency-dependent axes
    b = np.broadcast_to(model.B @ u, (w.size, model.kernels.NDOF))[..., None]
    return np.linalg.solve(Z, b)[..., 0]


def frequency_outputs(model, omega: np.ndarray, u: np.ndarray) -> tuple:
    """Every output's fundamental y1 (its rate part included), mean y0 and 2nd harmonic y2
    from one solve a frequency (:func:`dof_phasors`): ``y1 = L x + (i w Lv - w^2 La) x +
    Du u``, ``y0 = Re(x^H Q x) / 2``, ``y2 = x^T Q x / 2`` (Q symmetric).

    Parameters
    ----------
    model : Model
        The model.
    omega : ndarray (NW,)
        Angular frequencies [rad/s].
    u : ndarray (NINPUT,) complex
        Input amplitudes.

    Returns
    -------
    y1, y0, y2 : ndarray (NW, NOUTPUT)
        Complex, float, complex.
    """
    w = np.asarray(omega, dtype=float)
    x = dof_phasors(model, w, u)
    y1 = x @ model.L.T + rate_part(model, w, x, u)
    n_out = model.kernels.NOUTPUT
    y0 = np.zeros((w.size, n_out))
    y2 = np.zeros((w.size, n_out), dtype=np.complex128)
    quadratic = np.flatnonzero(model.kernels.OUTPUT_IS_QUADRATIC)
    if quadratic.size:
        Q = model.Q[quadratic]
        y0[:, quadratic] = 0.5 * np.einsum("oij,wi,wj->wo", Q, x.conj(), x).real
        y2[:, quadratic] = 0.5 * np.einsum("oij,wi,wj->wo", Q, x, x)
    return y1, y0, y2


def rate_part(model, omega, x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """``(i w Lv - w^2 La) x + Du u``: the part of every output that the displacement map L
    does not give (velocities, accelerations, damping and actuator forces), from DOF phasors.

    Parameters
    ----------
    model : Model
        The model.
    omega : float or ndarray (NW,)
        Angular frequency [rad/s] of ``x``.
    x : ndarray (NDOF,) or (NW, NDOF) complex
        DOF phasors at ``omega``.
    u : ndarray (NINPUT,) complex
        Input amplitudes.

    Returns
    -------
    ndarray (NOUTPUT,) or (NW, NOUTPUT) complex
    """
    maps = model.rate_maps
    w = np.asarray(omega, dtype=float)[..., None]
    out = 1j * w * (x @ maps.Lv.T) - w**2 * (x @ maps.La.T) + maps.Du @ u
    if getattr(model.kernels, "NFDEP", 0):  # frequency-dependent axes' extra forces
        out = out + output_extra(model, np.atleast_1d(omega), x).reshape(out.shape)
    return out


def state_maps(model) -> tuple:
    """Time-domain output maps from the state and the input, for the rate outputs.

    Parameters
    ----------
    model : Model
        The model.

    Returns
    -------
    rows : tuple of int
        The outputs with a velocity, acceleration or input part.
    Cq, Cv : ndarray (NOUTPUT, NDOF)
        Their maps from q and q_dot: ``L - La M^-1 K`` and ``Lv - La M^-1 C`` (all outputs).
    D : ndarray (NOUTPUT, NINPUT)
        Their map from the inputs: ``Du + La M^-1 B``.
    """
    maps = model.rate_maps
    Minv = np.linalg.inv(model.M)
    Cq = model.L - maps.La @ Minv @ model.K
    Cv = maps.Lv - maps.La @ Minv @ model.C
    D = maps.Du + maps.La @ Minv @ model.B
    return maps.rows, Cq, Cv, D


#: complex-step size of the rate maps' derivatives (d f/dp = Im f(p + i h) / h, exact to
#: round-off for the polynomial and analytic lines of the generated output_rates: no
#: difference is taken, so h can be tiny)
COMPLEX_STEP = 1e-30
#: the math functions a generated module may call, as their complex versions
_COMPLEX_MATH = {n: getattr(cmath, n) for n in ("sqrt", "sin", "cos", "tan", "exp")}


def rate_maps_derivative(kernels, p: np.ndarray, index) -> tuple:
    """dLv/dp, dLa/dp, dDu/dp of the outputs' rate parts for the parameters ``index``.

    The generated ``output_rates`` (the Python source of its Numba kernel, with the math
    functions replaced by their complex versions) evaluated at ``p + i h e_v``, the complex
    step: ``Im(r) / h`` is the derivative to round-off.

    Parameters
    ----------
    kernels : KernelSet
        The kernel set whose ``output_rates`` is differentiated.
    p : ndarray (NPARAM,)
        The SI parameter vector it is differentiated at.
    index : sequence of int
        Rows of ``PARAM_NAMES`` to differentiate with respect to.

    Returns
    -------
    dLv, dLa : ndarray (NVAR, NOUTPUT, NDOF)
    dDu : ndarray (NVAR, NOUTPUT, NINPUT)

    Raises
    ------
    ActivemountError
        A rate map that calls a function without a complex version (atan2).
    """
    n, no, ni = kernels.NDOF, kernels.NOUTPUT, kernels.NINPUT
    index = np.asarray(index, np.int64)
    d = np.zeros((index.size, 2 * no * n + no * ni))
    fill = getattr(kernels.module, "output_rates", None)
    if fill is None or not getattr(kernels, "HAS_RATE_OUTPUTS", False):
        return (d[:, :no * n].reshape(-1, no, n), d[:, :no * n].reshape(-1, no, n).copy(),
                d[:, 2 * no * n:].reshape(-1, no, ni))
    fn = getattr(fill, "py_func", fill)
    fn = types.FunctionType(fn.__code__, {**fn.__globals__, **_COMPLEX_MATH})
    for v, i in enumerate(index):
        pc = np.asarray(p, float).astype(complex)
        pc[i] += 1j * COMPLEX_STEP
        r = np.zeros(d.shape[1], complex)
        try:
            fn(pc, r)
        except TypeError as exc:
            raise ActivemountError(f"vary: the rate parts of {kernels.TOPOLOGY}'s outputs call "
                                   f"a function without a complex derivative ({exc}); vary "
                                   f"other parameters") from None
        d[v] = r.imag / COMPLEX_STEP
    return (d[:, :no * n].reshape(-1, no, n), d[:, no * n:2 * no * n].reshape(-1, no, n),
            d[:, 2 * no * n:].reshape(-1, no, ni))


def rate_part_jacobian(kernels, p: np.ndarray, index, omega, channels) -> tuple:
    """The rate parts ``(i w Lv - w^2 La) x + Du e`` of channels (output, unit input) over
    ``omega`` and their derivatives with respect to the parameters ``index``.

    ``x = Z^-1 B e`` and ``dx/dp = Z^-1 (dB/dp e - dZ/dp x)`` with ``Z = K - w^2 M + i w C``
    (numpy, one LU a frequency); the maps' derivatives from :func:`rate_maps_derivative`.

    Parameters
    ----------
    kernels, p, index
        The kernel set, its SI parameters and the rows differentiated, as
        :func:`rate_maps_derivative` takes them.
    omega : ndarray (NW,)
        Angular frequencies [rad/s].
    channels : (ndarray, ndarray) of int
        The output row and the input row of every channel.

    Returns
    -------
    R : ndarray (NW, NCH) complex
    dR : ndarray (NW, NCH, NVAR) complex
    """
    k = kernels
    n, ni = k.NDOF, k.NINPUT
    rows, ins = (np.asarray(a, np.int64) for a in channels)
    index = np.asarray(index, np.int64)
    c, dc = k.coefficient_vector(p), k.jacobian_matrix(p)[index]
    maps = rate_maps(k, p)
    dLv, dLa, dDu = rate_maps_derivative(k, p, index)

    def block(arr, off, cols=n):
        return arr[..., off:off + n * cols].reshape(*arr.shape[:-1], n, cols)

    M, C, K, B = (block(c, k.OFF_M), block(c, k.OFF_C), block(c, k.OFF_K),
                  block(c, k.OFF_B, ni))
    dM, dC, dK, dB = (block(dc, k.OFF_M), block(dc, k.OFF_C), block(dc, k.OFF_K),
                      block(dc, k.OFF_B, ni))
    Lv, La, du = maps.Lv[rows], maps.La[rows], maps.Du[rows, ins]
    ddu = dDu[:, rows, ins].T  # (NCH, NVAR)
    R = np.empty((len(omega), rows.size), complex)
    dR = np.empty((len(omega), rows.size, index.size), complex)
    for i, w in enumerate(np.asarray(omega, float)):
        Z = K - w**2 * M + 1j * w * C
        dZ = dK - w**2 * dM + 1j * w * dC
        X = np.linalg.solve(Z, B)  # (NDOF, NINPUT): every input's unit response
        dX = np.linalg.solve(Z, dB - dZ @ X)  # (NVAR, NDOF, NINPUT)
        x, dx = X[:, ins], dX[:, :, ins]  # per channel (NDOF, NCH), (NVAR, NDOF, NCH)
        G = 1j * w * Lv - w**2 * La  # (NCH, NDOF)
        dG = 1j * w * dLv[:, rows] - w**2 * dLa[:, rows]  # (NVAR, NCH, NDOF)
        R[i] = np.einsum("cd,dc->c", G, x) + du
        dR[i] = (np.einsum("cd,vdc->cv", G, dx) + np.einsum("vcd,dc->cv", dG, x) + ddu)
    return R, dR
