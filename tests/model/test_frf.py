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
        assert list(doc) == ["topology", "input", "input_kind", "input_unit", "quantity", "unit",
                             "phase", "freq_hz", "responses"]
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
        if q == "dynamic-stiffness":  # an element's, not a path's (test_element_dynamic_...)
            continue
        extra = ["--reference", "P1"] if q == "transmissibility" else []
        code, out, err = cli("frf", "-t", "paper-5dof", "--input", "f_ac1", "--outputs",
                             "P1,P2,P4,P5_vert", "--freq", FREQ, "--quantity", q, "--json", *extra)
        assert code == 0, err
        base[q] = json.loads(out)
    units = {q: base[q]["unit"] for q in base}
    assert units == {"receptance": "m/N", "mobility": "m/s/N", "accelerance": "m/s^2/N",
                     "apparent-stiffness": "N/m", "transmissibility": "m/m"}
    assert base["transmissibility"]["reference"] == "P1"
    w = 2 * np.pi * GRID[:, None]
    H = from_json(base["receptance"])
    # the JSON holds magnitude and degrees: the round trip costs ~1e-15
    assert rel_err(from_json(base["mobility"]), 1j * w * H) < 1e-12
    assert rel_err(from_json(base["accelerance"]), -(w**2) * H) < 1e-12
    assert rel_err(from_json(base["apparent-stiffness"]), 1 / H) < 1e-12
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
    assert ds["magnitude"].dims == ("freq_hz", "output")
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


# --- an element's dynamic stiffness, on a user's topology file -------------------------------------
#: tr4cyl's elements: the parameters of their (kx, ky, kz) and (cx, cy, cz), own axes
TR4CYL_RATES = {"m1": (("k_mw", "k_mv", "k_mu"), ("c_mw", "c_mv", "c_mu")),
                "m3": (("k_mw", "k_mv", "k_mu"), ("c_mw", "c_mv", "c_mu")),
                "rr": (("k_rt", "k_ra", "k_rt"), ("c_rt", "c_ra", "c_rt")),
                "bush2": (("k_bh", "k_bh", "k_bv"), ("c_bh", "c_bh", "c_bv"))}


def test_element_dynamic_stiffness_is_k_plus_i_omega_c(tr4cyl):
    """k*(w) = k + i w c per own axis, on 4 seeded random parameter sets (+-30 %) of a user
    file with inclined (40 deg) mounts.  The values are the parameters themselves through the
    generated element_rates kernel and one complex multiply-add: 1e-12 relative is round-off
    with a wide margin; a wrong axis, element or sign is off by O(1)."""
    rng = np.random.default_rng(2326)
    f = np.geomspace(1.0, 500.0, 40)
    w = 2 * np.pi * f
    rates = [n for n in tr4cyl.params if n.startswith(("k_", "c_"))]
    for _ in range(4):
        m = tr4cyl.with_params(**{n: tr4cyl.params[n] * rng.uniform(0.7, 1.3) for n in rates})
        for el, (ks, cs) in TR4CYL_RATES.items():
            r = frequency_response_function(m, el, None, f, "dynamic-stiffness")
            assert r.outputs == (f"{el}.x", f"{el}.y", f"{el}.z")  # diagonal: no couplings
            assert (r.input, r.input_kind, r.unit, r.modes) == (el, "element", "N/m", ())
            for o, kn, cn in zip(r.outputs, ks, cs, strict=True):
                assert rel_err(r[o], m.params[kn] + 1j * w * m.params[cn]) < 1e-12
    act = frequency_response_function(tr4cyl, "m1", None, f, "dynamic-stiffness")
    assert act.actuators == (("f_m1", (0.0, 0.0, 1.0)),)  # along its own z: blocked stiffness
    assert frequency_response_function(tr4cyl, "m3", None, f, "dynamic-stiffness").actuators == ()
    # a path's 1/receptance is something else: a mass line at high frequency, not k + i w c
    ap = frequency_response_function(tr4cyl, "F_2nd", "m1_p_z", f, "apparent-stiffness")
    assert rel_err(ap["m1_p_z"], 1 / numpy_receptance(tr4cyl, "F_2nd", ["m1_p_z"], f)[:, 0]) < 1e-9


