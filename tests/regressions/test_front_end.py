"""The engineer's front end (issue 15): one default topology, --phase and the holds explained,
dB beside % in tables that never run together, measured adaptive diagnostics, nlms --out and
--mu-normalized, the switch-on transient.  Each misleading case of the issue has a regression
test here (the ones of one module's own live with that module's tests)."""

import json
import math
import re

import numpy as np
import pytest
from conftest import FS, _independent_path

import activemount as am
from activemount.adaptive import NLMS, run_adaptive, step_size_for, write_timeseries
from activemount.cli import command_parser
from activemount.cli.registry import COMMANDS
from activemount.errors import ActivemountError
from activemount.timedomain import signals
from activemount.timedomain.settings import RunSettings
from activemount.topologies import DEFAULT_TOPOLOGY

SHORT = ("--duration", "1.05", "--window", "1.0:1.05")


def _assert_columns_apart(out: str, first: str, ncols: int, nrows: int = 6) -> list:
    """The header (starting with ``first``) and ``nrows`` rows of a text table, split on 2+
    spaces: every cell stands apart from its neighbours, whatever its width."""
    lines = out.splitlines()
    start = next(i for i, line in enumerate(lines) if line.strip().startswith(first))
    rows = [re.split(r"\s{2,}", line.strip()) for line in lines[start:start + 1 + nrows]]
    for r in rows:
        assert len(r) == ncols, r
    return rows


# --- one default topology ----------------------------------------------------------------------
def test_one_default_topology_for_every_command_and_said_in_each_help():
    assert DEFAULT_TOPOLOGY == "paper-5dof" and am.Model().topology == DEFAULT_TOPOLOGY
    with_topology = []
    for name in COMMANDS:
        p = command_parser(name)
        opts = {o: a for a in p._actions for o in a.option_strings}
        if "--topology" in opts:
            with_topology.append(name)
            assert opts["--topology"].default == DEFAULT_TOPOLOGY, name
            text = re.sub(r"\s+", " ", p.format_help())
            assert f"default: {DEFAULT_TOPOLOGY}, the default of every command" in text, name
    assert {"info", "response", "cases", "simulate", "nlms", "runup", "failure", "sweep", "frf",
            "export", "reproduce"} <= set(with_topology)


def test_cases_and_simulate_use_the_same_default(cli):
    """The issue: `cases` gave 2.20 N (6-DOF) and `simulate --control case1` 5.87 N."""
    code, out, _ = cli("cases", "--json")
    cases = json.loads(out)
    code2, out2, _ = cli("simulate", "--control", "case1", *SHORT, "--json")
    sim = json.loads(out2)
    assert code == code2 == 0 and cases["topology"] == sim["topology"] == "paper-5dof"
    f_case = cases["cases"][0]["control_force"]["amplitude_n"]
    assert f_case == pytest.approx(sim["control_force"]["amplitude_n"], rel=1e-12)
    assert f_case == pytest.approx(5.8744, abs=1e-4)


def test_failure_says_in_one_line_when_the_topology_lacks_an_actuator(cli):
    code, out, err = cli("failure")  # the default topology has one actuator: no switching
    assert code == 2 and out == "" and err.count("\n") == 1
    assert err.startswith("activemount: error: --topology:") and "both mounts" in err
    assert "paper-5dof has only f_ac1" in err and "both-active" in err


# --- --phase and the holds explained -----------------------------------------------------------
def test_phase_sine_is_the_reports_table6_run(cli):
    """The issue: Table 6 (sine) and `nlms` (cosine) disagreed with no option to choose."""
    m = am.Model()
    r = run_adaptive(m, signals.sine(10.0, 400.0, -math.pi / 2), NLMS())  # as the report
    code, out, _ = cli("nlms", "--phase", "sine", "--json")
    doc = json.loads(out)
    assert code == 0 and doc["settings"]["phase"] == "sine"
    assert doc["excitation"] == "W: 10 sin(2 pi 400 t) N"
    assert doc["convergence"] == json.loads(json.dumps(r.convergence()))
    code, out, _ = cli("nlms", "--json")
    cos = json.loads(out)
    assert cos["settings"]["phase"] == "cosine" and cos["excitation"] == "W: 10 cos(2 pi 400 t) N"
    # the same steady state before control, another transient and convergence
    for n, e in cos["positions"].items():
        assert e["rms_before_um"] == pytest.approx(doc["positions"][n]["rms_before_um"],
                                                   rel=1e-6)
    assert cos["convergence"]["time_to_90pct_s"] > 2 * doc["convergence"]["time_to_90pct_s"]


