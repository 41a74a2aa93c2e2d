"""activemount.sweep.plan and .compute: the chunk grid, the jobs it hands out, the kernels and
the checks of what comes back."""

import dataclasses

import numpy as np
import pytest

import activemount as am
from activemount.errors import ActivemountError
from activemount.sweep import SweepSpec, compute_chunk, evaluate_chunk
from activemount.sweep import plan as sweep_plan
from activemount.sweep.plan import make_plan


@pytest.fixture(scope="module")
def m5():
    return am.Model("paper-5dof")


def _plan(model, chunk_points=10, **kw):
    spec = SweepSpec(**{"vary": {"k_m2z": "1e5:2e6:7", "m_1": "1.5:2:2"}, "freq": "100:500:3",
                        **kw})
    return make_plan(model, spec.resolve(model), chunk_points, None)


def test_jobs_cover_the_grid_once_in_order(m5):
    plan = _plan(m5)
    lay = plan.layout
    assert lay.lead_dims == ("k_m2z", "m_1", "freq") and lay.lead_shape == (7, 2, 3)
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


def test_compute_chunk_is_evaluate_chunk_shaped_and_cast(m5):
    plan = _plan(m5)
    job = plan.job(3)
    raw = evaluate_chunk(job)
    assert raw["rms_m"].shape == (2, 3, len(m5.outputs)) and raw["rms_m"].dtype == np.float64
    got = compute_chunk(job)
    for name, a in raw.items():
        assert got[name].shape == (1, 2, 3, len(m5.outputs))
        assert np.array_equal(got[name].reshape(a.shape), a)
    f32 = compute_chunk(dataclasses.replace(job, dtype="float32"))
    assert all(a.dtype == np.float32 and a.flags.c_contiguous for a in f32.values())
    plan.check(3, got)  # what the kernels give passes the chunk check


def test_chunk_points_are_capped_by_memory(m5, monkeypatch):
    monkeypatch.setattr(sweep_plan, "CHUNK_BYTES", 2000)  # a few points per chunk at most
    plan = _plan(m5, chunk_points=10**6)
    assert np.prod(plan.layout.chunk_lead) < 14 * 3


def test_a_malformed_or_non_finite_chunk_is_refused(m5):
    plan = _plan(m5)
    good = compute_chunk(plan.job(0))
    with pytest.raises(ActivemountError, match=r"chunk 0 came back malformed \(variables"):
        plan.check(0, {k: v for k, v in good.items() if k != "rms_m"})
    with pytest.raises(ActivemountError, match="rms_m: float32 .* expected float64"):
        plan.check(0, {**good, "rms_m": good["rms_m"].astype(np.float32)})
    bad = {**good, "rms_m": good["rms_m"].copy()}
    bad["rms_m"][0, 1, 2, 0] = np.nan
    with pytest.raises(ActivemountError, match=r"rms_m is not finite at k_m2z=100000, m_1=2, "
                                               r"freq=500 Hz"):
        plan.check(0, bad)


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
