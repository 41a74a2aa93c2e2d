"""activemount.model.core: the Model of a topology: responses on its mount coordinates, modes,
zero-stiffness detection, conditioning, labels and coefficients, its JSON (`info`'s)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla
from conftest import _undamped_mode_hz, as_json, cli_json, random_models, rel_err

import activemount as am
from activemount import Model
from activemount.studies import hong2024


def test_dynamic_stiffness_condition():
    m, f1 = _undamped_mode_hz()
    w = 2 * np.pi * np.array([f1, 400.0])
    c = m.dynamic_stiffness_condition(w)
    assert c[0] > 1e14 and c[1] < 10
    # scale-free: masses, stiffnesses and damping all times s scale Z by s, not its condition
    d = am.Model("paper-5dof")
    k = d.kernels
    scaled = [n for n, kind in zip(k.PARAM_NAMES, k.PARAM_KINDS, strict=True)
              if kind in ("mass", "inertia", "stiffness", "damping", "coupling_stiffness",
                          "coupling_damping")]
    w = 2 * np.pi * np.array([10.0, 54.0, 400.0, 3000.0])
    ref = d.dynamic_stiffness_condition(w)
    for s_ in (1e-4, 1e5):
        big = d.with_params(**{n: d.params[n] * s_ for n in scaled})
        np.testing.assert_allclose(big.dynamic_stiffness_condition(w), ref, rtol=1e-8)


@pytest.mark.parametrize("topology,zeros", [("paper", 1), ("paper-5dof", 0),
                                            ("both-active", 0)])
def test_zero_stiffness_test_does_not_depend_on_the_masses(topology, zeros):
    """Scaling every mass and inertia by s scales the eigenvalues by 1/s: the zero-stiffness
    flags must not move (s drawn over 12 decades, seeded)."""
    base = am.Model(topology)
    k = base.kernels
    inertial = [n for n, kind in zip(k.PARAM_NAMES, k.PARAM_KINDS, strict=True)
                if kind in ("mass", "inertia")]
    flags0 = [m.zero_stiffness for m in base.modal.modes]
    assert sum(flags0) == zeros
    rng = np.random.default_rng(11)
    for s in 10.0 ** rng.uniform(-5, 7, 6):
        m = base.with_params(**{n: base.params[n] * s for n in inertial})
        assert [x.zero_stiffness for x in m.modal.modes] == flags0, s
        f0 = [x.freq_hz for x in base.modal.modes if not x.zero_stiffness]
        f = [x.freq_hz for x in m.modal.modes if not x.zero_stiffness]
        np.testing.assert_allclose(np.array(f) * np.sqrt(s), f0, rtol=1e-8)


def test_a_real_stiffness_is_not_zero():
    """A small but real spring on the zero mode of `paper` (k_m3x = 1 kN/m against kN/mm
    elsewhere) is a slow mode, not a zero-stiffness one; 1e-6 N/m is below the tolerance."""
    m = am.Model("paper")
    assert sum(x.zero_stiffness for x in m.with_params(k_m3x=1e3).modal.modes) == 0
    assert sum(x.zero_stiffness for x in m.with_params(k_m3x=1e-6).modal.modes) == 1


def test_output_labels(monkeypatch):
    """The labels a topology file declares ([labels]): the paper's positions read as in its
    Figure 9, the same in its three topologies; without a label, the name."""
    for topology in hong2024.TOPOLOGIES:
        m = am.Model(topology)
        assert m.output_labels["P1"] == "P1: source at vertical mount (z)"
        assert all(label.startswith(f"{n}: ") for n, label in m.output_labels.items())
        assert m.output_labels == am.Model("paper-5dof").output_labels
    m = am.Model("both-active")
    labels = tuple(f"position {i}" for i in range(len(m.outputs)))
    monkeypatch.setattr(m.kernels, "OUTPUT_LABELS", labels, raising=False)
    assert list(m.output_labels.values()) == list(labels)
    monkeypatch.setattr(m.kernels, "OUTPUT_LABELS", m.kernels.OUTPUT_NAMES)
    assert m.output_labels == {n: n for n in m.outputs}


def test_linear_outputs_and_coefficients():
    m = am.Model("paper")
    quad = m.kernels.OUTPUT_IS_QUADRATIC
    assert m.linear_outputs == tuple(n for n, q in zip(m.outputs, quad, strict=True) if not q)
    c = m.coefficients
    k = m.kernels
    n = k.NDOF
    np.testing.assert_array_equal(c[k.OFF_K:k.OFF_K + n * n].reshape(n, n), m.K)
    c[:] = np.nan  # a copy: the model is unaffected
    assert np.all(np.isfinite(m.coefficients)) and np.all(np.isfinite(m.M))


def test_random_parameters_are_physical(top):
    for m in random_models(top, seed=11, n=5):
        assert np.linalg.eigvalsh(m.K).min() > -1e-9 * np.abs(m.K).max()
        assert np.linalg.eigvalsh(m.C).min() > -1e-9 * np.abs(m.C).max()
        assert np.linalg.eigvalsh(m.M).min() > 0


# --- CG route vs mount-coordinate route (Eq. 11) ----------------------------------------------

def test_mount_coordinate_route_5dof():
    m = Model("paper-5dof")
    w = 2 * np.pi * 400.0
    M, C, K, B, T, Pi = m.M, m.C, m.K, m.B, m.T, m.Pi
    np.testing.assert_allclose(Pi @ T, np.eye(m.kernels.NDOF), atol=1e-12)
    np.testing.assert_allclose(T @ Pi, np.eye(m.kernels.NDOF), atol=1e-12)
    kappa = -w**2 * M + 1j * w * C + K
    # M' = M Pi, C' = C Pi, K' = K Pi: the rows stay the CG equations, forces untransformed.
    kappa_p = -w**2 * (M @ Pi) + 1j * w * (C @ Pi) + K @ Pi
    np.testing.assert_allclose(kappa_p, kappa @ Pi, rtol=1e-14, atol=1e-14 * np.abs(kappa).max())
    u = m.input_vector(10.0, {"f_ac1": 3.0 - 2.0j})
    WF = B @ u
    q_mount = np.linalg.solve(kappa_p, WF)
    q_cg = T @ np.linalg.solve(kappa, WF)
    assert rel_err(q_mount, q_cg) < 1e-10
    # ... and the mount coordinates are the named positions P1, P2, eps_ac1z, P4, P5_vert.
    fr = m.frequency_response(omega=[w], force=10.0, controls={"f_ac1": 3.0 - 2.0j})
    for j, name in enumerate(m.mount_coordinates):
        if name in m.outputs:
            assert abs(fr[name][0] - q_mount[j]) < 1e-10 * np.abs(q_mount).max()
        else:
            x = m.dof_response(w, 10.0, {"f_ac1": 3.0 - 2.0j})
            assert abs(x[m.dofs.index(name)] - q_mount[j]) < 1e-10 * np.abs(q_mount).max()
    # The kernel's compliance is the same H' (Eq. 22).
    cols = list(m.kernels.FORCE_COLUMNS)
    H = m.compliance(w)
    assert rel_err(H @ WF[cols], q_mount) < 1e-10


# --- P3 / P2 --------------------------------------------------------------------------------

@pytest.mark.parametrize("name", ["paper", "paper-5dof", "both-active"])
def test_p3_over_p2(name):
    m = Model(name)
    ratio = m.params["l_s3"] / m.params["l_s2"]
    assert abs(ratio - 0.2827) < 1e-4  # Tables 2-9
    fr = m.frequency_response(freq=[100.0, 400.0, 1000.0], force=10.0)
    p2, p3 = fr["P2"], fr["P3"]
    np.testing.assert_allclose(p3 / p2, ratio, rtol=1e-12)
    i2, i3 = fr.outputs.index("P2"), fr.outputs.index("P3")
    rms2, rms3 = fr.rms[:, i2], fr.rms[:, i3]
    assert np.all(np.abs(rms3 - ratio * rms2) < 1e-4 * ratio * rms2)
    assert np.all(fr.y0[:, i3] != 0)  # the theta/2 term is there, just tiny


def test_p5_horiz_is_quadratic():
    m = Model("paper-5dof")
    i = m.outputs.index("P5_horiz")
    a = m.frequency_response(freq=[400.0], force=10.0)
    b = m.frequency_response(freq=[400.0], force=20.0)
    assert a.y1[0, i] == 0
    np.testing.assert_allclose(b.rms[0, i], 4 * a.rms[0, i], rtol=1e-12)


# --- modes ------------------------------------------------------------------------------------

def test_modes_paper_zero_stiffness():
    m = Model("paper")
    res = m.modes()
    assert len(res.zero_stiffness) == 1
    assert "k_m3x" in res.remedies
    assert res.zero_stiffness[0].freq_hz < 1e-3
    # Adding k_m3x removes it.
    fixed = m.with_params(k_m3x=float(np.median(m.K.diagonal())))
    assert fixed.modes().zero_stiffness == []


@pytest.mark.parametrize("name", ["paper", "paper-5dof", "both-active"])
def test_modes_frequencies(name):
    m = Model(name)
    res = m.modes()
    lam = sla.eigh(m.K, m.M, eigvals_only=True)
    ref = np.sqrt(np.clip(lam, 0.0, None)) / (2 * np.pi)
    zero = np.array([mode.zero_stiffness for mode in res.modes])
    np.testing.assert_allclose(res.freq_hz[~zero], ref[~zero], rtol=1e-10)
    # A zero-stiffness mode's frequency is round-off (~1e-6 Hz), not a number to compare.
    assert np.all(res.freq_hz[zero] < 1e-3) and np.all(ref[zero] < 1e-3)
    assert len(res.modes) == len(m.dofs)
    if name != "paper":
        assert res.zero_stiffness == []
        assert res.remedies == []
        assert np.all(res.freq_hz > 1.0)
    for mode in res.modes:
        assert abs(np.abs(mode.shape).max() - 1.0) < 1e-12


def test_modes_random_parameters():
    for m in random_models("paper-5dof", seed=6, n=5):
        lam = sla.eigh(m.K, m.M, eigvals_only=True)
        np.testing.assert_allclose(m.modes().freq_hz, np.sqrt(lam) / (2 * np.pi), rtol=1e-10)


# --- to_dict() is the CLI's JSON ---------------------------------------------------------------
@pytest.mark.parametrize("topology", ["paper", "paper-5dof"])
def test_model_to_dict_is_info_json(capsys, topology):
    assert as_json(am.Model(topology).to_dict()) == cli_json(capsys, "info", "-t", topology)
