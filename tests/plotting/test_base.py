"""plotting.base: the one PlotResult, the Axes Layout and the one atomic savefig; the package
imports no result module and no matplotlib until a plot is drawn."""

import ast
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import activemount as am
from activemount import plotting as plots
from activemount.adaptive import run_adaptive
from activemount.control.least_squares import least_squares_control
from activemount.control.zeroing import zeroing_sweep
from activemount.errors import ActivemountError
from activemount.plotting.base import Layout, PlotResult, savefig
from activemount.studies.hong2024 import plots as study_plots
from activemount.studies.hong2024.adaptive import adaptive_algorithm
from activemount.studies.hong2024.cases import run_cases
from activemount.studies.hong2024.failure import authority_sweep, failure_analysis
from activemount.timedomain import signals
from activemount.timedomain.scenarios import run_scenario
from activemount.timedomain.settings import RunSettings

plt = pytest.importorskip("matplotlib.pyplot")
PLOTTING = Path(__file__).resolve().parents[2] / "src" / "activemount" / "plotting"
#: what plotting may import of the project: foundations and itself
ALLOWED = {"activemount.errors", "activemount.validation", "activemount.units",
           "activemount.atomic", "activemount.rigid_body"}


def _project_imports(path: Path) -> set:
    out = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom) and node.level:
            base = "activemount.plotting" if node.level == 1 else "activemount"
            mod = f"{base}.{node.module}" if node.module else base
            out |= {mod} if node.module else {f"{base}.{a.name}" for a in node.names}
        elif isinstance(node, ast.ImportFrom | ast.Import):
            names = [node.module] if isinstance(node, ast.ImportFrom) else \
                [a.name for a in node.names]
            out |= {n for n in names if n and n.split(".")[0] in ("activemount", "derivation")}
    return out


@pytest.mark.parametrize("path", sorted(PLOTTING.glob("*.py")), ids=lambda p: p.name)
def test_plotting_knows_no_result_module(path):
    """It duck-types the results it draws: nothing from model, control, timedomain, adaptive,
    orders, sweep, measured, studies or topologies."""
    bad = {m for m in _project_imports(path)
           if not m.startswith("activemount.plotting") and m not in ALLOWED}
    assert not bad, f"{path.name} imports {sorted(bad)}"


def test_importing_plotting_loads_no_matplotlib():
    code = ("import sys, activemount.plotting; "
            "assert not [m for m in sys.modules if m.startswith('matplotlib')]")
    subprocess.run([sys.executable, "-c", code], check=True, timeout=300)


def _figure():
    lay = Layout(None, (1, 2), (4, 2), "two")
    lay.axes[0, 0].plot([0, 1], [0, 1])
    lay.axes[0, 1].bar([0, 1], [1, 2])
    return lay


@pytest.mark.parametrize("suffix, magic", [(".png", b"\x89PNG"), (".svg", b"<?xml"),
                                           (".pdf", b"%PDF")])
def test_savefig_writes_the_format_of_the_suffix_atomically(tmp_path, suffix, magic):
    res = _figure().finish()
    try:
        out = tmp_path / "sub" / f"f{suffix}"
        assert savefig(res.figure, out) == out and res.savefig(out) == out
        assert out.read_bytes().startswith(magic)
        assert sorted(p.name for p in out.parent.iterdir()) == [out.name]  # no temp file left
    finally:
        plt.close(res.figure)


def test_a_failed_save_leaves_the_target_as_it_was(tmp_path, monkeypatch):
    res = _figure().finish()
    out = tmp_path / "f.png"
    out.write_bytes(b"old")

    def broken(*_a, **_k):
        raise RuntimeError("disk full")

    monkeypatch.setattr(res.figure, "savefig", broken)
    try:
        with pytest.raises(RuntimeError):
            savefig(res.figure, out)
    finally:
        plt.close(res.figure)
    assert out.read_bytes() == b"old" and [p.name for p in tmp_path.iterdir()] == ["f.png"]


def test_finish_collects_what_was_drawn_and_save_closes_a_new_figure(tmp_path):
    before = plt.get_fignums()
    lay = _figure()
    res = lay.finish(tmp_path / "f.png", {"note": 1})
    assert isinstance(res, PlotResult) and res.info == {"note": 1}
    assert res.axes.shape == res.lines.shape == (1, 2)
    assert len(res.lines[0, 0]) == 1 and len(res.lines[0, 1]) == 1  # a line; a bar container
    assert res.artists == [*res.lines[0, 0], *res.lines[0, 1]]
    assert plt.get_fignums() == before and (tmp_path / "f.png").stat().st_size > 0


def test_the_callers_axes_are_checked_and_kept(tmp_path):
    fig, axes = plt.subplots(1, 3)
    try:
        axes[0].plot([0, 1])  # the caller's own line is not reported as drawn
        with pytest.raises(ActivemountError, match=r"^ax: this plot draws on 2 matplotlib Axes "
                                                   r"\(two\); got 3 object"):
            Layout(axes, (1, 2), (4, 2), "two")
        lay = Layout(axes, (1, 2), (4, 2), "three in a column", need=3)
        assert lay.axes.shape == (3, 1) and not lay.created
        lay.suptitle("", "default only on a new figure")
        res = lay.finish(tmp_path / "f.png")
        assert res.figure is fig and res.artists == [] and fig._suptitle is None
        assert plt.fignum_exists(fig.number)
        assert np.array_equal(res.axes.ravel(), axes)
    finally:
        plt.close(fig)


# --- plots: ax= in, artists out -----------------------------------------------------------------
@pytest.fixture(scope="module")
def results(m5):
    ba = am.Model("both-active")
    xr = pytest.importorskip("xarray")
    return {
        "fr": m5.frequency_response(freq=np.geomspace(50.0, 800.0, 30), force=10.0),
        "fr2": ba.frequency_response(freq=np.geomspace(50.0, 800.0, 30), force=10.0),
        "modal": m5.modes(),
        "scenario": run_scenario(m5, signals.sine(10.0, 400.0),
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
