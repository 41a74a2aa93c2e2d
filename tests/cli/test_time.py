"""`activemount simulate | nlms | runup`: JSON, output files, settling, the registered algorithm
classes, one-line errors with exit code 2."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from conftest import run

import activemount as am
from activemount.adaptive import MultiFxLMS, run_adaptive
from activemount.cli import main
from activemount.studies.hong2024 import REFERENCE_COMPONENTS_HZ
from activemount.timedomain import signals
from activemount.timedomain.settings import RunSettings


def test_nlms_cli_json(capsys):
    assert main(["nlms", "--signal", "am", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["signal"] == "am" and doc["algorithm"] == "multi-nlms"
    assert doc["error_sensor"] == "P1" and set(doc["positions"]) >= {"P1", "P2", "P4"}
    assert set(doc["positions"]["P1"]) >= {"rms_before_um", "rms_after_um", "change_pct"}
    assert doc["convergence"]["final_attenuation_db"] > 40


@pytest.mark.parametrize("argv,needle", [
    (["--mu", "0"], "--mu"), (["--mu", "abc"], "--mu"), (["--mu", "-2"], "--mu"),
    (["--algorithm", "lms", "--mu", "1e9"], "diverged"),
    (["--signal", "noise"], "tonal reference"),
    (["--error-sensor", "P9"], "--error-sensor"),
])
def test_nlms_cli_errors(capsys, argv, needle):
    try:
        code = main(["nlms", "--duration", "0.2", "--window", "0.1:0.15", *argv])
    except SystemExit as exc:
        code = exc.code
    out, err = capsys.readouterr()
    assert code == 2 and out == "" and err.count("\n") == 1 and needle in err


def test_cli_runs_the_registered_class(capsys):
    """`activemount nlms --algorithm multi-fxlms` = MultiFxLMS with the excitation's tones."""
    argv = ["nlms", "--signal", "am", "--algorithm", "multi-fxlms", "--sp-phase-deg", "30",
            "--duration", "0.55", "--window", "0.5:0.55", "--json"]
    assert main(argv) == 0
    doc = json.loads(capsys.readouterr().out)
    r = run_adaptive(am.Model("paper-5dof"), signals.am(carrier_hz=400.0),
                     MultiFxLMS(secondary_path_phase_deg=30.0),
                     RunSettings(duration=0.55, window=(0.5, 0.55)))
    b, a = r.rms()
    assert doc["algorithm"] == "multi-fxlms" and doc["settings"]["step_size"] == 2e-3
    assert doc["settings"]["reference_hz"] == list(REFERENCE_COMPONENTS_HZ)
    assert doc["settings"]["secondary_path_phase_deg"] == 30.0
    for j, name in enumerate(r.outputs):
        assert doc["positions"][name]["rms_after_um"] == pytest.approx(a[j] * 1e6, rel=1e-12)


def test_update_flag_needs_a_filtered_x_algorithm(cli):
    code, out, err = cli("nlms", "--algorithm", "nlms", "--update", "preconditioned")
    assert code == 2 and out == "" and err.startswith("activemount: error: --update:")
    code, out, err = cli("runup", "--rpm", "3000", "--duration", "2", "--update", "newton")
    assert code == 2 and out == ""


def test_simulate_case_json_and_files(capsys, tmp_path):
    csv, png = tmp_path / "ts.csv", tmp_path / "ts.png"
    code, out, err = run(capsys, "simulate", "-t", "paper-5dof", "--control", "case3",
                         "--json", "--out", str(csv), "--plot", str(png))
    assert code == 0, err
    doc = json.loads(out)
    assert doc["control"] == "case3" and doc["window_s"] == [4.0, 4.05]
    assert doc["rms_after_um"]["P2"] < 1e-6 * doc["rms_before_um"]["P2"]
    assert doc["change_pct"]["P2"] == pytest.approx(-100.0, abs=1e-4)
    data = np.loadtxt(csv, delimiter=",", skiprows=1)
    header = csv.read_text().splitlines()[0].split(",")
    assert header[0] == "time_s" and "P2_after_m" in header
    assert data.shape == (int(4.05 * 15000) + 1, len(header))
    assert png.stat().st_size > 10_000
    assert not list(tmp_path.glob(".*.tmp"))


def test_simulate_settling(capsys):
    code, out, _ = run(capsys, "simulate", "-t", "paper-5dof", "--control", "case1",
                       "--switch-on", "0.5", "--duration", "1.2", "--window", "1.1:1.15",
                       "--json")
    doc = json.loads(out)
    assert code == 0
    st = doc["settling_time_s"]
    # the slowest mode (54 Hz, zeta 0.06) decays to 2 % in about ln(50)/(zeta omega) ~ 0.2 s
    assert all(v is not None and 0 < v < 0.5 for v in st.values())


