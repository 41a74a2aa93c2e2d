"""activemount._kernels.timestep: the stepping loops (dense, modal, blocks of both holds) and
the fused adaptive loop, bound to a dense test topology, against plain numpy loops."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla
from conftest import rel_err

from .conftest import _dense_disc, dense_system


def _reference_stepping(disc, s, u, nt):
    """x_{k+1} = Phi x_k + sum_t G[t] u[stride k + t]; y = L q + q^T Q q (numpy)."""
    n = s["M"].shape[0]
    x = np.zeros(disc.Phi.shape[0])
    y = np.empty((nt, s["L"].shape[0]))
    for step in range(nt):
        q = x[:n]
        y[step] = s["L"] @ q + np.einsum("i,oij,j->o", q, s["Q"], q)
        if step < nt - 1:
            x = disc.Phi @ x + sum(disc.G[t] @ u[disc.stride * step + t]
                                   for t in range(disc.G.shape[0]))
    return y, x


@pytest.mark.parametrize("hold", ["zoh", "quadratic"])
def test_dense_stepping_kernels_vs_numpy_loop(dense, hold):
    """simulate_dense, simulate_modal and the block kernels of both holds against a numpy
    loop over the same discretisation, 400 steps of a random input.  Tolerance 1e-9 of the
    largest output (dense: summation order only; modal and blocks: the eigenvector change
    of basis, cond(W) < 1e8 by construction, costs a few more digits)."""
    k = dense
    rng = np.random.default_rng(76)
    p, s = dense_system(k, rng)
    fs = 20 * np.sqrt(sla.eigh(s["K"], s["M"], eigvals_only=True).max())
    disc = _dense_disc(k, p, s, fs, hold)
    assert disc.blocks is not None and disc.modal is not None
    nt = 400
    u = rng.normal(size=(disc.stride * (nt - 1) + disc.G.shape[0], k.NINPUT))
    y_ref, x_ref = _reference_stepping(disc, s, u, nt)
    scale = np.abs(y_ref).max()
    y = np.empty((nt, k.NOUTPUT))
    x_end = np.empty(k.NSTATE)
    k.simulate_dense(disc.Phi, disc.G, disc.stride, p, u, np.zeros(k.NSTATE), y, x_end)
    assert np.abs(y - y_ref).max() < 1e-9 * scale
    assert rel_err(x_end, x_ref) < 1e-9
    lam, Gm, Vq, _ = disc.modal
    z_end = np.empty(lam.size, complex)
    k.simulate_modal(lam, Gm, Vq, disc.stride, p, u, np.zeros(lam.size, complex), y, z_end)
    assert np.abs(y - y_ref).max() < 1e-9 * scale
    Ab, Gb, Vb, Winv = disc.blocks
    kern = k.simulate_blocks_zoh if hold == "zoh" else k.simulate_blocks_quadratic
    s_end = np.empty(k.NSTATE)
    kern(Ab, Gb, Vb, p, u, np.zeros(k.NSTATE), y, s_end)
    assert np.abs(y - y_ref).max() < 1e-9 * scale
    assert rel_err(np.linalg.solve(Winv, s_end), x_ref) < 1e-8


def _reference_adaptive(disc, s, u, acts, errs, refs, xf, length, mu, delta, leak, normalized,
                        k_on, noise, f_max, feed=None, sat=None):
    """The multi-channel (Fx)(N)LMS loop of adaptive_blocks, written plainly in numpy: the
    errors' feedthrough ``feed`` from the inputs held over the previous step; ``sat``
    (limits, mode, leak): the command clipped, the weights left (0), leaked (1) or rescaled
    (2) on a saturated sample."""
    n = s["M"].shape[0]
    nt, na, nc = u.shape[0], acts.size, refs.shape[1]
    u = u.copy()
    w = np.zeros((na, nc, length))
    y = np.empty((nt, s["L"].shape[0]))
    f_out = np.zeros((nt, na))
    cmd = np.zeros(na)
    x = np.zeros(disc.Phi.shape[0])
    for step in range(nt):
        q = x[:n]
        y[step] = s["L"] @ q + np.einsum("i,oij,j->o", q, s["Q"], q)
        e = y[step, errs] + noise[step] + (feed @ u[step - 1] if step and feed is not None
                                           else 0.0)
        lags = [lag for lag in range(length) if step - lag >= 0]
        for a in range(na):
            if step >= k_on:
                for cc in range(nc):
                    taps = xf[[step - lag for lag in lags], :, a, cc]  # (lags, sensors)
                    gain = mu / (delta + np.sum(taps**2)) if normalized else mu
                    grad = taps @ e
                    w[a, cc] *= leak
                    w[a, cc, :len(lags)] -= gain * grad
                f_out[step, a] = sum(w[a, cc, lag] * refs[step - lag, cc] for cc in range(nc)
                                     for lag in lags)
            cmd[a] = f_out[step, a]
            if sat is not None and abs(cmd[a]) > sat[0][a]:
                w[a] *= (1.0, 1.0 - sat[2], sat[0][a] / abs(cmd[a]))[sat[1]]
                f_out[step, a] = np.sign(cmd[a]) * sat[0][a]
            u[step, acts[a]] += f_out[step, a]
        if np.any(np.abs(cmd) > f_max):
            return y, f_out, step
        x = disc.Phi @ x + disc.G[0] @ u[step]
    return y, f_out, nt


def _adaptive_case(k, rng, nt=600):
    """A seeded random system, its ZOH discretisation at 20x its highest mode, two reference
    components, random filtered references around them and the excitation on input 0."""
    p, s = dense_system(k, rng)
    wmax = np.sqrt(sla.eigh(s["K"], s["M"], eigvals_only=True).max())
    fs = 20 * wmax
    disc = _dense_disc(k, p, s, fs, "zoh")
    t = np.arange(nt) / fs
    refs = np.column_stack([np.sin(0.05 * wmax * t), np.cos(0.11 * wmax * t)])
    xf = np.ascontiguousarray(rng.normal(size=(nt, 2, 2, 2)) * 0.1 + refs[:, None, None, :])
    u0 = np.zeros((nt, k.NINPUT))
    u0[:, 0] = np.sin(0.05 * wmax * t)
    return p, s, disc, refs, xf, u0


@pytest.mark.parametrize("normalized", [True, False])
def test_dense_adaptive_loop_vs_numpy(dense, normalized):
    """adaptive_blocks_zoh (2 actuators, 2 error sensors, 2 reference components of 3 taps,
    measurement noise, a feedthrough of the inputs into the errors, switch-on at step 50)
    against the plain numpy loop: 1e-9 of the largest output and force; then the force limit
    stops both at the same step."""
    k = dense
    rng = np.random.default_rng(77)
    p, s, disc, refs, xf, u0 = _adaptive_case(k, rng)
    Ab, Gb, Vb, _ = disc.blocks
    nt = refs.shape[0]
    acts, errs = np.array([1, 2], np.int64), np.array([0, 3], np.int64)
    noise = 1e-6 * rng.normal(size=(nt, 2))
    mu = 0.05 if normalized else 0.5
    feed = 1e-3 * rng.normal(size=(2, k.NINPUT))  # a load cell's share of every input

    def run(f_max):
        y = np.empty((nt, k.NOUTPUT))
        f, e = np.zeros((nt, 2)), np.zeros((nt, 2))
        w = np.zeros((2, 2, 3))
        done = k.adaptive_blocks_zoh(Ab, Gb, Vb, p, u0.copy(), acts, errs, refs, xf, 3, mu,
                                     1e-9, 0.999, normalized, 50, noise, f_max,
                                     np.full(2, np.inf), 0, 0.0, y, f, e, w,
                                     np.zeros(k.NSTATE), np.empty(k.NSTATE), feed)
        ref = _reference_adaptive(disc, s, u0, acts, errs, refs, xf, 3, mu, 1e-9, 0.999,
                                  normalized, 50, noise, f_max, feed)
        return (y, f, done), ref

    (y, f, done), (y_ref, f_ref, done_ref) = run(1e30)
    assert done == done_ref == nt
    assert np.abs(f[:, 0]).max() > 0 and np.all(f[:50] == 0)
    assert np.abs(y - y_ref).max() < 1e-9 * np.abs(y_ref).max()
    assert np.abs(f - f_ref).max() < 1e-9 * np.abs(f_ref).max()
    limit = 0.5 * np.abs(f_ref).max()
    (_, _, done), (_, _, done_ref) = run(limit)
    assert 50 <= done == done_ref < nt


@pytest.mark.parametrize("mode", [0, 1, 2])
def test_adaptive_loop_saturation_vs_numpy(dense, mode):
    """Saturation in adaptive_blocks_zoh (clip 0, leak 1, rescale 2) against the numpy loop:
    1e-9 of the largest force (round-off of two summation orders); the applied force never
    beyond its limit, exactly (the kernel writes +-limit), and at the limit on some samples."""
    k = dense
    p, s, disc, refs, xf, u0 = _adaptive_case(k, np.random.default_rng(78))
    Ab, Gb, Vb, _ = disc.blocks
    nt = refs.shape[0]
    acts, errs = np.array([1, 2], np.int64), np.array([0, 3], np.int64)
    noise = np.zeros((nt, 2))

    def run(lim):
        y = np.empty((nt, k.NOUTPUT))
        f, e = np.zeros((nt, 2)), np.zeros((nt, 2))
        w = np.zeros((2, 2, 3))
        done = k.adaptive_blocks_zoh(Ab, Gb, Vb, p, u0.copy(), acts, errs, refs, xf, 3, 0.05,
                                     1e-9, 1.0, True, 50, noise, 1e30, lim, mode, 0.05, y, f,
                                     e, w, np.zeros(k.NSTATE), np.empty(k.NSTATE),
                                     np.zeros((2, k.NINPUT)))
        return f, done

    free, _ = run(np.full(2, np.inf))
    lim = 0.3 * np.abs(free).max(axis=0)
    f, done = run(lim)
    _, f_ref, done_ref = _reference_adaptive(disc, s, u0, acts, errs, refs, xf, 3, 0.05, 1e-9,
                                             1.0, True, 50, noise, 1e30, sat=(lim, mode, 0.05))
    assert done == done_ref == nt
    assert np.abs(f - f_ref).max() < 1e-9 * lim.max()
    assert np.all(np.abs(f) <= lim)
    assert np.all(np.any(np.abs(f) == lim, axis=0))
