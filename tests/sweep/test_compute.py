"""activemount.sweep.compute: the chunk kernels, every quantity against point evaluations of the
model (responses, cases, modes with their damping), and the checks of what a chunk returns."""

import dataclasses

import numpy as np
import pytest
from conftest import load_cell_model, load_cell_outputs

import activemount as am
from activemount.errors import ActivemountError
from activemount.studies.hong2024.cases import run_cases
from activemount.sweep import ComputeOptions, SweepSpec, compute_chunk, evaluate_chunk, sweep
from activemount.sweep.plan import make_plan


# --- sweeps: modes with damping, no position; sweep_map labels and log axes --------------------
def test_modes_sweep_has_damping_and_no_position(tmp_path):
    from activemount.sweep import ComputeOptions, StoreOptions, SweepSpec, sweep

    m = am.Model()
    quiet = ComputeOptions(progress=False)
    ds = sweep(m, SweepSpec({"k_m1z": "2e6:8e6:3"}, quantity="modes"), compute=quiet)
    assert "position" not in ds.dims and "position" not in ds.coords
    assert set(ds.data_vars) == {"natural_frequency_hz", "damping_ratio"}
    assert ds["damping_ratio"].attrs["units"] == "1"
    assert ds["damping_ratio"].attrs["long_name"] == "modal damping ratio"
    assert "phi^T C phi" in ds["damping_ratio"].attrs["comment"]
    for i, kv in enumerate(ds["k_m1z"].values):
        ref = m.with_params(k_m1z=float(kv)).modes()
        assert np.allclose(ds["damping_ratio"].values[i], ref.damping_ratio, rtol=1e-10, atol=0)
    six = sweep(am.Model("paper"), SweepSpec({"k_m1z": "2e6:8e6:2"}, quantity="modes"),
                compute=quiet)
    ref = am.Model("paper").with_params(k_m1z=2e6).modes()
    zero = [mo.zero_stiffness for mo in ref.modes]
    assert zero[0] and six["damping_ratio"].values[0, 0] == 0.0  # no damping ratio: 0 stored
    assert np.allclose(six["damping_ratio"].values[0, 1:], ref.damping_ratio[1:], rtol=1e-10)
    out = tmp_path / "m.nc"
    sweep(m, SweepSpec({"k_m1z": "2e6:8e6:3"}, quantity="modes"), StoreOptions(str(out)), quiet)
    import xarray as xr

    back = xr.load_dataset(out)
    assert "position" not in back.dims and "damping_ratio" in back


QUIET = ComputeOptions(progress=False)


def test_response_equals_point_evaluations(m5):
    ds = sweep(m5, SweepSpec({"k_m2z": "1e5:2e6:4", "m_1": "1.5 kg:2 kg:3"}, "50:1500:7:log"),
               compute=QUIET)
    assert ds["response_re_m"].dims == ("k_m2z", "m_1", "freq_hz", "position")
    for kv in ds.k_m2z.values[[0, 3]]:
        for mv in ds.m_1.values[[0, 2]]:
            fr = m5.with_params(k_m2z=float(kv), m_1=float(mv)).frequency_response(
                freq=ds.freq_hz.values, force=10.0)
            sel = ds.sel(k_m2z=kv, m_1=mv)
            z = sel["response_re_m"].values + 1j * sel["response_im_m"].values
            assert np.all(np.abs(z - fr.y1) <= 1e-12 * np.abs(fr.y1).max(axis=1)[:, None])
            assert np.allclose(sel["rms_m"].values, fr.rms, rtol=1e-12, atol=0)


def test_cases_equal_run_cases(m5):
    ds = sweep(m5, SweepSpec(["c_m1z=10:40:3"], "400", quantity="cases"), compute=QUIET)
    for cv in ds.c_m1z.values:
        ref = run_cases(m5.with_params(c_m1z=float(cv)), 400.0, 10.0)
        sel = ds.sel(c_m1z=cv, freq_hz=400.0)
        for r in ref:
            row = sel.sel(case=r.case)
            assert row["force_amplitude_n"].item() == pytest.approx(r.control.amplitude_n,
                                                                   rel=1e-12)
            assert row["force_phase_deg"].item() == pytest.approx(r.control.phase_deg,
                                                                 abs=1e-9)
            assert np.allclose(row["rms_after_m"].values, r.rms_after, rtol=1e-9,
                               atol=1e-12 * r.rms_before.max())
        assert np.allclose(sel["rms_before_m"].values, ref[0].rms_before, rtol=1e-12)


def test_modes_equal_modal_analysis(m5):
    ds = sweep(m5, SweepSpec({"k_m1z": "2e6:8e6:3"}, quantity="modes"), compute=QUIET)
    for kv in ds.k_m1z.values:
        ref = m5.with_params(k_m1z=float(kv)).modes().freq_hz
        assert np.allclose(ds["natural_frequency_hz"].sel(k_m1z=kv).values, ref, rtol=1e-10)


def _plan(model, chunk_points=10, **kw):
    spec = SweepSpec(**{"vary": {"k_m2z": "1e5:2e6:7", "m_1": "1.5:2:2"}, "freq": "100:500:3",
                        **kw})
    return make_plan(model, spec.resolve(model), chunk_points, None)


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


def test_sweep_of_force_velocity_acceleration_positions():
    """A response sweep over load cells, an acceleration and a displacement of the load-cell
    file (a random sample of three parameters): every phasor equals the outputs written from
    the physics in numpy at that sample (conftest.load_cell_outputs: round-off, 1e-9 of the
    value), the RMS is |y| / sqrt 2, and the store says each position's
    unit and kind (the variable's units point to the coordinate since they differ)."""
    m = load_cell_model(None)
    pos = ("lc_rear", "lc_total", "eng_az", "sub_z")
    ds = sweep(m, SweepSpec({"k_r": "1e5:4e5:3", "c_f": "100:900:3", "m_e": "80:160:3"},
                            "5:90:6", positions=pos, sample="random", count=5, seed=11),
               compute=ComputeOptions(progress=False))
    assert list(ds["position_unit"].values) == ["N", "N", "m/s^2", "m"]
    assert list(ds["position_kind"].values) == ["force", "force", "acceleration",
                                                 "displacement"]
    assert ds["response_re_m"].attrs["units"] == "see position_unit"
    y = ds["response_re_m"].values + 1j * ds["response_im_m"].values
    u = np.array([25.0, 0.0])  # the file's declared amplitude of F_eng, the sweep's default
    for s in range(5):
        ms = m.with_params(**{n: float(ds[n].values[s]) for n in ("k_r", "c_f", "m_e")})
        for i, f in enumerate(ds["freq_hz"].values):
            ref = load_cell_outputs(ms, 2 * np.pi * f, u)
            for j, p in enumerate(pos):
                assert abs(y[s, i, j] - ref[p]) <= 1e-9 * abs(ref[p])
    np.testing.assert_allclose(ds["rms_m"].values, np.abs(y) / np.sqrt(2), rtol=1e-12)
