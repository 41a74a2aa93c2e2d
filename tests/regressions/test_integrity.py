"""Issue 11, "other commands": each case a one-line error (exit 2) or a correct result.

Files a user points at by mistake are never quoted, parameter strings cannot hang the parser,
a near-singular system warns once with its condition number and the parameter to change, and
nothing non-finite is printed or written with exit 0."""

import json
import math

import numpy as np
import pytest
from conftest import _undamped_mode_hz, run

import activemount as am
from activemount.cli import NON_FINITE
from activemount.cli.common import finite_doc
from activemount.errors import ActivemountError

SECRET = "s3cr3t-Token-4242"


def one_line_error(code, out, err, *needles):
    assert code == 2 and out == "" and err.count("\n") == 1, (code, out, err)
    assert err.startswith("activemount") and "Traceback" not in err
    for n in needles:
        assert n in err, (n, err)
    return err


# --- signal files ----------------------------------------------------------------------------
def _npy(path, kind):
    if kind == "text":
        np.save(path, np.array(["1.0", "2.0", "3.0"]))
    elif kind == "structured":
        np.save(path, np.zeros(3, dtype=[("t", "f8"), ("f", "i4")]))
    elif kind == "complex":
        np.save(path, np.ones(3, complex))
    elif kind == "object":
        np.save(path, np.array([1.0, None], dtype=object), allow_pickle=True)
    elif kind == "npz":
        with open(path, "wb") as fh:
            np.savez(fh, a=np.ones(3))
    elif kind == "empty":
        path.write_bytes(b"")
    elif kind == "huge-header":  # claims 10^12 samples, holds 10
        with open(path, "wb") as fh:
            np.lib.format.write_array_header_1_0(
                fh, {"descr": "<f8", "fortran_order": False, "shape": (10**12,)})
            fh.write(b"\0" * 80)
    elif kind == "not-npy":
        path.write_text(SECRET)


@pytest.mark.parametrize("kind,needle", [
    ("text", "holds text values"), ("structured", "holds a structured array"),
    ("complex", "holds complex values"), ("object", "cannot read"), ("npz", "not a single"),
    ("empty", "cannot read"), ("huge-header", "cannot read"), ("not-npy", "cannot read")])
def test_bad_npy_signal_is_one_line(capsys, tmp_path, kind, needle):
    f = tmp_path / "force.npy"
    _npy(f, kind)
    code, out, err = run(capsys, "simulate", "--signal", str(f), "--duration", "0.1",
                         "--window", "0:0.1")
    one_line_error(code, out, err, "--signal", needle)
    assert SECRET not in err


def test_numeric_npy_signal_still_works(capsys, tmp_path):
    fs = 15000.0
    t = np.arange(int(0.12 * fs)) / fs
    f = tmp_path / "force.npy"
    np.save(f, (10 * np.cos(2 * np.pi * 400 * t)).astype(np.float32))  # any real dtype
    code, out, err = run(capsys, "simulate", "-t", "paper-5dof", "--signal", str(f),
                         "--duration", "0.1", "--window", "0.05:0.1", "--json")
    assert code == 0, err
    assert json.loads(out)["rms_before_um"]["P1"] > 0


def test_error_messages_never_quote_the_file(capsys, tmp_path):
    """`--signal /etc/passwd`: the row and column at fault, not a line of the file."""
    f = tmp_path / "accounts.csv"
    f.write_text(f"root:x:0:0:{SECRET}:/root:/bin/bash\nuser:x:1:1:{SECRET}:/home:/bin/sh\n")
    code, out, err = run(capsys, "simulate", "--signal", str(f), "--duration", "0.1",
                         "--window", "0:0.1")
    one_line_error(code, out, err, "line 2, column 1 is not a number")
    assert SECRET not in err and "root" not in err and "/bin" not in err
    g = tmp_path / "w.csv"
    g.write_text("0,1\n1,2\n2\n")
    code, out, err = run(capsys, "simulate", "--signal", str(g))
    one_line_error(code, out, err, "line 3 has 1 columns, the lines before 2")


