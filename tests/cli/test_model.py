"""`activemount info | response | export`: JSON schema, Table 1 values, files that reopen,
one-line errors with exit code 2."""

import json
import warnings

import numpy as np
import pytest
import scipy.io
import scipy.signal
from conftest import run

import activemount as am
from activemount.model.export import to_statespace

POSITIONS = ["P1", "P2", "P3", "P4", "P5_vert", "P5_horiz"]


@pytest.mark.parametrize("topology", ["paper", "paper-5dof"])
def test_response_json_schema_and_values(capsys, topology):
    code, out, err = run(capsys, "response", "--topology", topology, "--json")
    assert code == 0, err
    doc = json.loads(out)
    assert doc["topology"] == topology and doc["freq_hz"] == 400.0 and doc["force_n"] == 10.0
    assert list(doc["positions"]) == POSITIONS
    fr = am.Model(topology).frequency_response(freq=[400.0], force=10.0)
    for j, name in enumerate(POSITIONS):
        e = doc["positions"][name]
        assert set(e) >= {"amplitude_m", "phase_deg", "rms_um"}
        assert e["amplitude_m"] == pytest.approx(abs(fr.y1[0, j]), rel=1e-12)
        assert e["rms_um"] == pytest.approx(fr.rms[0, j] * 1e6, rel=1e-12)
        # RMS of a pure fundamental is amplitude / sqrt(2)
        if name not in ("P3", "P5_horiz"):
            assert e["rms_um"] == pytest.approx(e["amplitude_m"] / np.sqrt(2) * 1e6, rel=1e-12)
    # P3/P2 = l_s3/l_s2 (Eq. 15 with the ERRATA correction; Tables 2-9 give 0.2827)
    p = doc["positions"]
    assert p["P3"]["amplitude_m"] / p["P2"]["amplitude_m"] == pytest.approx(50.686 / 179.314,
                                                                          rel=1e-12)
    assert p["P5_horiz"]["amplitude_m"] == 0.0 and p["P5_horiz"]["quadratic"]


def test_response_set_and_params_file(capsys, tmp_path):
    f = tmp_path / "p.toml"
    f.write_text('k_m1z = "6 kN/mm"\nm_1 = 1.9\n')
    code, out, _ = run(capsys, "response", "-t", "paper-5dof", "--params", str(f),
                       "--set", "I_1=30 g*m**2", "--json")
    assert code == 0
    ref = am.Model("paper-5dof").with_params(k_m1z=6e6, m_1=1.9, I_1=0.030)
    fr = ref.frequency_response(freq=[400.0], force=10.0)
    assert json.loads(out)["positions"]["P1"]["rms_um"] == pytest.approx(fr.rms[0, 0] * 1e6,
                                                                         rel=1e-12)


def test_info_json_flags_zero_stiffness_mode(capsys):
    code, out, _ = run(capsys, "info", "-t", "paper", "--json")
    doc = json.loads(out)
    assert code == 0 and doc["topology"] == "paper"
    assert doc["dofs"] == ["eps_1z", "eps_2z", "eps_ac1z", "eps_ac1x", "theta_1y", "theta_2y"]
    assert doc["parameters"]["k_m1z"] == {"value": 5.46e6, "unit": "N/m", "kind": "stiffness"}
    assert sum(m["zero_stiffness"] for m in doc["modes"]) == 1
    assert "k_m3x" in doc["zero_stiffness_remedies"]
    code, out, _ = run(capsys, "info", "-t", "paper-5dof", "--json")
    assert not any(m["zero_stiffness"] for m in json.loads(out)["modes"])


def test_info_text(capsys):
    code, out, _ = run(capsys, "info", "-t", "paper")
    assert code == 0 and "ZERO-STIFFNESS MODE" in out and "kN/mm" in out