@pytest.mark.parametrize("argv,needle", [
    (["--fs", "500"], "twice the highest"),
    (["--duration", "2"], "shorter than the RMS window"),
    (["--control", "case7"], "--control"),
    (["--window", "4.05:4.0"], "--window"),
    (["--window", "abc"], "START:STOP"),
    (["--signal", "noise", "--control", "case1"], "harmonic excitation"),
    (["--signal", "square"], "--signal"),
    (["--signal", "/nonexistent.csv"], "does not exist"),
    (["--out", "x.txt"], "--out"),
    (["--plot", "x.jpgg"], "--plot"),
    (["--out", "/proc/x.csv"], "cannot write"),
    (["--out", "ok.csv", "--plot", "/proc/x.png"], "cannot write"),
    (["--signal", "noise", "--seed=-1"], "--seed"),
    (["--fs", "1e15"], "limit"),
    (["--switch-on", "1"], "--control"),
    (["--window", "-1:2"], "--option=VALUE"),
])
def test_simulate_bad_input(capsys, tmp_path, argv, needle, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, out, err = run(capsys, "simulate", "-t", "paper-5dof", "--duration", "4.05", *argv)
    assert code == 2 and err.count("\n") == 1 and needle in err, err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("signal", ["am", "fm"])
def test_case_control_of_modulated_signals_cancels_the_carrier(capsys, signal):
    """The Case force is computed for the carrier line of Eq. 41 (5 sin) / Eq. 45 (10 J0(1) cos):
    the zeroed position's carrier line vanishes, so its RMS falls."""
    code, out, _ = run(capsys, "simulate", "--signal", signal, "--control", "case1", "--json")
    doc = json.loads(out)
    assert code == 0 and doc["rms_after_um"]["P1"] < 0.8 * doc["rms_before_um"]["P1"]


def test_signal_file_checks(capsys, tmp_path):
    short = tmp_path / "short.csv"
    short.write_text("1\n2\n3\n")
    code, _, err = run(capsys, "simulate", "-t", "paper-5dof", "--signal", str(short))
    assert code == 2 and "covers" in err
    hdr = tmp_path / "hdr.csv"
    fs = 15000.0
    t = np.arange(int(0.12 * fs)) / fs
    hdr.write_text("time,force\n" + "\n".join(f"{a:.10g},{10 * np.cos(2 * np.pi * 400 * a):.10g}"
                                               for a in t) + "\n")
    code, out, err = run(capsys, "simulate", "-t", "paper-5dof", "--signal", str(hdr),
                         "--duration", "0.1", "--window", "0.05:0.1", "--json")
    assert code == 0, err


def test_simulate_user_signal_file(capsys, tmp_path):
    fs = 15000.0
    t = np.arange(int(0.3 * fs)) / fs
    f = tmp_path / "force.csv"
    np.savetxt(f, np.column_stack([t, 10 * np.cos(2 * np.pi * 400 * t)]), delimiter=",")
    code, out, err = run(capsys, "simulate", "-t", "paper-5dof", "--signal", str(f),
                         "--duration", "0.25", "--window", "0.2:0.25", "--json")
    assert code == 0, err
    ref_code, ref_out, _ = run(capsys, "simulate", "-t", "paper-5dof", "--duration", "0.25",
                               "--window", "0.2:0.25", "--json")
    a, b = json.loads(out)["rms_before_um"], json.loads(ref_out)["rms_before_um"]
    # linear interpolation of 15 kHz samples of a 400 Hz sine: error ~ (pi f/fs)^2/3 ~ 2e-3
    assert a["P1"] == pytest.approx(b["P1"], rel=5e-3)


def test_hold_error_warning(capsys):
    code, out, err = run(capsys, "simulate", "-t", "paper-5dof", "--fs", "1000", "--json")
    assert code == 0 and "warning: --fs: at 1000 Hz the input hold changes" in err
    code, out, err = run(capsys, "simulate", "-t", "paper-5dof", "--json")
    assert code == 0 and "warning" not in err  # quadratic hold at 15 kHz: ~1e-6


# --- the runup command -------------------------------------------------------------------
def test_runup_json_is_exactly_the_issue_schema(capsys):
    code, out, err = run(capsys, "runup", "--rpm", "2000:3000", "--duration", "2.5",
                         "--orders", "2,4", "--order-amplitudes", "10,2", "--json")
    assert code == 0, err
    doc = json.loads(out)
    assert set(doc) == {"topology", "orders", "positions", "actuator_force_max_n", "settings",
                        "conditioning", "slow_mode_time_constant_s", "saturation"}
    assert doc["saturation"] is None  # the paper declares no actuator limit
    assert doc["topology"] == "paper-5dof" and list(doc["orders"]) == ["2", "4"]
    # one sensor, one actuator: condition number 1, the normalised update
    assert doc["settings"]["update"] == "normalized"
    assert doc["conditioning"]["condition_number_max"] == pytest.approx(1.0)
    for e in doc["orders"].values():
        assert set(e) == {"attenuation_db", "max_residual_um", "rpm_at_max",
                          "optimum_attenuation_db", "time_at_max_s", "sensor_at_max",
                          "max_in_startup", "max_residual_after_startup_um",
                          "rpm_at_max_after_startup"}
        assert e["attenuation_db"] > 10 and 2000 <= e["rpm_at_max"] <= 3000
        assert e["max_residual_um"] >= e["max_residual_after_startup_um"]
        assert e["optimum_attenuation_db"] == 300.0  # one actuator zeroes one sensor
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


def test_cli_reports_the_cause_in_one_line(capsys):
    code = main(["runup", "--rpm", "1200:6000", "--duration", "3", "--sp-phase-deg", "120"])
    out, err = capsys.readouterr()
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and err.startswith("activemount: error: --sp-phase-deg:")


@pytest.mark.parametrize("argv, target", [
    (("simulate", "--duration", "0.3", "--window", "0.25:0.3"),
     "activemount.timedomain.scenarios.ScenarioResult.plot"),
    (("nlms", "--duration", "1.05", "--window", "1.0:1.05"),
     "activemount.adaptive.results.AdaptiveResult.plot"),
    (("runup", "--rpm", "1500:2400", "--duration", "1.5"),
     "activemount.cli.time._runup_figure"),
])
def test_time_results_stand_when_the_figure_fails(cli, tmp_path, monkeypatch, argv, target):
    """Issue 23: simulate, nlms and runup print their results and write --out before the
    figure; a figure that cannot be drawn costs only itself (one line, exit 2, no file)."""
    def broken(*args, **kwargs):
        raise RuntimeError("no display\nsecond line")

    monkeypatch.setattr(target, broken)
    out = tmp_path / "r.nc" if argv[0] == "runup" else tmp_path / "r.csv"
    png = tmp_path / "r.png"
    code, stdout, err = cli(*argv, "--out", str(out), "--plot", str(png))
    assert code == 2, err
    assert err.strip().splitlines() == ["activemount: error: --plot: no figure written "
                                        "(RuntimeError: no display)"]
    assert "RMS" in stdout and f"wrote time series to {out}" in stdout
    assert out.is_file() and not png.exists()


# --- actuator limits (a non-paper file with two force-limited actuators) ------------------
LIMITED = str(Path(__file__).parents[1] / "data" / "two_mount_limits.toml")
LIMITED_RUN = ["-t", LIMITED, "--error-sensor", "front_z,rear_z", "--actuator", "f_1,f_2",
               "--fs", "4000"]


def test_nlms_actuator_limits_json_and_text(capsys):
    argv = ["nlms", *LIMITED_RUN, "--algorithm", "fxlms", "--freq", "30", "--mu", "0.02",
            "--duration", "2", "--window", "1.5:2", "--actuator-limit", "f_1=3",
            "--actuator-limit", "f_2=1.5 N", "--saturation", "leak"]
    code, out, err = run(capsys, *argv, "--json")
    assert code == 0, err
    sat = json.loads(out)["saturation"]
    assert sat["strategy"] == "leak" and sat["leak"] == 0.01
    assert [sat["actuators"][a]["force_limit"] for a in ("f_1", "f_2")] == [3.0, 1.5]
    assert all(0 < sat["actuators"][a]["saturated_fraction"] < 1 for a in ("f_1", "f_2"))
    assert sat["attenuation_lost_db"] > 10
    code, out, err = run(capsys, *argv)
    assert code == 0 and "saturation (leak): f_1 limit 3 N, saturated" in out
    assert "attenuation lost to the limits" in out


@pytest.mark.parametrize("extra,needle", [
    (["--actuator-limit", "f_1=0"], "--actuator-limit: f_1: must be finite and > 0"),
    (["--actuator-limit", "f_1"], "--actuator-limit: cannot read 'f_1'"),
    (["--actuator-limit", "f_7=2"], "--actuator-limit"),
    (["--saturation-leak", "2"], "--saturation-leak"),
])
def test_actuator_limit_errors_exit_2(capsys, extra, needle):
    code, out, err = run(capsys, "nlms", *LIMITED_RUN, "--algorithm", "fxlms", "--freq", "30",
                         "--duration", "0.5", "--window", "0.4:0.5", *extra)
    assert code == 2 and out == "" and err.count("\n") == 1 and needle in err, err


def test_runup_reports_saturation(capsys):
    code, out, err = run(capsys, "runup", *LIMITED_RUN, "--rpm", "1200:3000", "--duration", "2",
                         "--actuator-limit", "f_1=0.1", "--actuator-limit", "f_2=0.05",
                         "--json")
    assert code == 0, err
    doc = json.loads(out)
    assert doc["actuator_force_max_n"] == 0.1  # clipped exactly at f_1's limit
    assert doc["saturation"]["strategy"] == "rescale"
    assert doc["saturation"]["actuators"]["f_2"]["saturated_fraction"] > 0
