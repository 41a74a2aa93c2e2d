"""FRFs (`activemount frf`), Bode plots and sweep plots (`activemount plot`).

Tolerances: the FRF is checked against ``Model.frequency_response`` (the same generated
kernel: the only differences are the JSON round trip through magnitude and degrees, ~1e-15)
and against an independent dense solve of (-w^2 M + i w C + K) x = B u with numpy's LAPACK
(a different algorithm, both backward stable).  Measured worst over 1-2000 Hz: ~1e-11, and
1.1e-10 where the response itself cancels (both-active's internal force pair f_ac2 at P5_vert
near 1 Hz, 2.8e-12 m/N, vanishing towards 0 Hz).  1e-9 relative keeps that margin and still
catches any wrong sign, column, unit or frequency.
"""

import json
import warnings

import matplotlib.image as mpimg
import numpy as np
import pytest
import xarray as xr

import activemount as am
from activemount.errors import ActivemountError
from activemount.model.frf import QUANTITIES, frequency_response_function
from activemount.plotting.frequency import bode_plot
from activemount.plotting.sweep import is_log_grid, label_of, sweep_plot

FREQ = "1:2000:300:log"
GRID = np.geomspace(1.0, 2000.0, 300)


def numpy_receptance(model, inp, outputs, freq_hz):
    """Independent path: dense complex solve with the model's M, C, K, B, L."""
    M, C, K, B, L = model.M, model.C, model.K, model.B, model.L
    u = np.zeros(B.shape[1])
    u[model.inputs.index(inp)] = 1.0
    rows = [model.outputs.index(o) for o in outputs]
    out = np.empty((len(freq_hz), len(outputs)), dtype=complex)
    for i, f in enumerate(freq_hz):
        w = 2 * np.pi * f
        x = np.linalg.solve(-(w**2) * M + 1j * w * C + K, B @ u)
        out[i] = L[rows] @ x
    return out


def from_json(doc):
    """Complex FRF (NW, NOUT) rebuilt from the JSON magnitudes and phases."""
    return np.column_stack([np.asarray(r["magnitude"]) * np.exp(1j * np.radians(r["phase_deg"]))
                            for r in doc["responses"].values()])


def rel_err(a, b):
    return np.max(np.abs(a - b) / np.abs(b))


@pytest.mark.parametrize("topology", ["paper", "paper-5dof", "both-active"])
def test_frf_json_agrees_with_model_and_numpy(cli, topology):
    model = am.Model(topology)
    for inp in model.inputs:
        code, out, err = cli("frf", "-t", topology, "--input", inp, "--freq", FREQ,
                             "--json")
        assert code == 0, err
        doc = json.loads(out)
        assert list(doc) == ["topology", "input", "quantity", "unit", "freq_hz", "responses"]
        assert (doc["topology"], doc["input"], doc["quantity"], doc["unit"]) == (
            topology, inp, "receptance", "m/N")
        assert np.allclose(doc["freq_hz"], GRID, rtol=1e-15)
        outs = list(doc["responses"])
        assert outs == ["P1", "P2", "P4", "P5_vert"]  # the linear outputs
        h = from_json(doc)
        fr = model.frequency_response(freq=GRID, force=0.0, controls={inp: 1.0})
        ref = fr.y1[:, [fr.outputs.index(o) for o in outs]]
        assert rel_err(h, ref) < 1e-9
        assert rel_err(h, numpy_receptance(model, inp, outs, GRID)) < 1e-9
        for o in outs:  # unwrapped: continuous, and the principal value modulo 360
            ph = np.asarray(doc["responses"][o]["phase_deg"])
            assert np.all(np.abs(np.diff(ph)) < 180)
            d = (ph - np.degrees(np.angle(fr[o]))) % 360
            assert np.all(np.minimum(d, 360 - d) < 1e-9)


