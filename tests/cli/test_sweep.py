"""`activemount sweep | plot`: JSON, files, resume and finished runs, option parsing that never
reaches a traceback (property-based), one-line errors with exit code 2."""

import json
import warnings

import matplotlib.image as mpimg
import numpy as np
import pytest
import xarray as xr
from conftest import _RANGE, _synthetic_sweep
from hypothesis import HealthCheck, event, given, settings  # noqa: E402
from hypothesis import strategies as hs  # noqa: E402

from activemount.cli import main
from activemount.sweep import plan as sweep_plan


def test_plot_command_on_a_real_sweep_file(cli, tmp_path):
    nc = tmp_path / "s.nc"
    code, _, err = cli("sweep", "-t", "paper-5dof", "--vary", "k_m2z=1e5:2e6:4:log",
                       "--freq", "100:2000:5:log", "--out", str(nc), "--no-progress",
                       "--table", "none")
    assert code == 0, err
    code, out, err = cli("plot", str(nc), "--select", "position=P1", "--json")
    assert code == 0, err
    doc = json.loads(out)
    png = tmp_path / "s.png"  # default: beside the dataset
    assert doc["out"] == str(png) and doc["kind"] == "map"
    assert doc["log_x"] and doc["log_y"] and (doc["x"], doc["y"]) == ("freq_hz", "k_m2z")
    img = mpimg.imread(png)
    assert img.shape[0] > 300 and img.shape[1] > 400
    code, out, err = cli("plot", str(nc), "--select", "freq_hz=400", "--out",
                         str(tmp_path / "l.png"))
    assert code == 0, err and "lines of rms_m over k_m2z" in out
    assert mpimg.imread(tmp_path / "l.png").shape[1] > 400


def _real_sweep(cli, path, *extra):
    code, _, err = cli("sweep", "-t", "paper-5dof", "--vary", "k_m2z=1e5:2e6:4:log", "--freq",
                       "100:2000:6:log", "--positions", "P1,P4", "--out", str(path),
                       "--no-progress", "--table", "none", "--chunk-points", "6", *extra)
    assert code == 0, err


@pytest.mark.parametrize("make, argv, message", [
    (None, ["missing.nc"], "FILE: 'missing.nc' does not exist"),
    (None, ["data.csv"], "FILE: 'data.csv' must end in .nc or .zarr"),
    ("garbage", ["bad.nc"], "bad.nc: not a readable sweep dataset"),
    ("synthetic", ["ok.nc"], "ok.nc: not an activemount sweep dataset (no sweep_key"),
    ("sweep", ["ok.nc", "--select", "position"], "--select: expected DIM=VALUE"),
    ("sweep", ["ok.nc", "--var", "rms"], "--var: 'rms' is not a variable"),
    ("sweep", ["ok.nc", "--out", "x.gif"], "--out: 'x.gif' must end in"),
])
def test_plot_bad_input_one_line_exit_2(cli, tmp_path, monkeypatch, make, argv, message):
    monkeypatch.chdir(tmp_path)
    if make == "garbage":
        (tmp_path / "bad.nc").write_bytes(b"not a netcdf file\n")
    elif make == "synthetic":  # not written by a sweep: no content hash to verify
        _synthetic_sweep().to_netcdf(tmp_path / "ok.nc", engine="h5netcdf")
    elif make == "sweep":
        _real_sweep(cli, tmp_path / "ok.nc")
    before = set(tmp_path.iterdir())
    code, out, err = cli("plot", *argv)
    assert code == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and message in err, err
    assert set(tmp_path.iterdir()) == before


def test_plot_zarr(cli, tmp_path):
    path = tmp_path / "s.zarr"
    _real_sweep(cli, path)
    code, out, err = cli("plot", str(path), "--select", "position=P4")
    assert code == 0, err
    assert mpimg.imread(tmp_path / "s.png").shape[1] > 400


def _tamper(path):
    """The issue's edit in place of a finished store: ``rms_m[:, :2, :] *= 1000``."""
    import zarr

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        g = zarr.open_group(str(path), mode="r+", zarr_format=2, use_consolidated=False)
        a = g["rms_m"][:]
        a[:, :2, :] *= 1000
        g["rms_m"][:] = a


