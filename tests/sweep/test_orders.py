"""activemount.sweep.orders, engine speed as a sweep axis (issue 14): each order's steady-state
response and least-squares force against direct evaluations; the store, resume and bad input."""

import json

import numpy as np
import pytest
import xarray as xr
from conftest import TR4CYL

import activemount as am
from activemount.cli import main
from activemount.errors import ActivemountError
from activemount.orders.profiles import OrderExcitation, RpmProfile
from activemount.orders.steady import order_optimum
from activemount.sweep import ComputeOptions, OrderSweep, StoreOptions, SweepSpec, run_sweep, sweep

RPM = "1200:6000:13"
QUIET = ComputeOptions(progress=False)


def _sample_values(ds, i, names):
    return {n: float(ds[n].values[i]) for n in names}


def test_order_response_equals_frequency_response_times_amplitude(m5):
    """Seeded random parameter sets x the rpm axis, two orders on the rpm^2 law, sine phase:
    every phasor equals the direct frequency response at o rpm / 60 Hz per newton times
    A_o (rpm / ref)^2 e^{-i pi/2}.  1e-9 relative: both sides solve the same linear system
    at the same frequency in double precision (measured differences ~1e-15)."""
    names = ("k_m2z", "c_m1z", "m_1")
    orders = (2.0, 4.5)
    spec = SweepSpec({"rpm": RPM, "k_m2z": "1e5:2e6", "c_m1z": "10:60", "m_1": "1.2:2.5"},
                     sample="random", count=5, seed=11, positions=["P1", "P4", "P2"],
                     orders=OrderSweep(orders, (8.0, 1.5), "rpm2", 2500.0, "sine"))
    ds = sweep(m5, spec, compute=QUIET)
    assert ds["response_re_m"].dims == ("sample", "rpm", "order", "position")
    assert "order_freq_hz" in ds.coords
    rpm = ds.rpm.values
    assert np.allclose(rpm, np.linspace(1200, 6000, 13), rtol=0, atol=0)
    fo = rpm[:, None] * np.array(orders) / 60.0
    amp = np.array([8.0, 1.5]) * (rpm[:, None] / 2500.0) ** 2
    rows = [m5.outputs.index(p) for p in ("P1", "P4", "P2")]
    checked = 0
    for i in range(5):
        model = m5.with_params(**_sample_values(ds, i, names))
        z = (ds["response_re_m"].values[i] + 1j * ds["response_im_m"].values[i])
        assert np.array_equal(ds["order_freq_hz"].values[i], fo)
        for k in range(len(orders)):
            y1 = model.frequency_response(freq=fo[:, k], force=1.0).y1[:, rows]
            want = amp[:, k, None] * np.exp(-0.5j * np.pi) * y1
            err = np.abs(z[:, k] - want) / np.abs(want).max(axis=1, keepdims=True)
            assert err.max() <= 1e-9
            checked += want.size
    assert checked == 5 * 13 * 2 * 3


def test_order_response_grid_with_parameters_and_magphase(m5):
    """rpm combined with parameter axes is a grid (rpm last); amplitude/phase as the sweep's
    --complex magphase."""
    ds = sweep(m5, SweepSpec({"k_m2z": "1e5:2e6:3", "rpm": "1500:4500:4", "m_1": "1.5:2:2"},
                             positions=["P1"], orders=OrderSweep((2,), 10.0),
                             complex_as="magphase"), compute=QUIET)
    assert ds["response_amp_m"].dims == ("k_m2z", "m_1", "rpm", "order", "position")
    kv, mv, r = 1.05e6, 2.0, 3500.0
    sel = ds.sel(k_m2z=kv, m_1=mv, rpm=r, order=2.0, position="P1")
    y1 = m5.with_params(k_m2z=kv, m_1=mv).frequency_response(freq=[2 * r / 60], force=10.0)
    z = complex(y1.y1[0, m5.outputs.index("P1")])
    assert sel["response_amp_m"].item() == pytest.approx(abs(z), rel=1e-9)
    assert sel["response_phase_deg"].item() == pytest.approx(np.degrees(np.angle(z)),
                                                             abs=1e-7)
    assert sel["order_freq_hz"].item() == pytest.approx(2 * r / 60, rel=1e-15)


