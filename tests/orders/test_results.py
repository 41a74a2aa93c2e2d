"""activemount.orders.results: RunupResult's plots, xarray and netCDF, the force per order; the
order modules import no matplotlib or xarray."""

import json

import numpy as np
import pytest

from activemount.errors import ActivemountError
from activemount.orders import OrderExcitation, OrderFxLMS, RpmProfile, run_runup


# --- result object: plots, xarray, netCDF ---------------------------------------------------
@pytest.fixture(scope="module")
def short_run():
    import activemount as am
    from activemount.orders import OrderFxLMS, run_runup

    exc = OrderExcitation(RpmProfile.linear(2000, 4000, 2.0), (2, 4), (10, 2))
    return run_runup(am.Model("paper-5dof"), exc, OrderFxLMS())


def test_modules_import_without_matplotlib_or_xarray():
    import subprocess
    import sys

    code = ("import sys, activemount.orders, activemount.adaptive, activemount.timedomain; "
            "assert 'matplotlib' not in sys.modules and 'xarray' not in sys.modules")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_plots_draw_on_the_given_axes_and_return_artists(short_run):
    from matplotlib.collections import QuadMesh
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D

    from activemount.plotting.orders import campbell_plot, force_orders_plot, order_cuts_plot

    ax = Figure().subplots(2, 2)
    arts = short_run.plot(ax=ax[0, 0]).artists
    assert arts and all(isinstance(a, Line2D) and a.axes is ax[0, 0] for a in arts)
    # per order: before, after (after the start-up), the start-up lighter, the largest
    # residual's mark; the zero-residual LS optimum is a note, not a legend entry
    assert len(arts) == 8 and len(ax[0, 0].lines) == 8
    labels = [t.get_text() for t in ax[0, 0].get_legend().get_texts()]
    assert not any("zero residual" in x for x in labels)
    assert any("zero residual" in t.get_text() for t in ax[0, 0].texts)
    for o in short_run.orders:
        top = short_run.largest_residual(o)
        mark = [a for a in arts if a.get_marker() == "x" and
                a.get_label().startswith(f"order {o:g} largest")]
        assert len(mark) == 1 and mark[0].get_xdata()[0] == top["rpm"]
    res = campbell_plot(short_run, ax=ax[0, 1], position="P4", which="after")
    mesh, lines = res.info["mesh"], res.info["order_lines"]
    assert isinstance(mesh, QuadMesh) and len(lines) == 2 and mesh.axes is ax[0, 1]
    arts = force_orders_plot(short_run, ax=ax[1, 0]).artists
    assert arts[-1].get_ydata()[0] == short_run.force_limit  # the limit line
    arts = order_cuts_plot(short_run, ax=ax[1, 1], position="P2", orders=[4]).artists
    assert len(arts) == 3  # before, after, the start-up; P2 is no error sensor: no LS, no mark


def test_to_xarray_matches_to_dict_and_netcdf_refuses_non_finite(short_run, tmp_path):
    from activemount.orders.results import write_netcdf

    ds = short_run.to_xarray()
    doc = short_run.to_dict()
    assert json.loads(ds.attrs["summary"]) == doc
    cut = ds["order_amplitude_after"].sel(order="2", position="P1")
    late = ds["cut_time"].values >= 1.0
    assert float(cut[late].max()) * 1e6 <= doc["orders"]["2"]["max_residual_um"] * (1 + 1e-12)
    assert np.array_equal(ds["y_before"].values, short_run.y_before)
    bad = short_run.y_after.copy()
    bad[-1, 2] = np.nan
    import dataclasses

    broken = dataclasses.replace(short_run, y_after=bad, _cache={})
    out = tmp_path / "x.nc"
    with pytest.raises(ActivemountError, match="non-finite"):
        write_netcdf(broken, out)
    assert list(tmp_path.iterdir()) == []


# --- analysis consistency ---------------------------------------------------------------------
def test_force_per_order_matches_the_weights(m5):
    """The tracked DFT of the actuator force reads back the narrowband weights of each order
    (constant speed, converged)."""
    exc = OrderExcitation(RpmProfile.constant(3600, 3.0), (2.0, 4.0), (10.0, 3.0))
    r = run_runup(m5, exc, OrderFxLMS())
    th, W = r.weight_history
    for k, o in enumerate(exc.orders):
        A = r.force_amplitudes(o)[:, 0]
        i = np.nonzero(np.isfinite(A))[0][-1]
        assert A[i] == pytest.approx(complex(r.weights[0, k]), rel=1e-6)
        assert W[-1, 0, k] == pytest.approx(complex(r.weights[0, k]), rel=1e-6)


def test_largest_residual_is_the_true_maximum_of_the_cuts(short_run):
    """The JSON's largest residual is the maximum of |after| over every rpm the order cuts
    cover (numpy argmax of the same cuts), with its rpm, time and sensor; the one after the
    start-up is the maximum over t >= skip_s; neither is the evaluated window's first sample
    unless the maximum lies there."""
    r = short_run
    doc = r.to_dict()
    cols = [r.outputs.index(s) for s in r.sensors]
    for o in r.orders:
        A = np.abs(r.order_amplitudes("after", o)[:, cols])
        ok = np.isfinite(A[:, 0])
        k = int(np.nanargmax(np.where(ok[:, None], A, np.nan)) // A.shape[1])
        e = doc["orders"][f"{o:g}"]
        assert e["max_residual_um"] == pytest.approx(float(np.nanmax(A[ok])) * 1e6, rel=1e-12)
        assert e["rpm_at_max"] == r.rpm[k] and e["time_at_max_s"] == r.timepts[k]
        assert e["max_in_startup"] == bool(r.timepts[k] < r.skip_s)
        late = ok & (r.timepts >= r.skip_s)
        assert e["max_residual_after_startup_um"] == pytest.approx(
            float(np.max(A[late])) * 1e6, rel=1e-12)


def test_order_cuts_at_every_error_sensor():
    """A 2 x 2 run-up: one panel per error sensor, each with its own cuts."""
    import activemount as am
    from activemount.timedomain.settings import RunSettings

    exc = OrderExcitation(RpmProfile.linear(1500, 3000, 0.6), (2.0,), (10.0,))
    r = run_runup(am.Model("both-active"), exc, OrderFxLMS(),
                  RunSettings(("P1", "P4"), ("f_ac1", "f_ac2")), skip_s=0.2)
    res = r.plot()
    assert res.axes.shape == (2, 1)
    assert [a.get_ylabel() for a in res.axes[:, 0]] == ["order amplitude at P1 [µm]",
                                                       "order amplitude at P4 [µm]"]
    assert r.controller.update == "preconditioned" and r.conditioning.ill
    assert r.to_dict()["settings"]["update_reason"].startswith("auto: condition number")
