"""plotting.time: traces, bars, convergence and spectra of duck-typed results."""

from types import SimpleNamespace

import numpy as np
import pytest

import activemount as am
from activemount.errors import ActivemountError
from activemount.plotting.time import change_bars_plot, rms_bars_plot, time_plot
from activemount.timedomain import signals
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