def test_etc_passwd_is_not_echoed(capsys):
    import pathlib

    passwd = pathlib.Path("/etc/passwd")
    if not passwd.is_file():
        pytest.skip("no /etc/passwd here")
    code, out, err = run(capsys, "simulate", "--signal", str(passwd))
    one_line_error(code, out, err, "--signal")
    lines = [ln for ln in passwd.read_text(errors="replace").splitlines() if len(ln) > 3]
    assert not any(ln in err for ln in lines)
    assert not any(field in err for ln in lines for field in ln.split(":") if len(field) > 8)


def test_parameter_file_strings_are_bounded(capsys, tmp_path):
    p = tmp_path / "p.toml"
    p.write_text(f'm_1 = "{SECRET} ' + "x" * 500 + '"\n' + f'"{SECRET * 20}" = 1\n')
    code, out, err = run(capsys, "info", "--params", str(p))
    one_line_error(code, out, err, "m_1")
    assert SECRET not in err and len(err) < 300
    p.write_text(f'"{SECRET * 20}" = 1\n')
    code, out, err = run(capsys, "info", "--params", str(p))
    one_line_error(code, out, err, "unknown parameter")
    assert err.count(SECRET) <= 3 and len(err) < 300  # the name, cut at 60 characters


def test_rpm_file_rows_are_not_echoed_in_full(capsys, tmp_path):
    f = tmp_path / "rpm.csv"
    f.write_text("time,rpm\n0,1000\n1,2000\n" + f"{SECRET * 10},{SECRET}\n")
    code, out, err = run(capsys, "runup", "--rpm-file", str(f))
    one_line_error(code, out, err, "--rpm-file", "row 4")
    assert SECRET * 3 not in err


@pytest.mark.parametrize("value", ["10**10**10", "9**9**9 kg", "2**(2**(2**(2**(2**2))))",
                                   "(10**99)**99 kg"])
def test_unit_strings_cannot_hang_the_parser(capsys, value):
    """pint evaluates powers: in Python integers 10**10**10 runs for hours; it is refused."""
    code, out, err = run(capsys, "info", "--set", f"m_1={value}")
    one_line_error(code, out, err, "--set m_1")


# --- adaptive control ------------------------------------------------------------------------
NLMS = ("nlms", "-t", "paper-5dof", "--duration", "0.3", "--window", "0.2:0.3", "--json")


def test_nlms_huge_snr_is_no_noise(capsys):
    """--snr-db 1e308 was an OverflowError; above ~320 dB the noise is below round-off, so the
    result is the noiseless one exactly."""
    code, out, err = run(capsys, *NLMS, "--snr-db", "1e308")
    assert code == 0, err
    noisy = json.loads(out)
    code, out, _ = run(capsys, *NLMS)
    clean = json.loads(out)
    assert noisy["settings"]["snr_db"] == 1e308
    assert noisy["positions"] == clean["positions"]
    assert noisy["convergence"] == clean["convergence"]


def test_nlms_snr_bounds(capsys):
    one_line_error(*run(capsys, *NLMS, "--snr-db=-1e308"), "--snr-db: must be >= -100 dB")
    code, out, err = run(capsys, *NLMS, "--snr-db=-20")  # noise 10x the signal: a result
    assert code in (0, 2) and "Traceback" not in err
    if code == 0:
        finite_doc(json.loads(out))


def test_nlms_zero_force_is_refused(capsys):
    """--force 0 was a math domain error: nothing moves, nothing to control."""
    err = one_line_error(*run(capsys, *NLMS, "--force", "0"), "--signal", "at rest")
    assert "--force" in err


def test_nlms_length_is_bounded(capsys):
    one_line_error(*run(capsys, *NLMS, "--length", "99999999999"), "--length",
                   "in [1, 4096]")