@pytest.mark.filterwarnings("ignore:freq_hz. the phase of")  # sharp zeros of random sets
def test_frf_seeded_random_parameters_against_numpy():
    """Kernel vs the independent solve on 5 seeded random parameter sets (+-30 %)."""
    base = am.Model("both-active")
    rng = np.random.default_rng(20240515)
    names = [n for n in base.params if base.params[n] > 0]
    for _ in range(5):
        over = {n: base.params[n] * rng.uniform(0.7, 1.3) for n in names}
        model = base.with_params(**over)
        for inp in model.inputs:
            r = frequency_response_function(model, inp, "P1,P4,P2,P5_vert", GRID)
            assert rel_err(r.values, numpy_receptance(model, inp, r.outputs, r.freq_hz)) < 1e-9


def test_quantity_conversions(cli):
    base = {}
    for q in QUANTITIES:
        extra = ["--reference", "P1"] if q == "transmissibility" else []
        code, out, err = cli("frf", "-t", "paper-5dof", "--input", "f_ac1", "--outputs",
                             "P1,P2,P4,P5_vert", "--freq", FREQ, "--quantity", q, "--json", *extra)
        assert code == 0, err
        base[q] = json.loads(out)
    units = {q: base[q]["unit"] for q in QUANTITIES}
    assert units == {"receptance": "m/N", "mobility": "m/s/N", "accelerance": "m/s^2/N",
                     "dynamic-stiffness": "N/m", "transmissibility": "m/m"}
    assert base["transmissibility"]["reference"] == "P1"
    w = 2 * np.pi * GRID[:, None]
    H = from_json(base["receptance"])
    # the JSON holds magnitude and degrees: the round trip costs ~1e-15
    assert rel_err(from_json(base["mobility"]), 1j * w * H) < 1e-12
    assert rel_err(from_json(base["accelerance"]), -(w**2) * H) < 1e-12
    assert rel_err(from_json(base["dynamic-stiffness"]), 1 / H) < 1e-12
    assert rel_err(from_json(base["transmissibility"]), H / H[:, [0]]) < 1e-12
    t1 = base["transmissibility"]["responses"]["P1"]
    assert np.allclose(t1["magnitude"], 1.0, rtol=1e-14) and np.allclose(t1["phase_deg"], 0.0)
    # phases: mobility leads the receptance by 90 deg, accelerance by 180 (mod 360)
    for q, lead in (("mobility", 90.0), ("accelerance", 180.0)):
        for o in base[q]["responses"]:
            d = (np.asarray(base[q]["responses"][o]["phase_deg"])
                 - np.asarray(base["receptance"]["responses"][o]["phase_deg"]) - lead) % 360
            assert np.all(np.minimum(d, 360 - d) < 1e-9)


def test_views_open_the_files_they_write(cli, tmp_path):
    png, nc, csv = tmp_path / "b.png", tmp_path / "f.nc", tmp_path / "f.csv"
    args = ("frf", "-t", "paper-5dof", "--input", "f_ac1", "--freq", FREQ, "--db")
    code, out, err = cli(*args, "--plot", str(png), "--out", str(nc))
    assert code == 0, err
    assert f"wrote plot to {png}" in out and f"wrote FRF to {nc}" in out
    img = mpimg.imread(png)
    assert img.shape[0] > 500 and img.shape[1] > 800 and img.shape[2] in (3, 4)
    assert img[..., :3].std() > 0.05  # not a blank page
    code, out, _ = cli(*args, "--json")
    doc = json.loads(out)
    ds = xr.load_dataset(nc, engine="scipy")
    assert set(ds.data_vars) == {"magnitude", "phase_deg", "real", "imag"}
    assert ds["magnitude"].dims == ("freq", "output")
    assert list(ds.output.values) == list(doc["responses"])
    assert ds.attrs["input"] == "f_ac1" and ds.attrs["quantity"] == "receptance"
    assert ds["magnitude"].attrs["units"] == "m/N" and "long_name" in ds["phase_deg"].attrs
    for o, r in doc["responses"].items():  # JSON and netCDF agree (dB only in the table)
        assert np.allclose(ds["magnitude"].sel(output=o), r["magnitude"], rtol=1e-15)
        assert np.allclose(ds["phase_deg"].sel(output=o), r["phase_deg"], rtol=1e-15)
    code, _, err = cli(*args, "--out", str(csv))
    assert code == 0, err
    head = csv.read_text().splitlines()[0].split(",")
    assert head[:3] == ["freq_hz", "P1_magnitude [m/N]", "P1_phase_deg"]
    table = np.loadtxt(csv, delimiter=",", skiprows=1)
    assert table.shape == (300, 1 + 2 * 4)
    assert np.array_equal(table[:, 1], doc["responses"]["P1"]["magnitude"])  # %.17g round trip
    assert not list(tmp_path.glob(".*tmp"))  # no temporary file left


