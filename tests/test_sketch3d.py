"""topology_sketch_plot in three views from the generated module's geometry (any topology)."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from test_topology_files import TINY

import activemount as am
from activemount.errors import ActivemountError
from activemount.plotting.sketch import THREE_VIEWS, topology_sketch_plot
from activemount.rigid_body import sketch_geometry
from activemount.topologies.files import CACHE_ENV

pytest.importorskip("matplotlib")


@pytest.fixture(scope="module")
def p3d():
    return am.Model("powertrain-3d")


def _line(result, ax_index, gid):
    ax = result.axes.flat[ax_index]
    found = [a for a in result.lines.flat[ax_index] if getattr(a, "get_gid", lambda: None)()
             == gid]
    assert len(found) == 1, (gid, ax)
    return np.column_stack([found[0].get_xdata(), found[0].get_ydata()])


def test_points_are_drawn_at_their_coordinates(p3d):
    """Engine points at their offsets from the engine's CG (the origin), subframe points at the
    subframe's CG (x_sf, y_sf, z_sf, solved from the coincident mount points) plus theirs;
    compared with the parameters directly, in every view."""
    import matplotlib.pyplot as plt

    p = p3d.params
    r = topology_sketch_plot(p3d)
    try:
        assert r.axes.shape == (1, 3) and all(len(g) > 10 for g in r.lines.flat)
        eng = np.array([[p[f"x_{n}"], p[f"y_{n}"], p[f"z_{n}"]]
                        for n in ("em1", "em2", "em3", "unb")]) * 1e3
        sf = np.array([p["x_sf"], p["y_sf"], p["z_sf"]])
        sub = np.array([[p[f"x_{n}"], p[f"y_{n}"], p[f"z_{n}"]] for n in ("em1", "em2", "em3")]
                       + [sf + [p[f"x_{n}"], p[f"y_{n}"], p[f"z_{n}"]]
                          for n in ("b1", "b2", "b3", "b4")]) * 1e3
        for i, (h, v) in enumerate(((0, 2), (1, 2), (0, 1))):
            np.testing.assert_allclose(_line(r, i, "points:engine"), eng[:, [h, v]],
                                       atol=1e-6)
            np.testing.assert_allclose(_line(r, i, "points:subframe"), sub[:, [h, v]],
                                       atol=1e-6)
            np.testing.assert_allclose(_line(r, i, "cg:subframe"), [sf[[h, v]] * 1e3],
                                       atol=1e-6)
    finally:
        plt.close(r.figure)


def test_geometry_kernel_agrees_with_the_output_rows(p3d):
    """Independent check of the generated geometry: every ux/uy/uz(point) row of L is the
    point's [I, -skew(r)] row for the offset r the geometry kernel gives."""
    geo = sketch_geometry(p3d)
    k = p3d.kernels
    L = p3d.L
    for j, (name, pts) in enumerate(zip(k.OUTPUT_NAMES, k.OUTPUT_POINTS, strict=True)):
        (pt,) = pts
        body = geo.point_body[pt]
        r = geo.points[pt] - geo.origin[body]
        axis = "xyz".index(name[-1])
        skew = np.array([[0, -r[2], r[1]], [r[2], 0, -r[0]], [-r[1], r[0], 0]])
        want = np.concatenate([np.eye(3)[axis], -skew[axis]])
        cols = [i for i, b in enumerate(k.DOF_BODY) if b == body]
        np.testing.assert_allclose(L[j, cols], want, atol=1e-12)


def test_axes_given_and_bad_views(p3d):
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2)
    try:
        r = topology_sketch_plot(p3d, ax=axes, views=("xz", "xy"))
        assert r.figure is fig and list(r.axes.flat) == list(axes)
        assert all(len(g) > 0 for g in r.lines.flat)
        with pytest.raises(ActivemountError, match="ax:"):
            topology_sketch_plot(p3d, ax=axes[0])
        with pytest.raises(ActivemountError, match="views:"):
            topology_sketch_plot(p3d, views=("xq",))
    finally:
        plt.close("all")


def test_user_file_in_three_views(tmp_path, monkeypatch):
    import matplotlib.pyplot as plt

    monkeypatch.setenv(CACHE_ENV, str(tmp_path / "cache"))
    f = tmp_path / "tiny.toml"
    f.write_text(TINY, encoding="utf-8")
    m = am.Model(str(f))
    r = topology_sketch_plot(m, params={"a": 0.3}, views=THREE_VIEWS)  # planar: asked for
    try:
        front = _line(r, 0, "points:engine")[0]
        assert front == pytest.approx([300.0, 0.0])  # x = a, z = 0 in the side view
    finally:
        plt.close(r.figure)


def test_a_shipped_sketch_needs_no_sympy(tmp_path):
    code = ("import sys, matplotlib; matplotlib.use('Agg'); import activemount as am; "
            "from activemount.plotting import topology_sketch_plot; "
            "topology_sketch_plot(am.Model('powertrain-3d'), save=sys.argv[1]); "
            "assert 'sympy' not in sys.modules and set(m for m in sys.modules "
            "if m.startswith('derivation')) <= {'derivation', 'derivation.quantities'}")
    out = tmp_path / "p3d.png"
    subprocess.run([sys.executable, "-c", code, str(out)], check=True, timeout=300)
    assert out.stat().st_size > 10_000
