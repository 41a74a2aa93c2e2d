"""Engine orders: rpm profiles, crank angle, order excitation, rpm files, order analysis, CLI."""

import json
import math

import numpy as np
import pytest
from conftest import run

from activemount.errors import ActivemountError
from activemount.orders.analysis import campbell, default_window_revs, tracked_dft
from activemount.orders.profiles import OrderExcitation, RpmProfile


# --- rpm profiles and the crank angle ----------------------------------------------------
def test_crank_angle_is_the_exact_integral_of_piecewise_linear_rpm():
    """revolutions(t) against scipy's adaptive quadrature of rpm(t)/60, seeded knots."""
    from scipy.integrate import quad

    rng = np.random.default_rng(11)
    t = np.concatenate([[0.0], np.cumsum(rng.uniform(0.05, 1.0, 12))])
    r = rng.uniform(800, 7000, t.size)
    prof = RpmProfile(t, r, "random")
    probe = np.concatenate([rng.uniform(0, t[-1], 40), t, [t[-1] + 0.5]])
    got = prof.revolutions(probe)
    for x, g in zip(probe, got, strict=True):
        want = quad(lambda s: prof.rpm_at(s) / 60.0, 0.0, x, points=t[t < x], limit=200,
                    epsabs=1e-12, epsrel=1e-13)[0]
        # exact formula vs adaptive quadrature of a piecewise-linear integrand: round-off
        assert g == pytest.approx(want, rel=1e-11, abs=1e-11)
    assert np.allclose(prof.crank_angle(probe), 2 * np.pi * got, rtol=1e-15)


def test_constant_and_linear_profiles():
    c = RpmProfile.constant(3000, 2.0)
    t = np.linspace(0, 2, 7)
    assert np.allclose(c.revolutions(t), 50.0 * t, rtol=1e-14)
    lin = RpmProfile.linear(1200, 6000, 8.0)
    # rpm(t) = 1200 + 600 t: revolutions = (1200 t + 300 t^2) / 60
    assert np.allclose(lin.revolutions(t * 4), (1200 * 4 * t + 300 * (4 * t) ** 2) / 60,
                       rtol=1e-14)
    assert lin.rpm_at(4.0) == pytest.approx(3600.0)
    assert lin.duration == 8.0 and lin.min_rpm == 1200 and lin.max_rpm == 6000
    down = RpmProfile.parse("5000:2000", 3.0)
    assert down.source.startswith("run-down") and down.rpm_at(3.0) == pytest.approx(2000)
    assert RpmProfile.parse("3000", 1.0).rpm_at(0.5) == 3000.0


@pytest.mark.parametrize("text,duration,match", [
    ("1200:", 2.0, "START:STOP"), ("a:b", 2.0, "START:STOP"), ("1:2:3", 2.0, "START:STOP"),
    ("-100", 2.0, "rpm must be"), ("0:3000", 2.0, "rpm must be"), ("nan", 2.0, "rpm must be"),
    ("3000", None, "^duration: needed with `rpm`"), ("3000", -1.0, "^duration: "),
])
def test_rpm_spec_errors(text, duration, match):
    with pytest.raises(ActivemountError, match=match):
        RpmProfile.parse(text, duration)


# --- order excitation --------------------------------------------------------------------
def test_excitation_phase_follows_the_crank_angle():
    prof = RpmProfile.linear(1000, 5000, 4.0)
    exc = OrderExcitation(prof, (2, 4.5), (10, 3))
    t = np.linspace(0, 4, 2001)
    th = prof.crank_angle(t)
    want = 10 * np.cos(2 * th) + 3 * np.cos(4.5 * th)
    assert np.allclose(exc(t), want, rtol=0, atol=1e-12)
    assert np.allclose(exc.phasors(t).real.sum(axis=1), want, atol=1e-12)
    assert exc.max_freq_hz == pytest.approx(4.5 * 5000 / 60)
    assert np.allclose(exc.order_frequencies(prof.rpm_at(t))[:, 0], 2 * prof.rpm_at(t) / 60)


