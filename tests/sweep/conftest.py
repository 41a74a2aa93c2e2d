"""Shared by the tests of the sweep store and its files: one sweep run into an output, the
reference dataset of an undamaged run, and the bit-for-bit comparison."""

import pytest

from activemount.sweep import ComputeOptions, StoreOptions, SweepSpec, run_sweep, sweep

# 12 sets x 5 frequencies, chunks of 2 sets: 6 chunks of 10 points
SPEC = SweepSpec({"k_m2z": "1e5:2e6:12"}, "100:900:5")
QUIET = ComputeOptions(progress=False)


def _run(m5, out, spec=SPEC, **store):
    """``run_sweep`` of ``spec`` into ``out`` in chunks of 10 points (``store``: the other
    store options)."""
    return run_sweep(m5, spec, StoreOptions(out, chunk_points=10, **store), QUIET, "test")


@pytest.fixture(scope="module")
def ref(m5):
    return sweep(m5, SPEC, StoreOptions(chunk_points=10), QUIET, "test")


def _same(ds, ref):
    assert ds.identical(ref.assign_attrs(ds.attrs))
    for name in ref.data_vars:  # bit for bit, not just equal within NaN rules
        assert ds[name].values.tobytes() == ref[name].values.tobytes()
