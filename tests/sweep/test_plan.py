"""activemount.sweep.plan: the chunk grid, the jobs it hands out, the sampled parameter sets
(seeded, LHS stratified) and the memory and disk guards."""

import numpy as np
import pytest

from activemount.errors import ActivemountError
from activemount.sweep import ComputeOptions, SweepSpec, sweep
from activemount.sweep import plan as sweep_plan
from activemount.sweep.plan import make_plan


def _plan(model, chunk_points=10, **kw):
    spec = SweepSpec(**{"vary": {"k_m2z": "1e5:2e6:7", "m_1": "1.5:2:2"}, "freq": "100:500:3",
                        **kw})
    return make_plan(model, spec.resolve(model), chunk_points, None)


def test_jobs_cover_the_grid_once_in_order(m5):
    plan = _plan(m5)
    lay = plan.layout
    assert lay.lead_dims == ("k_m2z", "m_1", "freq_hz") and lay.lead_shape == (7, 2, 3)
    assert lay.chunk_lead == (1, 2, 3) and lay.n_chunks == 7  # (1, c, full) blocks
    rows = []
    for i in range(lay.n_chunks):
        job = plan.job(i)
        assert job.lead == (1, 2, 3) and np.array_equal(job.freq_hz, [100.0, 300.0, 500.0])
        rows.append(job.params)
    P = np.concatenate(rows)
    k = m5.kernels.PARAM_NAMES
    kv, mv = P[:, k.index("k_m2z")], P[:, k.index("m_1")]
    want = np.meshgrid(np.linspace(1e5, 2e6, 7), [1.5, 2.0], indexing="ij")
    assert np.array_equal(kv, want[0].ravel()) and np.array_equal(mv, want[1].ravel())
    fixed = [j for j, n in enumerate(k) if n not in ("k_m2z", "m_1")]
    assert np.array_equal(P[:, fixed], np.tile(m5.params.array()[fixed], (14, 1)))


def test_chunk_points_are_capped_by_memory(m5, monkeypatch):
    monkeypatch.setattr(sweep_plan, "CHUNK_BYTES", 2000)  # a few points per chunk at most
    plan = _plan(m5, chunk_points=10**6)
    assert np.prod(plan.layout.chunk_lead) < 14 * 3


def test_invalid_parameter_sets_are_refused_before_the_kernels(m5):
    plan = _plan(m5, vary={"k_m2z": "1e5:2e6:3"})
    plan.base = plan.base.copy()
    plan.base[m5.kernels.PARAM_NAMES.index("m_1")] = -1.0
    with pytest.raises(ActivemountError, match=r"vary\['m_1'\]: mass must stay > 0"):
        plan.job(0)


def test_guards_refuse_an_axis_a_result_and_a_disk(m5, monkeypatch, tmp_path):
    monkeypatch.setattr(sweep_plan, "_available_memory", lambda: 2**30)
    spec = SweepSpec({"k_m2z": "1e5:2e6:100000000"}).resolve(m5)
    with pytest.raises(ActivemountError, match=r"vary\['k_m2z'\]: 100,000,000 values need"):
        make_plan(m5, spec, 10, None)
    spec = SweepSpec({"k_m2z": "1e5:2e6:3000"}, "1:100:3000").resolve(m5)
    with pytest.raises(ActivemountError, match="the result needs .* in memory"):
        make_plan(m5, spec, 10, None)
    monkeypatch.setattr(sweep_plan, "_free_disk", lambda path: 1000)
    with pytest.raises(ActivemountError, match="of disk .* are free at"):
        make_plan(m5, spec, 10, tmp_path / "big.zarr")


QUIET = ComputeOptions(progress=False)


def test_sampling_is_seeded_and_lhs_stratified(m5):
    spec = SweepSpec({"k_m2z": "1e5:1e6", "d": "0.01:0.1"}, "400", sample="lhs", count=16,
                     seed=5)
    a = sweep(m5, spec, compute=QUIET)
    b = sweep(m5, spec, compute=QUIET)
    assert a.identical(b) and a["rms_m"].dims[0] == "sample"
    u = (a.k_m2z.values - 1e5) / 9e5
    assert sorted(np.floor(u * 16).astype(int)) == list(range(16))  # one per stratum
    r = sweep(m5, SweepSpec({"k_m2z": "1e5:1e6:log"}, "400", sample="random", count=50,
                            seed=1), compute=QUIET)
    assert r.k_m2z.min() >= 1e5 and r.k_m2z.max() <= 1e6
