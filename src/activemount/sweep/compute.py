"""The chunk kernels of a sweep: one chunk of parameter sets x frequencies evaluated in the
topology's batched generated kernels (parallel over sets), in process or on a Dask worker.

:class:`ChunkJob` names what a chunk evaluates; :func:`evaluate_chunk` returns the raw float64
arrays, :func:`compute_chunk` those shaped to the chunk's block and cast to the stored dtype;
:func:`modal_damping_ratios` is the modes quantity's damping.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model.core import Model
from ..model.loads import Drive, Loads
from ..model.outputs import rate_maps, rate_rows
from . import modal
from . import orders as order_sweep
from .spec import case_table, stores_rms


@dataclass(frozen=True, eq=False)
class ChunkJob:
    """One chunk of a sweep: what to evaluate (shared by every chunk of a sweep) on which
    parameter sets and frequencies.

    Parameters
    ----------
    topology : str
        Name or file of the topology (a worker builds its :class:`~activemount.Model`).
    quantity : str
        ``response``, ``control-force``, ``cases``, ``modes``, or with ``orders``
        ``order-response`` / ``order-control``.
    positions : tuple of str
        Positions reported.
    force : float
        Excitation amplitude W [N] (not used with ``orders``).
    loads : tuple
        ``(input, amplitude, phase_deg)`` of each driven excitation (empty: the default
        input at ``force``).
    actuator : str or None
        Actuator of the zeroing cases (None: the topology's first).
    complex_as : {"reim", "magphase"} or None
        Complex outputs as re/im or amplitude/phase (None: re/im for the response,
        amplitude/phase for the control forces).
    dtype : str
        Stored precision (:func:`compute_chunk`).
    orders : dict or None
        Engine orders (:mod:`activemount.sweep.orders`): ``freq_hz`` is the engine speed [rpm].
    params : numpy.ndarray or None
        Parameter sets (rows, SI) of the chunk, (NS, NPARAM).
    freq_hz : numpy.ndarray or None
        Frequencies [Hz] (or engine speeds [rpm]) of the chunk.
    lead : tuple of int
        The chunk's block of the leading dimensions (sets..., frequencies).
    method : {"auto", "solve", "modal"}
        How the response's frequencies are computed (:func:`.modal.sweep_method` chooses
        for the chunk).
    """

    topology: str
    quantity: str
    positions: tuple
    force: float
    actuator: str | None
    complex_as: str | None = None
    dtype: str = "float64"
    orders: dict | None = None
    params: np.ndarray | None = None
    loads: tuple = ()
    freq_hz: np.ndarray | None = None
    lead: tuple = ()
    method: str = "auto"


def evaluate_chunk(job: ChunkJob) -> dict:
    """Evaluate one chunk of parameter sets (rows of ``job.params``, SI) over ``job.freq_hz``.

    Runs entirely in the generated batched kernels (parallel over sets).

    Parameters
    ----------
    job : ChunkJob
        The chunk and what to evaluate there.

    Returns
    -------
    dict
        Variable name -> plain ``(sets, frequencies, ...)`` float64 array (``(sets, ...)``
        for the modes).
    """
    positions, complex_as = job.positions, job.complex_as
    if job.orders is not None:
        return order_sweep.evaluate_chunk(job.topology, job.params, job.freq_hz, job.quantity,
                                          positions, complex_as, job.orders)
    model = Model(job.topology)
    k = model.kernels
    params = np.ascontiguousarray(job.params, dtype=np.float64)
    ns = params.shape[0]
    omega = np.ascontiguousarray(2 * np.pi * np.asarray(job.freq_hz, dtype=float))
    pos_idx = np.array([k.OUTPUT_NAMES.index(p) for p in positions], dtype=np.int64)
    if job.quantity == "modes":
        out = np.empty((ns, k.NDOF))
        k.natural_frequencies_batch(params, out)
        return {"natural_frequency_hz": out, "damping_ratio": modal_damping_ratios(k, params)}
    u = model.input_vector(job.force) if not job.loads else Loads(
        tuple(Drive(n, a, ph) for n, a, ph in job.loads)).vector(model)
    if job.quantity == "response":
        rated = [i for i, j in enumerate(pos_idx) if j in set(rate_rows(k))]

        def solve(P, re, im, rms):  # the compiled lanes, + the rate parts they leave out
            k.response_batch(omega, P, u, pos_idx, re, im, rms)
            if rated:  # force, velocity, acceleration positions: + (i w Lv - w^2 La) x + Du u
                y = re[..., rated] + 1j * im[..., rated] + rate_parts(k, P, omega, u,
                                                                      pos_idx[rated])
                re[..., rated], im[..., rated], rms[..., rated] = y.real, y.imag, \
                    np.abs(y) / np.sqrt(2.0)  # linear outputs: RMS = |y1| / sqrt 2

        if modal.sweep_method(model, job.quantity, omega.size, job.method) == "modal":
            re, im, rms = modal.response(k, params, omega, u, pos_idx, solve)[:3]
        else:
            shape = (ns, omega.size, pos_idx.size)
            re, im, rms = np.empty(shape), np.empty(shape), np.empty(shape)
            solve(params, re, im, rms)
        out = ({"response_amp_m": np.hypot(re, im),
                "response_phase_deg": np.degrees(np.arctan2(im, re))}
               if complex_as == "magphase" else {"response_re_m": re, "response_im_m": im})
        if stores_rms(complex_as, any(k.OUTPUT_IS_QUADRATIC[i] for i in pos_idx)):
            out["rms_m"] = rms
        return out
    act = job.actuator or model.actuators[0]
    ua = np.zeros(k.NINPUT, np.complex128)
    ua[k.INPUT_NAMES.index(act)] = 1.0
    cases = case_table(model)[0]
    targets = np.array([k.OUTPUT_NAMES.index(cases[c]) for c in sorted(cases)], dtype=np.int64)
    nt = targets.size
    f = np.empty((ns, omega.size, nt), np.complex128)
    rb = np.empty((ns, omega.size, k.NOUTPUT))
    ra = np.empty((ns, omega.size, nt, k.NOUTPUT))
    k.cases_batch(omega, params, u, ua, targets, f, rb, ra)
    if complex_as == "reim":
        out = {"force_re_n": f.real.copy(), "force_im_n": f.imag.copy()}
    else:
        out = {"force_amplitude_n": np.abs(f), "force_phase_deg": np.degrees(np.angle(f))}
    if job.quantity == "cases":
        out["rms_before_m"] = rb[..., pos_idx]
        out["rms_after_m"] = ra[..., pos_idx]
    return out


def rate_parts(k, params: np.ndarray, omega: np.ndarray, u: np.ndarray, rows) -> np.ndarray:
    """``(i w Lv - w^2 La) x + Du u`` of outputs ``rows`` per parameter set and frequency:
    the part of force, velocity and acceleration outputs beyond the displacement map L
    that the compiled response lanes evaluate (:func:`activemount.model.outputs.rate_part`,
    the same formula, on each set's own Lv, La, Du).

    x = (K - w^2 M + i w C)^-1 B u by numpy (LAPACK, partial pivoting), batched over the
    sets and frequencies of the chunk.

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
    rows : sequence of int
        Output indices.

    Returns
    -------
    ndarray (NS, NW, len(rows)) complex
    """
    ns, n, ni = params.shape[0], k.NDOF, k.NINPUT
    rows = np.asarray(rows, np.int64)
    out = np.empty((ns, omega.size, rows.size), np.complex128)
    w = omega[:, None, None]
    for s in range(ns):
        c = k.coefficient_vector(params[s])
        M, C, K = (c[o:o + n * n].reshape(n, n) for o in (k.OFF_M, k.OFF_C, k.OFF_K))
        B = c[k.OFF_B:k.OFF_B + n * ni].reshape(n, ni)
        maps = rate_maps(k, params[s])
        x = np.linalg.solve(K[None] - w**2 * M[None] + 1j * w * C[None],
                            np.broadcast_to(B @ u, (omega.size, n))[..., None])[..., 0]
        out[s] = (1j * omega[:, None] * (x @ maps.Lv[rows].T) - omega[:, None] ** 2
                  * (x @ maps.La[rows].T) + (maps.Du[rows] @ u)[None])
    return out


def modal_damping_ratios(k, params: np.ndarray, zero_tol: float = 1e-9) -> np.ndarray:
    """Modal damping ratios phi^T C phi / (2 omega phi^T M phi) per parameter set.

    The modes of (K, M) in ascending order (those of ``natural_frequencies_batch`` and
    :meth:`activemount.Model.modes`), by a batched symmetric eigen-solve after the Cholesky
    congruence M = R R^T.  A mode without stiffness (eigenvalue below ``zero_tol`` times the
    largest, 0 Hz) has no damping ratio: 0 is stored (``Model.modes`` gives NaN).

    Parameters
    ----------
    k : KernelSet
        The topology's kernels.
    params : numpy.ndarray
        Parameter sets (NS, NPARAM), SI.
    zero_tol : float
        Relative eigenvalue below which a mode has no stiffness.

    Returns
    -------
    numpy.ndarray
        (NS, NDOF) damping ratios.
    """
    ns, n = params.shape[0], k.NDOF
    c = np.empty((ns, k.NCOEF))
    for s in range(ns):
        k.coefficients(params[s], c[s])

    def block(off):
        return c[:, off:off + n * n].reshape(ns, n, n)

    Rinv = np.linalg.inv(np.linalg.cholesky(block(k.OFF_M)))
    RinvT = np.swapaxes(Rinv, 1, 2)
    S = Rinv @ block(k.OFF_K) @ RinvT
    lam, Y = np.linalg.eigh(0.5 * (S + np.swapaxes(S, 1, 2)))
    cr = np.einsum("sir,sij,sjr->sr", Y, Rinv @ block(k.OFF_C) @ RinvT, Y)  # phi^T M phi = 1
    zero = lam < zero_tol * np.maximum(np.abs(lam).max(axis=1, keepdims=True), 1e-300)
    with np.errstate(divide="ignore", invalid="ignore"):
        zeta = cr / (2 * np.sqrt(np.where(zero, 1.0, lam)))
    return np.where(zero, 0.0, zeta)


def compute_chunk(job: ChunkJob) -> dict:
    """:func:`evaluate_chunk` shaped to the chunk's block ``job.lead`` and cast to
    ``job.dtype`` (non-finite values are left for the caller to refuse).

    Parameters
    ----------
    job : ChunkJob
        The chunk and what to evaluate there.

    Returns
    -------
    dict
        Variable name -> C-contiguous array of shape ``lead + trailing`` in ``job.dtype``.
    """
    with np.errstate(over="ignore", invalid="ignore"):  # non-finite values are refused after
        raw = evaluate_chunk(job)
        out = {}
        for name, a in raw.items():
            trail = a.shape[1:] if job.quantity == "modes" else a.shape[2:]
            out[name] = np.ascontiguousarray(a.reshape(tuple(job.lead) + trail), dtype=job.dtype)
    return out