def test_rpm2_law_scales_with_speed_squared():
    prof = RpmProfile.linear(1000, 4000, 2.0)
    exc = OrderExcitation(prof, (2,), (5.0,), "rpm2", 2000)
    assert exc.order_amplitudes([1000, 2000, 4000])[:, 0] == pytest.approx([1.25, 5.0, 20.0])
    t = np.linspace(0, 2, 501)
    amp = 5.0 * (prof.rpm_at(t) / 2000) ** 2
    assert np.allclose(exc(t), amp * np.cos(2 * prof.crank_angle(t)), atol=1e-12)


@pytest.mark.parametrize("kw,match", [
    ({"orders": (2, 2)}, "distinct"), ({"orders": (0,)}, "^orders: "),
    ({"orders": (2, 4), "amplitudes": (1, 2, 3)}, "one amplitude per order"),
    ({"amplitudes": (-1,)}, "^amplitudes: "), ({"force_law": "rpm3"}, "^force_law: "),
    ({"force_law": "rpm2"}, "^ref_rpm: needed"), ({"ref_rpm": 3000}, "only with"),
])
def test_excitation_errors(kw, match):
    args = {"orders": (2,), "amplitudes": (10,)} | kw
    with pytest.raises(ActivemountError, match=match):
        OrderExcitation(RpmProfile.constant(3000, 1.0), **args)


# --- rpm files (untrusted input) ---------------------------------------------------------
def test_rpm_file_with_header_and_comments(tmp_path):
    f = tmp_path / "speed.csv"
    f.write_text("# measured tacho\ntime_s,rpm\n0,1000\n0.5,1500\n\n2.0,3000\n", encoding="utf-8")
    prof = RpmProfile.from_csv(f)
    assert prof.duration == 2.0 and prof.time_s.tolist() == [0, 0.5, 2.0]
    short = RpmProfile.from_csv(f, 1.0)
    assert short.duration == 1.0 and short.rpm_at(1.0) == pytest.approx(2000.0)
    assert short.revolutions(1.0) == pytest.approx(prof.revolutions(1.0), rel=1e-14)
    with pytest.raises(ActivemountError, match="longer than speed.csv"):
        RpmProfile.from_csv(f, 3.0)


BAD_FILES = {
    "not_monotonic": ("0,1000\n1,2000\n0.5,3000\n", "not after the previous row"),
    "duplicate_time": ("0,1000\n1,2000\n1,3000\n", "not after the previous row"),
    "nan": ("0,1000\n1,nan\n", "finite"),
    "inf_time": ("0,1000\ninf,2000\n", "finite"),
    "negative_rpm": ("0,1000\n1,-5\n", "rpm -5 must be in"),
    "zero_rpm": ("0,0\n1,1000\n", "rpm 0 must be in"),
    "huge_rpm": ("0,1000\n1,1e9\n", "must be in"),
    "late_start": ("0.5,1000\n1,2000\n", "first time must be 0"),
    "one_row": ("0,1000\n", "at least two rows"),
    "empty": ("", "at least two rows"),
    "three_columns": ("0,1000,5\n1,2000,5\n", "expected 2 columns"),
    "text_in_data": ("0,1000\n1,fast\n", "expected two numbers"),
    "two_headers": ("time,rpm\ntime,rpm\n0,1000\n1,2000\n", "expected two numbers"),
    "huge_field": ("0,1000\n1," + "9" * 200_000 + "\n", "not a CSV row"),
    "nul_byte": ("0,1000\n1,20\x0000\n", "row 2"),
    "python": ("0,1000\n__import__('os').system('echo hi'),1\n", "expected two numbers"),
}


@pytest.mark.parametrize("name", list(BAD_FILES))
def test_bad_rpm_files_are_one_line_errors(tmp_path, capsys, name):
    text, match = BAD_FILES[name]
    f = tmp_path / f"{name}.csv"
    f.write_text(text, encoding="utf-8")
    out = tmp_path / "never.nc"
    code, stdout, err = run(capsys, "runup", "--rpm-file", str(f), "--out", str(out))
    assert code == 2 and stdout == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("activemount: error: --rpm-file"), err
    assert match in lines[0]
    assert not out.exists() and list(tmp_path.iterdir()) == [f]