def test_text_table_columns_never_run_together(cli):
    code, out, _ = cli("frf", "-t", "paper-5dof", "--input", "f_ac1", "--freq",
                       "100:1000:40:log", "--db")
    assert code == 0
    rows = out.splitlines()[3:]
    assert len(rows) == 40
    for row in rows:
        assert len(row.split()) == 1 + 2 * 4  # every cell separated by blanks
    assert "dB re 1 m/N" in out


def test_bode_plot_features():
    m5 = am.Model("paper-5dof")
    r = frequency_response_function(m5, "f_ac1", None, GRID)
    bp = bode_plot(r)
    ax_m, ax_p = bp.axes[:, 0]
    assert ax_m.get_xscale() == "log" and ax_p.get_xscale() == "log"
    assert ax_m.get_yscale() == "log"
    in_range = [f for _, f, _ in r.modes if 1.0 <= f <= 2000.0]
    assert len(bp.info["mode_lines"]) == 2 * len(in_range) == 10
    labels = [t.get_text() for t in ax_m.texts]
    assert labels[0] == f"1: {in_range[0]:.4g} Hz" and len(labels) == len(in_range)
    assert bp.info["bands"]  # actuator input: the plain-NLMS band is shaded
    for lo, hi in bp.info["bands"]:  # 180 + 360 k +- 90
        assert (lo - 90) % 360 == 0 and hi - lo == 180
    p_lo, p_hi = ax_p.get_ylim()  # every band that meets the drawn phases, none beyond
    want = [(90 + 360 * k, 270 + 360 * k) for k in range(-5, 5)
            if 270 + 360 * k > p_lo and 90 + 360 * k < p_hi]
    assert sorted(bp.info["bands"]) == want and len(want) == 2  # 180 and -180 (P1: -630)
    np.testing.assert_allclose(bp.info["output_lines"]["P1"][1].get_ydata(), r.phase_deg[:, 0])
    bd = bode_plot(r, db=True)
    assert "dB re 1 m/N" in bd.axes[0, 0].get_ylabel() and bd.axes[0, 0].get_yscale() == "linear"
    np.testing.assert_allclose(bd.info["output_lines"]["P4"][0].get_ydata(),
                               20 * np.log10(r.magnitude[:, 2]))
    rw = frequency_response_function(m5, "W", "P1", GRID)
    assert bode_plot(rw).info["bands"] == []  # an excitation is no secondary path
    assert bode_plot(r, modes=False, nlms_band=False).info["mode_lines"] == []


def test_nlms_band_matches_the_measured_divergence():
    """test_adaptive measures plain NLMS converging at P1 and diverging at P4 (400 Hz,
    f_ac1): the shaded band must contain P1's secondary-path phase and not P4's."""
    r = frequency_response_function(am.Model("paper-5dof"), "f_ac1", "P1,P4", [400.0])
    p1, p4 = r.phase_deg[0]
    assert abs(((p1 - 180) + 180) % 360 - 180) < 90  # about 150 deg
    assert abs(((p4 - 180) + 180) % 360 - 180) > 90  # about -68 deg


