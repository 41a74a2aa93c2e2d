"""plotting.frequency: Bode plots, frequency responses and transmissibility; labels come from
the caller (a result's .plot() passes its topology's)."""

from __future__ import annotations

import numpy as np
import pytest

import activemount as am
from activemount.errors import ActivemountError
from activemount.model.frf import frequency_response_function
from activemount.plotting.frequency import (
    bode_plot,
    frequency_response_plot,
    mode_label_texts,
    transmissibility_plot,
    wrapped_phase_deg,
)
from activemount.topologies import output_labels

plt = pytest.importorskip("matplotlib.pyplot")


@pytest.fixture(scope="module")
def fr(m5):
    return m5.frequency_response(freq=np.geomspace(50.0, 800.0, 20), force=10.0)


def test_bode_plot_on_one_axes_draws_the_magnitude_only(m5):
    r = frequency_response_function(m5, "f_ac1", "P1,P4", np.geomspace(10.0, 1000.0, 400))
    fig, ax = plt.subplots()
    try:
        res = bode_plot(r, ax=ax)
        assert res.axes.shape == (1, 1) and res.figure is fig
        assert all(p is None for _, p in res.info["output_lines"].values())
        assert res.info["bands"] == []  # no phase Axes: nothing shaded
        assert ax.get_xlabel() == "frequency [Hz]"
    finally:
        plt.close(fig)


def test_the_nlms_band_is_the_frfs(m5):
    act = frequency_response_function(m5, "f_ac1", "P1", [400.0])
    exc = frequency_response_function(m5, "W", "P1", [400.0])
    assert act.nlms_phase_band == [(-90.0, 90.0)] and exc.nlms_phase_band is None


def test_labels_are_the_callers_and_the_result_passes_its_topologys(fr):
    labels = output_labels("paper-5dof")
    assert labels["P1"] != "P1"  # the file's [labels]
    named = frequency_response_plot(fr, positions=["P1", "P4"])
    own = fr.plot(positions=["P1", "P4"])
    given = frequency_response_plot(fr, positions=["P1", "P4"], labels={"P1": "source"})
    try:
        def legend(res):
            return [ln.get_label() for ln in res.axes[0, 0].lines[:2]]

        assert legend(named) == ["P1", "P4"]
        assert legend(own) == [labels["P1"], labels["P4"]]
        assert legend(given) == ["source", "P4"]
    finally:
        for r in (named, own, given):
            plt.close(r.figure)


def test_transmissibility_needs_its_pairs(fr):
    with pytest.raises(ActivemountError, match="^pairs: give the"):
        transmissibility_plot(fr)
    res = transmissibility_plot({"a": fr, "b": fr}, pairs=[("P1", "P4")])
    try:
        assert res.axes.shape == (1, 1) and res.axes[0, 0].get_title() == "P4 / P1"
        ratio = res.axes[0, 0].lines[0].get_ydata()
        np.testing.assert_allclose(ratio, np.abs(fr["P4"]) / np.abs(fr["P1"]))
    finally:
        plt.close(res.figure)


def test_wrapped_phase_breaks_the_line_at_each_wrap():
    ph = wrapped_phase_deg(np.exp(1j * np.radians([170.0, 179.0, -179.0, -170.0])))
    assert np.isnan(ph[2]) and ph[1] == pytest.approx(179.0) and ph[3] == pytest.approx(-170.0)


GRID = np.geomspace(1.0, 2000.0, 300)


def test_bode_plot_features():
    m5 = am.Model("paper-5dof")
    r = frequency_response_function(m5, "f_ac1", None, GRID)
    bp = bode_plot(r)
    ax_m, ax_p = bp.axes[:, 0]
    assert ax_m.get_xscale() == "log" and ax_p.get_xscale() == "log"
    assert ax_m.get_yscale() == "log"
    in_range = [f for _, f, _ in r.modes if 1.0 <= f <= 2000.0]
    assert len(bp.info["mode_lines"]) == 2 * len(in_range) == 10
    labels = [t.get_text() for t in ax_m.texts]
    assert labels[0] == f"1: {in_range[0]:.4g} Hz" and len(labels) == len(in_range)
    assert bp.info["bands"]  # actuator input: the plain-NLMS band is shaded
    for lo, hi in bp.info["bands"]:  # 180 + 360 k +- 90
        assert (lo - 90) % 360 == 0 and hi - lo == 180
    p_lo, p_hi = ax_p.get_ylim()  # every band that meets the drawn phases, none beyond
    want = [(90 + 360 * k, 270 + 360 * k) for k in range(-5, 5)
            if 270 + 360 * k > p_lo and 90 + 360 * k < p_hi]
    assert sorted(bp.info["bands"]) == want and len(want) == 2  # 180 and -180 (P1: -630)
    np.testing.assert_allclose(bp.info["output_lines"]["P1"][1].get_ydata(), r.phase_deg[:, 0])
    bd = bode_plot(r, db=True)
    assert "dB re 1 m/N" in bd.axes[0, 0].get_ylabel() and bd.axes[0, 0].get_yscale() == "linear"
    np.testing.assert_allclose(bd.info["output_lines"]["P4"][0].get_ydata(),
                               20 * np.log10(r.magnitude[:, 2]))
    rw = frequency_response_function(m5, "W", "P1", GRID)
    assert bode_plot(rw).info["bands"] == []  # an excitation is no secondary path
    assert bode_plot(r, modes=False, nlms_band=False).info["mode_lines"] == []