def test_rpm_file_size_row_and_encoding_limits(tmp_path, capsys, monkeypatch):
    from activemount.orders import profiles as orders

    f = tmp_path / "big.csv"
    f.write_text("0,1000\n" + "".join(f"{i},1000\n" for i in range(1, 50)), encoding="utf-8")
    monkeypatch.setattr(orders, "MAX_RPM_FILE_BYTES", 100)
    code, _, err = run(capsys, "runup", "--rpm-file", str(f))
    assert code == 2 and "above the 100-byte limit" in err
    monkeypatch.setattr(orders, "MAX_RPM_FILE_BYTES", 10**6)
    monkeypatch.setattr(orders, "MAX_RPM_ROWS", 20)
    code, _, err = run(capsys, "runup", "--rpm-file", str(f))
    assert code == 2 and "more than 20 rows" in err
    b = tmp_path / "binary.csv"
    b.write_bytes(b"\xff\xfe\x00\x01")
    code, _, err = run(capsys, "runup", "--rpm-file", str(b))
    assert code == 2 and "not UTF-8" in err
    for missing in (tmp_path / "missing.csv", tmp_path):
        code, _, err = run(capsys, "runup", "--rpm-file", str(missing))
        assert code == 2 and len(err.strip().splitlines()) == 1 and "--rpm-file" in err


# --- order analysis ----------------------------------------------------------------------
def test_default_window_revs():
    assert default_window_revs((2, 4)) == 4.0
    assert default_window_revs((1.5, 3)) == 4.0  # common period 2 rev
    assert default_window_revs((0.5,), min_revs=5) == 6.0
    assert default_window_revs((2.37,)) == 4.0  # no common period: the minimum


def test_tracked_dft_recovers_amplitude_and_phase_and_rejects_other_orders():
    """Constant speed: a_o cos(o theta + phi_o) + offset; the Hann window over whole cycles of
    every order nulls the others.  Measured error 1.2e-9 of the largest amplitude (trapezoid and
    window ends interpolated in angle); 1e-7 leaves a margin."""
    rng = np.random.default_rng(5)
    prof = RpmProfile.constant(3300, 1.5)
    t = np.arange(int(1.5 * 15000) + 1) / 15000
    th = prof.crank_angle(t)
    orders, amps = (1.5, 2.0, 4.0, 6.0), rng.uniform(0.5, 10, 4)
    phases = rng.uniform(-np.pi, np.pi, 4)
    y = 0.3 + sum(a * np.cos(o * th + p) for o, a, p in zip(orders, amps, phases, strict=True))
    win = default_window_revs(orders)
    for o, a, p in zip(orders, amps, phases, strict=True):
        A = tracked_dft(y, th, o, win)
        ok = np.isfinite(A)
        half = win / 2 / 55.0  # half a window [s] at 3300 rpm = 55 rev/s: out at each end
        assert abs(ok.sum() - np.sum((t >= half) & (t <= 1.5 - half))) <= 2
        assert np.abs(A[ok] - a * np.exp(1j * p)).max() < 1e-7 * amps.max()
    assert np.abs(tracked_dft(y, th, 3.0, win)[ok]).max() < 1e-7 * amps.max()  # absent order


def test_tracked_dft_follows_a_run_up():
    """a(t) cos(2 theta) with a linear amplitude ramp during a run-up: the Hann average
    of a linear ramp in a window symmetric in angle is close to the centre value (measured
    7e-5 of the largest amplitude: the window is symmetric in angle, not in time)."""
    prof = RpmProfile.linear(1500, 5000, 3.0)
    t = np.arange(int(3 * 15000) + 1) / 15000
    th = prof.crank_angle(t)
    a = 1 + t
    A = tracked_dft(np.column_stack([a * np.cos(2 * th), 2 * a * np.sin(2 * th)]), th, 2.0, 4)
    ok = np.isfinite(A[:, 0])
    assert np.abs(np.abs(A[ok, 0]) - a[ok]).max() < 5e-4 * a.max()
    assert np.allclose(A[ok, 1] / A[ok, 0], -2j, rtol=1e-4)  # sin = cos delayed 90 deg


