"""plotting.sweep: sweep datasets on the caller's Axes, one colour map, zeroing sweeps."""

import numpy as np
import pytest
from conftest import _synthetic_sweep

from activemount.errors import ActivemountError
from activemount.plotting.sweep import ColorScale, is_log_grid, label_of, sweep_map_plot, sweep_plot
from activemount.sweep import ComputeOptions, OrderSweep, SweepSpec, sweep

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


def test_sweep_map_labels_from_attributes_and_log_grid_of_ratio_20():
    import xarray as xr

    k = np.geomspace(1e5, 2e6, 6)  # range ratio exactly 20
    f = np.linspace(100, 1000, 5)  # linear, ratio 10
    da = xr.DataArray(np.outer(k, f) * 1e-12, dims=("k_m2z", "freq"),
                      coords={"k_m2z": ("k_m2z", k, {"units": "N/m",
                                                     "long_name": "parameter k_m2z"}),
                              "freq": ("freq", f, {"units": "Hz",
                                                   "long_name": "excitation frequency"})},
                      name="rms_m", attrs={"units": "m",
                                           "long_name": "steady-state RMS of the position"})
    res = sweep_map_plot(da, x="freq", y="k_m2z")
    ax = res.axes[0, 0]
    assert ax.get_yscale() == "log" and ax.get_xscale() == "linear"
    assert ax.get_xlabel() == "excitation frequency [Hz]"
    cbar = res.figure.axes[-1]
    assert cbar.get_ylabel() == "steady-state RMS of the position [m]"  # not "rms_m"


def test_is_log_grid_including_ratio_20():
    assert is_log_grid(np.geomspace(100.0, 2000.0, 5))  # exactly 20 end to end
    assert is_log_grid(np.geomspace(1e5, 2e6, 50))
    assert is_log_grid([1.0, 2.0, 4.0])
    assert not is_log_grid(np.linspace(100.0, 2000.0, 5))
    assert not is_log_grid([100.0, 2000.0])  # two points: no ratio to compare
    assert not is_log_grid([-1.0, -2.0, -4.0]) and not is_log_grid([5.0, 5.0, 5.0])


def test_sweep_plot_maps_lines_labels_and_log_axes():
    ds = _synthetic_sweep()
    sp = sweep_plot(ds)
    info, axes = sp.info, list(sp.axes.flat)
    assert info["kind"] == "map" and (info["x"], info["y"]) == ("freq", "k_m2z")
    assert info["log_x"] and info["log_y"]
    assert len(axes) == 2 and [a.get_title() for a in axes] == ["position P1", "position P4"]
    for a in axes:
        assert a.get_xscale() == "log" and a.get_yscale() == "log"
    cbar_labels = [a.get_ylabel() for a in sp.figure.axes if a not in axes]
    assert cbar_labels == ["steady-state RMS [m]"] * 2  # never the bare "rms_m"
    assert axes[0].get_xlabel() == "frequency [Hz]"
    assert axes[0].get_ylabel() == "k_m2z [N/m]"
    lines = sweep_plot(ds, select={"freq": "400"})
    assert lines.info["kind"] == "lines" and lines.info["x"] == "k_m2z" and lines.info["log_x"]
    assert lines.info["selected"] == {"freq": pytest.approx(ds.freq.values[2])}  # nearest
    assert len(lines.axes[0, 0].get_lines()) == 2
    ph = sweep_plot(ds, var="force_phase_deg", select={"k_m2z": 1e5})
    assert ph.info["kind"] == "lines" and not ph.info["log_y"]
    assert ph.axes[0, 0].get_ylabel() == "control force phase [deg]"
    lin = ds.assign_coords(freq=("freq", np.linspace(100.0, 2000.0, 6), {"units": "Hz"}))
    assert not sweep_plot(lin, select={"position": "P1"}).info["log_x"]
    dbp = sweep_plot(ds, select={"position": "P1"}, db=True)
    assert dbp.figure.axes[-1].get_ylabel() == "steady-state RMS [dB re 1 m]"
    assert label_of(xr.DataArray([1.0], attrs={"units": "N"}), "peak_force_n") == "peak force [N]"
    with pytest.raises(ActivemountError, match="^select: 'pos' is not a dimension"):
        sweep_plot(ds, select={"pos": "P1"})
    with pytest.raises(ActivemountError, match="^select: position='P9' unknown"):
        sweep_plot(ds, select={"position": "P9"})
    with pytest.raises(ActivemountError, match="^var: 'rms' is not a variable"):
        sweep_plot(ds, var="rms")
    with pytest.raises(ActivemountError, match="^x: 'frq' is not a swept dimension"):
        sweep_plot(ds, x="frq")
    flipped = sweep_plot(ds, x="k_m2z", select={"position": "P4"})
    assert (flipped.info["x"], flipped.info["y"]) == ("k_m2z", "freq")


RPM = "1200:6000:13"
QUIET = ComputeOptions(progress=False)


def test_plot_of_an_order_sweep_defaults_to_each_orders_amplitude(m5):
    """With no ``var`` an order sweep (re/im stored) is drawn as each order's amplitude over
    rpm, one line per order and position, not as its imaginary part."""
    from activemount.plotting.sweep import sweep_plot

    ds = sweep(m5, SweepSpec({"rpm": RPM}, positions=["P1", "P4"],
                             orders=OrderSweep((2, 4), 10.0)), compute=QUIET)
    assert "response_amp_m" not in ds.data_vars
    sp = sweep_plot(ds)
    assert (sp.info["variable"], sp.info["kind"], sp.info["x"]) == ("response_amp_m", "lines",
                                                                    "rpm")
    lines = [ln for a in sp.axes.flat for ln in a.get_lines()]
    assert len(lines) == 4  # 2 orders x 2 positions
    amp = np.hypot(ds["response_re_m"], ds["response_im_m"])
    drawn = sorted(np.asarray(ln.get_ydata(), dtype=float)[0] for ln in lines)
    assert drawn == pytest.approx(sorted(amp.isel(rpm=0).values.ravel()), rel=1e-12)
