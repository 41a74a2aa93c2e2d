"""Frequency-domain numerics: dynamic stiffness, solves, output maps over frequency grids.

General code, compiled per topology (:mod:`.binding`): the sizes, the coefficient layout and
the generated closed forms and output maps are the topology's (:mod:`.interface`).  Every
kernel takes the flat parameter vector p (or a batch of them, one per row) in
``PARAM_NAMES`` order, SI units.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from .binding import kernel
from .interface import (
    BLOCK_HEAD,
    BLOCK_STRIDE,
    FORCE_COLUMNS,
    NBLOCK,
    NCOEF,
    NCOLUMN,
    NDOF,
    NFDEP,
    NINPUT,
    NOUTPUT,
    OFF_B,
    OFF_C,
    OFF_F,
    OFF_K,
    OFF_M,
    OFF_T,
    WBLOCK,
    closed_form_det_adj,
    closed_form_solve,
    coefficients,
    output_phasors,
    output_phasors_lane,
    sweep_constants,
    sweep_solve_lane,
)
from .simd import prefer_wide_vectors
from .threads import fetch_add, team_size

PIVOT_GROWTH2 = 1e6  # |multiplier|^2 above which a frequency is re-solved with pivoting
#: work items per thread of a batch sweep (:func:`sweep_batch`): enough that a thread delayed
#: for a while leaves its items to the others, few enough that claiming them costs nothing
ITEMS_PER_THREAD = 32
#: fewest blocks of WBLOCK frequencies in a work item (its coefficients, block array and
#: claim cost about a block's time)
MIN_ITEM_BLOCKS = 8


@njit(inline="always")
def store_phasors_lane(y1, y0, y2, blk, t, wblock, head, stride):
    """Re y1, Im y1, y0, Re y2, Im y2 of every output o (y1, y0, y2: (NOUTPUT,)) into lane t of
    the work array of :func:`solve_sym_block`, rows head + stride o ... + 4 (``wblock`` lanes
    a row; the generated WBLOCK, BLOCK_HEAD, BLOCK_STRIDE): the layout
    ``output_phasors_lane`` fills, for a frequency solved another way.

    Plain njit, not a per-topology kernel: the sizes come from the arguments.
    """
    for o in range(y1.shape[0]):
        r = (head + stride * o) * wblock + t
        blk[r] = y1[o].real
        blk[r + wblock] = y1[o].imag
        blk[r + 2 * wblock] = y0[o]
        blk[r + 3 * wblock] = y2[o].real
        blk[r + 4 * wblock] = y2[o].imag


@kernel(inline="always")
def fdep_delta(omega, c, a):
    """k*(omega) - k of frequency-dependent axis a (row a of the F block of c): hysteretic
    i eta k, fractional c (i omega)^alpha = c omega^alpha (cos(alpha pi/2) + i sin(alpha pi/2))."""
    r = OFF_F + a * (4 + NDOF)
    if c[r] == 1.0:
        return complex(0.0, c[r + 2] * c[r + 1])
    w = abs(omega)
    alpha = c[r + 3]
    mag = c[r + 2] * w ** alpha if w > 0.0 else 0.0
    return complex(mag * np.cos(0.5 * np.pi * alpha), mag * np.sin(0.5 * np.pi * alpha))


@kernel(inline="always")
def add_fdep(omega, c, A):
    """A += sum_a (k*_a(omega) - k_a) g_a g_a^T over the frequency-dependent axes (none: a
    no-op compiled away)."""
    for a in range(NFDEP):
        d = fdep_delta(omega, c, a)
        r = OFF_F + a * (4 + NDOF) + 4
        for i in range(NDOF):
            gi = c[r + i]
            if gi != 0.0:
                f = d * gi
                for j in range(NDOF):
                    A[i, j] += f * c[r + j]


@kernel()
def dynamic_stiffness(omega, p, out):
    """kappa(omega) = -omega^2 M + i omega C + K (+ the frequency-dependent axes, add_fdep)
    into out (NDOF, NDOF) complex; omega [rad/s]."""
    c = np.empty(NCOEF)
    coefficients(p, c)
    for i in range(NDOF):
        for j in range(NDOF):
            out[i, j] = complex(c[OFF_K + i * NDOF + j] - omega * omega * c[OFF_M + i * NDOF + j],
                                omega * c[OFF_C + i * NDOF + j])
    add_fdep(omega, c, out)


@kernel()
def compliance_closed_form(omega, p, out):
    """Closed-form H'_jk into out (NDOF, NCOLUMN): mount coordinate j, CG equation FORCE_COLUMNS[k].

    With no mount coordinates in the topology, j runs over the CG coordinates (T = I).
    """
    c = np.empty(NCOEF)
    coefficients(p, c)
    adj = np.empty((NDOF, NCOLUMN), dtype=np.complex128)
    det = closed_form_det_adj(omega, c, adj)
    for j in range(NDOF):
        for k in range(NCOLUMN):
            acc = 0j
            for i in range(NDOF):
                acc += c[OFF_T + j * NDOF + i] * adj[i, k]
            out[j, k] = acc / det


@kernel()
def compliance_numeric(omega, p, out):
    """H'_jk as :func:`compliance_closed_form`, by numeric elimination: column k of
    T kappa^-1 from one partially pivoted solve (:func:`solve_lu`) per FORCE_COLUMNS entry."""
    c = np.empty(NCOEF)
    coefficients(p, c)
    A = np.empty((NDOF, NDOF), dtype=np.complex128)
    b = np.empty(NDOF, dtype=np.complex128)
    e = np.zeros(NDOF, dtype=np.complex128)
    x = np.empty(NDOF, dtype=np.complex128)
    for k in range(NCOLUMN):
        e[:] = 0j
        e[FORCE_COLUMNS[k]] = 1.0
        solve_lu(omega, c, e, A, b, x)
        for j in range(NDOF):
            acc = 0j
            for i in range(NDOF):
                acc += c[OFF_T + j * NDOF + i] * x[i]
            out[j, k] = acc


@kernel()
def dof_response_closed_form(omega, p, u, out):
    """Steady-state DOF phasors (NDOF,) for input amplitudes u (NINPUT,) at omega [rad/s],
    by the generated closed form."""
    c = np.empty(NCOEF)
    coefficients(p, c)
    adj = np.empty((NDOF, NCOLUMN), dtype=np.complex128)
    closed_form_solve(omega, c, u, adj, out)


@kernel()
def dof_response_numeric(omega, p, u, out):
    """:func:`dof_response_closed_form` by numeric elimination (:func:`solve_lu`)."""
    c = np.empty(NCOEF)
    coefficients(p, c)
    b0 = np.empty(NDOF, dtype=np.complex128)
    force_vector(c, u, b0)
    A = np.empty((NDOF, NDOF), dtype=np.complex128)
    b = np.empty(NDOF, dtype=np.complex128)
    solve_lu(omega, c, b0, A, b, out)


@kernel(inline="always")
def force_vector(c, u, b0):
    """Generalised force b0 = B u (NDOF,) for input amplitudes u (NINPUT,)."""
    for i in range(NDOF):
        acc = 0j
        for m in range(NINPUT):
            acc += c[OFF_B + i * NINPUT + m] * u[m]
        b0[i] = acc


@kernel(inline="always")
def solve_lu(omega, c, b0, A, b, x):
    """x = kappa(omega)^-1 b0 by Gaussian elimination with partial pivoting (the sweep path).

    Work arrays A (NDOF, NDOF) and b (NDOF,) complex; loops have compile-time trip counts.
    Same algorithm as LAPACK's zgesv, so as accurate as numpy.linalg.solve.
    """
    w2 = omega * omega
    for i in range(NDOF):
        b[i] = b0[i]
        for j in range(NDOF):
            A[i, j] = complex(c[OFF_K + i * NDOF + j] - w2 * c[OFF_M + i * NDOF + j],
                              omega * c[OFF_C + i * NDOF + j])
    add_fdep(omega, c, A)
    for k in range(NDOF):
        p = k
        best = A[k, k].real * A[k, k].real + A[k, k].imag * A[k, k].imag
        for i in range(k + 1, NDOF):
            v = A[i, k].real * A[i, k].real + A[i, k].imag * A[i, k].imag
            if v > best:
                best = v
                p = i
        if p != k:
            for j in range(k, NDOF):
                t = A[k, j]
                A[k, j] = A[p, j]
                A[p, j] = t
            t = b[k]
            b[k] = b[p]
            b[p] = t
        piv = A[k, k]
        inv = piv.conjugate() / (piv.real * piv.real + piv.imag * piv.imag)
        A[k, k] = inv
        for i in range(k + 1, NDOF):
            f = A[i, k] * inv
            for j in range(k + 1, NDOF):
                A[i, j] -= f * A[k, j]
            b[i] -= f * b[k]
    for i in range(NDOF - 1, -1, -1):
        acc = b[i]
        for j in range(i + 1, NDOF):
            acc -= A[i, j] * x[j]
        x[i] = acc * A[i, i]


@kernel(fastmath={"contract"})
def solve_sym_block(c, b0, blk):
    """Outputs of WBLOCK frequencies at once, struct of arrays in the flat work array blk
    (NBLOCK,) = ((BLOCK_HEAD + BLOCK_STRIDE NOUTPUT) WBLOCK,): row r (blk[r WBLOCK + t],
    lane t) holds

    - row 0: the frequencies omega [rad/s] (input), row 1: the growth (output, see below),
    - rows BLOCK_HEAD + BLOCK_STRIDE o ... + 4: Re y1, Im y1, y0, Re y2, Im y2 of output o
      (rows that are structurally zero are not written: the caller zeroes blk once).

    The loop over the lanes runs the generated straight-line symmetric elimination of kappa
    (``sweep_solve_lane``: upper triangle, no pivoting, real and imaginary parts apart) and
    output map (``output_phasors_lane``), both inlined: no branch, no call, the coefficients
    in registers (``sweep_constants``) and one array accessed at constant offsets (WBLOCK is
    a generated constant), so LLVM vectorises it with no runtime alias check, the lanes
    being the frequencies.  The growth is the largest |multiplier|^2 met in lane t, nan if
    its solution is not finite: above PIVOT_GROWTH2 (or nan) the caller re-solves that
    frequency with partial pivoting (:func:`solve_lu`).
    """
    prefer_wide_vectors()
    k = sweep_constants(c, b0)  # loop-invariant: registers, no loads in the loop
    for t in range(WBLOCK):
        x = sweep_solve_lane(k, blk[t])
        blk[WBLOCK + t] = x[0]
        output_phasors_lane(k, x, blk, t)


@kernel(inline="always")
def frequency_sweep_set(omega, c, b0, y1, y0, y2, positions, re, im, rms, mode):
    """All frequencies of one parameter set: the vectorised symmetric block solver, partial
    pivoting where it flags a frequency, then the outputs.  mode 0: full y1/y0/y2 rows;
    mode 1: re/im/RMS of ``positions``.  Returns the number of frequencies re-solved by
    pivoting.
    """
    nw = omega.shape[0]
    blk = np.zeros(NBLOCK)  # rows output_phasors_lane skips stay 0
    A = np.empty((NDOF, NDOF), dtype=np.complex128)
    b = np.empty(NDOF, dtype=np.complex128)
    x = np.empty(NDOF, dtype=np.complex128)
    z1 = np.empty(NOUTPUT, dtype=np.complex128)
    z2 = np.empty(NOUTPUT, dtype=np.complex128)
    z0 = np.empty(NOUTPUT)
    nfb = 0
    for w0 in range(0, nw, WBLOCK):
        m = min(WBLOCK, nw - w0)
        for t in range(WBLOCK):  # a partial last block repeats its last frequency
            blk[t] = omega[w0 + min(t, m - 1)]
        if NFDEP == 0:
            solve_sym_block(c, b0, blk)
        for t in range(m):
            w = w0 + t
            if NFDEP > 0:  # frequency-dependent axes: every frequency by solve_lu
                solve_lu(omega[w], c, b0, A, b, x)
                output_phasors(c, x, z1, z0, z2)
                store_phasors_lane(z1, z0, z2, blk, t, WBLOCK, BLOCK_HEAD, BLOCK_STRIDE)
            elif not (blk[WBLOCK + t] <= PIVOT_GROWTH2):
                nfb += 1
                solve_lu(omega[w], c, b0, A, b, x)
                output_phasors(c, x, z1, z0, z2)
                store_phasors_lane(z1, z0, z2, blk, t, WBLOCK, BLOCK_HEAD, BLOCK_STRIDE)
            if mode == 0:
                for o in range(NOUTPUT):
                    r = (BLOCK_HEAD + BLOCK_STRIDE * o) * WBLOCK + t
                    y1[w, o] = complex(blk[r], blk[r + WBLOCK])
                    y0[w, o] = blk[r + 2 * WBLOCK]
                    y2[w, o] = complex(blk[r + 3 * WBLOCK], blk[r + 4 * WBLOCK])
            else:
                for i in range(positions.shape[0]):
                    r = (BLOCK_HEAD + BLOCK_STRIDE * positions[i]) * WBLOCK + t
                    zr = blk[r]
                    zi = blk[r + WBLOCK]
                    z0r = blk[r + 2 * WBLOCK]
                    re[w, i] = zr
                    im[w, i] = zi
                    rms[w, i] = np.sqrt(z0r * z0r + 0.5 * (zr * zr + zi * zi)
                                        + 0.5 * (blk[r + 3 * WBLOCK] ** 2
                                                 + blk[r + 4 * WBLOCK] ** 2))
    return nfb


@kernel()
def frequency_response(omega, p, u, y1, y0, y2):
    """Named outputs over a frequency grid.

    Parameters
    ----------
    omega : (NW,) float64, rad/s
    p : (NPARAM,) float64, SI
    u : (NINPUT,) complex128, input amplitudes [N]
    y1, y2 : (NW, NOUTPUT) complex128, fundamental and 2nd-harmonic phasors [m]
    y0 : (NW, NOUTPUT) float64, mean (quadratic outputs only) [m]

    Returns
    -------
    int
        The number of frequencies solved with partial pivoting (see solve_sym_block).
    """
    c = np.empty(NCOEF)
    coefficients(p, c)
    b0 = np.empty(NDOF, dtype=np.complex128)
    force_vector(c, u, b0)
    e = np.empty((1, 1))
    return frequency_sweep_set(omega, c, b0, y1, y0, y2, np.empty(0, np.int64), e, e, e, 0)


@kernel(inline="always")
def sweep_batch(omega, params, u, y1, y0, y2, positions, re, im, rms, mode):
    """:func:`frequency_sweep_set` for every parameter set, the work shared dynamically.

    The (set, block of WBLOCK frequencies) pairs, sets major, are cut into work items of
    equal runs of blocks (a run may span sets, a set may span runs: a few parameter sets
    with many frequencies keep every thread busy too); one worker per thread claims item
    after item (:func:`.threads.fetch_add`) and sweeps the part of each set in it.  Blocks
    start at multiples of WBLOCK within a set, as in :func:`frequency_sweep_set` over the
    whole grid, so every frequency gets the same bits whoever computes it.  mode 0: y1, y0,
    y2 (NS, NW, NOUTPUT); mode 1: re, im, rms (NS, NW, NP) at ``positions``; the other
    three are (1, 1, 1) placeholders.
    """
    ns = params.shape[0]
    nw = omega.shape[0]
    nb = (nw + WBLOCK - 1) // WBLOCK  # blocks per set
    total = ns * nb
    nthreads = team_size()
    size = max(MIN_ITEM_BLOCKS, (total + nthreads * ITEMS_PER_THREAD - 1)
               // (nthreads * ITEMS_PER_THREAD))
    nitems = (total + size - 1) // size
    claimed = np.zeros(1, np.int64)
    for _ in prange(min(nthreads, nitems)):
        c = np.empty(NCOEF)
        b0 = np.empty(NDOF, dtype=np.complex128)
        j = fetch_add(claimed, 1)
        while j < nitems:
            f0 = j * size
            f1 = min(f0 + size, total)
            s = f0 // nb
            while s < ns and s * nb < f1:
                w0 = max(f0 - s * nb, 0) * WBLOCK
                w1 = min(min(f1 - s * nb, nb) * WBLOCK, nw)
                coefficients(params[s], c)
                force_vector(c, u, b0)
                if mode == 0:
                    frequency_sweep_set(omega[w0:w1], c, b0, y1[s, w0:w1], y0[s, w0:w1],
                                        y2[s, w0:w1], positions, re[0], im[0], rms[0], 0)
                else:
                    frequency_sweep_set(omega[w0:w1], c, b0, y1[0], y0[0], y2[0], positions,
                                        re[s, w0:w1], im[s, w0:w1], rms[s, w0:w1], 1)
                s += 1
            j = fetch_add(claimed, 1)


@kernel(parallel=True)
def frequency_response_batch(omega, params, u, y1, y0, y2):
    """:func:`frequency_response` for many parameter sets, in parallel (:func:`sweep_batch`).

    params : (NS, NPARAM); y1, y2 : (NS, NW, NOUTPUT) complex128; y0 : (NS, NW, NOUTPUT).
    """
    e = np.empty((1, 1, 1))
    sweep_batch(omega, params, u, y1, y0, y2, np.empty(0, np.int64), e, e, e, 0)


@kernel(parallel=True)
def response_batch(omega, params, u, positions, re, im, rms):
    """Sweep kernel: fundamental phasor (real and imaginary part) [m] and RMS [m] of the
    selected outputs.

    positions : (NP,) int64 output indices; re, im, rms : (NS, NW, NP).  Fuses
    :func:`frequency_response_batch` with the reductions, so no complex temporaries; in
    parallel as it (:func:`sweep_batch`).
    """
    y = np.empty((1, 1, NOUTPUT), dtype=np.complex128)
    y0 = np.empty((1, 1, NOUTPUT))
    sweep_batch(omega, params, u, y, y0, y, positions, re, im, rms, 1)


@kernel(parallel=True)
def cases_batch(omega, params, u_exc, u_act, targets, force, rms_before, rms_after):
    """Secondary-path zeroing (Eq. 32) for many parameter sets and frequencies.

    For every set and omega: x_e = kappa^-1 B u_exc, x_a = kappa^-1 B u_act (unit actuator);
    for each target output j = targets[i] the force f = -y1_e[j] / y1_a[j] and the controlled
    DOF phasors x_e + f x_a (superposition) give the RMS of every output.

    force : (NS, NW, NT) complex [N]; rms_before : (NS, NW, NOUTPUT); rms_after :
    (NS, NW, NT, NOUTPUT) [m].  A target the actuator cannot move (y1_a[j] = 0) gives nan.
    """
    nt = targets.shape[0]
    for s in prange(params.shape[0]):
        c = np.empty(NCOEF)
        be = np.empty(NDOF, dtype=np.complex128)
        ba = np.empty(NDOF, dtype=np.complex128)
        A = np.empty((NDOF, NDOF), dtype=np.complex128)
        b = np.empty(NDOF, dtype=np.complex128)
        xe = np.empty(NDOF, dtype=np.complex128)
        xa = np.empty(NDOF, dtype=np.complex128)
        xc = np.empty(NDOF, dtype=np.complex128)
        y1e = np.empty(NOUTPUT, dtype=np.complex128)
        y1a = np.empty(NOUTPUT, dtype=np.complex128)
        y1c = np.empty(NOUTPUT, dtype=np.complex128)
        y2 = np.empty(NOUTPUT, dtype=np.complex128)
        y0 = np.empty(NOUTPUT)
        coefficients(params[s], c)
        force_vector(c, u_exc, be)
        force_vector(c, u_act, ba)
        for w in range(omega.shape[0]):
            solve_lu(omega[w], c, be, A, b, xe)
            solve_lu(omega[w], c, ba, A, b, xa)
            output_phasors(c, xe, y1e, y0, y2)
            for j in range(NOUTPUT):
                rms_before[s, w, j] = np.sqrt(y0[j] * y0[j] + 0.5 * abs(y1e[j]) ** 2
                                              + 0.5 * abs(y2[j]) ** 2)
            output_phasors(c, xa, y1a, y0, y2)
            for i in range(nt):
                g = y1a[targets[i]]
                f = -y1e[targets[i]] / g if g != 0 else complex(np.nan, np.nan)
                force[s, w, i] = f
                for d in range(NDOF):
                    xc[d] = xe[d] + f * xa[d]
                output_phasors(c, xc, y1c, y0, y2)
                for j in range(NOUTPUT):
                    rms_after[s, w, i, j] = np.sqrt(y0[j] * y0[j] + 0.5 * abs(y1c[j]) ** 2
                                                    + 0.5 * abs(y2[j]) ** 2)


@kernel(parallel=True)
def natural_frequencies_batch(params, out):
    """Undamped natural frequencies [Hz] of (K, M) per parameter set, ascending: out (NS, NDOF).

    K is congruence-transformed with the Cholesky factor of M (M = R R^T) and the symmetric
    eigenvalues taken; negative round-off eigenvalues (zero-stiffness modes) give 0 Hz.
    """
    for s in prange(params.shape[0]):
        c = np.empty(NCOEF)
        coefficients(params[s], c)
        M = np.empty((NDOF, NDOF))
        K = np.empty((NDOF, NDOF))
        for i in range(NDOF):
            for j in range(NDOF):
                M[i, j] = c[OFF_M + i * NDOF + j]
                K[i, j] = c[OFF_K + i * NDOF + j]
        Rinv = np.linalg.inv(np.linalg.cholesky(M))
        S = Rinv @ K @ Rinv.T
        S = 0.5 * (S + S.T)
        lam = np.linalg.eigvalsh(S)
        for i in range(NDOF):
            out[s, i] = np.sqrt(max(lam[i], 0.0)) / (2.0 * np.pi)