def test_campbell_peaks_sit_on_the_order_lines():
    prof = RpmProfile.linear(1200, 6000, 4.0)
    exc = OrderExcitation(prof, (2, 4), (1e-5, 1e-6))  # [m]: a 10 um and a 1 um order
    fs = 5000.0
    t = np.arange(int(4 * fs) + 1) / fs
    c = campbell(exc(t), fs, prof.rpm_at(t))
    df = c["f"][1] - c["f"][0]
    for i in range(c["t"].size):
        fo2 = 2 * c["rpm"][i] / 60
        lo = c["f"] < 1.5 * fo2
        peak = c["f"][lo][np.argmax(c["db"][lo, i])]
        # the order sweeps ~6.7 Hz/frame-length; the peak bin stays within two bins of it
        assert abs(peak - fo2) <= 2 * df + 1e-9
    mid = c["t"].size // 2
    assert c["db"][:, mid].max() == pytest.approx(20.0, abs=2.0)  # 10 um = 20 dB re 1 um


# --- the runup command -------------------------------------------------------------------
def test_runup_json_is_exactly_the_issue_schema(capsys):
    code, out, err = run(capsys, "runup", "--rpm", "2000:3000", "--duration", "2.5",
                         "--orders", "2,4", "--order-amplitudes", "10,2", "--json")
    assert code == 0, err
    doc = json.loads(out)
    assert set(doc) == {"topology", "orders", "positions", "actuator_force_max_n"}
    assert doc["topology"] == "paper-5dof" and list(doc["orders"]) == ["2", "4"]
    for e in doc["orders"].values():
        assert set(e) == {"attenuation_db", "max_residual_um", "rpm_at_max"}
        assert e["attenuation_db"] > 10 and 2000 <= e["rpm_at_max"] <= 3000
    assert list(doc["positions"]) == ["P1", "P2", "P3", "P4", "P5_vert", "P5_horiz"]
    for e in doc["positions"].values():
        assert set(e) == {"rms_before_um", "rms_after_um"}
    assert 0 < doc["actuator_force_max_n"] < 200


def test_runup_algorithm_none_reports_zero_db(capsys):
    code, out, err = run(capsys, "runup", "--rpm", "3000", "--duration", "2", "--orders", "2,4",
                         "--algorithm", "none", "--json")
    assert code == 0, err
    doc = json.loads(out)
    assert all(e["attenuation_db"] == 0.0 for e in doc["orders"].values())
    assert all(e["rms_before_um"] == e["rms_after_um"] for e in doc["positions"].values())
    assert doc["actuator_force_max_n"] == 0.0


def test_runup_text_plot_and_netcdf(tmp_path, capsys):
    import xarray as xr

    png, nc = tmp_path / "runup.png", tmp_path / "runup.nc"
    code, out, err = run(capsys, "runup", "--rpm", "1500:3500", "--duration", "2",
                         "--plot", str(png), "--out", str(nc))
    assert code == 0, err
    assert "order 2" in out and "dB" in out and f"wrote time series to {nc}" in out
    assert png.stat().st_size > 10_000
    assert sorted(p.name for p in tmp_path.iterdir()) == ["runup.nc", "runup.png"]  # no temp
    ds = xr.load_dataset(nc, engine="scipy")
    assert ds.sizes["time"] == 30001 and list(ds["position"].values)[0] == "P1"
    assert np.all(np.isfinite(ds["y_after"].values))
    summary = json.loads(ds.attrs["summary"])
    assert summary["orders"]["2"]["attenuation_db"] > 10
    rms = math.sqrt(float((ds["y_after"].sel(position="P1")[ds["time"] >= 1.0] ** 2).mean()))
    assert rms * 1e6 == pytest.approx(summary["positions"]["P1"]["rms_after_um"], rel=1e-12)


