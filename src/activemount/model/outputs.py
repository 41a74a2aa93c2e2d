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

from dataclasses import dataclass

import numpy as np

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
    Z = dynamic_stiffness_grid(model, w)
    x = np.linalg.solve(Z, np.broadcast_to(model.B @ u, (w.size, model.kernels.NDOF))[..., None])
    return out + rate_part(model, w, x[..., 0], u)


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