# --- frequency domain: overflow, underflow, near-singular ------------------------------------
def test_failure_at_1e300_hz_is_one_line(capfd):
    """SVD did not converge (and LAPACK wrote to stdout) before; now the overflow is named."""
    from activemount.cli import main

    code = main(["failure", "-t", "both-active", "--freq", "1e300"])
    out, err = capfd.readouterr()
    one_line_error(code, out, err, "not finite", "--freq")


def test_failure_tiny_force_limit_is_refused(capfd):
    from activemount.cli import main

    code = main(["failure", "-t", "both-active", "--force-limit", "5e-324"])
    out, err = capfd.readouterr()
    one_line_error(code, out, err, "--force-limit", "below 1e-09 x W")
    assert "DLASCL" not in out + err


def _failure_rows(capsys, force):
    code, out, err = run(capsys, "failure", "-t", "both-active", "--force", force, "--json")
    assert code == 0, err
    doc = json.loads(out, parse_constant=lambda c: pytest.fail(f"{c} in the JSON"))
    return {r["position"]: r for r in doc["table"]}


def test_failure_tiny_force_gives_finite_json(capsys):
    """W = 2.6e-144 N printed NaN: the % changes are scale-free (linear positions linear in
    W, the quadratic P5_horiz quadratic), so they equal those at 10 N; at 1e-160 N the
    quadratic RMS (~1e-327 m) underflows to 0 and its change is None ("—"), not NaN."""
    ref = _failure_rows(capsys, "10")
    tiny = _failure_rows(capsys, "2.6e-144")
    for p in ("P1", "P4", "P5_horiz"):
        assert tiny[p]["change_healthy_pct"] == pytest.approx(ref[p]["change_healthy_pct"],
                                                              rel=1e-9)
    tinier = _failure_rows(capsys, "1e-160")
    assert tinier["P5_horiz"]["rms_uncontrolled_um"] == 0.0
    assert tinier["P5_horiz"]["change_healthy_pct"] is None
    code, out, _ = run(capsys, "failure", "-t", "both-active", "--force", "1e-160")
    assert code == 0 and "| P5_horiz (not in J) | 0 | 0 | — | 0 | — |" in out


def test_response_rms_does_not_underflow(capsys):
    """At W = 1e-300 N the amplitudes are ~1e-307 m; the RMS is amplitude / sqrt(2), not 0."""
    code, out, err = run(capsys, "response", "-t", "paper-5dof", "--force", "1e-300", "--json")
    assert code == 0, err
    for name in ("P1", "P2", "P4"):
        e = json.loads(out)["positions"][name]
        assert e["amplitude_m"] > 0
        assert e["rms_um"] == pytest.approx(e["amplitude_m"] / math.sqrt(2) * 1e6, rel=1e-12)


@pytest.mark.parametrize("argv", [
    ["response", "--force", "1e160"], ["response", "--freq", "1e308"],
    ["failure", "-t", "both-active", "--force", "1e160"], ["cases", "--force", "1e300"],
    ["frf", "--freq", "1e299:1e300:3"]])
def test_overflow_is_one_line_and_quiet(capsys, argv):
    """An overflow is one error line: no numpy RuntimeWarning, no partial table."""
    one_line_error(*run(capsys, *argv))


UNDAMPED = ["--set", "c_m1z=0", "--set", "c_m2z=0", "--set", "c_m2x=0", "--set", "c_m2zx=0",
            "--set", "c_m3z=0", "--set", "c_b1z=0", "--set", "c_b2z=0"]


