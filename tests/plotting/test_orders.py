"""plotting.orders: its options are checked; it draws any result shaped as a run-up."""

from types import SimpleNamespace

import numpy as np
import pytest

from activemount.errors import ActivemountError
from activemount.plotting.orders import CampbellOptions, campbell_plot

plt = pytest.importorskip("matplotlib.pyplot")


@pytest.mark.parametrize("kw, message", [({"nperseg": 1}, "^nperseg: must be an integer >= 2"),
                                         ({"fmax": 0.0}, "^fmax: "),
                                         ({"span_db": -1.0}, "^span_db: "),
                                         ({"vmax": float("nan")}, "^vmax: ")])
def test_campbell_options_are_checked(kw, message):
    with pytest.raises(ActivemountError, match=message):
        CampbellOptions(**kw)


def _runup():
    """A duck-typed run-up: what campbell_plot reads of it."""
    t = np.linspace(0.0, 2.0, 9)
    f = np.linspace(0.0, 400.0, 5)
    rpm = np.linspace(1200.0, 3000.0, t.size)

    def campbell(position, which, nperseg):
        assert (position, which, nperseg) == ("S", "after", 64)
        return {"t": t, "f": f, "rpm": rpm, "db": np.arange(f.size * t.size, dtype=float)
                .reshape(f.size, t.size)}

    return SimpleNamespace(sensors=("S",), orders=(2.0,), fs=1000.0, topology="duck",
                           excitation=SimpleNamespace(max_freq_hz=100.0), campbell=campbell)


def test_campbell_plot_draws_the_runs_stft_with_the_options():
    res = campbell_plot(_runup(), which="after",
                        options=CampbellOptions(nperseg=64, vmax=10.0, span_db=5.0,
                                                colorbar=False))
    try:
        mesh = res.info["mesh"]
        assert mesh.get_clim() == (5.0, 10.0)
        (line,) = res.info["order_lines"]
        np.testing.assert_allclose(line.get_ydata(), 2.0 * np.linspace(1200.0, 3000.0, 9) / 60)
        ax = res.axes[0, 0]
        assert ax.get_ylim() == (0.0, 150.0)  # 1.5 x the highest order frequency
        assert ax.get_xlabel() == "engine speed [rpm]" and len(res.figure.axes) == 1
        assert ax.get_title() == "duck: S after control, dB re 1 µm"
    finally:
        plt.close(res.figure)
