"""design_plot: tables before/after, frequencies, and the Pareto panel, on a duck-typed
result."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from activemount.errors import ActivemountError
from activemount.plotting.base import pyplot
from activemount.plotting.design import design_plot


def _result(pareto=None):
    ke = np.eye(3)
    return SimpleNamespace(dofs=("a", "b", "c"), topology="t", pareto=pareto,
                           modes_before=(np.array([1.0, 2.0, 3.0]), ke * 0.8 + 0.2 / 3),
                           modes_after=(np.array([1.5, 2.5, 3.5]), ke))


def test_three_panels_and_the_tables_drawn():
    pr = design_plot(_result())
    assert pr.axes.size == 3
    im = pr.info["images"][1]
    np.testing.assert_array_equal(im.get_array(), np.eye(3))
    pyplot().close(pr.figure)


def test_pareto_panel_and_callers_axes():
    plt = pyplot()
    fig, axes = plt.subplots(1, 4)
    front = [{"objectives": {"f": 0.1, "g": 2.0}}, {"objectives": {"f": 0.2, "g": 1.0}}]
    pr = design_plot(_result(front), ax=axes)
    x, y = pr.lines[0, 3][0].get_data()
    np.testing.assert_array_equal(x, [0.1, 0.2])
    np.testing.assert_array_equal(y, [2.0, 1.0])
    with pytest.raises(ActivemountError, match="ax: this plot draws on 4"):
        design_plot(_result(front), ax=axes[:3])
    plt.close(fig)
