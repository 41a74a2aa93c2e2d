"""activemount.sweep.pages: sweeps run on base pages, the NumPy setting restored."""

import pytest

from activemount.sweep import ComputeOptions, SweepSpec, sweep
from activemount.sweep import run as sweep_run

QUIET = ComputeOptions(progress=False)


def test_sweeps_run_on_base_pages_and_restore_numpy_setting(m5, monkeypatch):
    """Huge-page advice is off while any sweep computes (nested or concurrent ones too), back
    as it was after the last, and untouched when NUMPY_MADVISE_HUGEPAGE is the user's."""
    setter = pytest.importorskip("numpy._core.multiarray")._set_madvise_hugepage

    def state():
        prev = setter(False)
        setter(prev)
        return prev

    seen = []
    real = sweep_run.compute_chunk
    monkeypatch.setattr(sweep_run, "compute_chunk", lambda *a: seen.append(state()) or real(*a))
    monkeypatch.delenv("NUMPY_MADVISE_HUGEPAGE", raising=False)
    before = setter(True)
    try:
        with sweep_run.small_pages():
            assert state() is False
            sweep(m5, SweepSpec({"k_m2z": "1e5:2e6:2"}, "400"), compute=QUIET)
            assert state() is False  # the outer one still runs
        assert state() is True and seen == [False]
        monkeypatch.setenv("NUMPY_MADVISE_HUGEPAGE", "1")
        sweep(m5, SweepSpec({"k_m2z": "1e5:2e6:2"}, "400"), compute=QUIET)
        assert seen == [False, True]
    finally:
        setter(before)
