"""topology_sketch_plot of a planar model, drawn from its generated geometry and sensitivities
(:mod:`activemount.rigid_body`), not from a topology file's expressions."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import activemount as am
from activemount.errors import ActivemountError
from activemount.plotting.frequency import transmissibility_plot
from activemount.plotting.sketch import topology_sketch_plot
from activemount.rigid_body import dof_motion, element_matrices, geometry_arrays
from activemount.topologies.files import CACHE_ENV

pytest.importorskip("matplotlib")
ROOT = Path(__file__).resolve().parent.parent
TOPOLOGIES = ROOT / "derivation" / "topologies"
PLANAR = ("paper-5dof", "paper", "both-active")


def _texts(result) -> list:
    return [t.get_text() for t in result.axes.flat[0].texts]


def _element_sum(model):
    """sum over elements of G^T k_e G (and c_e) from the sketch's per-element matrices."""
    k = model.kernels
    offsets, axes, _ = geometry_arrays(model)
    motion = dof_motion(model, offsets)
    zero = np.zeros((3, k.NDOF))
    KC = np.zeros((2, k.NDOF, k.NDOF))
    for (a, b), R, m in zip(k.ELEMENT_POINTS, axes, element_matrices(model, offsets, axes),
                            strict=True):
        G = R @ (motion.get(a, zero) - motion.get(b, zero))
        KC += np.einsum("ri,wrs,sj->wij", G, m, G)
    return KC


@pytest.mark.parametrize("name", [*PLANAR, "powertrain-3d"])
def test_element_matrices_rebuild_k_and_c(name):
    """The stiffness and damping the sketch attributes to each element add up to the model's
    K and C (seeded random stiffness and damping values, so no cancellation hides a wrong
    attribution): an independent check of the attribution by sensitivities.  Tolerance 1e-9
    of the largest entry: the least-squares fits are exact up to rounding."""
    base = am.Model(name)
    rng = np.random.default_rng(7)
    kinds = base.params.kinds
    over = {n: base.params[n] * rng.uniform(0.5, 2.0) + (1e3 if "stiff" in kinds[n] else 1.0)
            for n in base.params if "stiffness" in kinds[n] or "damping" in kinds[n]}
    model = base.with_params(**over)
    K, C = _element_sum(model)
    assert np.max(np.abs(K - model.K)) <= 1e-9 * np.max(np.abs(model.K))
    assert np.max(np.abs(C - model.C)) <= 1e-9 * np.max(np.abs(model.C))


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
    a = topology_sketch_plot(am.Model(str(TOPOLOGIES / "both-active.toml")))  # derived here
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
