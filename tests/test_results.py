"""Result objects carry their own views: to_dict() is the CLI's JSON, to_xarray() is labelled,
.plot() draws on the Axes it is given, and none of it loads matplotlib/xarray until used."""

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import activemount as am
from activemount import plotting as plots
from activemount.adaptive import run_adaptive
from activemount.cli import main
from activemount.control.least_squares import least_squares_control
from activemount.control.zeroing import case_of_control, zeroing_force, zeroing_sweep
from activemount.errors import ActivemountError
from activemount.studies.hong2024 import plots as study_plots
from activemount.studies.hong2024.adaptive import adaptive_algorithm
from activemount.studies.hong2024.cases import run_cases
from activemount.studies.hong2024.failure import authority_sweep, failure_analysis
from activemount.timedomain import signals
from activemount.timedomain.scenarios import run_scenario
from activemount.timedomain.settings import RunSettings
from activemount.timedomain.signals import build_signal
from activemount.timedomain.simulate import simulate
from activemount.topologies import DEFAULT_TOPOLOGY

ROOT = Path(__file__).resolve().parent.parent


def cli_json(capsys, *argv) -> dict:
    code = main([*argv, "--json"])
    out, err = capsys.readouterr()
    assert code == 0, err
    return json.loads(out)


def as_json(doc: dict) -> dict:
    """What the CLI prints: strict JSON (no NaN), tuples as lists."""
    return json.loads(json.dumps(doc, allow_nan=False))


@pytest.fixture(scope="module")
def m5():
    return am.Model("paper-5dof")


# --- to_dict() is the CLI's JSON ---------------------------------------------------------------
@pytest.mark.parametrize("topology", ["paper", "paper-5dof"])
def test_model_to_dict_is_info_json(capsys, topology):
    assert as_json(am.Model(topology).to_dict()) == cli_json(capsys, "info", "-t", topology)


def test_modal_to_dict_is_the_modes_of_info(capsys):
    doc = cli_json(capsys, "info", "-t", "paper")
    modal = am.Model("paper").modes().to_dict()
    assert as_json(modal) == {k: doc[k] for k in ("modes", "zero_stiffness_remedies")}
    assert modal["zero_stiffness_remedies"] and doc["modes"][0]["damping_ratio"] is None


@pytest.mark.parametrize("topology, freq, force", [("paper", 400.0, 10.0),
                                                   ("both-active", 123.4, -3.0)])
def test_frequency_response_to_dict_is_response_json(capsys, topology, freq, force):
    fr = am.Model(topology).frequency_response(freq=[freq], force=force)
    doc = cli_json(capsys, "response", "-t", topology, "--freq", str(freq), f"--force={force}")
    assert as_json(fr.to_dict()) == doc
    assert doc["freq_hz"] == freq and doc["force_n"] == force


def test_frequency_response_to_dict_over_several_frequencies(m5):
    many = m5.frequency_response(freq=[100.0, 400.0], force=10.0).to_dict()
    one = m5.frequency_response(freq=[400.0], force=10.0).to_dict()
    assert many["freq_hz"] == [100.0, 400.0]
    for name, entry in one["positions"].items():
        for key, value in entry.items():
            # the kernel evaluates each frequency on its own: same arithmetic
            assert many["positions"][name][key][1] == pytest.approx(value, rel=1e-14, abs=0)


@pytest.mark.parametrize("argv, call", [
    ((), {}),
    (("-t", "both-active", "--actuator", "f_ac2", "--freq", "250"),
     {"topology": "both-active", "actuator": "f_ac2", "freq": 250.0}),
])
def test_case_results_to_dict_is_cases_json(capsys, argv, call):
    model = am.Model(call.get("topology", DEFAULT_TOPOLOGY))
    res = run_cases(model, call.get("freq", 400.0), 10.0, call.get("actuator"))
    assert as_json(res.to_dict()) == cli_json(capsys, "cases", *argv)
    assert as_json(res[0].to_dict()) == cli_json(capsys, "cases", *argv)["cases"][0]
    assert len(res) == 4 and [r.case for r in res] == [1, 2, 3, 4]


@pytest.mark.parametrize("control, switch_on", [("none", 0.0), ("case2", 0.5)])
def test_scenario_to_dict_is_simulate_json(capsys, m5, control, switch_on):
    case = case_of_control(m5, control)
    sc = run_scenario(m5, "sine", RunSettings(duration=1.05, fs=15000.0, window=(1.0, 1.05),
                                              switch_on=switch_on),
                      target=case and case.target, control_name=control)
    doc = cli_json(capsys, "simulate", "--control", control, "--duration", "1.05",
                   "--window", "1.0:1.05", "--switch-on", str(switch_on))
    assert as_json(sc.to_dict()) == doc
    assert ("settling_time_s" in doc) == (control != "none")