def test_phase_of_am_and_fm_and_refused_for_noise(cli):
    t = np.linspace(0, 0.01, 9)
    a = am.timedomain.signals.build_signal("am", freq_hz=400.0, phase="cosine")
    assert np.allclose(a(t), 5 * np.cos(2 * np.pi * 400 * t) * (1 + np.cos(2 * np.pi * 20 * t)))
    f = am.timedomain.signals.build_signal("fm", freq_hz=400.0, phase="sine")
    assert np.allclose(f(t), 10 * np.sin(2 * np.pi * 400 * t + np.sin(2 * np.pi * 20 * t)))
    assert signals.phase_name(am.timedomain.signals.build_signal("am", freq_hz=400.0)) == "sine"
    code, out, err = cli("simulate", "--signal", "noise", "--phase", "sine", *SHORT)
    assert code == 2 and out == "" and err.startswith("activemount: error: --phase:")


def test_the_holds_are_explained_where_they_differ(cli):
    """The issue: P1 before control 0.5709 in `nlms`, 0.5715 in `simulate`, unexplained."""
    code, out, _ = cli("nlms", "--json")
    nl = json.loads(out)
    code2, out2, _ = cli("simulate", "--json")
    sim = json.loads(out2)
    assert nl["settings"]["hold"] == "zoh" and sim["hold"] == "quadratic"
    g = float(np.sinc(400 / FS))
    assert f"{g:.5f}" in nl["hold_note"] and f"{g:.5f}" in sim["hold_note"]
    ratio = nl["positions"]["P1"]["rms_before_um"] / sim["rms_before_um"]["P1"]
    assert ratio == pytest.approx(g, rel=2e-5)  # 0.5709 / 0.5715 is the zoh's sinc
    code, text, _ = cli("nlms", *SHORT)
    assert "sinc(f/fs) = 0.99883" in text and "Table 6" in text and "--phase sine" in text


# --- tables: dB beside %, columns apart ---------------------------------------------------------
def test_nlms_worse_exits_3_with_the_cause_and_a_table_that_stays_apart(cli):
    """The issue: `--error-sensor P4 --mu 2000` exited 0 with P1 +2469 % and the columns ran
    together (``+2002.99%+1135092.19%``)."""
    code, out, err = cli("nlms", "--error-sensor", "P4", "--mu", "2000")
    assert code == 3
    assert err.count("\n") == 1 and err.startswith("activemount: warning: --algorithm:")
    assert "worse" in err and "-72.8 deg" in err and "--algorithm fxlms" in err
    rows = _assert_columns_apart(out, "position", 7)
    cells = {r[0]: r for r in rows[1:]}
    assert cells["P5_horiz"][3] == "+1135092.19 % (+81.10 dB)"
    assert cells["P1"][3].startswith("+2469.16 % (+28.20 dB)")
    code, out, _ = cli("nlms", "--error-sensor", "P4", "--mu", "2000", "--json")
    doc = json.loads(out)
    assert code == 3 and doc["worse"] and doc["diagnosis"]["cause"] == "secondary_path_phase"


@pytest.mark.parametrize("argv, first, ncols", [
    (("cases",), "position", 4),
    (("simulate", "--control", "case2", *SHORT), "position", 4),
    (("runup", "--rpm", "2000:3000", "--duration", "2"), "position", 4),
])
def test_before_after_tables_carry_db_and_stay_apart(cli, argv, first, ncols):
    code, out, err = cli(*argv)
    assert code == 0, err
    rows = _assert_columns_apart(out, first, ncols)
    for r in rows[1:]:
        pct, db = re.fullmatch(r"([+-]\d+\.\d\d) % \(([+-]\d+\.\d\d|-inf) dB\)", r[3]).groups()
        before, after = float(r[1]), float(r[2])
        assert float(pct) == pytest.approx(100 * (after - before) / before, abs=0.02 + 1e-3
                                           * abs(float(pct)))
        if db != "-inf":
            assert float(db) == pytest.approx(20 * math.log10(after / before), abs=0.02)


