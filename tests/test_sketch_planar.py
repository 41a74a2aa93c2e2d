"""plots.topology_sketch of a planar topology file, drawn from the model (its generated
geometry and sensitivities), not from the file's expressions."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import activemount as am
from activemount.errors import ActivemountError
from activemount.plotting import figures as plots

pytest.importorskip("matplotlib")
ROOT = Path(__file__).resolve().parent.parent
TOPOLOGIES = ROOT / "derivation" / "topologies"
PLANAR = ("paper-5dof", "paper", "both-active")


def _texts(result) -> list:
    return [t.get_text() for t in result.axes.flat[0].texts]


def _element_sum(model):
    """sum over elements of G^T k_e G (and c_e) from the sketch's per-element matrices."""
    k = model.kernels
    offsets, axes, _ = plots.geometry_arrays(model)
    motion = plots._dof_motion(model, offsets)
    zero = np.zeros((3, k.NDOF))
    KC = np.zeros((2, k.NDOF, k.NDOF))
    for (a, b), R, m in zip(k.ELEMENT_POINTS, axes, plots._element_matrices(model, offsets, axes),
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
    """The file is not re-read as TOML: the sketch of a shipped file is its module's."""
    import tomllib

    def refuse(*_a, **_k):
        raise AssertionError("the sketch parsed the TOML file")

    monkeypatch.setattr(tomllib, "loads", refuse)
    monkeypatch.setattr(tomllib, "load", refuse)
    r = plots.topology_sketch(TOPOLOGIES / "paper-5dof.toml")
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

    from derivation.topology import load_topology

    out = {}
    for name in ("paper", "paper-5dof"):
        params = am.Model(name).params.replace({"k_m3x": 1000.0})
        r = plots.topology_sketch(load_topology(TOPOLOGIES / f"{name}.toml"), params)
        out[name] = [t for t in _texts(r) if t.startswith("mount_3")]
        plt.close(r.figure)
    assert out == {"paper": ["mount_3 (z, x)"], "paper-5dof": ["mount_3 (z)"]}


def test_file_and_topology_object_draw_the_same():
    import matplotlib.pyplot as plt

    from derivation.topology import load_topology

    a = plots.topology_sketch(TOPOLOGIES / "both-active.toml")
    b = plots.topology_sketch(load_topology(TOPOLOGIES / "both-active.toml"))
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
    with pytest.raises(ActivemountError, match="topology: give a Model"):
        plots.topology_sketch({"name": "x"})


def test_transmissibility_pairs_come_from_the_study_or_the_caller():
    import matplotlib.pyplot as plt

    fr = am.Model().frequency_response(freq=np.geomspace(50.0, 800.0, 12))
    r = plots.transmissibility(fr)
    assert [a.get_title() for a in r.axes.flat] == ["P4 / P1", "P5_vert / P2"]
    plt.close(r.figure)
    p3d = am.Model("powertrain-3d").frequency_response(freq=np.geomspace(5.0, 200.0, 12))
    with pytest.raises(ActivemountError, match="pairs: topology powertrain-3d has no default"):
        plots.transmissibility(p3d)
    r = plots.transmissibility(p3d, pairs=[("em1_engine_z", "em1_subframe_z")])
    assert [a.get_title() for a in r.axes.flat] == ["em1_subframe_z / em1_engine_z"]
    plt.close(r.figure)