@pytest.mark.parametrize("argv, message", [
    (["--input", "f_ac"], "--input: unknown input 'f_ac' (did you mean 'f_ac1'?)"),
    (["--outputs", "P1,P44"], "--outputs: unknown output 'P44' (did you mean 'P4'?)"),
    (["--outputs", "P3,P5_horiz"], "--outputs: P3, P5_horiz are quadratic"),
    (["--outputs", "P1,P1"], "--outputs: an output is given twice"),
    (["--freq", "100:10:5"], "--freq: empty or reversed range"),
    (["--freq", "1:10"], "--freq: expected START:STOP:N[:log]"),
    (["--freq", "1:10:x"], "--freq: N must be an integer"),
    (["--freq", "0:10:5"], "--freq: every frequency must be finite and > 0 Hz"),
    (["--freq=-1:10:5:log"], "--freq: a log scale needs START > 0"),
    (["--freq", "nan"], "--freq: 'nan' is not finite"),
    (["--freq", "1:10:2000000"], "--freq: 2000000 points is more than 1,000,000"),
    (["--quantity", "mobilty"], "--quantity: 'mobilty' is not one of"),
    (["--quantity", "transmissibility"], "--reference: a transmissibility needs"),
    (["--quantity", "transmissibility", "--reference", "P3"], "--reference: P3 is quadratic"),
    (["--reference", "P1"], "--reference: only a transmissibility has a reference"),
    (["--topology", "paper5"], "--topology: unknown topology 'paper5'"),
    (["--out", "f.txt"], "--out: 'f.txt' must end in .csv or .nc"),
    (["--plot", "f.jpg"], "--plot: 'f.jpg' must end in"),
])
def test_bad_input_one_line_exit_2(cli, tmp_path, monkeypatch, argv, message):
    monkeypatch.chdir(tmp_path)
    code, out, err = cli("frf", "-t", "paper-5dof", "--freq", "1:100:5",
                         "--plot", "ok.png", "--out", "ok.nc", *argv)
    assert code == 2
    assert out == "" and len(err.strip().splitlines()) == 1 and message in err, err
    assert "Traceback" not in err
    assert list(tmp_path.iterdir()) == []  # validated before any work: no partial output


def test_library_frf_errors_and_grid_rules():
    m5 = am.Model("paper-5dof")
    with pytest.raises(ActivemountError, match="strictly increasing"):
        frequency_response_function(m5, "W", "P1", [10.0, 5.0])
    with pytest.raises(ActivemountError, match="non-empty 1-D"):
        frequency_response_function(m5, "W", "P1", np.ones((2, 2)))
    with pytest.raises(ActivemountError, match="give the frequencies"):
        frequency_response_function(m5, "W", "P1", None)
    with pytest.warns(UserWarning, match="too coarse to unwrap"):
        frequency_response_function(m5, "f_ac1", "P1", "100:1000:10:log")
    r = frequency_response_function(m5, "W", ["P4"], [400.0])
    assert r["P4"].shape == (1,) and r.to_dict()["responses"]["P4"]["magnitude"][0] > 0
    with pytest.raises(ActivemountError, match="did you mean 'P4'"):
        r["P5"]


def test_is_log_grid_including_ratio_20():
    assert is_log_grid(np.geomspace(100.0, 2000.0, 5))  # exactly 20 end to end
    assert is_log_grid(np.geomspace(1e5, 2e6, 50))
    assert is_log_grid([1.0, 2.0, 4.0])
    assert not is_log_grid(np.linspace(100.0, 2000.0, 5))
    assert not is_log_grid([100.0, 2000.0])  # two points: no ratio to compare
    assert not is_log_grid([-1.0, -2.0, -4.0]) and not is_log_grid([5.0, 5.0, 5.0])


