"""plotting.time: traces, bars, convergence and spectra of duck-typed results."""

import math
from types import SimpleNamespace

import numpy as np
import pytest

import activemount as am
from activemount.adaptive import NLMS, run_adaptive
from activemount.errors import ActivemountError
from activemount.plotting.time import change_bars_plot, rms_bars_plot, time_plot
from activemount.timedomain import signals
from activemount.timedomain.settings import RunSettings
from activemount.timedomain.simulate import simulate
from activemount.topologies import output_labels

plt = pytest.importorskip("matplotlib.pyplot")


@pytest.fixture(scope="module")
def sim():
    return simulate(am.Model("paper-5dof"), {"W": signals.sine(10.0, 400.0)}, 0.02, 15000.0)


def test_time_plot_titles_are_the_labels_given(sim):
    plain = time_plot(sim, positions=["P1", "P4"])
    own = sim.plot(positions=["P1", "P4"])
    try:
        assert [a.get_title(loc="left") for a in plain.axes[:, 0]] == ["P1", "P4"]
        labels = output_labels(sim.topology)
        assert [a.get_title(loc="left") for a in own.axes[:, 0]] == [labels["P1"], labels["P4"]]
        line = plain.axes[0, 0].lines[0]
        np.testing.assert_allclose(line.get_ydata(), sim["P1"] * 1e6)
    finally:
        plt.close(plain.figure)
        plt.close(own.figure)


def test_bars_of_any_result_with_outputs_and_rms():
    fake = SimpleNamespace(outputs=("a", "b"), rms_before=[2e-6, 1e-6], rms_after=[1e-6, 0.0],
                           change_pct=[-50.0, -100.0])
    res = rms_bars_plot(fake, title="duck")
    ch = change_bars_plot({"panel": {"ours": fake, "reference": [-40.0, np.nan]}})
    try:
        before, after = res.lines[0, 0]  # two bar containers, nothing else
        assert [b.get_height() for b in before] == pytest.approx([2.0, 1.0])
        assert [b.get_height() for b in after] == pytest.approx([1.0, 1e-12])  # log axis floor
        ours, ref = ch.axes[0, 0].containers
        assert [b.get_height() for b in ours] == pytest.approx([-50.0, -100.0])
        assert [b.get_height() for b in ref] == pytest.approx([-40.0, 0.0])  # NaN: no bar
    finally:
        plt.close(res.figure)
        plt.close(ch.figure)
    with pytest.raises(ActivemountError, match="^positions: give the position names"):
        change_bars_plot({"panel": {"reference": [1.0]}})


def test_diverged_plot_marks_the_divergence():
    m = am.Model()
    r = run_adaptive(m, signals.sine(10.0, 400.0), NLMS(),
                     RunSettings(error_sensor="P4", duration=3.0, window=(2.9, 3.0)))
    assert r.diverged_at is not None
    res = r.plot()
    marks = [ln for ln in res.artists if getattr(ln, "get_label", lambda: "")().startswith(
        "diverged at")]
    assert len(marks) == 2 and marks[0].get_xdata()[0] == pytest.approx(r.diverged_at)
    assert "cause: secondary path phase" in res.figure._suptitle.get_text()


# --- spectra in dB -----------------------------------------------------------------------------
def test_spectra_in_db_with_window_scaling_markers_and_2f():
    r = run_adaptive(am.Model(), signals.sine(10.0, 400.0), NLMS(),
                     RunSettings(duration=2.05, window=(2.0, 2.05)))
    res = r.plot(kind="spectra")
    assert res.axes.shape == (6, 1)
    texts = " ".join(t.get_text() for t in res.figure.texts)
    assert "Hann window over the last 1 s" in texts and "2|X|/sum(w)" in texts
    for ax, name in zip(res.axes[:, 0], r.outputs, strict=True):
        assert ax.get_ylabel() == "[dB re 1 µm]"
        marks = sorted(ln.get_xdata()[0] for ln in ax.lines if ln.get_linestyle() == ":")
        assert marks == ([400.0, 800.0] if name in ("P3", "P5_horiz") else [400.0])
    # a bin falls on 400 Hz (1 s window): the before-control peak is the amplitude in dB
    before = next(ln for ln in res.axes[0, 0].lines if ln.get_label() == "without control")
    f, level = before.get_xdata(), before.get_ydata()
    amp_um = math.sqrt(2) * r.rms()[0][0] * 1e6  # the window is a whole number of periods
    assert level[np.argmin(abs(f - 400))] == pytest.approx(20 * math.log10(amp_um), abs=0.01)
    p5 = next(ln for ln in res.axes[5, 0].lines if ln.get_label() == "with control")
    f5, l5 = p5.get_xdata(), p5.get_ydata()
    assert f5.max() >= 800 and l5[np.argmin(abs(f5 - 800))] > l5[np.argmin(abs(f5 - 400))] + 50
