"""Pole–residue (modal) sweeps: one eigen-decomposition per parameter set, then every
frequency from the poles.

For a parameter set the first-order system of ``M q'' + C q' + K q = B u`` (state
``z = [q, q']``, 2 NDOF states) is ``z' = A z + b`` with ``A = [[0, I], [-M^-1 K, -M^-1 C]]``;
with ``A = V diag(lambda) V^-1`` its steady state at ``omega`` is
``z(omega) = sum_k V[:, k] g_k / (i omega - lambda_k)``, ``g = V^-1 b``.  An output
``y = L q + Lv q' + La q'' + Du u`` is ``Cq q + Cv q' + D u`` with ``Cq = L - La M^-1 K``,
``Cv = Lv - La M^-1 C`` and ``D = Du + La M^-1 B`` (:func:`activemount.model.outputs.state_maps`,
exact: q'' is the equation of motion), so

    y1(omega) = sum_k R_k / (i omega - lambda_k) + D u,   R_k = ([Cq Cv] V)[:, k] g_k,

and a frequency costs O(2 NDOF x outputs) instead of an O(NDOF^3) solve.  The quadratic
outputs' mean and 2nd harmonic come from the DOF phasors, reconstructed the same way.  Above
the largest |lambda| the sum is rewritten with its first :data:`MOMENTS` Markov parameters
taken exactly (the residues cancel there: a 12-DOF receiver response 1e-10 of its peak at
2 kHz kept 5 digits in the plain sum, 9 with the moments).

The decomposition is used where it is exact enough: each set is checked against a direct
solve (numpy, partial pivoting) at its first, last and largest-response frequencies; a set
whose eigenvectors are near-dependent (a near-defective A: repeated poles that do not
diagonalise, the 1-norm condition number of V above :data:`COND_MAX`) or whose check misses
:data:`CHECK_RTOL` is solved by the direct kernels instead.  :func:`sweep_method` chooses
between the two; every choice goes through it (a model with frequency-dependent elements
must be solved).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import validation
from .._kernels.modal import MOMENTS, modal_eval
from ..errors import ActivemountError

METHODS = ("auto", "solve", "modal")
#: ``auto`` sweeps a chunk modally from this many frequencies per parameter set on, for
#: models of at least MODAL_MIN_DOF DOF (bench_modal, 2 cores: the decomposition and check
#: of a set cost ~1000-2000 direct solves; per frequency the evaluation takes ~1/3 of the
#: solve's CPU at 12 DOF, ~0.6 at 6 DOF, where with the check and its arrays the whole path
#: is no faster than the generated block solver)
MODAL_MIN_FREQS = 4096
MODAL_MIN_DOF = 10
#: a set whose eigenvector matrix has a larger 1-norm condition number is solved directly
#: (near-defective: its residues cancel to lose more digits than the check allows)
COND_MAX = 1e7
#: relative agreement with the direct solve the check asks of every set (10x below the
#: 1e-9 the modal path promises, as the check sees three frequencies of the set)
CHECK_RTOL = 1e-10


def frequency_dependent(model) -> bool:
    """Whether ``model`` has frequency-dependent parts (its M, C, K change with omega), which
    a constant first-order system cannot represent: then only ``solve`` is exact.

    The one place the sweep asks: a generated module's ``NFDEP`` counts its hysteretic and
    fractional axes (0 or absent: none; a hydraulic mount is rational, its fluid DOFs are
    in M, C, K).

    Parameters
    ----------
    model : Model
        The model.

    Returns
    -------
    bool
    """
    return bool(getattr(model.kernels, "NFDEP", 0))


def check_method(model, quantity: str, method: str) -> str:
    """``method`` checked for a sweep of ``quantity`` on ``model`` (before anything runs).

    Parameters
    ----------
    model : Model
        The model.
    quantity : str
        The sweep's quantity (as :class:`~activemount.sweep.spec.ResolvedSweep`).
    method : {"auto", "solve", "modal"}
        How the frequencies are computed.

    Returns
    -------
    str
        ``method``.

    Raises
    ------
    ActivemountError
        ``modal`` for another quantity than ``response`` or on a frequency-dependent model.
    """
    validation.choice(method, "method", METHODS)
    if method == "modal" and quantity != "response":
        raise ActivemountError(f"method: modal computes quantity response only, not "
                               f"{quantity}; use `method` auto or solve")
    if method == "modal" and frequency_dependent(model):
        raise ActivemountError(f"method: {model.topology} has frequency-dependent elements, "
                               f"which the modal path cannot represent; use `method` auto or "
                               f"solve")
    return method


def sweep_method(model, quantity: str, n_freq: int, method: str = "auto") -> str:
    """``solve`` or ``modal``: how a chunk of ``n_freq`` frequencies per parameter set is
    computed (``auto``: modal for the response from :data:`MODAL_MIN_FREQS` frequencies on
    for models of :data:`MODAL_MIN_DOF` DOF or more, never for a frequency-dependent one).

    Parameters
    ----------
    model : Model
        The model.
    quantity : str
        The sweep's quantity.
    n_freq : int
        Frequencies per parameter set in the chunk.
    method : {"auto", "solve", "modal"}
        What was asked (:func:`check_method`).

    Returns
    -------
    str
    """
    if method != "auto":
        return check_method(model, quantity, method)
    if quantity != "response" or frequency_dependent(model):
        return "solve"
    return ("modal" if n_freq >= MODAL_MIN_FREQS and model.kernels.NDOF >= MODAL_MIN_DOF
            else "solve")


@dataclass
class ModalSets:
    """Poles and residues of parameter sets (see :func:`decompose`).

    Attributes
    ----------
    lam : ndarray (NS, 2 NDOF) complex
        Poles.
    R : ndarray (NS, NP, 2 NDOF) complex
        Residues of the outputs ``positions``.
    d : ndarray (NS, NP) complex
        Their direct part D u.
    Rx : ndarray (NS, NX, 2 NDOF) complex
        Residues of the DOF phasors (NX = NDOF with a quadratic position, else 0).
    Q : ndarray (NS, NQ, NDOF, NDOF)
        Quadratic maps of the quadratic positions.
    quad : ndarray (NP,) int64
        Index into Q of each position, -1 for a linear one.
    ok : ndarray (NS,) bool
        Sets the decomposition represents (the others are solved directly).
    top : ndarray (NS,)
        Largest |lambda| of each set: from there on the moment form is used.
    mom, momx : ndarray (NS, MOMENTS, NP) and (NS, MOMENTS, NX) complex
        Markov parameters of the positions and of the DOF phasors.
    mats : tuple
        (M, C, K, L, Lv, La, bu, du) per set, for the direct check.
    kind : ndarray (NS, 2 NDOF) int8
        1 at the upper pole of a conjugate pair (the pair summed at once: one division, half
        the multiplications), 2 at its partner, 0 at a pole summed alone.
    phase : ndarray (NS,) complex
        The inputs' common phase: the residues are of ``u / phase`` (real when they share
        one), the fundamental is multiplied by it.
    """

    lam: np.ndarray
    R: np.ndarray
    d: np.ndarray
    Rx: np.ndarray
    Q: np.ndarray
    quad: np.ndarray
    ok: np.ndarray
    top: np.ndarray
    mom: np.ndarray
    momx: np.ndarray
    mats: tuple
    kind: np.ndarray
    phase: np.ndarray


def decompose(k, params: np.ndarray, u: np.ndarray, positions: np.ndarray) -> ModalSets:
    """Poles and residues of every parameter set (rows of ``params``) for input ``u``.

    Parameters
    ----------
    k : KernelSet
        The topology's kernels.
    params : ndarray (NS, NPARAM)
        Parameter sets, SI.
    u : ndarray (NINPUT,) complex
        Input amplitudes.
    positions : ndarray (NP,) int64
        Output indices.

    Returns
    -------
    ModalSets
    """
    ns, n, no, ni = params.shape[0], k.NDOF, k.NOUTPUT, k.NINPUT
    c = np.empty((ns, k.NCOEF))
    for s in range(ns):
        k.coefficients(params[s], c[s])

    def block(off, rows, cols):
        return c[:, off:off + rows * cols].reshape(ns, rows, cols)

    M, C, K = block(k.OFF_M, n, n), block(k.OFF_C, n, n), block(k.OFF_K, n, n)
    L = block(k.OFF_L, no, n)[:, positions]
    B = block(k.OFF_B, n, ni)
    Lv, La, Du = _rate_maps(k, params)
    Lv, La, Du = Lv[:, positions], La[:, positions], Du[:, positions]
    Minv = np.linalg.inv(M)
    A = np.zeros((ns, 2 * n, 2 * n))
    A[:, :n, n:] = np.eye(n)
    A[:, n:, :n] = -Minv @ K
    A[:, n:, n:] = -Minv @ C
    bu = B @ u
    mbu = np.einsum("sij,sj->si", Minv, bu)
    phase, u_core = _common_phase(u)  # u = phase u_core, u_core real where it can be
    bs = np.concatenate([np.zeros((ns, n), complex),
                         np.einsum("sij,sj->si", Minv, B @ u_core)], axis=1)
    lam, V = np.linalg.eig(A)
    Vinv, cond = invert(V)
    ok = np.isfinite(cond) & (cond <= COND_MAX) & np.isfinite(lam).all(axis=1)
    Vs = np.where(ok[:, None, None], V, np.eye(2 * n))  # the refused sets: any invertible V
    g = np.einsum("sij,sj->si", np.where(ok[:, None, None], Vinv, np.eye(2 * n)), bs)
    Cs = np.concatenate([L - La @ Minv @ K, Lv - La @ Minv @ C], axis=2)
    R = (Cs @ Vs) * g[:, None, :]
    d = np.einsum("spi,si->sp", Du, np.broadcast_to(u, (ns, ni))) \
        + np.einsum("spj,sj->sp", La, mbu)
    quadratic = np.asarray(k.OUTPUT_IS_QUADRATIC, bool)[positions]
    quad = np.where(quadratic, np.cumsum(quadratic) - 1, -1).astype(np.int64)
    Q = c[:, k.OFF_Q:k.OFF_Q + no * n * n].reshape(ns, no, n, n)[:, positions[quadratic]]
    nx = n if quadratic.any() else 0
    Rx = Vs[:, :nx, :] * g[:, None, :]
    mom = np.empty((ns, MOMENTS, positions.size), complex)
    momx = np.empty((ns, MOMENTS, nx), complex)
    v = bs
    for j in range(MOMENTS):  # [Cq Cv] A^j b and [I 0] A^j b
        mom[:, j] = np.einsum("spi,si->sp", Cs, v)
        momx[:, j] = v[:, :nx]
        v = np.einsum("sij,sj->si", A, v)
    top = np.where(ok, np.abs(lam).max(axis=1), np.inf)
    kind = _pairs(lam) if np.isrealobj(u_core) else np.zeros(lam.shape, np.int8)
    return ModalSets(lam, R, d, Rx, np.ascontiguousarray(Q), quad, ok, top, mom, momx,
                     (M, C, K, L, Lv, La, bu, Du @ u), kind,
                     np.full(ns, phase, complex))


def _common_phase(u: np.ndarray) -> tuple:
    """(phase, u_core) with u = phase u_core and u_core real when every input shares one
    phase (a real system's residues then come in conjugate pairs), else (1, u)."""
    u = np.asarray(u, complex)
    nz = np.flatnonzero(u)
    if nz.size == 0:
        return 1.0 + 0j, u.real.copy()
    phase = u[nz[0]] / abs(u[nz[0]])
    core = u * phase.conjugate()
    if np.abs(core.imag).max() <= 1e-15 * np.abs(core).max():
        return phase, core.real.copy()
    return 1.0 + 0j, u


def _pairs(lam: np.ndarray) -> np.ndarray:
    """1 at the upper pole of each conjugate pair (as LAPACK returns them for a real matrix:
    adjacent, exactly conjugate), 2 at its partner, 0 at a real pole."""
    kind = np.zeros(lam.shape, np.int8)
    upper = (lam[:, :-1].imag > 0) & (lam[:, 1:] == lam[:, :-1].conj())
    for j in range(lam.shape[1] - 1):
        take = upper[:, j] & (kind[:, j] == 0)
        kind[take, j] = 1
        kind[take, j + 1] = 2
    return kind


def invert(V: np.ndarray) -> tuple:
    """Inverses and 1-norm condition numbers of a stack of eigenvector matrices (no SVD);
    an exactly singular one gets nan and an infinite condition number.

    Parameters
    ----------
    V : ndarray (NS, N, N) complex

    Returns
    -------
    Vinv : ndarray (NS, N, N) complex
    cond : ndarray (NS,)
    """
    def norm1(X):
        return np.abs(X).sum(axis=-2).max(axis=-1)

    with np.errstate(all="ignore"):
        try:
            Vinv = np.linalg.inv(V)
        except np.linalg.LinAlgError:  # some V exactly singular: refuse those sets alone
            Vinv = np.full(V.shape, np.nan, complex)
            for s in range(V.shape[0]):
                try:
                    Vinv[s] = np.linalg.inv(V[s])
                except np.linalg.LinAlgError:
                    pass
        cond = norm1(V) * norm1(Vinv)
    return Vinv, np.where(np.isnan(cond), np.inf, cond)


def _rate_maps(k, params: np.ndarray) -> tuple:
    """Lv, La (NS, NOUTPUT, NDOF) and Du (NS, NOUTPUT, NINPUT) of every set (zeros without
    rate outputs)."""
    ns, n, no, ni = params.shape[0], k.NDOF, k.NOUTPUT, k.NINPUT
    fill = getattr(k.module, "output_rates", None)
    if fill is None or not getattr(k, "HAS_RATE_OUTPUTS", False):
        return np.zeros((ns, no, n)), np.zeros((ns, no, n)), np.zeros((ns, no, ni))
    r = np.empty((ns, 2 * no * n + no * ni))
    for s in range(ns):
        fill(params[s], r[s])
    return (r[:, :no * n].reshape(ns, no, n), r[:, no * n:2 * no * n].reshape(ns, no, n),
            r[:, 2 * no * n:].reshape(ns, no, ni))


def evaluate(sets: ModalSets, omega: np.ndarray, re, im, rms) -> None:
    """Re, Im of the fundamental and the RMS of every position, (NS, NW, NP) each, from the
    poles and residues (parallel over sets; the refused sets are filled too, to be
    overwritten).

    Parameters
    ----------
    sets : ModalSets
        From :func:`decompose`.
    omega : ndarray (NW,)
        Angular frequencies [rad/s].
    re, im, rms : ndarray (NS, NW, NP)
        Filled.
    """
    lp = sets.lam[:, None, :] ** MOMENTS
    modal_eval(np.ascontiguousarray(omega, dtype=float), sets.lam, sets.R, sets.R * lp, sets.d,
              sets.Rx, sets.Rx * lp, sets.Q, sets.quad, sets.top, sets.mom, sets.momx,
              sets.kind, sets.phase, re, im, rms)


def direct(sets: ModalSets, rows: np.ndarray, omega: np.ndarray) -> tuple:
    """The same outputs by a direct solve (numpy, partial pivoting) for sets ``rows`` at
    ``omega`` (NR, NC) [rad/s]: (re, im, rms), (NR, NC, NP) each.

    Parameters
    ----------
    sets : ModalSets
        From :func:`decompose`.
    rows : ndarray (NR,) int
        Parameter sets.
    omega : ndarray (NR, NC)
        Angular frequencies of each set [rad/s].

    Returns
    -------
    tuple of ndarray
    """
    M, C, K, L, Lv, La, bu, du = (a[rows] for a in sets.mats)
    w = omega[..., None, None]
    Z = K[:, None] - w**2 * M[:, None] + 1j * w * C[:, None]
    x = np.linalg.solve(Z, np.broadcast_to(bu[:, None, :, None], Z.shape[:-1] + (1,)))[..., 0]
    wv = omega[..., None]
    y1 = (np.einsum("spi,swi->swp", L, x) + 1j * wv * np.einsum("spi,swi->swp", Lv, x)
          - wv**2 * np.einsum("spi,swi->swp", La, x) + du[:, None, :])
    y0 = np.zeros(y1.shape)
    y2 = np.zeros(y1.shape, complex)
    for p in np.flatnonzero(sets.quad >= 0):
        Q = sets.Q[rows, sets.quad[p]]
        y0[..., p] = 0.5 * np.einsum("sij,swi,swj->sw", Q, x.conj(), x).real
        y2[..., p] = 0.5 * np.einsum("sij,swi,swj->sw", Q, x, x)
    rms = np.sqrt(y0**2 + 0.5 * np.abs(y1)**2 + 0.5 * np.abs(y2)**2)
    return y1.real, y1.imag, rms


def check(sets: ModalSets, omega: np.ndarray, re, im, rms) -> float:
    """Refuse (``sets.ok`` False) the sets whose modal outputs miss the direct solve by more
    than :data:`CHECK_RTOL` at their first, last and largest-RMS frequencies; returns the
    largest relative difference of the sets kept.

    The difference of a position is relative to its largest magnitude at the checked
    frequencies (a zero crossing does not make round-off look large).

    Parameters
    ----------
    sets : ModalSets
        From :func:`decompose` (``ok`` updated).
    omega : ndarray (NW,)
        Angular frequencies [rad/s].
    re, im, rms : ndarray (NS, NW, NP)
        The modal outputs (:func:`evaluate`).

    Returns
    -------
    float
    """
    rows = np.flatnonzero(sets.ok)
    if rows.size == 0 or re.shape[2] == 0:
        return 0.0
    npos = re.shape[2]  # argmax over each set's flat rows: a nan is the largest
    kept = rms if rows.size == rms.shape[0] else rms[rows]
    peak = kept.reshape(rows.size, -1).argmax(axis=1) // npos
    idx = np.stack([np.zeros_like(peak), np.full_like(peak, omega.size - 1), peak], axis=1)
    dr, di, dm = direct(sets, rows, omega[idx])
    mr, mi, mm = (a[rows[:, None], idx] for a in (re, im, rms))
    with np.errstate(all="ignore"):
        scale = np.maximum(np.hypot(dr, di).max(axis=1, keepdims=True), 1e-300)
        scale_m = np.maximum(dm.max(axis=1, keepdims=True), 1e-300)
        err = np.maximum(np.hypot(mr - dr, mi - di) / scale, np.abs(mm - dm) / scale_m)
    worst = np.nan_to_num(err, nan=np.inf).max(axis=(1, 2))
    sets.ok[rows[~(worst <= CHECK_RTOL)]] = False
    kept = worst[worst <= CHECK_RTOL]
    return float(kept.max()) if kept.size else 0.0


def response(k, params, omega, u, positions, solve) -> tuple:
    """Re, Im, RMS (NS, NW, NP) of ``positions`` by the modal path, the sets it cannot
    represent (or whose check fails) by ``solve(params_subset, re, im, rms)``.

    Parameters
    ----------
    k : KernelSet
        The topology's kernels.
    params : ndarray (NS, NPARAM)
        Parameter sets, SI.
    omega : ndarray (NW,)
        Angular frequencies [rad/s].
    u : ndarray (NINPUT,) complex
        Input amplitudes.
    positions : ndarray (NP,) int64
        Output indices.
    solve : callable
        The direct path for a subset of the sets (fills its three arrays).

    Returns
    -------
    re, im, rms : ndarray
    fallback : int
        Sets solved directly.
    worst : float
        Largest relative difference from the direct solve at the checked frequencies.
    """
    ns = params.shape[0]
    shape = (ns, omega.size, positions.size)
    re, im, rms = np.empty(shape), np.empty(shape), np.empty(shape)
    sets = decompose(k, params, u, positions)
    with np.errstate(all="ignore"):
        evaluate(sets, omega, re, im, rms)
    worst = check(sets, omega, re, im, rms)
    bad = np.flatnonzero(~sets.ok)
    if bad.size:
        sub = (bad.size, omega.size, positions.size)
        r2, i2, m2 = np.empty(sub), np.empty(sub), np.empty(sub)
        solve(np.ascontiguousarray(params[bad]), r2, i2, m2)
        re[bad], im[bad], rms[bad] = r2, i2, m2
    return re, im, rms, int(bad.size), worst
