"""plotting.modes: the mode shapes of a duck-typed modal result, one line per mode."""

from types import SimpleNamespace

import numpy as np
import pytest

import activemount as am
from activemount.plotting.modes import mode_shapes_plot

plt = pytest.importorskip("matplotlib.pyplot")


def _modal():
    mode = SimpleNamespace
    return SimpleNamespace(dofs=("z", "pitch", "x"), modes=[
        mode(shape=np.array([1.0, 0.2, -0.1]), freq_hz=0.0004, zero_stiffness=True),
        mode(shape=np.array([-0.3, 1.0, 0.5]), freq_hz=54.321, zero_stiffness=False)])


def test_one_line_per_mode_over_the_dofs_on_the_callers_axes():
    fig, ax = plt.subplots()
    try:
        res = mode_shapes_plot(_modal(), ax=ax)
        assert res.figure is fig and res.axes[0, 0] is ax
        shapes = [ln for ln in ax.lines if ln.get_label().startswith("mode")]
        assert [ln.get_label() for ln in shapes] == ["mode 1: 0.0004 Hz (zero stiffness)",
                                                     "mode 2: 54.32 Hz"]
        for ln, m in zip(shapes, _modal().modes, strict=True):
            np.testing.assert_array_equal(ln.get_xdata(), [0, 1, 2])
            np.testing.assert_array_equal(ln.get_ydata(), m.shape)
        assert shapes[0].get_linestyle() != shapes[1].get_linestyle()
        assert [t.get_text() for t in ax.get_xticklabels()] == ["z", "pitch", "x"]
        assert ax.get_title() == "undamped mode shapes" and res.legend is not None
    finally:
        plt.close(fig)


def test_a_models_modes_normalised_to_a_largest_entry_of_one(tmp_path):
    """On the paper's 6-DOF model: one line per DOF's mode, each peaking at +1, the one
    zero-stiffness mode named; saved and closed when the figure is the plot's own."""
    modal = am.Model("paper").modes()
    before = plt.get_fignums()
    res = mode_shapes_plot(modal, title="paper", save=tmp_path / "modes.png")
    assert (tmp_path / "modes.png").stat().st_size > 0 and plt.get_fignums() == before
    ax = res.axes[0, 0]
    shapes = [ln for ln in ax.lines if ln.get_label().startswith("mode")]
    assert len(shapes) == len(modal.dofs) == 6 and ax.get_title() == "paper"
    for ln in shapes:
        assert np.max(ln.get_ydata()) == pytest.approx(1.0, abs=1e-12)
    assert sum("(zero stiffness)" in ln.get_label() for ln in shapes) == 1