def test_failure_table_in_db(cli):
    code, out, _ = cli("failure", "-t", "both-active")
    assert code == 0
    p1 = next(line for line in out.splitlines() if line.startswith("| P1 |"))
    assert re.search(r"\| -89\.\d\d % \(-19\.\d\d dB\) \|", p1)
    code, out, _ = cli("failure", "-t", "both-active", "--json")
    row = json.loads(out)["table"][0]
    assert row["change_healthy_db"] == pytest.approx(
        20 * math.log10(row["rms_healthy_um"] / row["rms_uncontrolled_um"]), rel=1e-12)


def test_json_change_db_beside_change_pct(cli):
    code, out, _ = cli("cases", "--json")
    for c in json.loads(out)["cases"]:
        for n, pct in c["change_pct"].items():
            b, a = c["rms_before_um"][n], c["rms_after_um"][n]
            assert pct == pytest.approx(100 * (a - b) / b, rel=1e-9)
            assert c["change_db"][n] == pytest.approx(20 * math.log10(a / b), rel=1e-9)
    code, out, _ = cli("simulate", "--control", "case3", *SHORT, "--json")
    doc = json.loads(out)
    for n, v in doc["change_db"].items():
        b, a = doc["rms_before_um"][n], doc["rms_after_um"][n]
        assert v == pytest.approx(20 * math.log10(a / b), rel=1e-9)
    code, out, _ = cli("nlms", *SHORT, "--json")
    for e in json.loads(out)["positions"].values():
        assert e["change_db"] == pytest.approx(
            20 * math.log10(e["rms_after_um"] / e["rms_before_um"]), rel=1e-9)
        if "band_change_pct" in e:
            assert e["band_change_db"] == pytest.approx(
                20 * math.log10(e["band_rms_after_um"] / e["band_rms_before_um"]), rel=1e-9)


# --- adaptive diagnostics ---------------------------------------------------------------------
def test_divergence_names_the_secondary_path_phase_and_writes_the_marked_plot(cli, tmp_path):
    """The issue: `nlms --error-sensor P4` said "lower --mu" though the cause is the path's
    phase, and a diverged run wrote no plot."""
    png = tmp_path / "div.png"
    code, out, err = cli("nlms", "--error-sensor", "P4", "--plot", png)
    assert code == 2 and out == "" and err.count("\n") == 1
    assert err.startswith("activemount: error: --algorithm: the nlms controller diverged at")
    m = am.Model()
    S = _independent_path(m, "f_ac1", "P4", 400.0)
    ph = math.degrees(np.angle(S))
    assert f"has phase {ph:.1f} deg at 400 Hz" in err
    assert f"{abs(math.degrees(np.angle(-S))):.0f} deg from the 180 deg" in err
    assert "use --algorithm fxlms" in err and "lower --mu" not in err
    assert f"wrote the convergence plot (divergence marked) to {png}" in err
    import matplotlib.image as mpimg

    img = mpimg.imread(png)
    assert img.shape[0] > 400 and img.shape[1] > 600
    assert not list(tmp_path.glob(".activemount-tmp-*"))


@pytest.mark.parametrize("argv, flag, needle", [
    (("--mu", "2e6"), "--mu", "loop gain 0.275 per sample) is too large"),
    (("--force", "1e7"), "--error-sensor", "needs 5.874e+06 N, above the divergence guard"),
    (("--algorithm", "fxlms", "--sp-phase-deg", "120"), "--sp-phase-deg",
     "120 deg off the model's path at 400 Hz"),
])
def test_divergence_names_the_measured_cause(cli, argv, flag, needle):
    code, out, err = cli("nlms", *argv, "--duration", "2.05", "--window", "2:2.05")
    assert code == 2 and out == "" and err.count("\n") == 1
    assert err.startswith(f"activemount: error: {flag}: ") and needle in err, err


def test_noise_that_buries_the_residual_is_named(cli):
    code, out, err = cli("nlms", "--snr-db=-40", "--json")
    assert code == 3 and json.loads(out)["diagnosis"]["cause"] == "noise"
    assert err.startswith("activemount: warning: --snr-db: control made the error sensor P1 "
                          "worse")