@pytest.mark.parametrize("argv,match", [
    ([], "exactly one of --rpm"),
    (["--rpm", "3000", "--rpm-file", "x.csv", "--duration", "1"], "exactly one of --rpm"),
    (["--rpm", "3000"], "--duration: needed"),
    (["--rpm", "3000", "--duration", "1"], "--duration: 1 s leaves nothing"),
    (["--rpm", "3000", "--duration", "2", "--algorithm", "nlms"], "--algorithm"),
    (["--rpm", "3000", "--duration", "2", "--error-sensor", "P3"], "is quadratic"),
    (["--rpm", "3000", "--duration", "2", "--error-sensor", "P9"], "unknown position"),
    (["--rpm", "3000", "--duration", "2", "--actuator", "f_ac2"], "not an actuator"),
    (["--rpm", "3000", "--duration", "2", "--fs", "150"], "--fs"),
    (["--rpm", "3000", "--duration", "2", "--orders", "2,x"], "--orders"),
    (["--rpm", "3000", "--duration", "2", "--ref-rpm", "3000"], "--ref-rpm"),
    (["--rpm", "3000", "--duration", "2", "--out", "x.csv"], "--out"),
    (["--rpm", "3000", "--duration", "2", "--plot", "x.txt"], "--plot"),
    (["--rpm", "3000", "--duration", "2", "--taps", "0", "--algorithm", "broadband"], "--taps"),
])
def test_runup_bad_input_one_line_exit_2(capsys, argv, match):
    code, out, err = run(capsys, "runup", *argv)
    assert code == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and match in err, err


# --- result object: plots, xarray, netCDF ---------------------------------------------------
@pytest.fixture(scope="module")
def short_run():
    import activemount as am
    from activemount.orders import OrderFxLMS, run_runup

    exc = OrderExcitation(RpmProfile.linear(2000, 4000, 2.0), (2, 4), (10, 2))
    return run_runup(am.Model("paper-5dof"), exc, OrderFxLMS())


def test_modules_import_without_matplotlib_or_xarray():
    import subprocess
    import sys

    code = ("import sys, activemount.orders, activemount.adaptive, activemount.timedomain; "
            "assert 'matplotlib' not in sys.modules and 'xarray' not in sys.modules")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_plots_draw_on_the_given_axes_and_return_artists(short_run):
    from matplotlib.collections import QuadMesh
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D

    from activemount.plotting.orders import campbell_plot, force_orders_plot, order_cuts_plot

    ax = Figure().subplots(2, 2)
    arts = short_run.plot(ax=ax[0, 0]).artists
    assert arts and all(isinstance(a, Line2D) and a.axes is ax[0, 0] for a in arts)
    # before/after of each order, plus the (zero-residual) LS optimum legend entry
    assert len(arts) == 6 and len(ax[0, 0].lines) == 6
    res = campbell_plot(short_run, ax=ax[0, 1], position="P4", which="after")
    mesh, lines = res.info["mesh"], res.info["order_lines"]
    assert isinstance(mesh, QuadMesh) and len(lines) == 2 and mesh.axes is ax[0, 1]
    arts = force_orders_plot(short_run, ax=ax[1, 0]).artists
    assert arts[-1].get_ydata()[0] == short_run.force_limit  # the limit line
    arts = order_cuts_plot(short_run, ax=ax[1, 1], position="P2", orders=[4]).artists
    assert len(arts) == 2  # P2 is not an error sensor: no LS curve


def test_to_xarray_matches_to_dict_and_netcdf_refuses_non_finite(short_run, tmp_path):
    from activemount.orders.results import write_netcdf

    ds = short_run.to_xarray()
    doc = short_run.to_dict()
    assert json.loads(ds.attrs["summary"]) == doc
    cut = ds["order_amplitude_after"].sel(order="2", position="P1")
    late = ds["cut_time"].values >= 1.0
    assert float(cut[late].max()) * 1e6 <= doc["orders"]["2"]["max_residual_um"] * (1 + 1e-12)
    assert np.array_equal(ds["y_before"].values, short_run.y_before)
    bad = short_run.y_after.copy()
    bad[-1, 2] = np.nan
    import dataclasses

    broken = dataclasses.replace(short_run, y_after=bad, _cache={})
    out = tmp_path / "x.nc"
    with pytest.raises(ActivemountError, match="non-finite"):
        write_netcdf(broken, out)
    assert list(tmp_path.iterdir()) == []
