"""Frequency-dependent element axes (hysteretic, fractional) on the numpy side.

The generated module carries them in the coefficient vector (``NFDEP`` rows of the F block
at ``OFF_F``: model code, k, the second and third parameters, the axis's deflection per DOF
g; the H block at ``OFF_H``: each axis's weight in every output).  The compiled kernels add
them at each frequency (:func:`activemount._kernels.frequency.add_fdep`); these are the same
terms for the numpy paths: kappa(w) = K + i w C - w^2 M + sum_a (k*_a(w) - k_a) g_a g_a^T.
"""

from __future__ import annotations

import numpy as np

#: model codes of the F block (derivation.topology.structure.FDEP_CODES)
HYSTERETIC, FRACTIONAL = 1, 2


def fdep_rows(kernels, c: np.ndarray) -> np.ndarray:
    """The F block of ``c``: (NFDEP, 4 + NDOF) rows code, k, second, third, g.

    Parameters
    ----------
    kernels : KernelSet
        A topology's kernels (``NFDEP``, ``NDOF``, ``OFF_F``).
    c : ndarray (NCOEF,)
        Its coefficient vector.

    Returns
    -------
    ndarray (NFDEP, 4 + NDOF)
    """
    nf, n = getattr(kernels, "NFDEP", 0), kernels.NDOF
    off = getattr(kernels, "OFF_F", 0)
    return np.asarray(c[off:off + nf * (4 + n)]).reshape(nf, 4 + n)


def axis_delta(rows: np.ndarray, omega) -> np.ndarray:
    """k*(w) - k of every frequency-dependent axis: (NW, NFDEP) complex.

    Hysteretic i eta k; fractional c (i w)^alpha.

    Parameters
    ----------
    rows : ndarray (NFDEP, 4 + NDOF)
        :func:`fdep_rows`.
    omega : array_like (NW,)
        Angular frequencies [rad/s].

    Returns
    -------
    ndarray (NW, NFDEP) complex
    """
    w = np.abs(np.atleast_1d(np.asarray(omega, dtype=float)))[:, None]
    code, k, second, third = rows[:, 0], rows[:, 1], rows[:, 2], rows[:, 3]
    hyst = np.broadcast_to(1j * second * k, (w.shape[0], rows.shape[0]))
    frac = second * w**third * np.exp(0.5j * np.pi * third)
    return np.where(code == HYSTERETIC, hyst, frac)


def dynamic_stiffness_grid(model, omega) -> np.ndarray:
    """kappa(w) of ``model`` at every frequency, frequency-dependent axes included.

    Parameters
    ----------
    model : Model
        The model (``K``, ``C``, ``M``, ``kernels`` and its coefficient vector).
    omega : array_like (NW,)
        Angular frequencies [rad/s].

    Returns
    -------
    ndarray (NW, NDOF, NDOF) complex
    """
    w = np.atleast_1d(np.asarray(omega, dtype=float))
    Z = (model.K[None] - w[:, None, None] ** 2 * model.M[None]
         + 1j * w[:, None, None] * model.C[None])
    rows = fdep_rows(model.kernels, model._coef)
    if rows.shape[0]:
        g = rows[:, 4:]
        Z = Z + np.einsum("wa,ai,aj->wij", axis_delta(rows, w), g, g)
    return Z


def output_extra(model, omega, x: np.ndarray) -> np.ndarray:
    """What the frequency-dependent axes add to the outputs that read their element's force:
    H (k*(w) - k) g.x, (NW, NOUTPUT) complex (0 without such axes).

    Parameters
    ----------
    model : Model
        The model.
    omega : array_like (NW,)
        Angular frequencies [rad/s].
    x : ndarray (NW, NDOF) complex
        DOF phasors.

    Returns
    -------
    ndarray (NW, NOUTPUT) complex
    """
    k = model.kernels
    rows = fdep_rows(k, model._coef)
    x = np.atleast_2d(x)
    if not rows.shape[0]:
        return np.zeros((x.shape[0], k.NOUTPUT), dtype=np.complex128)
    off = k.OFF_H
    H = np.asarray(model._coef[off:off + k.NOUTPUT * k.NFDEP]).reshape(k.NOUTPUT,
                                                                              k.NFDEP)
    force = axis_delta(rows, omega) * (x @ rows[:, 4:].T)  # (NW, NFDEP)
    return force @ H.T


def output_extra_rows(kernels, p) -> np.ndarray:
    """Per output, the summed weight of the frequency-dependent axes' extra forces in it
    (NOUTPUT,): non-zero for the outputs that read such an element's force.

    Parameters
    ----------
    kernels : KernelSet
        A topology's kernels.
    p : ndarray (NPARAM,)
        Parameters, SI.

    Returns
    -------
    ndarray (NOUTPUT,)
    """
    nf = getattr(kernels, "NFDEP", 0)
    if not nf:
        return np.zeros(kernels.NOUTPUT)
    c = kernels.coefficient_vector(p)
    H = c[kernels.OFF_H:kernels.OFF_H + kernels.NOUTPUT * nf].reshape(kernels.NOUTPUT, nf)
    return np.abs(H).sum(1)


def axis_extra_stiffness(model, element: str, omega) -> dict:
    """What an element's axis models add to its Kelvin-Voigt k + i w c, per axis: (NW,)
    complex arrays keyed by axis (0, 1, 2) for its hysteretic and fractional axes
    (k*(w) - k) and its hydraulic axis (the inertia track's A_p p1 / d with the fluid
    coordinates free: A_p^2 / C1 - (A_p / C1)^2 a^T Z_ff(w)^-1 a, Z_ff the fluid DOFs' block
    of the model's dynamic stiffness, a their areas).

    Parameters
    ----------
    model : Model
        The model.
    element : str
        One of its elements.
    omega : array_like (NW,)
        Angular frequencies [rad/s].

    Returns
    -------
    dict
        axis -> ndarray (NW,) complex; empty for a Kelvin-Voigt element.
    """
    k = model.kernels
    w = np.atleast_1d(np.asarray(omega, dtype=float))
    out = {}
    rows = fdep_rows(k, model._coef)
    for a, name in enumerate(getattr(k, "FDEP_AXES", ())):
        el, _, ax = name.rpartition(".")
        if el == element:
            out["xyz".index(ax)] = axis_delta(rows[a:a + 1], w)[:, 0]
    off = getattr(k, "OFF_Y", 0)
    for h, (name, dofs) in enumerate(getattr(k, "HYDRAULIC_AXES", ())):
        el, _, ax = name.rpartition(".")
        if el != element:
            continue
        A_p, C1, _, A_t, A_d = model._coef[off + 5 * h:off + 5 * h + 5]
        idx = [k.DOF_NAMES.index(d) for d in dofs]
        area = np.array([A_t, A_d][:len(idx)])
        sub = np.ix_(idx, idx)
        Z = (model.K[sub][None] + 1j * w[:, None, None] * model.C[sub][None]
             - w[:, None, None] ** 2 * model.M[sub][None])
        x = np.linalg.solve(Z, np.broadcast_to(area, (w.size, len(idx)))[..., None])[..., 0]
        out["xyz".index(ax)] = A_p**2 / C1 - (A_p / C1) ** 2 * (x @ area)
    return out