@pytest.mark.parametrize("signal, algorithm, band", [("sine", "nlms", (350.0, 450.0)),
                                                     ("am", "multi-fxlms", (300.0, 500.0))])
def test_adaptive_to_dict_is_nlms_json(capsys, m5, signal, algorithm, band):
    run = RunSettings(duration=1.05, fs=15000.0, window=(1.0, 1.05))
    sig = build_signal(signal, run, force=10.0, freq_hz=400.0)
    r = run_adaptive(m5, sig, adaptive_algorithm(algorithm), run)
    doc = cli_json(capsys, "nlms", "--signal", signal, "--algorithm", algorithm, "--duration",
                   "1.05", "--window", "1.0:1.05", "--band", f"{band[0]:g}:{band[1]:g}")
    assert as_json(r.to_dict(band)) == doc
    assert "band_rms_before_um" not in doc["positions"]["P3"]  # a quadratic trend
    assert r.change_pct == pytest.approx(np.array([doc["positions"][n]["change_pct"]
                                                   for n in r.outputs]), rel=1e-12)


def test_ls_control_to_dict():
    model = am.Model("both-active")
    r = least_squares_control(model, 400.0, ("P1", "P4"), force_limit=2.0)
    doc = as_json(r.to_dict())
    assert doc["objective_m2"] == {"uncontrolled": r.objective_before,
                                   "controlled": r.objective_after,
                                   "unconstrained": r.objective_unconstrained}
    assert doc["forces"] == r.force_rows() and doc["active_constraints"]
    assert [row["position"] for row in doc["table"]] == list(model.outputs)
    assert all(row["commanded_n"] <= 2.0 for row in doc["forces"])


def test_simulation_and_sweep_to_dict(m5):
    res = simulate(m5, {"W": signals.sine(10.0, 400.0)}, 0.01, 15000.0)
    doc = as_json(res.to_dict())
    assert doc["time_s"] == res.timepts.tolist() and len(doc["time_s"]) == 151
    assert doc["positions_m"]["P4"] == res["P4"].tolist()
    freqs = [200.0, 400.0, 700.0]
    sw = zeroing_sweep(m5, "P2", freqs)
    d = as_json(sw.to_dict())
    for i, f in enumerate(freqs):
        c = zeroing_force(m5, "P2", f)
        assert d["control_force"]["amplitude_n"][i] == c.amplitude_n
    at400 = run_cases(m5, 400.0, 10.0, cases=[3])[0].to_dict()
    assert d["rms_after_um"]["P4"][1] == at400["rms_after_um"]["P4"]
    assert d["rms_before_um"]["P4"][1] == at400["rms_before_um"]["P4"]


def test_zeroing_sweep_marks_uncontrollable_frequencies(m5):
    detached = m5.with_params(k_m2z=0, k_m2x=0, k_m2zx=0, c_m2z=0, c_m2x=0, c_m2zx=0,
                              k_m3z=0, k_m3x=0, k_m3zx=0, c_m3z=0, c_m3x=0, c_m3zx=0)
    sw = zeroing_sweep(detached, "P1", [100.0, 400.0])
    assert not sw.controllable.any() and np.isnan(sw.rms_after).all()
    assert as_json(sw.to_dict())["control_force"]["amplitude_n"] == [None, None]
    with pytest.raises(ActivemountError, match="target"):
        zeroing_sweep(m5, "P3", [400.0])  # quadratic: refused before any work
    with pytest.raises(ActivemountError, match="actuator"):
        zeroing_sweep(m5, "P1", [400.0], actuator="f_ac9")


