"""activemount.model.frf: FRFs of one input to named outputs and `activemount frf`.

Tolerances: the FRF is checked against ``Model.frequency_response`` (the same generated
kernel: the only differences are the JSON round trip through magnitude and degrees, ~1e-15)
and against an independent dense solve of (-w^2 M + i w C + K) x = B u with numpy's LAPACK
(a different algorithm, both backward stable).  Measured worst over 1-2000 Hz: ~1e-11, and
1.1e-10 where the response itself cancels (both-active's internal force pair f_ac2 at P5_vert
near 1 Hz, 2.8e-12 m/N, vanishing towards 0 Hz).  1e-9 relative keeps that margin and still
catches any wrong sign, column, unit or frequency."""

import json

import matplotlib.image as mpimg
import numpy as np
import pytest
import xarray as xr

import activemount as am
from activemount.errors import ActivemountError
from activemount.model.frf import QUANTITIES, frequency_response_function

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
        assert list(doc) == ["topology", "input", "input_unit", "quantity", "unit", "freq_hz",
                             "responses"]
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
    lines = csv.read_text().splitlines()
    assert lines[0].startswith("# activemount frf topology=paper-5dof input=f_ac1 "
                               "quantity=receptance unit=m/N")
    head = lines[1].split(",")
    assert head[:3] == ["freq_hz", "P1_magnitude [m/N]", "P1_phase_deg"]
    table = np.loadtxt(csv, delimiter=",", skiprows=2)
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


def test_nlms_band_matches_the_measured_divergence():
    """tests/adaptive/ measures plain NLMS converging at P1 and diverging at P4 (400 Hz,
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
        "topology powertrain-3d: steady-state response to F_unb = 10 N at 30 Hz "
        "(phase relative to F_unb)"), out_text.splitlines()[0]