# --- --mu-normalized ----------------------------------------------------------------------------
def test_mu_normalized_maps_by_the_path_gain(cli):
    m = am.Model()
    S1 = abs(_independent_path(m, "f_ac1", "P1", 400.0))
    assert step_size_for("nlms", 0.01, m, frequencies_hz=(400.0,)) == pytest.approx(0.01 / S1,
                                                                                 rel=1e-9)
    assert step_size_for("lms", 0.01, m, frequencies_hz=(400.0,), length=4) == pytest.approx(
        0.01 / (S1 * 2), rel=1e-9)
    assert step_size_for("fxlms", 0.01, m, RunSettings(error_sensor="P4")) == 0.01
    S_multi = max(abs(_independent_path(m, "f_ac1", "P1", f)) for f in (380, 400, 420))
    assert step_size_for("multi-nlms", 0.01, m, frequencies_hz=(380, 400, 420)) == \
        pytest.approx(0.01 / S_multi, rel=1e-9)
    code, out, _ = cli("nlms", "--mu-normalized", "0.00275", *SHORT, "--json")
    st = json.loads(out)["settings"]
    assert code == 0 and st["step_size"] == pytest.approx(0.00275 / S1, rel=1e-9)
    assert st["step_size_normalized"] == pytest.approx(0.00275, rel=1e-9)


def test_mu_normalized_makes_nlms_and_fxlms_comparable(cli):
    t90 = {}
    for alg in ("nlms", "fxlms"):
        code, out, _ = cli("nlms", "--algorithm", alg, "--mu-normalized", "0.005", "--duration",
                           "2.05", "--window", "2:2.05", "--json")
        t90[alg] = json.loads(out)["convergence"]["time_to_90pct_s"]
    assert 0.5 < t90["nlms"] / t90["fxlms"] < 2  # the same loop gain per sample


@pytest.mark.parametrize("argv, needle", [
    (("--mu-normalized", "2"), "--mu-normalized: must be in (0, 2), got 2"),
    (("--mu-normalized", "0"), "--mu-normalized: must be in (0, 2)"),
    (("--mu-normalized", "0.1", "--mu", "3"), "not allowed with argument"),
])
def test_mu_normalized_errors(cli, argv, needle):
    code, out, err = cli("nlms", *argv, *SHORT)
    assert code == 2 and out == "" and err.count("\n") == 1 and needle in err


# --- nlms --out, file excitations ---------------------------------------------------------------
@pytest.mark.parametrize("suffix", [".nc", ".csv", ".npz"])
def test_nlms_out_writes_the_time_series(cli, tmp_path, suffix):
    out = tmp_path / f"ts{suffix}"
    code, text, err = cli("nlms", *SHORT, "--out", out)
    assert code == 0, err and f"wrote time series to {out}" in text
    r = run_adaptive(am.Model(), signals.sine(10.0, 400.0), NLMS(),
                     RunSettings(duration=1.05, window=(1.0, 1.05)))
    if suffix == ".nc":
        import xarray as xr

        ds = xr.load_dataset(out, engine="scipy")
        assert {"y_before", "y_after", "error", "force", "excitation"} <= set(ds.data_vars)
        assert np.array_equal(ds["y_after"].values, r.y_after)
        assert ds.attrs["hold"] == "zoh" and ds.attrs["phase"] == "cosine"
    else:
        if suffix == ".npz":
            data = dict(np.load(out))
        else:
            header = out.read_text().splitlines()[0].split(",")
            arr = np.loadtxt(out, delimiter=",", skiprows=1)
            data = {h: arr[:, i] for i, h in enumerate(header)}
        assert list(data)[:5] == ["time_s", "W_N", "error_P1_m", "force_f_ac1_N", "P1_before_m"]
        rtol = 0 if suffix == ".npz" else 1e-9  # csv keeps 10 significant digits
        assert np.allclose(data["P1_after_m"], r.y_after[:, 0], rtol=rtol, atol=0)
        assert np.allclose(data["W_N"], 10 * np.cos(2 * np.pi * 400 * r.timepts), rtol=rtol,
                           atol=1e-12)
    assert sorted(p.name for p in tmp_path.iterdir()) == [out.name]


