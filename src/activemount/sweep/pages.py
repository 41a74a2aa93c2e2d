"""The memory pages of a sweep: NumPy's arrays on the system's base pages while it runs."""

from __future__ import annotations

import contextlib
import os
import threading

import numpy as np

_PAGES_LOCK = threading.Lock()
_PAGES_USERS = [0, True]  # sweeps in progress, NumPy's setting before the first


@contextlib.contextmanager
def small_pages():
    """NumPy's arrays on the system's base pages while a sweep runs in this process.

    NumPy asks Linux for transparent huge pages (``madvise(MADV_HUGEPAGE)``) for every array
    of 4 MiB or more (its global state, ``NUMPY_MADVISE_HUGEPAGE``).  A sweep's chunk buffers
    are filled once and freed once written, so huge pages save them no TLB misses, and where
    the host's memory is fragmented the first touch of each one can stall in direct
    compaction: on this machine's VM 0.15-0.3 s of system CPU inside a single 24 MB chunk,
    and 0.95 s against 0.35 s of system CPU for a whole 10^7-point sweep.  The setting is
    process-wide: it is restored when the last concurrent sweep ends, and left alone when
    ``NUMPY_MADVISE_HUGEPAGE`` is set (the user's choice).  Results are unchanged.

    Yields
    ------
    None
    """
    setter = getattr(getattr(getattr(np, "_core", None), "multiarray", None),
                     "_set_madvise_hugepage", None)
    if setter is None or "NUMPY_MADVISE_HUGEPAGE" in os.environ:
        yield
        return
    with _PAGES_LOCK:
        if _PAGES_USERS[0] == 0:
            _PAGES_USERS[1] = setter(False)
        _PAGES_USERS[0] += 1
    try:
        yield
    finally:
        with _PAGES_LOCK:
            _PAGES_USERS[0] -= 1
            if _PAGES_USERS[0] == 0:
                setter(_PAGES_USERS[1])
