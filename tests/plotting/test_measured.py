"""plotting.measured: a fit's Bode curves and a mount's k*, drawn from duck-typed results on
the caller's Axes (one or a pair) or a new figure."""

from types import SimpleNamespace

import numpy as np
import pytest

from activemount.errors import ActivemountError
from activemount.plotting.measured import dynamic_stiffness_plot, fit_plot

plt = pytest.importorskip("matplotlib.pyplot")

F = np.geomspace(10.0, 1000.0, 25)


def _fit():
    """What fit_plot reads of a FitResult: two channels measured, their fitted curves."""
    rng = np.random.default_rng(4)
    H = (rng.normal(size=(F.size, 2)) + 1j * rng.normal(size=(F.size, 2))) * 1e-6
    meas = SimpleNamespace(freq_hz=F, frf=H, channels=[("P1", "W"), ("P4", "f_ac1")])
    return SimpleNamespace(measurements=[meas], fitted=lambda: [0.9 * H], topology="duck",
                           names=("k_1", "c_1"), residual_rms_rel=0.031)


def _mount():
    """What dynamic_stiffness_plot reads of a MountIdentification."""
    k = 2e5 + 1j * 2 * np.pi * F * 20.0  # Kelvin-Voigt: k' = k, k'' = c w
    band = (F >= 30.0) & (F <= 400.0)
    return SimpleNamespace(freq_hz=F, in_band=band, dynamic_stiffness=k,
                           coherence=np.linspace(0.8, 1.0, F.size), direct={"k": 2e5},
                           half_power={"k": 1.98e5}, source="rig.csv")


def test_fit_plot_draws_measured_points_and_fitted_lines_of_every_channel():
    r = _fit()
    fig, axes = plt.subplots(2, 1)
    try:
        res = fit_plot(r, ax=axes)
        mag, ph = res.axes[:, 0]
        assert res.figure is fig and mag is axes[0] and ph is axes[1]
        H = r.measurements[0].frf
        lines = {ln.get_label(): ln for ln in mag.lines}
        for j, lab in enumerate(("P1/W", "P4/f_ac1")):
            np.testing.assert_array_equal(lines[f"measured {lab}"].get_ydata(), np.abs(H[:, j]))
            np.testing.assert_allclose(lines[f"fitted {lab}"].get_ydata(), 0.9 * np.abs(H[:, j]))
            assert lines[f"fitted {lab}"].get_color() == lines[f"measured {lab}"].get_color()
        np.testing.assert_allclose(ph.lines[0].get_ydata(), np.degrees(np.angle(H[:, 0])))
        assert len(ph.lines) == 4 and ph.get_ylim() == (-185.0, 185.0)
        assert mag.get_xscale() == mag.get_yscale() == "log"
        assert mag.get_title() == "duck: fit of k_1, c_1 (residual 3.1 %)"
        assert len(res.artists) == 8 and res.legend is not None
    finally:
        plt.close(fig)


def test_fit_plot_on_one_axes_is_the_magnitude_only_and_a_new_figure_has_two():
    fig, ax = plt.subplots()
    try:
        res = fit_plot(_fit(), ax=ax, title="mine")
        assert res.axes.shape == (1, 1) and len(ax.lines) == 4 and ax.get_title() == "mine"
        assert ax.get_xlabel() == "frequency [Hz]"
    finally:
        plt.close(fig)
    res = fit_plot(_fit())
    try:
        assert res.axes.shape == (2, 1) and res.figure is not fig
    finally:
        plt.close(res.figure)
    with pytest.raises(ActivemountError, match=r"^ax: this plot draws on 2 matplotlib Axes"):
        fit_plot(_fit(), ax=[object(), object()])


def test_dynamic_stiffness_plot_shows_the_band_and_the_loss_factor():
    r = _mount()
    fig, axes = plt.subplots(2, 1)
    try:
        res = dynamic_stiffness_plot(r, ax=axes)
        top, bottom = res.axes[:, 0]
        f = F[r.in_band]
        storage, loss = top.lines[:2]
        np.testing.assert_array_equal(storage.get_xdata(), f)
        np.testing.assert_allclose(storage.get_ydata(), 2e5)
        np.testing.assert_allclose(loss.get_ydata(), 2 * np.pi * f * 20.0)
        assert [ln.get_label() for ln in top.lines[2:]] == ["direct k", "half-power k"]
        assert top.lines[3].get_ydata()[0] == 1.98e5
        eta = bottom.lines[0]
        np.testing.assert_allclose(eta.get_ydata(), 2 * np.pi * f * 20.0 / 2e5)  # k''/k'
        np.testing.assert_array_equal(bottom.lines[1].get_ydata(), r.coherence[r.in_band])
        assert top.get_title() == "rig.csv: dynamic stiffness k* = k' + i k''"
    finally:
        plt.close(fig)


def test_dynamic_stiffness_plot_without_half_power_on_one_axes():
    r = _mount()
    r.half_power = None
    fig, ax = plt.subplots()
    try:
        res = dynamic_stiffness_plot(r, ax=ax)
        assert [ln.get_label() for ln in ax.lines] == ["k' (storage)", "k'' (loss)", "direct k"]
        assert res.axes.shape == (1, 1) and ax.get_xlabel() == "frequency [Hz]"
    finally:
        plt.close(fig)