pytest.importorskip("matplotlib")


def test_transmissibility_pairs_come_from_the_topology_file_or_the_caller():
    import matplotlib.pyplot as plt

    fr = am.Model().frequency_response(freq=np.geomspace(50.0, 800.0, 12))
    r = fr.plot(kind="transmissibility")  # the [[transmissibility]] pairs of the file
    assert [a.get_title() for a in r.axes.flat] == ["P4 / P1", "P5_vert / P2"]
    plt.close(r.figure)
    with pytest.raises(ActivemountError, match="pairs: give the"):
        transmissibility_plot(fr)
    p3d = am.Model("powertrain-3d").frequency_response(freq=np.geomspace(5.0, 200.0, 12))
    with pytest.raises(ActivemountError, match="pairs: topology powertrain-3d has no default"):
        p3d.plot(kind="transmissibility")
    r = p3d.plot(kind="transmissibility", pairs=[("em1_engine_z", "em1_subframe_z")])
    assert [a.get_title() for a in r.axes.flat] == ["em1_subframe_z / em1_engine_z"]
    plt.close(r.figure)


def _overlaps(texts, renderer) -> list:
    boxes = [t.get_window_extent(renderer) for t in texts]
    return [(i, j) for i in range(len(boxes)) for j in range(i + 1, len(boxes))
            if boxes[i].overlaps(boxes[j])]


def test_bode_of_a_topology_file_wrapped_db_re_and_labels_that_never_overprint(tr4cyl):
    """tr4cyl has close modes (8.83 / 9.27 Hz, 67.2 / 69.1 / 74.5 Hz): every label stands
    clear of every other; the dB axis states its reference; the wrapped phase stays in
    (-180, 180]."""
    f = np.geomspace(5.0, 120.0, 400)
    r = frequency_response_function(tr4cyl, "T_roll", None, f)
    bp = bode_plot(r, db="1 um/(N*m)", phase="wrapped")  # T_roll is a moment
    ax_m, ax_p = bp.axes[:, 0]
    assert bp.info["db_reference"] == "re 1 µm/(N·m)" and "dB re 1 µm/(N·m)" in ax_m.get_ylabel()
    assert "wrapped" in ax_p.get_ylabel()
    lm, lp = bp.info["output_lines"]["b1_z"]
    j = r.outputs.index("b1_z")
    np.testing.assert_allclose(lm.get_ydata(), 20 * np.log10(r.magnitude[:, j] / 1e-6),
                               rtol=1e-12)
    ph = np.asarray(lp.get_ydata(), float)
    assert np.all((ph[np.isfinite(ph)] > -180) & (ph[np.isfinite(ph)] <= 180))
    fig = ax_m.figure
    fig.canvas.draw()
    texts = bp.info["mode_labels"]
    in_range = [n for n, fm, _ in r.modes if f[0] <= fm <= f[-1]]
    shown = [int(n) for t in texts for n in t.get_text().split(":")[0].split(",")]
    assert sorted(shown) == sorted(in_range)  # every mode labelled once
    assert _overlaps(texts, fig.canvas.get_renderer()) == []
    plt.close(fig)


def test_mode_labels_merge_only_where_the_axis_cannot_hold_them():
    fig, ax = plt.subplots(figsize=(3, 2))
    ax.set_xscale("log")
    ax.set_xlim(10, 1000)
    marked = [(i + 1, 50.0 + 0.5 * i) for i in range(40)] + [(41, 700.0)]  # 40 in one cluster
    texts = mode_label_texts(ax, marked, (10, 1000))
    fig.canvas.draw()
    assert _overlaps(texts, fig.canvas.get_renderer()) == []
    assert len(texts) < len(marked)  # merged
    shown = [int(n) for t in texts for n in t.get_text().split(":")[0].split(",")]
    assert shown == list(range(1, 42))
    assert texts[-1].get_text() == "41: 700 Hz"  # a lone mode keeps its own label
    two = mode_label_texts(ax, [(1, 100.0), (2, 101.0)], (10, 1000))  # room to spread
    assert [t.get_text() for t in two] == ["1: 100 Hz", "2: 101 Hz"]
    plt.close(fig)


def test_wrapped_phase_of_several_outputs_is_taken_along_frequency():
    z = np.exp(1j * np.radians(np.column_stack([np.linspace(0, 700, 50),
                                                np.linspace(0, -30, 50)])))
    ph = wrapped_phase_deg(z)
    assert ph.shape == (50, 2)
    assert np.isnan(ph[:, 0]).sum() == 2 and not np.isnan(ph[:, 1]).any()  # two wraps, none