def test_element_dynamic_stiffness_couplings_of_the_paper():
    """The paper's inclined mount 2 couples its x and z (k_m2zx): the zx entry is there."""
    m = am.Model("paper")
    r = frequency_response_function(m, "mount_2", None, [10.0, 400.0], "dynamic-stiffness")
    assert r.outputs == ("mount_2.x", "mount_2.z", "mount_2.zx")
    w = 2 * np.pi * np.array([10.0, 400.0])
    assert rel_err(r["mount_2.zx"], -(m.params["k_m2zx"] + 1j * w * m.params["c_m2zx"])) < 1e-12


def test_cli_element_dynamic_stiffness_and_its_errors(cli, tmp_path):
    from conftest import TR4CYL

    code, out, err = cli("frf", "-t", TR4CYL, "--quantity", "dynamic-stiffness", "--element",
                         "m2", "--freq", "10:100:3", "--json")
    assert code == 0, err
    doc = json.loads(out)
    assert (doc["input"], doc["input_kind"], doc["unit"]) == ("m2", "element", "N/m")
    assert doc["actuators"] == [{"name": "f_m2", "direction": [0.0, 0.0, 1.0]}]
    m = am.Model(TR4CYL)
    want = m.params["k_mu"] + 2j * np.pi * np.array([10.0, 55.0, 100.0]) * m.params["c_mu"]
    assert rel_err(from_json(doc)[:, 2], want) < 1e-12
    code, out, err = cli("frf", "-t", TR4CYL, "--quantity", "dynamic-stiffness", "--element",
                         "m2", "--freq", "10:100:3")
    assert code == 0 and "dynamic stiffness [N/m] of element m2" in out and "f_m2" in out
    for argv, needle in (
            (["--quantity", "dynamic-stiffness", "--element", "m9"],
             "--element: unknown element 'm9' (did you mean"),
            (["--quantity", "dynamic-stiffness", "--input", "F_2nd"],
             "--input: a dynamic stiffness is an element's"),
            (["--element", "m1"], "--element: only with --quantity dynamic-stiffness"),
            (["--quantity", "dynamic-stiffness"], "--element: name the element")):
        code, out, err = cli("frf", "-t", TR4CYL, "--freq", "10:100:3", *argv)
        assert code == 2 and out == "" and needle in err and len(err.strip().splitlines()) == 1, err


def test_wrapped_phase_and_db_reference_in_every_view(cli, tmp_path):
    """--phase wrapped: (-180, 180] in the table, JSON and --out, equal to the unwrapped one
    mod 360; --db REF: the table's levels re REF, stated in the header."""
    from conftest import TR4CYL

    base = ("frf", "-t", TR4CYL, "--input", "F_2nd", "--outputs", "m1_c_z,b1_z",
            "--freq", "5:120:60:log")
    un = json.loads(cli(*base, "--json")[1])
    code, out, err = cli(*base, "--json", "--phase", "wrapped", "--out", str(tmp_path / "f.nc"))
    assert code == 0, err
    wr = json.loads(out)
    assert un["phase"] == "unwrapped" and wr["phase"] == "wrapped"
    ds = xr.load_dataset(tmp_path / "f.nc", engine="scipy")
    assert ds.attrs["phase"] == "wrapped" and ds["magnitude"].dims == ("freq_hz", "output")
    for o in ("m1_c_z", "b1_z"):
        a, b = np.asarray(un["responses"][o]["phase_deg"]), np.asarray(wr["responses"][o]["phase_deg"])
        assert np.all((b > -180) & (b <= 180)) and np.min(a) < -180  # the unwrapped one leaves it
        d = (a - b) % 360
        assert np.all(np.minimum(d, 360 - d) < 1e-9)
        assert np.allclose(ds["phase_deg"].sel(output=o), b, rtol=0, atol=1e-12)
    code, out, err = cli(*base, "--db", "1 um/N")
    assert code == 0, err
    assert "[dB re 1 µm/N]" in out.splitlines()[2]
    row = out.splitlines()[3].split()
    mag = un["responses"]["m1_c_z"]["magnitude"][0]
    assert float(row[1]) == pytest.approx(20 * np.log10(mag / 1e-6), abs=5e-3)  # 3 decimals
    code, out, err = cli(*base, "--quantity", "accelerance", "--db")
    assert code == 0 and "[dB re 1 (m/s²)/N]" in out, out
    code, out, err = cli(*base, "--db", "1 m/s")
    assert code == 2 and out == "" and "--db: '1 m/s' is not a reference in m/N" in err
