"""Exact design sensitivities: undamped modes, kinetic-energy fractions and receptances, with
their derivatives with respect to chosen parameters, from the derived dM/dp, dK/dp.

The undamped problem ``K phi_r = lambda_r M phi_r`` with mass-normalised shapes
(``phi_r^T M phi_r = 1``) has, for distinct eigenvalues and a parameter p (``K' = dK/dp``,
``M' = dM/dp`` from the generated ``coefficient_jacobian`` kernel)::

    d lambda_r / dp = phi_r^T (K' - lambda_r M') phi_r
    d phi_r / dp    = sum_{s != r} phi_s (phi_s^T (K' - lambda_r M') phi_r) / (lambda_r - lambda_s)
                      - 1/2 (phi_r^T M' phi_r) phi_r

(the modal expansion of Nelson's result; exact here because every one of the NDOF modes is
in the sum).  A pair of modes closer than :data:`DEGENERATE_GAP` (relative) has no unique
shape derivative: their mutual term is dropped, which keeps the derivative finite and exact
for everything that depends on the pair's subspace only.

The kinetic-energy fraction of DOF i in mode r, ``e_ri = phi_ri (M phi_r)_i / (phi_r^T M
phi_r)`` (:func:`activemount.rigid_body.kinetic_energy_fractions`, the table ``info``
prints), is differentiated by the product rule.  Receptances and their derivatives come from
:func:`activemount.measured.jacobian.frf_jacobian` (one LU of the dynamic stiffness per
frequency for every parameter).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import ActivemountError
from ..measured.jacobian import frf_jacobian, jacobian_offsets
from ..model.outputs import rate_part_jacobian, rate_rows

#: relative eigenvalue gap below which two modes count as repeated (their mutual term of the
#: shape derivative is dropped)
DEGENERATE_GAP = 1e-10


@dataclass
class DesignPoint:
    """Everything the objectives and constraints read at one parameter vector.

    Attributes
    ----------
    p : ndarray (NPARAM,)
        The SI parameter vector.
    index : ndarray (NVAR,) of int
        The rows of ``PARAM_NAMES`` being varied.
    c : ndarray (NCOEF,)
        The coefficient vector (``coefficients``).
    dc : ndarray (NPARAM, NCOEF)
        ``coefficient_jacobian`` (dc/dp).
    M, K : ndarray (NDOF, NDOF)
    dM, dK : ndarray (NVAR, NDOF, NDOF)
        Their derivatives with respect to the varied parameters.
    """

    kernels: object
    p: np.ndarray
    index: np.ndarray
    c: np.ndarray
    dc: np.ndarray
    M: np.ndarray
    K: np.ndarray
    dM: np.ndarray
    dK: np.ndarray
    _cache: dict = field(default_factory=dict, repr=False)

    @property
    def modes(self) -> ModalSensitivity:
        """The undamped modes and their derivatives (computed once)."""
        if "modes" not in self._cache:
            self._cache["modes"] = modal_sensitivity(self.M, self.K, self.dM, self.dK)
        return self._cache["modes"]


def design_point(kernels, p, index) -> DesignPoint:
    """The :class:`DesignPoint` of ``kernels`` at parameters ``p``, varying rows ``index``.

    Parameters
    ----------
    kernels : KernelSet
        A model's kernels (``coefficient_vector``, ``jacobian_matrix``, ``OFF_M``, ...).
    p : array_like (NPARAM,)
        SI parameters in ``PARAM_NAMES`` order.
    index : array_like of int
        The varied parameters' rows.

    Returns
    -------
    DesignPoint

    Raises
    ------
    ActivemountError
        Non-finite coefficients (a degenerate geometry at these parameters).
    """
    k = kernels
    p = np.ascontiguousarray(p, dtype=float)
    index = np.asarray(index, dtype=np.int64)
    c = k.coefficient_vector(p)
    dc = k.jacobian_matrix(p)
    if not (np.all(np.isfinite(c)) and np.all(np.isfinite(dc[index]))):
        raise ActivemountError("parameters: the geometry is degenerate at these parameters "
                               "(non-finite coefficients); narrow `bounds`")
    n = k.NDOF

    def block(arr, off):
        return arr[..., off:off + n * n].reshape(*arr.shape[:-1], n, n)

    return DesignPoint(k, p, index, c, dc, block(c, k.OFF_M), block(c, k.OFF_K),
                       block(dc[index], k.OFF_M), block(dc[index], k.OFF_K))


@dataclass
class ModalSensitivity:
    """Undamped modes (ascending) and their exact derivatives.

    Attributes
    ----------
    lam : ndarray (NMODE,)
        Eigenvalues omega_r^2 [rad^2/s^2].
    phi : ndarray (NDOF, NMODE)
        Mass-normalised shapes (columns).
    dlam : ndarray (NVAR, NMODE)
    dphi : ndarray (NVAR, NDOF, NMODE)
    freq_hz, dfreq_hz : ndarray (NMODE,), (NVAR, NMODE)
        Natural frequencies sqrt(lam) / 2 pi and their derivatives.
    ke, dke : ndarray (NMODE, NDOF), (NVAR, NMODE, NDOF)
        Kinetic-energy fractions e_ri and their derivatives.
    """

    lam: np.ndarray
    phi: np.ndarray
    dlam: np.ndarray
    dphi: np.ndarray
    freq_hz: np.ndarray
    dfreq_hz: np.ndarray
    ke: np.ndarray
    dke: np.ndarray


def modal_sensitivity(M, K, dM, dK) -> ModalSensitivity:
    """The undamped modes of (K, M) and their derivatives along dM, dK (module docstring).

    Parameters
    ----------
    M, K : ndarray (NDOF, NDOF)
        Symmetric; M positive definite.
    dM, dK : ndarray (NVAR, NDOF, NDOF)
        Their derivatives with respect to each varied parameter.

    Returns
    -------
    ModalSensitivity

    Raises
    ------
    ActivemountError
        M not positive definite, or a mode with no stiffness (lambda <= 0: its frequency has
        no derivative).
    """
    import scipy.linalg as sla

    try:
        lam, phi = sla.eigh(K, M)
    except (np.linalg.LinAlgError, ValueError):
        raise ActivemountError("parameters: the mass matrix is not positive definite at "
                               "these parameters; narrow `bounds` of the masses and "
                               "inertias") from None
    if not lam[0] > 0:
        raise ActivemountError("parameters: a mode has zero stiffness at these parameters "
                               "(its frequency has no derivative); give every mode a spring "
                               "or narrow `bounds`")
    A = np.einsum("ir,aij,js->ars", phi, dK, phi)
    B = np.einsum("ir,aij,js->ars", phi, dM, phi)
    diagA = np.einsum("arr->ar", A)
    diagB = np.einsum("arr->ar", B)
    dlam = diagA - lam[None, :] * diagB
    gap = lam[None, :] - lam[:, None]  # [s, r] = lam_r - lam_s
    small = np.abs(gap) <= DEGENERATE_GAP * np.abs(lam).max()
    with np.errstate(divide="ignore", invalid="ignore"):
        coef = np.where(small[None], 0.0, (A - B * lam[None, None, :]) / gap[None])
    idx = np.arange(lam.size)
    coef[:, idx, idx] = -0.5 * diagB
    dphi = np.einsum("is,asr->air", phi, coef)
    freq = np.sqrt(lam) / (2 * np.pi)
    dfreq = dlam / (8 * np.pi**2 * freq[None, :])
    ke, dke = _kinetic_energy(M, dM, phi, dphi)
    return ModalSensitivity(lam, phi, dlam, dphi, freq, dfreq, ke, dke)


def _kinetic_energy(M, dM, phi, dphi):
    """e_ri = phi_ri (M phi_r)_i / (phi_r^T M phi_r) and its derivatives (product rule)."""
    Mphi = M @ phi  # (n, r)
    den = np.einsum("ir,ir->r", phi, Mphi)
    num = phi * Mphi  # (i, r)
    dMphi = np.einsum("aij,jr->air", dM, phi) + np.einsum("ij,ajr->air", M, dphi)
    dnum = dphi * Mphi[None] + phi[None] * dMphi
    dden = np.einsum("air,ir->ar", dphi, Mphi) + np.einsum("ir,air->ar", phi, dMphi)
    e = num / den[None, :]
    de = dnum / den[None, None, :] - num[None] * dden[:, None, :] / den[None, None, :] ** 2
    return e.T, np.transpose(de, (0, 2, 1))


def receptance_sensitivity(point: DesignPoint, omega, outputs, input_index):
    """Receptances of ``outputs`` to one input over ``omega`` and their derivatives.

    The FRF Jacobian kernel gives the displacement map's part ``L x``; a force, velocity or
    acceleration output adds its rate part ``(i w Lv - w^2 La) x + Du e`` and its exact
    derivative (:func:`activemount.model.outputs.rate_part_jacobian`).

    Parameters
    ----------
    point : DesignPoint
    omega : ndarray (NW,)
        Angular frequencies [rad/s].
    outputs : sequence of int
        Rows of ``OUTPUT_NAMES`` (linear outputs).
    input_index : int
        The row of ``INPUT_NAMES`` driven with unit amplitude.

    Returns
    -------
    H : ndarray (NW, NOUT) complex
        Receptances [output unit per input unit].
    J : ndarray (NW, NOUT, NVAR) complex
        dH/dp for each varied parameter.
    """
    k = point.kernels
    ch_out = np.asarray(outputs, np.int64)
    nw, nch = len(omega), ch_out.size
    H = np.empty((nw, nch), np.complex128)
    J = np.empty((nw, nch, point.index.size), np.complex128)
    offs = jacobian_offsets(k)
    frf_jacobian(np.ascontiguousarray(omega, float), point.c, point.dc, k.NDOF, k.NINPUT, offs,
                 np.array([input_index], np.int64), ch_out, np.zeros(nch, np.int64),
                 point.index, H, J)
    if set(ch_out.tolist()) & set(rate_rows(k)):  # forces, accelerations, ...
        R, dR = rate_part_jacobian(k, point.p, point.index, omega,
                                   (ch_out, np.full(nch, input_index, np.int64)))
        H, J = H + R, J + dR
    return H, J


__all__ = ["DEGENERATE_GAP", "DesignPoint", "ModalSensitivity", "design_point",
           "modal_sensitivity", "receptance_sensitivity"]
