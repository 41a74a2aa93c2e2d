"""activemount.studies.hong2024.plots: the failure study's figures draw the reports' numbers
(ax= in, a PlotResult out)."""

import numpy as np
import pytest

from activemount.errors import ActivemountError
from activemount.studies.hong2024.failure import authority_sweep, failure_analysis
from activemount.studies.hong2024.plots import (
    authority_curve_plot,
    failure_bars_plot,
    failure_frequency_plot,
)

plt = pytest.importorskip("matplotlib.pyplot")


@pytest.fixture(scope="module")
def reports():
    return [failure_analysis(f, 10.0) for f in (200.0, 400.0, 600.0)]


def test_bars_are_the_tables_rms_per_position(reports):
    report = reports[1]
    fig, ax = plt.subplots()
    try:
        res = failure_bars_plot(report, ax=ax)
        rows = report.to_table()
        groups = ax.containers
        assert [c.get_label() for c in groups] == ["uncontrolled", "healthy (both actuators)",
                                                   "damaged (vertical off)"]
        for c, key in zip(groups, ("rms_uncontrolled_um", "rms_healthy_um", "rms_damaged_um"),
                          strict=True):
            np.testing.assert_allclose([b.get_height() for b in c],
                                       [max(r[key], 1e-12) for r in rows], rtol=1e-15)
        assert [t.get_text() for t in ax.get_xticklabels()] == [r["position"] for r in rows]
        assert ax.get_yscale() == "log" and res.figure is fig
        assert ax.get_title() == "least-squares control at 400 Hz"
    finally:
        plt.close(fig)


def test_frequency_plot_draws_each_actuators_force_and_the_objective_ratios(reports):
    res = failure_frequency_plot(reports)
    try:
        forces, ratios = res.axes[:, 0]
        freqs = [r.freq_hz for r in reports]
        lines = {ln.get_label(): ln for ln in forces.lines}
        assert set(lines) == {"healthy: f_ac1", "healthy: f_ac2", "damaged: f_ac1 alone"}
        np.testing.assert_array_equal(lines["healthy: f_ac2"].get_xdata(), freqs)
        np.testing.assert_allclose(lines["damaged: f_ac1 alone"].get_ydata(),
                                   [abs(r.damaged.forces["f_ac1"]) for r in reports])
        healthy, damaged = ratios.lines
        np.testing.assert_allclose(healthy.get_ydata(),
                                   [r.healthy.objective_ratio for r in reports])
        # both actuators do at least as well as the horizontal one alone (same objective)
        assert np.all(healthy.get_ydata() <= damaged.get_ydata())
    finally:
        plt.close(res.figure)
    with pytest.raises(ActivemountError, match="^reports: give one FailureReport"):
        failure_frequency_plot([])


def test_authority_curve_is_the_sweeps_objective_ratio():
    sweep = authority_sweep([0.0, 0.5, 1.0], force_limit=3.0)
    fig, ax = plt.subplots()
    try:
        authority_curve_plot(sweep, ax=ax)
        curve, healthy = ax.lines
        rows = sweep.to_table()
        np.testing.assert_array_equal(curve.get_xdata(), [r["authority"] for r in rows])
        np.testing.assert_array_equal(curve.get_ydata(), [r["objective_over_healthy"]
                                                          for r in rows])
        assert curve.get_ydata()[-1] == 1.0 and healthy.get_ydata()[0] == 1.0  # full authority
        assert ax.get_title() == "force-limited control at 400 Hz"
    finally:
        plt.close(fig)
