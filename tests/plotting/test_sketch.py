"""plotting.sketch: topology_sketch_plot of a planar model and of any topology in three views,
drawn from its generated geometry and sensitivities (:mod:`activemount.rigid_body`), not from
a topology file's expressions."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import TINY

import activemount as am
from activemount.errors import ActivemountError
from activemount.plotting.sketch import THREE_VIEWS, topology_sketch_plot
from activemount.topologies.files import CACHE_ENV

pytest.importorskip("matplotlib")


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


ROOT = Path(__file__).resolve().parents[2]
TOPOLOGIES = ROOT / "derivation" / "topologies"


def _texts(result) -> list:
    return [t.get_text() for t in result.axes.flat[0].texts]


def test_planar_sketch_parses_no_toml(monkeypatch):
    """No TOML is read: the sketch of a shipped topology is its generated module's."""
    import tomllib

    def refuse(*_a, **_k):
        raise AssertionError("the sketch parsed the TOML file")

    monkeypatch.setattr(tomllib, "loads", refuse)
    monkeypatch.setattr(tomllib, "load", refuse)
    r = topology_sketch_plot(am.Model("paper-5dof"))
    try:
        texts = _texts(r)
    finally:
        import matplotlib.pyplot as plt

        plt.close(r.figure)
    assert "source (m_1, I_1)" in texts and "actuator_1\nm_ac1" in texts
    assert {"mount_1 (z)", "mount_2 (z, x, zx)", "mount_3 (z)", "base_1 (z)",
            "base_2 (z)"} <= set(texts)
    assert {"W", "f_ac1", "P1", "P2, P3", "P4", "P5_vert, P5_horiz"} <= set(texts)


def test_labels_follow_the_parameters_the_model_feels():
    """mount_3's x stiffness: zero by default; given, it shows where a DOF deflects it
    (``paper``: the actuator mass moves along x) and not where none does (``paper-5dof``)."""
    import matplotlib.pyplot as plt

    out = {}
    for name in ("paper", "paper-5dof"):
        model = am.Model(name)
        r = topology_sketch_plot(model, params=model.params.replace({"k_m3x": 1000.0}))
        out[name] = [t for t in _texts(r) if t.startswith("mount_3")]
        plt.close(r.figure)
    assert out == {"paper": ["mount_3 (z, x)"], "paper-5dof": ["mount_3 (z)"]}


def test_a_topology_file_and_its_shipped_module_draw_the_same(tmp_path, monkeypatch):
    import matplotlib.pyplot as plt

    monkeypatch.setenv(CACHE_ENV, str(tmp_path / "cache"))
    # under a name of its own: a file may not take a shipped topology's name (issue 26)
    text = (TOPOLOGIES / "both-active.toml").read_text(encoding="utf-8")
    assert text.count('name = "both-active"') == 1
    copy = tmp_path / "both-active-copy.toml"
    copy.write_text(text.replace('name = "both-active"', 'name = "both-active-copy"'),
                    encoding="utf-8")
    a = topology_sketch_plot(am.Model(str(copy)))  # derived here
    b = topology_sketch_plot(am.Model("both-active"))
    try:
        la, lb = a.axes.flat[0].lines, b.axes.flat[0].lines
        assert len(la) == len(lb) > 20
        for x, y in zip(la, lb, strict=True):
            assert np.array_equal(x.get_xydata(), y.get_xydata())
        assert _texts(a) == _texts(b)
        assert "+f_ac2" in _texts(a) and "-f_ac2" in _texts(a)  # the pair across mount 1
    finally:
        plt.close(a.figure)
        plt.close(b.figure)
    with pytest.raises(ActivemountError, match="model: give a Model"):
        topology_sketch_plot({"name": "x"})