@pytest.mark.parametrize("content,needle", [
    ('m_1 = "3 parsecs"\n', "not a mass"),
    ("m_1 = [\n", "not valid TOML"),
    ('m_11 = 2\n', "did you mean 'm_1'"),
    ('k_m1z = "5 kg"\n', "not a stiffness"),
])
def test_bad_parameter_file(capsys, tmp_path, content, needle):
    f = tmp_path / "bad.toml"
    f.write_text(content)
    code, out, err = run(capsys, "response", "--params", str(f))
    assert code == 2 and out == "" and err.count("\n") == 1 and needle in err


@pytest.mark.parametrize("fmt", ["mat", "json"])
def test_cli_export_writes_a_file_that_reopens(cli, tmp_path, fmt):
    out = tmp_path / f"m.{fmt}"
    code, stdout, err = cli("export", "-t", "paper-5dof", "--set", "k_m1z=6 kN/mm",
                            "--out", str(out))
    assert code == 0, err
    assert f"wrote {fmt} to {out}" in stdout
    assert "warning: P3, P5_horiz are quadratic" in err and len(err.strip().splitlines()) == 1
    model = am.Model("paper-5dof").with_params(k_m1z=6e6)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        ref = to_statespace(model, kind="scipy")
    if fmt == "mat":
        doc = scipy.io.loadmat(out)
        # cell arrays of char vectors (MATLAB: inputs{1}) load as object arrays of arrays
        names = {k: [str(np.ravel(x)[0]) for x in np.ravel(doc[k])] for k in
                 ("input_names", "output_names", "state_names", "parameter_names")}
        quad = np.ravel(doc["output_is_quadratic"]).astype(bool).tolist()
        topology = str(np.ravel(doc["topology"])[0])
    else:
        doc = json.loads(out.read_text())
        names = {k: doc[k] for k in ("input_names", "output_names", "state_names",
                                     "parameter_names")}
        quad = doc["output_is_quadratic"]
        topology = doc["topology"]
    assert topology == "paper-5dof"
    for key in ("A", "B", "C", "D"):  # exact: float64 written and read back
        np.testing.assert_array_equal(np.asarray(doc[key], dtype=float), getattr(ref.system, key))
    np.testing.assert_array_equal(np.asarray(doc["Q"], dtype=float), model.Q)
    assert names["input_names"] == list(ref.inputs) and names["output_names"] == list(ref.outputs)
    assert names["state_names"] == list(ref.states)
    assert names["parameter_names"] == list(model.params.names)
    vals = np.ravel(np.asarray(doc["parameter_values_si"], dtype=float))
    assert vals[list(model.params.names).index("k_m1z")] == 6e6
    assert quad == [False, False, True, False, False, True]
    assert [p.name for p in tmp_path.iterdir()] == [out.name]  # no temporary file left


def test_export_json_summary_and_model_method(cli, tmp_path):
    code, stdout, _ = cli("export", "-t", "both-active", "--out",
                          str(tmp_path / "b.json"), "--format", "json", "--json")
    assert code == 0
    doc = json.loads(stdout)
    assert doc["inputs"] == ["W", "f_ac1", "f_ac2"] and doc["quadratic_outputs"] == ["P3",
                                                                                     "P5_horiz"]
    assert doc["shapes"]["A"] == [10, 10] and doc["shapes"]["Q"] == [6, 5, 5]


@pytest.mark.parametrize("argv, message", [
    (["--out", "m.txt"], "--out: 'm.txt' must end in .mat or .json"),
    (["--out", "m.mat", "--format", "json"], "--out: 'm.mat' must end in .json for --format json"),
    (["--out", "m.mat", "--format", "hdf5"], "--format: 'hdf5' is not one of mat, json"),
    (["--out", "m.mat", "--topology", "papr"], "--topology: unknown topology 'papr'"),
    (["--out", "m.mat", "--set", "k_m1z=5 kg"], "k_m1z"),
    ([], "the following arguments are required: --out"),
])
def test_export_bad_input_one_line_exit_2(cli, tmp_path, monkeypatch, argv, message):
    monkeypatch.chdir(tmp_path)
    code, out, err = cli("export", *argv)
    assert code == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and message in err, err
    assert list(tmp_path.iterdir()) == []