def test_order_control_force_equals_order_optimum():
    """The least-squares force and residual per order (2 actuators, 3 error sensors: a
    non-zero residual) equal order_control.order_optimum on seeded random parameters;
    1e-9 relative to the largest force / residual of each (rpm, order): the same solve
    (least_squares_forces) on gains from two kernels."""
    mb = am.Model("both-active")
    sensors, acts = ("P1", "P4", "P2"), ("f_ac1", "f_ac2")
    orders, amps = (2.0, 3.5), (8.0, 2.0)
    spec = SweepSpec({"rpm": RPM, "k_m2z": "2e5:2e6", "c_m2z": "20:80"}, sample="random",
                     count=3, seed=4, quantity="control-force", complex_as="reim",
                     orders=OrderSweep(orders, amps, "rpm2", 3000.0, error_sensor=sensors,
                                       actuator=acts))
    ds = sweep(mb, spec, compute=QUIET)
    assert ds["force_re_n"].dims == ("sample", "rpm", "order", "actuator")
    assert ds["residual_re_m"].dims == ("sample", "rpm", "order", "error_sensor")
    assert list(ds.actuator.values) == list(acts)
    assert list(ds.error_sensor.values) == list(sensors)
    rpm = ds.rpm.values
    exc = OrderExcitation(RpmProfile.linear(1200, 6000, 1.0), orders, amps, "rpm2", 3000.0)
    for i in range(3):
        opt = order_optimum(mb.with_params(**_sample_values(ds, i, ("k_m2z", "c_m2z"))),
                            exc, sensors, acts, rpm)
        F = ds["force_re_n"].values[i] + 1j * ds["force_im_n"].values[i]
        res = ds["residual_re_m"].values[i] + 1j * ds["residual_im_m"].values[i]
        scale_f = np.abs(opt.forces).max(axis=-1, keepdims=True)
        scale_r = np.abs(opt.residual).max(axis=-1, keepdims=True)
        assert (np.abs(F - opt.forces) / scale_f).max() <= 1e-9
        assert (np.abs(res - opt.residual) / scale_r).max() <= 1e-9
        # three sensors, two actuators: the optimum leaves a residual, below the
        # uncontrolled level
        assert np.all(np.sum(np.abs(res) ** 2, -1) < np.sum(np.abs(opt.uncontrolled) ** 2, -1))
        assert np.all(np.sum(np.abs(res) ** 2, -1) > 1e-12 * np.sum(
            np.abs(opt.uncontrolled) ** 2, -1))


def test_order_control_one_actuator_one_sensor_cancels(m5):
    """One actuator, one sensor: the optimum zeroes the order (Eq. 32); magphase default."""
    ds = sweep(m5, SweepSpec({"rpm": "1200:6000:5"}, quantity="control-force",
                             orders=OrderSweep((2, 4))), compute=QUIET)
    assert set(ds.data_vars) == {"force_amplitude_n", "force_phase_deg", "residual_amp_m",
                                 "residual_phase_deg"}
    exc = OrderExcitation(RpmProfile.constant(3000, 1.0), (2.0, 4.0), (10.0,))
    opt = order_optimum(m5, exc, ("P1",), ("f_ac1",), ds.rpm.values)
    assert np.allclose(ds["force_amplitude_n"].values, np.abs(opt.forces), rtol=1e-9, atol=0)
    und = np.abs(opt.uncontrolled).max()
    assert ds["residual_amp_m"].values.max() <= 1e-9 * und