# --- to_xarray / to_pandas -----------------------------------------------------------------------
def test_frequency_response_to_xarray(m5):
    freqs = [50.0, 123.4, 400.0]
    fr = m5.frequency_response(freq=freqs, force=10.0)
    ds = fr.to_xarray()
    assert ds["rms"].dims == ("freq_hz", "output")
    assert ds["freq_hz"].values.tolist() == freqs  # exactly as requested
    assert list(ds["output"].values) == list(fr.outputs)
    assert ds["freq_hz"].attrs["units"] == "Hz" and ds["omega"].attrs["units"] == "rad/s"
    assert all(ds[v].attrs["units"] == "m" for v in ("y1", "y0", "y2", "rms"))
    assert ds["y1"].sel(freq_hz=123.4, output="P2").item() == fr["P2"][1]
    assert np.array_equal(ds["rms"].values, fr.rms)
    assert ds["quadratic"].sel(output="P3").item()
    assert ds["input_amplitude"].sel(input="W").item() == 10.0
    assert ds.attrs["derivation_hash"] == m5.kernels.DERIVATION_HASH
    df = fr.to_pandas()
    assert df.index.names == ["freq_hz", "output"] and len(df) == 3 * len(fr.outputs)
    assert df.loc[(400.0, "P1"), "rms"] == fr.rms[2, 0]


def test_modal_to_xarray(m5):
    modal = m5.modes()
    ds = modal.to_xarray()
    assert ds["shape"].dims == ("mode", "dof") and list(ds["dof"].values) == list(m5.dofs)
    assert ds["mode"].values.tolist() == list(range(1, len(modal.modes) + 1))
    assert np.array_equal(ds["freq_hz"].values, modal.freq_hz)
    assert ds["freq_hz"].attrs["units"] == "Hz" and ds["poles"].attrs["units"] == "rad/s"


def test_simulation_and_scenario_to_xarray(m5):
    sc = run_scenario(m5, "sine", RunSettings(duration=0.06, fs=15000.0, window=(0.05, 0.06)),
                      target="P1", control_name="case1")
    ds = sc.before.to_xarray()
    assert ds["y"].dims == ("time", "output") and ds["u"].dims == ("time", "input")
    assert ds["time"].attrs["units"] == "s" and ds["y"].attrs["units"] == "m"
    assert np.array_equal(ds["y"].sel(output="P4").values, sc.before["P4"])
    df = sc.before.to_pandas()
    assert df.index.name == "time_s" and list(df.columns) == list(sc.outputs)
    assert np.array_equal(df["P1"].values, sc.before["P1"])
    ds = sc.to_xarray()
    assert ds["y_after"].dims == ("time", "output")
    assert np.array_equal(ds["rms_after"].values, sc.rms_after)
    assert ds["u"].sel(input="f_ac1").values.any()  # the controlled run's inputs
    assert ds.attrs["control_actuator"] == "f_ac1"


def test_cases_sweep_ls_adaptive_to_xarray(m5):
    cases = run_cases(m5, 400.0, 10.0)
    ds = cases.to_xarray()
    assert ds["rms_after"].dims == ("case", "output") and ds["case"].values.tolist() == [1, 2,
                                                                                          3, 4]
    assert ds["target"].sel(case=4).item() == "P5_vert"
    assert ds["force"].sel(case=2).item() == cases[1].control.force
    sw = zeroing_sweep(m5, "P1", [300.0, 400.0]).to_xarray()
    assert sw["rms_after"].dims == ("freq_hz", "output") and sw["force"].attrs["units"] == "N"
    ls = least_squares_control(am.Model("both-active"), 400.0, ("P1", "P4")).to_xarray()
    assert ls["force"].dims == ("actuator",) and list(ls["actuator"].values) == ["f_ac1",
                                                                                   "f_ac2"]
    assert ls["weight"].sel(output="P2").item() == 0.0
    r = run_adaptive(m5, signals.sine(10.0, 400.0), adaptive_algorithm("nlms"),
                     RunSettings(duration=0.2, fs=15000.0, window=(0.15, 0.2)))
    ad = r.to_xarray()
    assert ad["y_after"].dims == ("time", "output") and ad["error"].dims == ("time", "sensor")
    assert ad["weights"].dims == ("actuator", "component", "tap")
    assert ad["component"].values.tolist() == [400.0]


def test_to_pandas_without_pandas_is_one_line(m5, monkeypatch):
    fr = m5.frequency_response(freq=[400.0])
    monkeypatch.setitem(sys.modules, "pandas", None)  # import pandas -> ImportError
    with pytest.raises(ActivemountError, match="to_pandas: needs pandas"):
        fr.to_pandas()