def test_zero_damping_at_resonance_warns_once(capsys):
    """P1 = 6.9e8 m for 10 N used to print without a word."""
    _, f1 = _undamped_mode_hz()
    code, out, err = run(capsys, "response", "-t", "paper-5dof", *UNDAMPED, "--freq",
                         repr(f1), "--json")
    assert code == 0
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("activemount: warning: --freq: at ")
    assert "near-singular (condition number" in lines[0] and "mode 1" in lines[0]
    assert "a non-zero c_m1z" in lines[0] and "move --freq off" in lines[0]
    # the same model off resonance, and the damped model at resonance: no warning
    assert run(capsys, "response", "-t", "paper-5dof", *UNDAMPED, "--json")[2] == ""
    assert run(capsys, "response", "-t", "paper-5dof", "--freq", repr(f1), "--json")[2] == ""
    # an FRF grid through the resonance: one warning, not one per frequency
    code, out, err = run(capsys, "frf", "-t", "paper-5dof", *UNDAMPED, "--freq",
                         f"{f1}:{f1 * 1.5}:3", "--json")
    assert code == 0 and err.count("near-singular") == 1


# --- parameters at extreme scales ------------------------------------------------------------
def test_extreme_mass_is_refused(capsys):
    """info --set m_1=1e-300 printed a mode at 3.9e152 Hz."""
    for v in ("1e-300", "5e-324", "1e300"):
        one_line_error(*run(capsys, "info", "--set", f"m_1={v}"), "m_1: ",
                       "cannot be resolved in double precision")


def test_large_mass_warns_and_keeps_real_modes(capsys):
    """--set m_1=1e9 labelled a real (slow) mode zero-stiffness."""
    code, out, err = run(capsys, "info", "-t", "paper-5dof", "--set", "m_1=1e9", "--json")
    assert code == 0
    assert err.count("\n") == 1 and "warning: m_1: 1e+09 kg is 1.3e+10 times larger" in err
    doc = json.loads(out)
    assert not any(m["zero_stiffness"] for m in doc["modes"])
    assert doc["modes"][0]["freq_hz"] > 0
    # the 6-DOF paper model keeps exactly its one true zero-stiffness mode and its remedy
    doc = json.loads(run(capsys, "info", "-t", "paper", "--set", "m_1=1e9", "--json")[1])
    assert sum(m["zero_stiffness"] for m in doc["modes"]) == 1
    assert doc["zero_stiffness_remedies"] == ["k_m3x"]


def test_cases_zero_force_is_refused(capsys):
    """cases --force 0 printed "inf x W"."""
    one_line_error(*run(capsys, "cases", "--force", "0"), "--force: 0 N excites nothing")
    one_line_error(*run(capsys, "cases", "--force=-0"), "--force: 0 N excites nothing")
    code, out, _ = run(capsys, "cases", "--force=-10")  # a sign is a phase, not an error
    assert code == 0 and not NON_FINITE.search(out)


# --- time domain -----------------------------------------------------------------------------
def test_simulate_far_too_low_fs(capsys):
    """A LinAlgError traceback (expm of A x 1e150 s) before."""
    from activemount.model.statespace import state_space
    from activemount.timedomain.simulate import discretize

    with pytest.raises(ActivemountError, match="^fs: 1e-150 Hz is too low to discretise"):
        discretize(state_space(am.Model("paper-5dof"), "linear"), 1e-150)
    one_line_error(*run(capsys, "simulate", "-t", "paper-5dof", "--signal", "noise",
                        "--duration", "1", "--window", "0:1", "--fs", "1e-150"),
                   "--window: 0:1 s holds no sample at 1e-150 Hz", "raise --fs")
    one_line_error(*run(capsys, "simulate", "-t", "paper-5dof", "--duration", "1e152",
                        "--window", "0:1e152", "--fs", "1e-150"), "below twice the highest")


@pytest.mark.parametrize("command", ["simulate", "nlms"])
def test_a_window_without_samples_is_refused(capsys, command):
    """--window 0:1e-300 divided by zero (nlms) or printed NaN (simulate)."""
    one_line_error(*run(capsys, command, "-t", "paper-5dof", "--duration", "0.05", "--window",
                        "0:1e-300"), "--window: 0:1e-300 s holds no sample at 15000 Hz")