def test_store_resume_and_attributes(m5, tmp_path):
    """The sweep's verified store: .zarr and .nc equal the in-memory result, a damaged chunk
    is recomputed (the others verified and kept), the orders are in the attributes and the
    key."""
    spec = SweepSpec({"rpm": "1200:6000:25", "k_m2z": "1e5:2e6:4"}, positions=["P1", "P4"],
                     orders=OrderSweep((2, 4), (10.0, 3.0)))

    def run(spec, out, **store):
        return run_sweep(m5, spec, StoreOptions(out, chunk_points=20, **store), QUIET, "test")

    ref = sweep(m5, spec, StoreOptions(chunk_points=20), QUIET, "test")
    out = tmp_path / "o.zarr"
    first = run(spec, out)
    assert first.chunks == 8 and first.points_computed == 100
    (out / "response_re_m" / "1.1.0.0").write_bytes(b"")  # one chunk damaged
    with pytest.warns(RuntimeWarning, match="failed verification"):
        again = run(spec, out)
    assert (again.chunks_verified, again.points_computed) == (7, 5)
    assert again.content_sha256 == first.content_sha256
    nc = run(spec, tmp_path / "o.nc", table="none")
    assert nc.content_sha256 == first.content_sha256
    for ds in (again.dataset, nc.dataset):
        assert "order_freq_hz" in ds.coords
        for name in ("response_re_m", "response_im_m", "order_freq_hz"):
            assert np.array_equal(ds[name].values, ref[name].values), name
        doc = json.loads(ds.attrs["orders"])
        assert doc["orders"] == [2.0, 4.0] and doc["amplitudes_n"] == [10.0, 3.0]
        assert json.loads(ds.attrs["rpm_axis"]) == [1200.0, 6000.0, 25, False]
        assert "force_n" not in ds.attrs
        ds.close()
    # another set of orders is another sweep: refused, not mixed
    other = SweepSpec(spec.vary, positions=spec.positions, orders=OrderSweep((2,), 10.0))
    with pytest.raises(ActivemountError, match="different command"):
        run(other, tmp_path / "o.nc")
    table = (tmp_path / "o.csv").read_text().splitlines()
    assert table[0].split(",")[:4] == ["k_m2z", "rpm", "order", "position"]
    assert "order_freq_hz" in table[0] and len(table) == 1 + 4 * 25 * 2 * 2


def test_api_orders_alone_and_bad_orders(m5):
    ds = sweep(m5, SweepSpec({"rpm": "1200:6000:3"}, orders="2,4", positions=["P1"]),
               compute=QUIET)
    assert dict(ds.sizes) == {"rpm": 3, "order": 2, "position": 1}
    with pytest.raises(ActivemountError, match="^orders: expected numbers"):
        sweep(m5, SweepSpec({"rpm": "1200:6000:3"}, orders=object()), compute=QUIET)
    with pytest.raises(ActivemountError, match="^orders: need an engine-speed axis"):
        sweep(m5, SweepSpec({"k_m2z": "1e5:2e6:3"}, orders=(2,)), compute=QUIET)
    for name, value in (("freq", "400"), ("force", 3.0)):  # the order amplitudes instead
        with pytest.raises(ActivemountError, match=f"^{name}: not used with `orders`"):
            SweepSpec({"rpm": "1200:6000:3"}, orders=(2,), **{name: value})


def test_order_sweep_drives_a_moment_with_its_phase(tmp_path):
    """`--drive T_roll='2 N*m@90'` with --orders: each order's response is 2 e^{i 90 deg}
    times the order amplitude (1 with a drive) times the moment's FRF, against
    `frequency_response` (measured <= 2.3e-16; 1e-12 relative)."""
    out = tmp_path / "o.zarr"
    code = main(["sweep", "-t", TR4CYL, "--vary", "rpm=1500:3000:4", "--orders", "2",
                 "--quantity", "response", "--positions", "m1_c_z", "--drive",
                 "T_roll=2 N*m@90", "--out", str(out), "--no-progress"])
    assert code == 0
    ds = xr.open_zarr(out)
    m = am.Model(TR4CYL)
    z = (ds["response_re_m"].values + 1j * ds["response_im_m"].values).ravel()
    for rpm, v in zip(ds["rpm"].values, z, strict=True):
        h = m.frequency_response(freq=2 * rpm / 60, force=0.0,
                                 controls={"F_2nd": 0.0, "T_roll": 1.0}).y1[0]
        assert abs(v / (2j * h[m.outputs.index("m1_c_z")]) - 1) < 1e-12