# --- plots: ax= in, artists out -----------------------------------------------------------------
@pytest.fixture(scope="module")
def results(m5):
    ba = am.Model("both-active")
    xr = pytest.importorskip("xarray")
    return {
        "fr": m5.frequency_response(freq=np.geomspace(50.0, 800.0, 30), force=10.0),
        "fr2": ba.frequency_response(freq=np.geomspace(50.0, 800.0, 30), force=10.0),
        "modal": m5.modes(),
        "scenario": run_scenario(m5, "sine",
                                 RunSettings(duration=0.06, fs=15000.0, window=(0.05, 0.06)),
                                 target="P1", control_name="case1"),
        "adaptive": run_adaptive(m5, signals.sine(10.0, 400.0), adaptive_algorithm("nlms"),
                                 RunSettings(duration=0.3, fs=15000.0, window=(0.25, 0.3))),
        "cases": run_cases(m5, 400.0, 10.0),
        "sweep": zeroing_sweep(m5, "P1", np.geomspace(100.0, 800.0, 8)),
        "ls": least_squares_control(ba, 400.0, ("P1", "P4")),
        "failure": failure_analysis(400.0, 10.0),
        "failures": [failure_analysis(f, 10.0) for f in (200.0, 400.0, 600.0)],
        "authority": authority_sweep([0.0, 0.5, 1.0], force_limit=3.0),
        "map": xr.DataArray(np.arange(1.0, 13.0).reshape(3, 4), dims=("k", "freq"),
                            coords={"k": [1.0, 2.0, 3.0], "freq": [100.0, 200.0, 300.0, 400.0]},
                            name="force"),
    }


NPOS5 = 6  # positions of paper-5dof
PLOTS = {  # name -> (call(results, ax), number of Axes)
    "frequency_response_plot": (lambda r, ax: plots.frequency_response_plot(r["fr"], ax=ax), 2),
    "frequency_response_plot several": (lambda r, ax: plots.frequency_response_plot(
        {"a": r["fr"], "b": r["fr2"]}, positions=["P1", "P4"], ax=ax), 4),
    "FrequencyResponse.plot": (lambda r, ax: r["fr"].plot(ax=ax), 2),
    "transmissibility_plot": (lambda r, ax: plots.transmissibility_plot(
        r["fr"], ax=ax, pairs=[("P1", "P4"), ("P2", "P5_vert")]), 2),
    "FrequencyResponse.plot transmissibility": (lambda r, ax: r["fr"].plot(
        kind="transmissibility", ax=ax), 2),
    "mode_shapes_plot": (lambda r, ax: plots.mode_shapes_plot(r["modal"], ax=ax), 1),
    "ModalResult.plot": (lambda r, ax: r["modal"].plot(ax=ax), 1),
    "time_plot": (lambda r, ax: plots.time_plot(r["scenario"].before, ax=ax,
                                                positions=["P1", "P4"]), 2),
    "SimulationResult.plot": (lambda r, ax: r["scenario"].after.plot(ax=ax), NPOS5),
    "ScenarioResult.plot": (lambda r, ax: r["scenario"].plot(ax=ax), NPOS5),
    "rms_bars_plot": (lambda r, ax: plots.rms_bars_plot(r["scenario"], ax=ax), 1),
    "CaseResult.plot": (lambda r, ax: r["cases"][0].plot(ax=ax), 1),
    "LSControlResult.plot": (lambda r, ax: r["ls"].plot(ax=ax), 1),
    "CaseResults.plot": (lambda r, ax: r["cases"].plot(ax=ax), 4),
    "change_bars_plot": (lambda r, ax: plots.change_bars_plot(
        {"Case 1": {"ours": r["cases"][0], "reference": [-100, 1, 2, 3, 4, 5]}}, ax=ax), 1),
    "error_convergence_plot": (lambda r, ax: plots.error_convergence_plot(r["adaptive"],
                                                                          ax=ax), 2),
    "AdaptiveResult.plot": (lambda r, ax: r["adaptive"].plot(ax=ax), 2),
    "spectra": (lambda r, ax: r["adaptive"].plot(kind="spectra", ax=ax, seconds=0.1), 6),  # P3, P5_horiz too
    "control_force_sweep_plot": (lambda r, ax: plots.control_force_sweep_plot(r["sweep"],
                                                                              ax=ax), 2),
    "ZeroingSweep.plot response": (lambda r, ax: r["sweep"].plot(kind="response", ax=ax,
                                                                 positions=["P1", "P2", "P4"]),
                                   3),
    "failure_bars_plot": (lambda r, ax: study_plots.failure_bars_plot(r["failure"], ax=ax), 1),
    "failure_frequency_plot": (lambda r, ax: study_plots.failure_frequency_plot(r["failures"],
                                                                               ax=ax), 2),
    "authority_curve_plot": (lambda r, ax: study_plots.authority_curve_plot(r["authority"],
                                                                           ax=ax), 1),
    "sweep_map_plot": (lambda r, ax: plots.sweep_map_plot(r["map"], ax=ax, x="freq", y="k",
                                                          contour=6.0), 1),
    "topology_sketch_plot": (lambda r, ax: plots.topology_sketch_plot(am.Model("paper-5dof"),
                                                                      ax=ax), 1),
    "sweep_plot": (lambda r, ax: plots.sweep_plot(r["map"].to_dataset(), ax=ax), 1),
}