def test_plot_refuses_a_damaged_dataset_and_draws_it_only_with_no_verify(cli, tmp_path,
                                                                         monkeypatch):
    import activemount.cli.sweep as cli_sweep

    path = tmp_path / "s.zarr"
    _real_sweep(cli, path)
    _tamper(path)
    png = tmp_path / "s.png"
    code, out, err = cli("plot", str(path), "--select", "position=P1")
    assert code == 2 and out == "" and err.count("\n") == 1, err
    assert "s.zarr: rms_m, chunk 0 (k_m2z 0:1, freq_hz 0:6): checksum mismatch" in err
    assert "pass --no-verify to read it anyway" in err and not png.exists()
    titles = []
    real = cli_sweep.savefig
    monkeypatch.setattr(cli_sweep, "savefig", lambda fig, p: (
        titles.append(fig._suptitle.get_text().replace("\n", " ")), real(fig, p))[1])
    code, out, err = cli("plot", str(path), "--select", "position=P1", "--no-verify", "--json")
    assert code == 0 and png.exists()
    assert "warning: s.zarr: read without verifying its checksums (--no-verify)" in err
    assert titles and "[NOT VERIFIED: --no-verify]" in titles[0], titles


def test_plot_of_a_nan_dataset_leaves_no_figure(cli, tmp_path):
    """A NaN in a dataset errored after the PNG was written (the PNG stayed)."""
    import zarr

    path = tmp_path / "n.zarr"
    _real_sweep(cli, path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        g = zarr.open_group(str(path), mode="r+", zarr_format=2, use_consolidated=False)
        a = g["rms_m"][:]
        a[0, 0, 0] = np.nan
        g["rms_m"][:] = a
    code, out, err = cli("plot", str(path), "--select", "position=P1")
    assert code == 2 and out == "" and "rms_m, chunk 0" in err, err
    code, out, err = cli("plot", str(path), "--select", "position=P1", "--no-verify")
    assert code == 2 and out == "" and "rms_m holds 1 non-finite value(s)" in err, err
    assert not (tmp_path / "n.png").exists()


def test_sweep_cli(capsys, tmp_path):
    out = tmp_path / "c.nc"
    code = main(["sweep", "--vary", "k_m2z=0.1 kN/mm:2 kN/mm:4:log", "--freq", "200:600:3",
                 "--quantity", "control-force", "--out", str(out), "--no-progress", "--json"])
    doc = json.loads(capsys.readouterr().out)
    assert code == 0 and doc["points"] == 12 and out.exists()
    ds = xr.load_dataset(out, engine="h5netcdf")
    assert ds.attrs["command"].startswith("activemount")
    for argv, needle in ((["--vary", "foo=1:2:3"], "unknown parameter"),
                         (["--vary", "k_m2z"], "NAME=START"),
                         (["--quantity", "power"], "--quantity"),
                         (["--out", "x.txt"], "--out"),
                         (["--workers", "0"], "--workers")):
        code = main(["sweep", "--no-progress", *argv] if "--vary" in argv else
                    ["sweep", "--no-progress", "--vary", "k_m2z=1e5:2e6:3", *argv])
        err = capsys.readouterr().err
        assert code == 2 and needle in err and err.count("\n") == 1, err


_PARAM = hs.sampled_from(["k_m2z", "m_1", "l_s2", "c_m1z", "d", "k_m2", "", "K_M2Z"])


_GOOD = hs.sampled_from(["k_m2z=1e5:2e6:3", "m_1=1.5 kg:2 kg:2", "c_m1z=10:40:2:log",
                         "d=0.01:0.1:2", "k_m2z=0.1 kN/mm:2 kN/mm:2:log"])


@given(vary=hs.lists(hs.one_of(_GOOD, _GOOD, hs.builds(lambda p, r: f"{p}={r}", _PARAM, _RANGE)),
                     max_size=3),
       freq=hs.one_of(_RANGE, hs.sampled_from(["400", "100:900:3", "50:1000:4:log"])),
       sample=hs.sampled_from(["grid", "random", "lhs"]),
       count=hs.one_of(hs.none(), hs.none(),
                       hs.sampled_from(["1", "3", "0", "-5", "x", "3000000000"])),
       quantity=hs.sampled_from(["response", "cases", "modes", "control-force", "power"]),
       extra=hs.sampled_from([[], [], [], ["--dtype", "float32"], ["--complex", "magphase"],
                              ["--positions", "P1,P1"], ["--positions", "P9"],
                              ["--workers", "0"], ["--scheduler", "not a url"],
                              ["--table", "parquet"], ["--out", "x.txt"]]))
@settings(max_examples=80, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
def test_sweep_options_give_a_result_or_one_line_error(capsys, vary, freq, sample, count,
                                                       quantity, extra):
    argv = ["sweep", "--no-progress", "--json", "--freq", freq, "--sample", sample,
            "--quantity", quantity, *extra]
    for v in vary:
        argv += ["--vary", v]
    if count is not None:
        argv += ["--count", count]
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse's own errors (one line, see cli._Parser)
        code = exc.code
    cap = capsys.readouterr()
    event(f"exit {code}")
    assert code in (0, 2), (argv, cap.err)
    if code == 2:
        lines = [ln for ln in cap.err.splitlines() if "warning" not in ln]
        assert len(lines) == 1 and lines[0].startswith("activemount"), (argv, cap.err)
        assert "Traceback" not in cap.err
    else:
        doc = json.loads(cap.out)
        assert doc["points"] >= 1 and doc["out"] is None


@given(vary=hs.lists(_GOOD, max_size=2, unique_by=lambda v: v.split("=")[0]),
       freq=hs.sampled_from(["400", "100:900:3", "50:1000:4:log"]),
       sample=hs.sampled_from(["grid", "random", "lhs"]), count=hs.integers(1, 4),
       quantity=hs.sampled_from(["response", "cases", "modes", "control-force"]),
       dtype=hs.sampled_from(["float64", "float32"]),
       complex_as=hs.sampled_from([None, "reim", "magphase"]))
@settings(max_examples=40, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
def test_valid_sweep_options_give_the_requested_dataset(capsys, vary, freq, sample, count,
                                                        quantity, dtype, complex_as):
    argv = ["sweep", "--no-progress", "--json", "--freq", freq, "--sample", sample,
            "--quantity", quantity, "--dtype", dtype, "--positions", "P1,P4"]
    for v in vary:
        argv += ["--vary", v]
    if sample != "grid":
        argv += ["--count", str(count)]
    if complex_as:
        argv += ["--complex", complex_as]
    code = main(argv)
    cap = capsys.readouterr()
    assert code == 0, (argv, cap.err)
    doc = json.loads(cap.out)
    sets = count if sample != "grid" else int(np.prod([int(v.split(":")[2]) for v in vary]))
    nf = 1 if quantity == "modes" else int(freq.split(":")[2]) if ":" in freq else 1
    assert doc["points"] == sets * nf
    names = set(doc["variables"])
    if quantity == "response":
        want = ({"response_amp_m", "response_phase_deg"} if complex_as == "magphase" else
                {"response_re_m", "response_im_m", "rms_m"})  # P1, P4: linear
        assert names == want
    elif quantity != "modes":
        pair = {"force_re_n", "force_im_n"} if complex_as == "reim" else \
            {"force_amplitude_n", "force_phase_deg"}
        assert pair <= names


@pytest.mark.parametrize("argv,needle", [
    (["--vary", "l_s2=-0.1:0.1:3"], "not finite at l_s2=0, freq=400 Hz"),
    (["--vary", "k_m2z=1e5:1e6:3", "--force", "1e308"], "not finite at k_m2z=100000"),
    (["--vary", "k_m2z=1e5:1e6:3", "--freq", "1e300"], "freq=1e+300 Hz"),
    (["--vary", "k_m2z=1e5:1e6:3", "--force", "1e100", "--dtype", "float32"],
     "not finite in float32"),
])
def test_non_finite_results_are_never_written(tmp_path, capsys, argv, needle):
    out = tmp_path / "n.nc"
    code = main(["sweep", "--no-progress", *argv, "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and needle in err and err.count("\n") == 1, err
    assert list(tmp_path.iterdir()) == []  # no store, no table, no lock


@pytest.mark.parametrize("argv,needle", [
    (["--vary", "k_m2z=1e5:1e6:1000000000000"], "1,000,000,000,000 values need"),
    (["--vary", "k_m2z=1e5:1e6:100000", "--freq", "1:1000:100000"],
     "the result needs 1.34e+03 GiB in memory"),
    (["--sample", "random", "--count", "3000000000", "--quantity", "modes",
      "--vary", "k_m2z=1e5:1e6"], "stream it to a store with --out"),
    (["--sample", "random", "--count", "3000000000", "--quantity", "modes",
      "--vary", "k_m2z=1e5:1e6", "--out", "OUT"], "GiB of disk"),
    (["--vary", "k_m2z=1e5:1e6:3", "--scheduler", "not a url"], "not a Dask scheduler"),
    (["--vary", "k_m2z=1e5:1e6:3", "--count", "5"], "--count: only with --sample"),
    (["--vary", "k_m2z=1e5:1e6:3", "--vary", "k_m2z=1:2:3"], "k_m2z is given twice"),
    (["--vary", "k_m2z=1e5:1e6:3", "--positions", "P1,P1"], "given twice"),
    (["--vary", "k_m2z=1e5:1e6:3", "--out", "OUT.txt"], "must end in .zarr"),
])
def test_requests_refused_before_any_allocation(tmp_path, capsys, monkeypatch, argv, needle):
    monkeypatch.setattr(sweep_plan, "_free_disk", lambda path: 50 * 2**30)
    monkeypatch.setattr(sweep_plan, "_available_memory", lambda: 16 * 2**30)
    argv = [str(tmp_path / "big.zarr") if a == "OUT" else
            str(tmp_path / "big.txt") if a == "OUT.txt" else a for a in argv]
    code = main(["sweep", "--no-progress", *argv])
    err = capsys.readouterr().err
    assert code == 2 and needle in err and err.count("\n") == 1, err
    assert list(tmp_path.iterdir()) == []


def test_cli_reports_resume_and_finished_runs(tmp_path, capsys):
    out = tmp_path / "r.zarr"
    argv = ["sweep", "--vary", "k_m2z=1e5:2e6:6", "--freq", "100:900:5", "--chunk-points",
            "10", "--no-progress", "--out", str(out)]
    assert main(argv) == 0
    first = capsys.readouterr().out
    assert "resumed" not in first and f"wrote {out}" in first and "compressed" in first
    assert main(argv) == 0
    again = capsys.readouterr().out
    assert "already done" in again and "0 points computed" in again
    (out / "rms_m" / "1.0.0").write_bytes(b"")
    assert main(argv) == 0
    cap = capsys.readouterr()
    assert "resumed: 2 of 3 chunks verified" in cap.out and "10 points computed" in cap.out
    assert cap.err.count("failed verification") == 1


def test_cli_zarr_and_controls(tmp_path, capsys):
    out = tmp_path / "c.zarr"
    argv = ["sweep", "--topology", "both-active", "--vary", "rpm=1200:6000:7", "--vary",
            "k_m2z=1e5:2e6:2", "--orders", "2,4", "--quantity", "control-force",
            "--actuator", "f_ac1,f_ac2", "--error-sensor", "P1,P4", "--force-law", "rpm2",
            "--ref-rpm", "3000", "--out", str(out), "--no-progress", "--json"]
    assert main(argv) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["points"] == 14
    assert doc["dims"] == {"k_m2z": 2, "rpm": 7, "order": 2, "actuator": 2, "error_sensor": 2}
    ds = xr.open_zarr(out)
    assert "order_freq_hz" in ds.coords and ds["force_amplitude_n"].shape == (2, 7, 2, 2)
    assert main(argv) == 0
    assert json.loads(capsys.readouterr().out)["points_computed"] == 0  # already done


@pytest.mark.parametrize("extra, message", [
    (["--orders", "2"], "--orders: need an engine-speed axis; add --vary rpm=START:STOP:N"),
    (["--vary", "rpm=1200:6000:9"], "--vary: 'rpm' is the engine speed and needs --orders"),
    (["--vary", "rpm=1200:6000:9", "--orders", "2", "--freq", "100"],
     "--freq: not used with --orders"),
    (["--vary", "rpm=1200:6000:9", "--orders", "2", "--force", "3"],
     "--force: not used with --orders"),
    (["--vary", "rpm=1200:6000:9", "--orders", "2", "--quantity", "cases"],
     "--quantity: with --orders give response"),
    (["--vary", "rpm=0:6000:9", "--orders", "2"], "--vary: 'rpm' must be in (0, 100000]"),
    (["--vary", "rpm=1200:6000", "--orders", "2"], "--vary: 'rpm' expected START:STOP:N"),
    (["--vary", "rpm=1200:6000:9", "--orders", "2,2"], "--orders: orders must be distinct"),
    (["--vary", "rpm=1200:6000:9", "--orders", "2", "--order-amplitudes", "1,2"],
     "--order-amplitudes: give one amplitude per order"),
    (["--vary", "rpm=1200:6000:9", "--orders", "2", "--force-law", "rpm2"],
     "--ref-rpm: needed with --force-law rpm2"),
    (["--vary", "k_m2z=1:2:3", "--order-amplitudes", "3"], "--order-amplitudes: only with "
                                                             "--orders"),
    (["--vary", "rpm=1200:6000:9", "--orders", "2", "--error-sensor", "P1"],
     "--error-sensor: only with --quantity control-force"),
    (["--vary", "rpm=1200:6000:9", "--orders", "2", "--quantity", "control-force",
      "--error-sensor", "P3"], "--error-sensor:"),
    (["--vary", "rpm=1200:6000:9", "--orders", "2", "--quantity", "control-force",
      "--actuator", "f_ac1,f_ac2"], "--actuator: 'f_ac2' is not an actuator of paper-5dof"),
    (["--vary", "rpm=1200:6000:9", "--orders", "2", "--order-amplitudes", "1e300",
      "--dtype", "float32"], "not finite in float32 at rpm=1200"),
    (["--vary", "rpm=1:2:1000000000000", "--orders", "2"], "--vary: 'rpm' 1,000,000,000,000 "
                                                             "values need"),
])
def test_cli_bad_input_is_one_line(tmp_path, capsys, extra, message):
    out = tmp_path / "bad.zarr"
    code = main(["sweep", "--topology", "paper-5dof", *extra, "--no-progress", "--out",
                 str(out)])
    err = capsys.readouterr().err.strip()
    assert code == 2 and "\n" not in err and message in err, err
    assert "Traceback" not in err
    assert not out.exists() and not (tmp_path / "bad.csv").exists()


def test_a_dataset_of_0_1_0_with_freq_is_still_read(cli, tmp_path):
    """Sweeps name the frequency freq_hz; one written before (freq) is read by `plot` (its
    --select freq_hz too) and by read_sweep, with the same numbers."""
    import xarray as xr

    from activemount.measured import read_sweep

    new = tmp_path / "new.nc"
    code, out, err = cli("sweep", "--freq", "100:500:5", "--out", str(new), "--no-progress",
                         "--table", "none")
    assert code == 0, err
    ds = xr.load_dataset(new)
    assert "freq_hz" in ds.dims and "freq" not in ds.dims
    old = tmp_path / "old.nc"
    ds.rename({"freq_hz": "freq"}).to_netcdf(old)
    # the content hash covers the coordinates' names: a renamed copy no longer matches the
    # hash it carries (a dataset written by 0.1.0 matches its own), so it is read unverified
    code, out, err = cli("plot", str(old), "--select", "position=P1", "--select",
                         "freq_hz=300", "--out", str(tmp_path / "p.png"), "--json",
                         "--no-verify")
    assert code == 0, err
    assert json.loads(out)["selected"]["freq_hz"] == pytest.approx(300.0)
    assert "content_sha256" in cli("plot", str(old), "--out", str(tmp_path / "q.png"))[2]
    a, b = read_sweep(new), read_sweep(old, verify=False)
    assert np.array_equal(a.freq_hz, b.freq_hz) and np.array_equal(a.frf, b.frf) and a.outputs == b.outputs
