"""plotting.sweep: sweep datasets on the caller's Axes, one colour map, zeroing sweeps."""

import numpy as np
import pytest

from activemount.errors import ActivemountError
from activemount.plotting.sweep import ColorScale, sweep_map_plot, sweep_plot

plt = pytest.importorskip("matplotlib.pyplot")
xr = pytest.importorskip("xarray")


def _dataset(npos=2):
    k = np.geomspace(1e5, 1e6, 3)
    f = np.linspace(100.0, 500.0, 4)
    rms = np.arange(1.0, 1.0 + 12 * npos).reshape(3, 4, npos) * 1e-7
    return xr.Dataset({"rms_m": (("k_m2z", "freq", "position"), rms, {"units": "m"})},
                      coords={"k_m2z": ("k_m2z", k, {"units": "N/m"}),
                              "freq": ("freq", f, {"units": "Hz"}),
                              "position": [f"X{i}" for i in range(npos)]},
                      attrs={"title": "a sweep"})


def test_maps_on_the_callers_axes_one_per_panel():
    ds = _dataset(npos=4)
    fig, axes = plt.subplots(2, 2)
    try:
        res = sweep_plot(ds, ax=axes)
        assert res.figure is fig and res.info["kind"] == "map" and len(res.info["panels"]) == 4
        assert [a.get_title() for a in res.axes.flat] == [f"position X{i}" for i in range(4)]
        assert fig._suptitle is None  # a caller's figure: no title unless asked
        with pytest.raises(ActivemountError, match=r"^ax: this plot draws on 4 matplotlib"):
            sweep_plot(ds, ax=axes[0])
    finally:
        plt.close(fig)


def test_a_new_figure_is_titled_and_lines_over_one_swept_dimension():
    res = sweep_plot(_dataset(), select={"freq": 240})  # nearest: 233.3
    try:
        assert res.info == {"kind": "lines", "variable": "rms_m", "x": "k_m2z", "y": None,
                            "log_x": True, "log_y": False,
                            "panels": [{"position": "X0"}, {"position": "X1"}],
                            "selected": {"freq": pytest.approx(700.0 / 3)}}
        assert res.figure._suptitle.get_text().startswith("a sweep: steady-state RMS")
        assert len(res.axes[0, 0].get_lines()) == 2
    finally:
        plt.close(res.figure)


def test_sweep_map_defaults_frequency_across_and_takes_its_colour_scale():
    da = _dataset()["rms_m"].isel(position=0)
    res = sweep_map_plot(da, color=ColorScale(label="my label", log=False))
    try:
        ax = res.axes[0, 0]
        assert ax.get_xlabel() == "frequency [Hz]" and ax.get_ylabel() == "k_m2z [N/m]"
        assert ax.get_yscale() == "log" and ax.get_xscale() == "linear"  # geometric k grid
        mesh = res.lines[0, 0][0]
        assert mesh.norm.__class__.__name__ == "Normalize"
        assert res.figure.axes[-1].get_ylabel() == "my label"
    finally:
        plt.close(res.figure)
