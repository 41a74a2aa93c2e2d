"""activemount._kernels.threads: work sharing between the threads of a parallel kernel, every
work item claimed exactly once."""

from __future__ import annotations

import numba
import numpy as np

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