def _synthetic_sweep():
    """A dataset shaped as `activemount sweep --out` writes it (no long_name attributes)."""
    k = np.geomspace(1e5, 2e6, 4)
    f = np.geomspace(100.0, 2000.0, 6)  # ratio exactly 20: a log grid on a log axis
    rng = np.random.default_rng(0)
    rms = rng.uniform(1e-8, 1e-6, (4, 6, 2))
    ds = xr.Dataset({"rms_m": (("k_m2z", "freq", "position"), rms, {"units": "m"}),
                     "force_phase_deg": (("k_m2z", "freq"), rng.uniform(-180, 180, (4, 6)),
                                         {"units": "deg"})},
                    coords={"k_m2z": ("k_m2z", k, {"units": "N/m"}),
                            "freq": ("freq", f, {"units": "Hz"}), "position": ["P1", "P4"]},
                    attrs={"title": "activemount sweep of paper-5dof: response"})
    return ds


def test_sweep_plot_maps_lines_labels_and_log_axes():
    ds = _synthetic_sweep()
    sp = sweep_plot(ds)
    info, axes = sp.info, list(sp.axes.flat)
    assert info["kind"] == "map" and (info["x"], info["y"]) == ("freq", "k_m2z")
    assert info["log_x"] and info["log_y"]
    assert len(axes) == 2 and [a.get_title() for a in axes] == ["position P1", "position P4"]
    for a in axes:
        assert a.get_xscale() == "log" and a.get_yscale() == "log"
    cbar_labels = [a.get_ylabel() for a in sp.figure.axes if a not in axes]
    assert cbar_labels == ["steady-state RMS [m]"] * 2  # never the bare "rms_m"
    assert axes[0].get_xlabel() == "frequency [Hz]"
    assert axes[0].get_ylabel() == "k_m2z [N/m]"
    lines = sweep_plot(ds, select={"freq": "400"})
    assert lines.info["kind"] == "lines" and lines.info["x"] == "k_m2z" and lines.info["log_x"]
    assert lines.info["selected"] == {"freq": pytest.approx(ds.freq.values[2])}  # nearest
    assert len(lines.axes[0, 0].get_lines()) == 2
    ph = sweep_plot(ds, var="force_phase_deg", select={"k_m2z": 1e5})
    assert ph.info["kind"] == "lines" and not ph.info["log_y"]
    assert ph.axes[0, 0].get_ylabel() == "control force phase [deg]"
    lin = ds.assign_coords(freq=("freq", np.linspace(100.0, 2000.0, 6), {"units": "Hz"}))
    assert not sweep_plot(lin, select={"position": "P1"}).info["log_x"]
    dbp = sweep_plot(ds, select={"position": "P1"}, db=True)
    assert dbp.figure.axes[-1].get_ylabel() == "steady-state RMS [dB re 1 m]"
    assert label_of(xr.DataArray([1.0], attrs={"units": "N"}), "peak_force_n") == "peak force [N]"
    with pytest.raises(ActivemountError, match="^select: 'pos' is not a dimension"):
        sweep_plot(ds, select={"pos": "P1"})
    with pytest.raises(ActivemountError, match="^select: position='P9' unknown"):
        sweep_plot(ds, select={"position": "P9"})
    with pytest.raises(ActivemountError, match="^var: 'rms' is not a variable"):
        sweep_plot(ds, var="rms")
    with pytest.raises(ActivemountError, match="^x: 'frq' is not a swept dimension"):
        sweep_plot(ds, x="frq")
    flipped = sweep_plot(ds, x="k_m2z", select={"position": "P4"})
    assert (flipped.info["x"], flipped.info["y"]) == ("k_m2z", "freq")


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
    assert doc["log_x"] and doc["log_y"] and (doc["x"], doc["y"]) == ("freq", "k_m2z")
    img = mpimg.imread(png)
    assert img.shape[0] > 300 and img.shape[1] > 400
    code, out, err = cli("plot", str(nc), "--select", "freq=400", "--out",
                         str(tmp_path / "l.png"))
    assert code == 0, err and "lines of rms_m over k_m2z" in out
    assert mpimg.imread(tmp_path / "l.png").shape[1] > 400


