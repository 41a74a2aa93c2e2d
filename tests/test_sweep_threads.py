"""The batch sweeps' work sharing (activemount._kernels.threads, frequency.sweep_batch): every
work item claimed once, and the same bits whatever the thread count or the cut into items."""

from __future__ import annotations

import numba
import numpy as np
import pytest

from activemount import Model
from activemount._kernels.threads import fetch_add, team_size


@numba.njit(parallel=True, cache=True)
def _claim_all(n, claims, owner):
    """Workers claim items 0..n-1 from one counter as sweep_batch does; claims[j] counts the
    claims of item j, owner[j] records the worker.  The workers first wait for each other
    (up to ~1 s), then claim side by side (an item is ~0.5 us of work: with none, one worker
    would take every item before the other saw the counter)."""
    counter = np.zeros(1, np.int64)
    arrived = np.zeros(1, np.int64)
    workers = team_size()
    for wk in numba.prange(workers):
        fetch_add(arrived, 1)
        spins = 0
        while fetch_add(arrived, 0) < workers and spins < 100_000_000:
            spins += 1
        j = fetch_add(counter, 1)
        while j < n:
            claims[j] += 1
            owner[j] = wk
            acc = 0.0
            for q in range(100):
                acc += np.sqrt(q + j)
            if acc < 0.0:  # never: keeps the work
                claims[j] = -1
            j = fetch_add(counter, 1)


def test_fetch_add_claims_every_item_exactly_once():
    n = 20000
    claims = np.zeros(n, np.int64)
    owner = np.full(n, -1, np.int64)
    _claim_all(n, claims, owner)
    assert np.all(claims == 1)
    assert owner.min() >= 0 and owner.max() < numba.get_num_threads()


def _sequential(k, omega, params, u):
    """frequency_response set by set (one call over the whole grid each): the reference."""
    ns, nw, no = params.shape[0], omega.size, k.NOUTPUT
    y1, y2 = np.empty((ns, nw, no), complex), np.empty((ns, nw, no), complex)
    y0 = np.empty((ns, nw, no))
    for s in range(ns):
        k.frequency_response(omega, params[s], u, y1[s], y0[s], y2[s])
    return y1, y0, y2


def _bits(a):
    return np.ascontiguousarray(a).view(np.uint8)


@pytest.mark.parametrize("threads", [1, 2])
@pytest.mark.parametrize("shape", [(3, 16 * 40 + 5), (1, 16 * 70 + 9), (37, 21)])
def test_batch_sweeps_bit_identical_to_set_by_set(threads, shape):
    """frequency_response_batch and response_batch cut the (set, block) pairs into work items
    (a set split over items, an item spanning sets, a partial last block; with 2 threads a
    1-set grid of 71 blocks is 9 items of 8 blocks): every value
    bit-identical (bytes, sign of zero and nan payloads included) to frequency_response over
    each set's whole grid, with 1 thread and with 2."""
    ns, nw = shape
    model = Model("paper")
    k = model.kernels
    rng = np.random.default_rng(1212)
    params = model.params.array() * rng.uniform(0.8, 1.2, size=(ns, k.NPARAM))
    omega = 2 * np.pi * np.sort(rng.uniform(5.0, 2500.0, nw))
    u = model.input_vector(force=10.0)
    ref1, ref0, ref2 = _sequential(k, omega, params, u)
    saved = numba.get_num_threads()
    numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
    try:
        y1, y0, y2 = np.empty_like(ref1), np.empty_like(ref0), np.empty_like(ref2)
        k.frequency_response_batch(omega, params, u, y1, y0, y2)
        pos = np.array([3, 0, 5], np.int64)
        re, im, rms = (np.empty((ns, nw, pos.size)) for _ in range(3))
        k.response_batch(omega, params, u, pos, re, im, rms)
    finally:
        numba.set_num_threads(saved)
    for got, ref in ((y1, ref1), (y0, ref0), (y2, ref2), (re, ref1.real[..., pos]),
                     (im, ref1.imag[..., pos])):
        assert np.array_equal(_bits(got), _bits(ref))
    ref_rms = np.sqrt(ref0[..., pos] * ref0[..., pos]
                      + 0.5 * (ref1.real[..., pos] ** 2 + ref1.imag[..., pos] ** 2)
                      + 0.5 * (ref2.real[..., pos] ** 2 + ref2.imag[..., pos] ** 2))
    assert np.array_equal(_bits(rms), _bits(ref_rms))
