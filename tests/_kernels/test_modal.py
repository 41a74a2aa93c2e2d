"""activemount._kernels.modal: the pole-residue evaluation kernel against the sum written in
numpy, its moment form against its plain form, and the quadratic outputs' mean and 2nd
harmonic from the reconstructed DOF phasors.

Tolerance 1e-12 relative: a few poles of well-separated frequencies, each term computed to
round-off (no cancellation beyond a factor ~10 at these frequencies).
"""

import numpy as np

from activemount._kernels.modal import MOMENTS, modal_eval


def _case(seed, nw=300, npos=3, nx=2):
    rng = np.random.default_rng(seed)
    lam = np.array([-3.0 + 200j, -3.0 - 200j, -20.0 + 900j, -20.0 - 900j, -50.0])[None]
    R = (rng.normal(size=(1, npos, lam.shape[1])) + 1j * rng.normal(size=(1, npos, lam.shape[1])))
    Rx = rng.normal(size=(1, nx, lam.shape[1])) + 1j * rng.normal(size=(1, nx, lam.shape[1]))
    d = rng.normal(size=(1, npos)) + 1j * rng.normal(size=(1, npos))
    omega = np.linspace(10.0, 5000.0, nw)
    return lam, R, Rx, d, omega


def _run(lam, R, Rx, d, omega, top, Q=None, quad=None, kind=None, phase=1.0 + 0j):
    npos = R.shape[1]
    Q = np.zeros((1, 0, Rx.shape[1], Rx.shape[1])) if Q is None else Q
    quad = np.full(npos, -1, np.int64) if quad is None else quad
    lp = lam[:, None, :] ** MOMENTS
    mom = np.stack([(R * lam[:, None, :] ** j).sum(axis=2) for j in range(MOMENTS)], axis=1)
    momx = np.stack([(Rx * lam[:, None, :] ** j).sum(axis=2) for j in range(MOMENTS)], axis=1)
    shape = (1, omega.size, npos)
    re, im, rms = np.empty(shape), np.empty(shape), np.empty(shape)
    kind = np.zeros(lam.shape, np.int8) if kind is None else kind
    modal_eval(omega, lam, R, R * lp, d, Rx, Rx * lp, Q, quad, np.array([top]), mom, momx,
               kind, np.array([phase]), re, im, rms)
    return re[0], im[0], rms[0]


def test_the_kernel_sums_the_poles():
    lam, R, Rx, d, omega = _case(0)
    re, im, rms = _run(lam, R, Rx, d, omega, np.inf)
    y = (R[0][None] / (1j * omega[:, None, None] - lam[0][None, None])).sum(axis=2) + d[0]
    assert np.allclose(re + 1j * im, y, rtol=1e-12, atol=0)
    assert np.allclose(rms, np.abs(y) / np.sqrt(2), rtol=1e-12, atol=0)  # linear outputs


def test_the_moment_form_is_the_same_sum():
    """Above ``top`` the kernel uses sum_j m_j (i w)^-(j+1) + (i w)^-4 sum R lam^4 / (i w -
    lam): an identity, so with the moments of the same residues both forms agree."""
    lam, R, Rx, d, omega = _case(1)
    top = np.abs(lam).max()  # where the kernel switches (the sweep's choice)
    assert (omega >= top).mean() > 0.5
    plain = _run(lam, R, Rx, d, omega, np.inf)
    moment = _run(lam, R, Rx, d, omega, top)
    for a, b in zip(plain, moment, strict=True):
        assert np.allclose(a, b, rtol=1e-12, atol=1e-12 * np.abs(b).max())
    assert plain[0].tobytes() != moment[0].tobytes()  # (computed another way)


def test_quadratic_outputs_from_the_dof_phasors():
    lam, R, Rx, d, omega = _case(2, npos=2, nx=2)
    Q = np.array([[[0.0, 0.5], [0.25, 2.0]]])[None]  # (1 set, 1 quadratic output, 2, 2)
    quad = np.array([-1, 0], np.int64)
    re, im, rms = _run(lam, R, Rx, d, omega, np.inf, Q, quad)
    x = (Rx[0][None] / (1j * omega[:, None, None] - lam[0][None, None])).sum(axis=2)
    q = Q[0, 0]
    y0 = 0.5 * np.einsum("ij,wi,wj->w", q, x.conj(), x).real
    y2 = 0.5 * np.einsum("ij,wi,wj->w", q, x, x)
    y1 = re[:, 1] + 1j * im[:, 1]
    ref = np.sqrt(y0**2 + 0.5 * np.abs(y1) ** 2 + 0.5 * np.abs(y2) ** 2)
    assert np.allclose(rms[:, 1], ref, rtol=1e-12, atol=0)
    assert np.allclose(rms[:, 0], np.hypot(re[:, 0], im[:, 0]) / np.sqrt(2), rtol=1e-12)


def test_conjugate_pairs_summed_at_once():
    """Residues of a real input come in conjugate pairs with their poles: kind 1/2 sums a
    pair as (a + i b w) / D (one division), the same as the two terms; then the common
    phase of the inputs multiplies the fundamental."""
    lam, R, Rx, d, omega = _case(3)
    R[..., 1] = R[..., 0].conj()  # pairs (0, 1), (2, 3); pole 4 real, its residue real
    R[..., 3] = R[..., 2].conj()
    R[..., 4] = R[..., 4].real
    Rx[..., 1], Rx[..., 3], Rx[..., 4] = Rx[..., 0].conj(), Rx[..., 2].conj(), Rx[..., 4].real
    kind = np.array([[1, 2, 1, 2, 0]], np.int8)
    phase = np.exp(0.7j)
    Q = np.array([[[1.0, 0.5], [0.5, 2.0]]])[None]
    quad = np.array([-1, 0, -1], np.int64)
    for top in (np.inf, np.abs(lam).max()):
        one = _run(lam, R, Rx, d, omega, top, Q, quad)
        two = _run(lam, R, Rx, d, omega, top, Q, quad, kind, phase)
        y1 = (one[0] + 1j * one[1] - d[0]) * phase + d[0]
        assert np.allclose(two[0] + 1j * two[1], y1, rtol=1e-12, atol=1e-12 * np.abs(y1).max())
        ref = one[2][:, 1] ** 2 - 0.5 * np.abs(one[0][:, 1] + 1j * one[1][:, 1]) ** 2 \
            + 0.5 * np.abs(two[0][:, 1] + 1j * two[1][:, 1]) ** 2  # rms^2 with the new y1
        assert np.allclose(two[2][:, 1], np.sqrt(ref), rtol=1e-12)
