"""activemount.measured: FRF files, UFF 58, sweep datasets, time records -> H1, and FxLMS
with measured or online-identified secondary paths."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

import activemount as am
from activemount import measured
from activemount.adaptive import NLMS, FxLMS, MeasuredPath, OnlinePath, run_adaptive
from activemount.errors import ActivemountError
from activemount.measured import Measurement, load_measurement, model_frf
from activemount.timedomain import signals
from activemount.timedomain.settings import RunSettings

FREQ = np.geomspace(20.0, 800.0, 50)


@pytest.fixture(scope="module")
def model():
    return am.Model("paper-5dof")


def frf(model, outputs=("P1", "P4"), inp="W", freq=FREQ):
    m = Measurement(freq, np.ones((freq.size, len(outputs)), complex), tuple(outputs),
                    (inp,) * len(outputs))
    return model_frf(model, m)[0]


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "activemount", *args], capture_output=True,
                          text=True)


def test_frf_csv_forms_and_quantities(tmp_path, model):
    H = frf(model)
    w = 2 * np.pi * FREQ[:, None]
    p = tmp_path / "a.csv"
    Measurement(FREQ, H, ("P1", "P4"), ("W", "W")).to_csv(p)
    m = load_measurement(p, model)
    assert m.inputs == ("W", "W") and np.allclose(m.frf, H, rtol=1e-15)
    # magnitude/phase columns, accelerance
    A = -(w**2) * H
    rows = ["freq_hz,P1_mag,P1_phase_deg"] + [
        f"{f:.17g},{abs(a):.17g},{np.degrees(np.angle(a)):.17g}" for f, a in zip(FREQ, A[:, 0],
                                                                         strict=True)]
    p.write_text("\n".join(rows) + "\n")
    m = load_measurement(p, model, quantity="accelerance")
    assert np.allclose(m.frf[:, 0], H[:, 0], rtol=1e-12)
    V = 1j * w * H
    rows = ["# mobility", "freq_hz,P4_re,P4_im"] + [
        f"{f:.17g},{v.real:.17g},{v.imag:.17g}" for f, v in zip(FREQ, V[:, 1], strict=True)]
    p.write_text("\n".join(rows) + "\n")
    m = load_measurement(p, model, quantity="mobility", input="f_ac1")
    assert m.inputs == ("f_ac1",) and np.allclose(m.frf[:, 0], H[:, 1], rtol=1e-12)


GOOD = "freq_hz,P1_re,P1_im\n10,1e-6,2e-7\n20,2e-6,1e-7\n30,1e-6,-1e-7\n"


@pytest.mark.parametrize("text, needle", [
    ("f,P1_re,P1_im\n10,1,2\n", "no freq_hz column"),
    ("freq_hz,P1_re\n10,1\n20,2\n", "missing column 'P1_im'"),
    ("freq_hz,P1_re,P1_im\n10,1,2\n30,1,2\n20,1,2\n", "not increasing at row 3"),
    ("freq_hz,P1_re,P1_im\n10,1,2\n20,1,2\n20,1,2\n", "20 Hz appears twice"),
    ("freq_hz,P1_re,P1_im\n10,1,2\n20,nan,2\n", "P1_re: row 2 is not finite"),
    ("freq_hz,P9_re,P9_im\n10,1,2\n20,1,2\n", "output 'P9' is not a position of paper-5dof"),
    ("freq_hz,P1_re,P1_im,junk\n10,1,2,3\n", "column 'junk' is not"),
    ("freq_hz,P1_re,P1_im\n10,1,2\n20,x" + "A" * 500 + ",2\n", "not a number"),
    ("freq_hz,P1_re,P1_im\n10,1,2\n20,1\n", "row 2 has 2 fields"),
    ("freq_hz,P1_re,P1_re\n10,1,2\n", "appears twice in the header"),
    ("freq_hz,P1_re,P1_im\n0,1,2\n", "frequencies must be > 0"),
    ("", "empty file"),
    ("freq_hz,P1_mag,P1_phase_deg\n10,-1,2\n", "negative"),
])
def test_bad_frf_files_are_one_line_errors(tmp_path, text, needle):
    p = tmp_path / "bad.csv"
    p.write_text(text)
    out = _cli("fit", "--measured", str(p), "--vary", "k_m1z")
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1, out.stderr
    assert needle in lines[0] and "bad.csv" in lines[0], lines[0]
    assert len(lines[0]) < 300 and "AAAAAAAAAAAAAAAAAAAAAAAAAAAAAA" not in lines[0]


def test_absurd_size_and_missing_file(tmp_path, monkeypatch, model):
    p = tmp_path / "big.csv"
    p.write_text(GOOD)
    monkeypatch.setattr(measured.files, "MAX_FILE_BYTES", 10)
    with pytest.raises(ActivemountError, match="big.csv: .* exceed the 10-byte limit"):
        load_measurement(p, model)
    with pytest.raises(ActivemountError, match="does not exist"):
        load_measurement(tmp_path / "none.csv", model)
    with pytest.raises(ActivemountError, match="unknown format"):
        (tmp_path / "x.xlsx").write_text("x")
        load_measurement(tmp_path / "x.xlsx", model)


def _write_uff(path, records):
    pyuff = pytest.importorskip("pyuff")
    sets = [pyuff.prepare_58(func_type=4, rsp_node=n, rsp_dir=d, ref_node=1, ref_dir=3,
                             data=h, x=f, id1="test", ord_data_type=6, abscissa_spacing=0,
                             ordinate_spec_data_type=q, orddenom_spec_data_type=13,
                             abscissa_spec_data_type=18, binary=0)
            for n, d, f, h, q in records]
    pyuff.UFF(str(path)).write_sets(sets, mode="overwrite")


def test_uff58_mapping_sign_and_quantity(tmp_path, model):
    f = np.linspace(50.0, 500.0, 46)  # ASCII UFF keeps 6 digits of the abscissa
    H = frf(model, freq=f)
    w = 2 * np.pi * f
    p = tmp_path / "rig.uff"
    _write_uff(p, [(101, 3, f, H[:, 0], 8), (104, -3, f, -(-(w**2) * H[:, 1]), 12),
                   (999, 1, f, H[:, 0], 8)])
    m = load_measurement(p, model, mapping="101:3=P1,104:3=P4")
    assert m.outputs == ("P1", "P4") and m.inputs == ("W", "W")
    assert np.allclose(m.frf, H, rtol=1e-10)
    mp = tmp_path / "map.toml"
    mp.write_text('[outputs]\n"101:3" = "P1"\n[inputs]\n"1:3" = "f_ac1"\n')
    m = load_measurement(p, model, mapping=str(mp))
    assert m.inputs == ("f_ac1",)
    with pytest.raises(ActivemountError, match="no FRF record .* matches the mapping"):
        load_measurement(p, model, mapping="7:3=P1")
    with pytest.raises(ActivemountError, match="mapping: .* is not NODE:DIR=NAME"):
        load_measurement(p, model, mapping="101=P1")
    (tmp_path / "junk.uff").write_text("    -1\n    58\nnot a record\n")
    with pytest.raises(ActivemountError, match="junk.uff: "):
        load_measurement(tmp_path / "junk.uff", model, mapping="101:3=P1")


def test_uff_without_pyuff_names_the_extra(tmp_path, monkeypatch, model):
    (tmp_path / "a.uff").write_text("x")
    monkeypatch.setitem(sys.modules, "pyuff", None)
    with pytest.raises(ActivemountError, match=r"activemount\[measured\]"):
        load_measurement(tmp_path / "a.uff", model, mapping="1:3=P1")


def test_sweep_netcdf(tmp_path, model):
    from activemount.sweep import ComputeOptions, StoreOptions, SweepSpec, sweep

    out = tmp_path / "s.nc"
    quiet = ComputeOptions(progress=False)
    sweep(model, SweepSpec(["k_m1z=5.46e6"], "20:800:30", positions=["P1", "P4"]),
          StoreOptions(str(out), table="none"), quiet)
    m = load_measurement(out, model)
    f = np.linspace(20, 800, 30)
    assert np.allclose(m.freq_hz, f)
    assert np.allclose(m.frf, frf(model, freq=f), rtol=1e-10)
    sweep(model, SweepSpec(["k_m1z=5e6:6e6:2"], "400"),
          StoreOptions(str(out), overwrite=True, table="none"), quiet)
    with pytest.raises(ActivemountError, match="holds 2 parameter sets"):
        load_measurement(out, model)


SWEEP_CLI = ("sweep", "-t", "paper-5dof", "--vary", "k_m1z=5.46e6", "--freq", "20:800:30",
             "--positions", "P1,P4", "--table", "none", "--no-progress")


@pytest.mark.parametrize("suffix", [".zarr", ".nc"])
def test_sweep_cli_output_is_a_measurement(tmp_path, model, suffix):
    """What `activemount sweep --out x.zarr` (the verified store) and `--out x.nc` (netCDF4
    via h5netcdf) write reads back as the model's receptances (to 1e-10: the batched
    kernels against the fit's LU path); `fit --measured x.nc` then recovers k_m1z from a
    start 25 % off to 1e-6."""
    out = tmp_path / f"x{suffix}"
    r = _cli(*SWEEP_CLI, "--out", str(out))
    assert r.returncode == 0, r.stderr
    m = load_measurement(out, model)
    f = np.linspace(20, 800, 30)
    assert m.outputs == ("P1", "P4") and m.inputs == ("W", "W") and m.source == out.name
    assert np.allclose(m.freq_hz, f, rtol=1e-15, atol=0)
    assert np.allclose(m.frf, frf(model, freq=f), rtol=1e-10, atol=0)
    if suffix == ".nc":
        r = _cli("fit", "--measured", str(out), "--vary", "k_m1z", "--set", "k_m1z=4.1e6",
                 "--starts", "1", "--json")
        assert r.returncode == 0, r.stderr
        got = json.loads(r.stdout)["parameters"]["k_m1z"]
        assert got["initial"] == 4.1e6 and abs(got["value"] / 5.46e6 - 1) < 1e-6, got


def test_sweep_magphase_float32_and_unfinished_store(tmp_path, model):
    """--complex magphase (amplitude, phase in degrees) in float32 reads back to float32
    precision (rtol 1e-6: 6e-8 per stored value, the phase's 1e-5 deg ~ 2e-7 rad); a store
    killed before it finished is refused in one line."""
    from activemount.sweep import ComputeOptions, StoreOptions, SweepSpec, sweep

    out = tmp_path / "m.zarr"
    sweep(model, SweepSpec(["k_m1z=5.46e6"], "20:800:30", positions=["P4", "P1"],
                           complex_as="magphase", dtype="float32"),
          StoreOptions(str(out), table="none"), ComputeOptions(progress=False))
    m = load_measurement(out, model)
    f = np.linspace(20, 800, 30)
    assert m.outputs == ("P4", "P1")
    ref = frf(model, ("P4", "P1"), freq=f)
    assert np.max(np.abs(m.frf / ref - 1)) < 1e-6
    env = dict(os.environ, ACTIVEMOUNT_TEST_KILL="manifest-written:3")
    dead = tmp_path / "dead.zarr"
    r = subprocess.run([sys.executable, "-m", "activemount", "sweep", "-t", "paper-5dof",
                        "--vary", "k_m1z=5e6:6e6:4", "--freq", "20:800:30", "--chunk-points",
                        "30", "--positions", "P1", "--table", "none", "--no-progress",
                        "--out", str(dead)], env=env, capture_output=True, text=True)
    assert r.returncode != 0 and dead.is_dir()
    out = _cli("fit", "--measured", str(dead), "--vary", "k_m1z")
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "dead.zarr: the sweep store is not finished" in lines[0], lines


def test_h1_from_simulated_chirp_recovers_the_frf(tmp_path, model):
    """A periodic chirp test simulated on the model (the DAQ's force samples held by a ZOH,
    so the reference is H times the hold's sinc e^{-i w T/2}), 1e-3 measurement noise: where
    the coherence exceeds 0.999, the Welch H1 estimate matches the model's receptance within
    2 % (H1's random error is about sqrt((1 - g^2) / (2 n g^2)) ~ 0.6 % for ~15 averages;
    at coherence 0.99 it reaches 3 %)."""
    from activemount.timedomain.simulate import simulate

    fs, dur = 4000.0, 16.0
    t = np.arange(int(dur * fs) + 1) / fs
    period = 2.0
    tau = t % period
    chirp = 10 * np.sin(2 * np.pi * (10 * tau + (900 - 10) * tau**2 / (2 * period)))
    sig = signals.Sampled("file", fs / 2, chirp, fs)
    res = simulate(model, {"W": sig}, dur, fs=fs, hold="zoh")
    rng = np.random.default_rng(0)
    cols = {"time_s": t, "W": chirp}
    for o in ("P1", "P4"):
        y = res[o]
        cols[o] = y + 1e-3 * np.std(y) * rng.standard_normal(y.size)
    p = tmp_path / "rec.csv"
    p.write_text(",".join(cols) + "\n" + "\n".join(
        ",".join(f"{v:.12g}" for v in row) for row in zip(*cols.values(), strict=True)))
    m = load_measurement(p, model, nperseg=4096)
    assert m.inputs == ("W", "W") and m.coherence is not None
    # ZOH: the staircase force's sampled response = H(omega) sinc e^{-i omega T/2} applied
    # to the held samples; compare with the model times that factor
    ref = frf(model, freq=m.freq_hz) * (np.sinc(m.freq_hz / fs)
                                        * np.exp(-1j * np.pi * m.freq_hz / fs))[:, None]
    good = (m.coherence > 0.999) & ((m.freq_hz > 15) & (m.freq_hz < 850))[:, None]
    assert good.sum() > 500
    err = np.abs(m.frf - ref) / np.abs(ref)
    i = np.unravel_index(np.argmax(np.where(good, err, 0)), err.shape)
    assert np.max(err[good]) < 0.02, (np.max(err[good]), m.freq_hz[i[0]], i, m.coherence[i])


def test_time_record_errors(tmp_path, model):
    p = tmp_path / "r.csv"
    p.write_text("time_s,force,P1\n" + "\n".join(f"{i / 100},{i % 3},{i % 5}" for i in range(40)))
    with pytest.raises(ActivemountError, match="nperseg: 64 must be in"):
        load_measurement(p, model, nperseg=64)
    p.write_text("time_s,force,P9\n" + "\n".join(f"{i / 100},{i % 3},{i % 5}" for i in range(40)))
    with pytest.raises(ActivemountError, match="'P9' is not a position"):
        load_measurement(p, model)
    p.write_text("time_s,P1\n" + "\n".join(f"{i / 100},{i % 5}" for i in range(40)))
    with pytest.raises(ActivemountError, match="exactly one force column"):
        load_measurement(p, model)
    p.write_text("time_s,force,P1\n" + "\n".join(f"{(i * i) / 100},{i % 3},{i}" for i in range(40)))
    with pytest.raises(ActivemountError, match="not uniformly increasing"):
        load_measurement(p, model)
    np.save(tmp_path / "r.npy", np.ones((40, 2)))
    with pytest.raises(ActivemountError, match="give `channels`"):
        load_measurement(tmp_path / "r.npy", model)
    np.save(tmp_path / "o.npy", np.array([{"a": 1}], dtype=object))
    with pytest.raises(ActivemountError, match="o.npy: not a numeric"):
        load_measurement(tmp_path / "o.npy", model, channels="force,P1", fs=100.0)


# --- measured secondary paths ----------------------------------------------------------

def _fxlms(model, sensor, source=None):
    path = {} if source is None else {"secondary_path": MeasuredPath(source)}
    r = run_adaptive(model, signals.sine(10.0, 400.0), FxLMS(**path),
                     RunSettings(error_sensor=sensor, duration=2.0, window=(1.95, 2.0)))
    return r.convergence()["final_attenuation_db"], r


@pytest.mark.parametrize("sensor", ["P1", "P4"])
def test_fxlms_with_measured_frf_converges_like_the_model(tmp_path, model, sensor):
    """S^ from a measured FRF file (actuator -> sensor, 5 Hz grid around the reference,
    interpolated) converges where the model-based FxLMS does, to a comparable depth."""
    f = np.arange(300.0, 505.0, 5.0)
    p = tmp_path / "s.csv"
    Measurement(f, frf(model, (sensor,), "f_ac1", f), (sensor,), ("f_ac1",)).to_csv(p)
    att_model, _ = _fxlms(model, sensor)
    src = measured.load_secondary_paths(str(p), model, ("f_ac1",), (sensor,))
    att_meas, r = _fxlms(model, sensor, lambda s, a, fr, fs:
                         measured.secondary_path_estimate(src, s, a, fr, fs))
    assert att_model > 20 and att_meas > 20 and abs(att_meas - att_model) < 3
    out = _cli("nlms", "--algorithm", "fxlms", "--error-sensor", sensor, "--duration", "2",
               "--window", "1.95:2", "--secondary-path", str(p), "--json")
    assert out.returncode == 0, out.stderr
    assert '"secondary_path"' in out.stdout


def test_fxlms_with_measured_fir(tmp_path, model):
    """FIR taps of the discretised path (what a rig's system identification returns)."""
    from activemount.model.statespace import state_space
    from activemount.timedomain.simulate import discretize

    ss = state_space(model, "linear")
    d = discretize(ss, 15000.0, "zoh")
    x = d.G[0][:, model.inputs.index("f_ac1")].copy()
    h = [0.0]
    for _ in range(6000):
        h.append(ss.C[model.outputs.index("P4")] @ x)
        x = d.Phi @ x
    p = tmp_path / "s.fir.csv"
    p.write_text("tap,P4\n" + "\n".join(f"{i},{float(v):.17g}" for i, v in enumerate(h)))
    src = measured.load_secondary_paths(f"f_ac1={p}", model, ("f_ac1",), ("P4",))
    S_fir = measured.secondary_path_estimate(src, ("P4",), ("f_ac1",), [400.0], 15000.0)
    from activemount.adaptive.secondary import secondary_path

    S_mod = secondary_path(model, "f_ac1", "P4", [400.0], 15000.0)
    assert abs(S_fir[0, 0, 0] / S_mod[0] - 1) < 0.01
    att, r = _fxlms(model, "P4", measured.MeasuredSecondaryPath(src))
    assert att > 20
    assert np.allclose(r.secondary_path_estimate, S_fir, rtol=1e-12)


def test_measured_path_errors(tmp_path, model):
    f = np.arange(300.0, 505.0, 5.0)
    p = tmp_path / "s.csv"
    Measurement(f, frf(model, ("P1",), "f_ac1", f), ("P1",), ("f_ac1",)).to_csv(p)
    src = measured.load_secondary_paths(str(p), model, ("f_ac1",), ("P1",))
    with pytest.raises(ActivemountError, match="outside the measured 300-500 Hz"):
        measured.secondary_path_estimate(src, ("P1",), ("f_ac1",), [600.0], 15000.0)
    with pytest.raises(ActivemountError, match="no channel 'P4'"):
        measured.secondary_path_estimate(src, ("P4",), ("f_ac1",), [400.0], 15000.0)
    out = _cli("nlms", "--algorithm", "nlms", "--secondary-path", str(p))
    assert out.returncode == 2 and "needs --algorithm fxlms" in out.stderr
    out = _cli("nlms", "--algorithm", "fxlms", "--secondary-path",
               f"f_ac1={tmp_path / 'none.csv'}")
    lines = out.stderr.strip().splitlines()
    assert out.returncode == 2 and len(lines) == 1
    assert "--secondary-path: file" in lines[0] and "does not exist" in lines[0], lines
    # the FxLMS secondary path: a callable returning S^ (NE, NA, NC), checked
    with pytest.raises(ActivemountError, match="secondary_path: a measured path must be a "
                                               "callable"):
        MeasuredPath(np.ones(3))
    with pytest.raises(ActivemountError, match="secondary_path: must be ModelPath()"):
        FxLMS(secondary_path=lambda s, a, fr, fs: np.ones(2))
    with pytest.raises(ActivemountError,
                       match=r"secondary_path: the measured path returned \(2,\) values"):
        _fxlms(model, "P1", lambda s, a, fr, fs: np.ones(2))
    with pytest.raises(TypeError):  # the path is a field of the filtered-x algorithms only
        NLMS(secondary_path=OnlinePath())
    with pytest.raises(ActivemountError, match="sp_mu: the normalised step size"):
        OnlinePath(sp_mu=2.0)


def test_online_identification_reaches_20_db_at_p4(model):
    """No model of the path: FxLMS with Eriksson's online identification (band-limited
    auxiliary noise, disturbance canceller) at P4, where plain NLMS diverges."""
    r = run_adaptive(model, signals.sine(10.0, 400.0), FxLMS(secondary_path=OnlinePath()),
                     RunSettings(error_sensor="P4"))
    assert r.diverged_at is None
    cv = r.convergence()
    assert cv["final_attenuation_db"] > 20
    b, a = r.rms()
    j = model.outputs.index("P4")
    assert 20 * np.log10(b[j] / a[j]) > 20
    out = _cli("nlms", "--algorithm", "fxlms", "--error-sensor", "P4", "--secondary-path",
               "online", "--json")
    assert out.returncode == 0, out.stderr
    d = json.loads(out.stdout)
    assert d["convergence"]["final_attenuation_db"] > 20
    assert d["settings"]["secondary_path"] == "online"