def test_nlms_out_refuses_a_diverged_run(cli, tmp_path):
    out = tmp_path / "ts.nc"
    code, _, err = cli("nlms", "--error-sensor", "P4", "--out", out)
    assert code == 2 and "diverged" in err and not out.exists()
    r = run_adaptive(am.Model(), signals.sine(10.0, 400.0), NLMS(), RunSettings(error_sensor="P4"))
    with pytest.raises(ActivemountError, match="^out: the run diverged"):
        write_timeseries(r, out)
    assert list(tmp_path.iterdir()) == []
    code, _, err = cli("nlms", "--out", tmp_path / "ts.txt", *SHORT)
    assert code == 2 and "--out: 'ts.txt' must end in .nc or .csv or .npz" in err


def test_file_excitation_requires_ref_freqs(cli, tmp_path):
    """The issue: a file excitation silently used a 400 Hz reference."""
    f = tmp_path / "w.csv"
    t = np.arange(int(1.06 * FS)) / FS
    np.savetxt(f, 10 * np.cos(2 * np.pi * 250 * t))
    code, out, err = cli("nlms", "--signal", f, *SHORT)
    assert code == 2 and out == "" and err.count("\n") == 1
    assert err.startswith("activemount: error: --ref-freqs:") and "has no known tone" in err
    code, out, err = cli("nlms", "--signal", f, "--ref-freqs", "250", *SHORT)
    assert code == 0, err
    assert "1 component(s) 250 Hz (from --ref-freqs)" in out


# --- simulate --switch-on: the transient, marked -------------------------------------------------
def test_switch_on_plot_shows_the_transient_and_marks_it(cli, tmp_path):
    sc = am.timedomain.scenarios.run_scenario(
        am.Model(), am.timedomain.signals.sine(10.0, 400.0),
        RunSettings(duration=1.2, window=(1.1, 1.15), switch_on=0.5), target="P1")
    res = sc.plot()
    ax = res.axes[0, 0]
    lo, hi = ax.get_xlim()
    assert lo < 0.5 < hi and hi < 1.0  # not the RMS window 1.1-1.15 s
    marks = [ln for ln in res.artists if ln.get_label() == "control on, 0.5 s"]
    assert len(marks) == len(sc.outputs)
    line = next(ln for ln in ax.lines if ln.get_label() == "after control")
    t = line.get_xdata()
    assert t[0] < 0.5 and t[-1] >= 0.5 + max(sc.settling_time.values())
    png = tmp_path / "sw.png"
    code, out, err = cli("simulate", "--control", "case1", "--switch-on", "0.5", "--duration",
                         "1.2", "--window", "1.1:1.15", "--plot", png)
    assert code == 0 and png.stat().st_size > 10_000 and "on from 0.5 s" in out
    rows = _assert_columns_apart(out, "position", 5)
    assert rows[0][-1] == "settle [s]"


# --- runup --phase -------------------------------------------------------------------------------
def test_runup_phase_sine_drives_sin_and_keeps_the_feedforward_exact(cli):
    from activemount.orders.profiles import OrderExcitation, RpmProfile

    exc = OrderExcitation(RpmProfile.constant(3000, 1.0), (2.0, 4.0), (10.0, 2.0), phase="sine")
    t = np.linspace(0, 0.02, 11)
    theta = exc.profile.crank_angle(t)
    assert np.allclose(exc(t), 10 * np.sin(2 * theta) + 2 * np.sin(4 * theta), atol=1e-12)
    assert np.allclose(exc.phasors(t).real.sum(axis=1), exc(t), atol=1e-12)
    for phase in ("cosine", "sine"):  # the per-rpm optimum follows the phase of the orders
        code, out, err = cli("runup", "--rpm", "3000", "--duration", "2", "--algorithm",
                             "optimal", "--phase", phase, "--json")
        assert code == 0, err
        assert json.loads(out)["orders"]["2"]["attenuation_db"] > 100
    with pytest.raises(ActivemountError, match="^phase: 'tan' is not one of cosine, sine"):
        OrderExcitation(RpmProfile.constant(3000, 1.0), (2.0,), (10.0,), phase="tan")