def _on(artist):
    """The Axes an artist is drawn on (a bar container: its bars')."""
    return artist.axes if hasattr(artist, "axes") else artist.patches[0].axes


@pytest.mark.parametrize("name", list(PLOTS))
def test_plot_draws_on_the_given_axes(results, name):
    plt = pytest.importorskip("matplotlib.pyplot")
    call, n = PLOTS[name]
    fig, axes = plt.subplots(n, 1, squeeze=False)
    try:
        given = axes[0, 0] if n == 1 else axes[:, 0]
        figures = plt.get_fignums()
        res = call(results, given)
        assert plt.get_fignums() == figures, "drew on a new figure"
        assert res.figure is fig
        assert [id(a) for a in res.axes.flat] == [id(a) for a in axes.flat]
        for ax, drawn in zip(res.axes.flat, res.lines.flat, strict=True):
            assert drawn, "an Axes got no artist"
            assert all(_on(a) is ax for a in drawn)
        assert res.artists and res.legend is not None
    finally:
        plt.close(fig)


def test_plot_without_ax_creates_a_figure_and_save_closes_it(results, tmp_path):
    plt = pytest.importorskip("matplotlib.pyplot")
    before = plt.get_fignums()
    res = results["fr"].plot(title="FRF")
    try:
        assert plt.get_fignums() == before + [res.figure.number]
        assert res.axes.shape == (2, 1) and res.figure._suptitle.get_text() == "FRF"
    finally:
        plt.close(res.figure)
    out = tmp_path / "sub" / "cases.png"
    res = results["cases"].plot(save=out)
    assert out.stat().st_size > 0 and plt.get_fignums() == before
    assert res.savefig(tmp_path / "again.svg").read_text().startswith("<?xml")


def test_plot_with_caller_axes_keeps_them_open_and_untitled(results, tmp_path):
    plt = pytest.importorskip("matplotlib.pyplot")
    fig, ax = plt.subplots()
    try:
        ax.plot([0, 1], [0, 1])  # the caller's own line is not reported as drawn
        res = results["ls"].plot(ax=ax, save=tmp_path / "ls.png")
        assert plt.fignum_exists(fig.number) and (tmp_path / "ls.png").exists()
        assert all(not hasattr(a, "get_xydata") for a in res.lines[0, 0])  # only bars
        assert fig._suptitle is None
    finally:
        plt.close(fig)


def test_plot_refuses_the_wrong_number_of_axes(results):
    plt = pytest.importorskip("matplotlib.pyplot")
    fig, ax = plt.subplots()
    try:
        with pytest.raises(ActivemountError, match=r"ax: this plot draws on 2 matplotlib Axes"):
            results["fr"].plot(ax=ax)
        with pytest.raises(ActivemountError, match="kind"):
            results["adaptive"].plot(ax=ax, kind="bode")
    finally:
        plt.close(fig)


# --- lazy imports -------------------------------------------------------------------------------
def test_import_and_response_do_not_load_matplotlib_or_xarray():
    code = (
        "import sys\n"
        "import activemount as am\n"
        "m = am.Model('paper-5dof')\n"
        "fr = m.frequency_response(freq=[400.0], force=10.0)\n"
        "fr.to_dict(); m.to_dict()\n"
        "from activemount.cli import main\n"
        "assert main(['response', '--json']) == 0\n"
        "assert main(['cases', '--json']) == 0\n"
        "bad = sorted(k for k in sys.modules if k.split('.')[0] in "
        "('matplotlib', 'xarray', 'pandas'))\n"
        "print('LOADED', bad)\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "LOADED []" in proc.stdout, proc.stdout.splitlines()[-1]


def test_json_float_helper():
    from activemount.views import json_float

    assert json_float(math.inf) is None and json_float(float("nan")) is None
    assert json_float(np.float64(2.5)) == 2.5 and type(json_float(np.float64(2.5))) is float