@pytest.mark.parametrize("make, argv, message", [
    (None, ["missing.nc"], "FILE: 'missing.nc' does not exist"),
    (None, ["data.csv"], "FILE: 'data.csv' must end in .nc or .zarr"),
    ("garbage", ["bad.nc"], "FILE: cannot read 'bad.nc' as netCDF"),
    ("sweep", ["ok.nc", "--select", "position"], "--select: expected DIM=VALUE"),
    ("sweep", ["ok.nc", "--var", "rms"], "--var: 'rms' is not a variable"),
    ("sweep", ["ok.nc", "--out", "x.gif"], "--out: 'x.gif' must end in"),
])
def test_plot_bad_input_one_line_exit_2(cli, tmp_path, monkeypatch, make, argv, message):
    monkeypatch.chdir(tmp_path)
    if make == "garbage":
        (tmp_path / "bad.nc").write_bytes(b"not a netcdf file\n")
    elif make == "sweep":
        _synthetic_sweep().to_netcdf(tmp_path / "ok.nc", engine="scipy")
    before = set(tmp_path.iterdir())
    code, out, err = cli("plot", *argv)
    assert code == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and message in err, err
    assert set(tmp_path.iterdir()) == before


def test_plot_zarr(cli, tmp_path, monkeypatch):
    path = tmp_path / "s.zarr"
    try:
        import zarr  # noqa: F401
    except ImportError:
        path.mkdir()
        code, _, err = cli("plot", str(path))
        assert code == 2 and "needs the zarr package" in err
        pytest.skip("zarr not installed: only the one-line error is checked")
    with warnings.catch_warnings():  # zarr's own notes on its v3 format, not ours
        warnings.simplefilter("ignore")
        _synthetic_sweep().to_zarr(path)
    code, out, err = cli("plot", str(path), "--select", "position=P4")
    assert code == 0, err
    assert mpimg.imread(tmp_path / "s.png").shape[1] > 400


@pytest.mark.filterwarnings("ignore:freq_hz. the phase of")  # coarse on purpose
def test_the_default_input_is_the_topologys_excitation(cli):
    """No ``input``: the topology's first input (its excitation), whatever it is named, on
    the command line too (``frf -t powertrain-3d`` used to fail: "unknown input 'W'")."""
    p3d = am.Model("powertrain-3d")
    assert p3d.inputs[0] == "F_unb" and p3d.kernels.INPUT_KINDS[0] == "excitation"
    grid = np.geomspace(5.0, 200.0, 40)
    out = ["em1_engine_z", "b1_subframe_z"]
    r = frequency_response_function(p3d, outputs=out, freq_hz=grid)
    assert r.input == "F_unb"
    ref = frequency_response_function(p3d, "F_unb", out, grid)
    assert np.array_equal(r.values, ref.values)
    assert rel_err(r.values, numpy_receptance(p3d, "F_unb", out, grid)) < 1e-9
    code, out_json, err = cli("frf", "-t", "powertrain-3d", "--outputs", ",".join(out),
                              "--freq", "5:200:40:log", "--json")
    assert code == 0, err
    doc = json.loads(out_json)
    assert doc["input"] == "F_unb"
    assert rel_err(from_json(doc), r.values) < 1e-12
    m5 = am.Model("paper-5dof")  # the shipped paper topology: unchanged (W)
    assert frequency_response_function(m5, freq_hz=[400.0]).input == "W"
    code, out_text, err = cli("response", "-t", "powertrain-3d", "--freq", "30")
    assert code == 0 and out_text.startswith(
        "topology powertrain-3d: steady-state response to F_unb, T_eng = 10 N each at 30 Hz "
        "(phase relative to F_unb)"), out_text.splitlines()[0]