def test_nlms_shorter_than_its_envelope(capsys):
    """0.03 s runs: the 50 ms convergence envelope is empty; its attenuation prints as —."""
    code, out, err = run(capsys, "nlms", "-t", "paper-5dof", "--duration", "0.03125",
                         "--window", "0:0.015625")
    assert code in (0, 3), err  # 3: a result, control made P1 worse this early
    assert "convergence: final attenuation — at P1" in out


def test_parameters_that_overflow_the_equations(capsys):
    one_line_error(*run(capsys, "info", "-t", "paper-5dof", "--set", "k_m1z=1.2e308"),
                   "k_m1z: 1.2e+308 N/m overflows the equations of motion")


# --- outputs -----------------------------------------------------------------------------------
def test_reproduce_refuses_an_empty_out(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for out in ("", "  "):
        one_line_error(*run(capsys, "reproduce", "--out", out), "--out: an empty folder name")
    assert list(tmp_path.iterdir()) == []


def test_dashdash_is_not_a_value(capsys):
    """argparse dropped a value "--" and skipped the type check (a traceback followed)."""
    for argv in (["response", "--force=--"], ["response", "--freq=--"],
                 ["info", "--set=--"]):
        code, out, err = run(capsys, *argv)
        assert code == 2 and out == "" and err.count("\n") == 1 and "'--' is not a value" in err


def test_library_messages_about_files_are_bounded(capsys, tmp_path):
    from activemount.validation import first_line

    assert first_line("line one\nline two") == "line one"
    assert first_line("a\x00b\x1b[31m") == "a?b?[31m" and first_line("") == ""
    assert len(first_line("x" * 10_000)) == 120
    f = tmp_path / "fake.nc"
    f.write_text(SECRET * 100 + "\n")
    code, out, err = run(capsys, "plot", str(f))
    one_line_error(code, out, err, "fake.nc: not a readable sweep dataset")
    assert SECRET not in err and len(err) < 400


def test_online_fxlms_shares_the_snr_and_zero_rules(capsys):
    """The online-identification FxLMS had its own copy of the SNR formula (the same
    OverflowError) and no zero-excitation check."""
    argv = ("nlms", "-t", "paper-5dof", "--algorithm", "fxlms", "--secondary-path", "online",
            "--duration", "2", "--window", "1.9:2", "--json")
    code, out, err = run(capsys, *argv, "--snr-db", "1e308")
    assert code in (0, 3), err
    code, ref, _ = run(capsys, *argv)
    assert json.loads(out)["positions"] == json.loads(ref)["positions"]
    one_line_error(*run(capsys, *argv, "--snr-db=-1e308"), "--snr-db: must be >= -100 dB")
    one_line_error(*run(capsys, *argv, "--force", "0"), "--signal", "at rest")


def test_fit_loss_scale_is_bounded(capsys, tmp_path):
    """fit --loss-scale 1e160 was an OverflowError inside scipy's robust loss."""
    from activemount.measured import Measurement

    m = am.Model("paper-5dof")
    f = np.geomspace(10, 1000, 40)
    fr = m.frequency_response(freq=f, force=0.0, controls={"W": 1.0})
    csv = Measurement(f, fr.y1[:, [0]], ("P1",), ("W",), "synthetic").to_csv(tmp_path / "r.csv")
    for scale in ("1e160", "1e-160"):
        one_line_error(*run(capsys, "fit", "--measured", str(csv), "--vary", "k_m1z", "--loss",
                            "cauchy", "--loss-scale", scale), "--loss-scale: must be in")
    code, out, err = run(capsys, "fit", "--measured", str(csv), "--vary", "k_m1z", "--loss",
                         "cauchy", "--loss-scale", "1e6", "--json")
    assert code == 0, err
    assert json.loads(out)["parameters"]["k_m1z"]["value"] == pytest.approx(5.46e6, rel=1e-6)
