"""activemount.sweep.modal: pole-residue sweeps against direct solves (numpy and the kernels),
rate and quadratic outputs, the fallback, and the one function that chooses the method.

Tolerances: the modal path promises 1e-9 relative to the direct solve at every point.  On
seeded random parameter sets (every parameter scaled by up to e^0.5) the worst pointwise
relative difference measured was 7.0e-10 on ``powertrain-3d`` (12 DOF, every output with
the rate outputs, four complex inputs, 0.5 Hz - 5 kHz; at an antiresonance 1e-7 of the
output's peak, where the kernel's solver and LAPACK's differ by 1e-10 themselves) and
2.2e-12 on ``paper``; the tests assert 1e-9.
"""

import dataclasses
from pathlib import Path

import numpy as np
import pytest

import activemount as am
from activemount.errors import ActivemountError
from activemount.model.outputs import rate_part
from activemount.sweep import ComputeOptions, SweepSpec, modal, sweep
from activemount.sweep.compute import ChunkJob, evaluate_chunk

RTOL = 1e-9


def _sets(model, n, seed):
    base = model.params.array()
    rng = np.random.default_rng(seed)
    return base * np.exp(rng.uniform(-0.5, 0.5, (n, base.size)))


def _solver(k, omega, u, pidx):
    def solve(P, re, im, rms):
        k.response_batch(omega, P, u, pidx, re, im, rms)
    return solve


def _rel(a, b):
    """Pointwise relative difference (exact zeros of ``b`` must be zeros of ``a``)."""
    s = np.abs(b)
    return np.where(s > 0, np.abs(a - b) / np.where(s > 0, s, 1.0), np.abs(a))


def test_rate_outputs_match_the_model_response_at_every_frequency():
    """Every output of a 12-DOF model (velocities, accelerations, forces with Du too) for
    four complex inputs at once, against numpy's solve of the model's matrices and
    ``rate_part`` (y = L x + (i w Lv - w^2 La) x + Du u)."""
    m = am.Model("powertrain-3d")
    k = m.kernels
    assert m.rate_maps.rows  # the test needs rate outputs
    rng = np.random.default_rng(3)
    u = rng.normal(size=k.NINPUT) + 1j * rng.normal(size=k.NINPUT)
    freq = np.geomspace(0.5, 5000.0, 700)
    P = _sets(m, 4, 1)
    pidx = np.arange(k.NOUTPUT, dtype=np.int64)
    re, im, rms, fallback, worst = modal.response(k, P, 2 * np.pi * freq, u, pidx, None)
    assert fallback == 0 and worst <= modal.CHECK_RTOL
    w = 2 * np.pi * freq
    for s in range(P.shape[0]):
        mp = m.with_params(**dict(zip(k.PARAM_NAMES, P[s], strict=True)))
        Z = mp.K - w[:, None, None] ** 2 * mp.M + 1j * w[:, None, None] * mp.C
        x = np.linalg.solve(Z, np.broadcast_to(mp.B @ u, (w.size, k.NDOF))[..., None])[..., 0]
        y1 = x @ mp.L.T + rate_part(mp, w, x, u)
        assert np.max(_rel(re[s] + 1j * im[s], y1)) < RTOL


def test_quadratic_outputs_and_rms_match_the_sweep_kernel():
    m = am.Model("paper")
    k = m.kernels
    pidx = np.arange(k.NOUTPUT, dtype=np.int64)  # P3 and P5_horiz are quadratic
    assert any(k.OUTPUT_IS_QUADRATIC)
    omega = 2 * np.pi * np.linspace(10.0, 3000.0, 2000)
    P = _sets(m, 6, 2)
    u = m.input_vector()
    re, im, rms, fallback, _ = modal.response(k, P, omega, u, pidx, None)
    shape = re.shape
    r2, i2, m2 = np.empty(shape), np.empty(shape), np.empty(shape)
    k.response_batch(omega, P, u, pidx, r2, i2, m2)
    assert fallback == 0
    assert np.max(_rel(re + 1j * im, r2 + 1j * i2)) < RTOL
    assert np.max(_rel(rms, m2)) < RTOL


def test_refused_sets_are_solved_directly(monkeypatch):
    """A set the decomposition cannot represent (here: every set, by the condition limit)
    is computed by the direct kernels, bit for bit."""
    m = am.Model("both-active")
    k = m.kernels
    pidx = np.array([0, 3], np.int64)
    omega = 2 * np.pi * np.linspace(20.0, 900.0, 300)
    P = _sets(m, 5, 4)
    u = m.input_vector()
    monkeypatch.setattr(modal, "COND_MAX", 0.0)
    re, im, rms, fallback, _ = modal.response(k, P, omega, u, pidx, _solver(k, omega, u, pidx))
    r2, i2, m2 = np.empty(re.shape), np.empty(re.shape), np.empty(re.shape)
    k.response_batch(omega, P, u, pidx, r2, i2, m2)
    assert fallback == 5
    assert re.tobytes() == r2.tobytes() and rms.tobytes() == m2.tobytes()


def test_the_check_refuses_a_wrong_reconstruction():
    m = am.Model("both-active")
    k = m.kernels
    pidx = np.array([0, 3], np.int64)
    omega = 2 * np.pi * np.linspace(20.0, 900.0, 300)
    P = _sets(m, 3, 5)
    sets = modal.decompose(k, P, m.input_vector(), pidx)
    shape = (3, omega.size, 2)
    re, im, rms = np.empty(shape), np.empty(shape), np.empty(shape)
    modal.evaluate(sets, omega, re, im, rms)
    re[1] *= 1 + 1e-8  # one set off by 1e-8 (100x the check's tolerance)
    modal.check(sets, omega, re, im, rms)
    assert sets.ok.tolist() == [True, False, True]


def test_a_defective_system_is_refused():
    """A state matrix with a Jordan block (a free mass, q'' = 0: lambda = 0 twice, one
    eigenvector): the eigenvectors are dependent and the condition limit refuses it."""
    A = np.array([[0.0, 1.0], [0.0, 0.0]])
    _, V = np.linalg.eig(A)
    assert not modal.invert(V[None])[1][0] <= modal.COND_MAX
    _, V = np.linalg.eig(A + np.diag([-1.0, -2.0]))  # damped: distinct poles, accepted
    assert modal.invert(V[None])[1][0] < 10


def test_sweep_modal_agrees_with_solve_and_auto_chooses_it(monkeypatch):
    monkeypatch.setattr(modal, "MODAL_MIN_FREQS", 300)
    monkeypatch.setattr(modal, "MODAL_MIN_DOF", 1)
    m = am.Model("both-active")
    quiet = ComputeOptions(progress=False)
    spec = SweepSpec({"k_m2z": "1e5:2e6:4"}, "10:1500:300", positions="P1,P4")
    solve = sweep(m, dataclasses.replace(spec, method="solve"), compute=quiet)
    mod = sweep(m, dataclasses.replace(spec, method="modal"), compute=quiet)
    auto = sweep(m, spec, compute=quiet)
    for v in solve.data_vars:
        a, b = mod[v].values, solve[v].values
        assert np.max(_rel(a, b)) < RTOL
        assert auto[v].values.tobytes() == a.tobytes()  # 300 frequencies a set: modal
        assert a.tobytes() != b.tobytes()  # (computed another way)


def test_sweep_method_is_chosen_in_one_place(monkeypatch):
    m = am.Model("powertrain-3d")
    n = modal.MODAL_MIN_FREQS
    assert m.kernels.NDOF >= modal.MODAL_MIN_DOF
    assert modal.sweep_method(m, "response", n) == "modal"
    assert modal.sweep_method(m, "response", n - 1) == "solve"
    assert modal.sweep_method(am.Model("both-active"), "response", n) == "solve"  # 6 DOF
    assert modal.sweep_method(m, "cases", 10 * n) == "solve"
    assert modal.sweep_method(m, "response", 1, "modal") == "modal"
    assert modal.sweep_method(m, "response", 10 * n, "solve") == "solve"
    with pytest.raises(ActivemountError, match=r"^method: modal computes quantity response"):
        modal.sweep_method(m, "cases", 10 * n, "modal")
    monkeypatch.setattr(m.kernels, "NFDEP", 1, raising=False)  # a hysteretic axis
    assert modal.frequency_dependent(m)
    assert modal.sweep_method(m, "response", 10 * n) == "solve"
    with pytest.raises(ActivemountError, match=r"^method: .* frequency-dependent"):
        modal.check_method(m, "response", "modal")


def test_spec_refuses_an_unknown_method_and_modal_for_other_quantities():
    with pytest.raises(ActivemountError, match=r"^method: "):
        SweepSpec({"k_m2z": "1e5:2e6:4"}, "100:200:3", method="eig")
    spec = SweepSpec({"k_m2z": "1e5:2e6:4"}, "100:200:3", quantity="cases", method="modal")
    with pytest.raises(ActivemountError, match=r"^method: modal computes"):
        spec.resolve(am.Model("both-active"))


def test_the_chunk_job_carries_the_method():
    m = am.Model("both-active")
    k = m.kernels
    P = np.tile(m.params.array(), (2, 1))
    job = ChunkJob(m.source, "response", ("P1",), 10.0, None, params=P,
                   freq_hz=np.linspace(10.0, 500.0, 3), lead=(2, 3), method="modal")
    a = evaluate_chunk(job)
    b = evaluate_chunk(dataclasses.replace(job, method="solve"))
    assert k.NDOF and np.max(_rel(a["response_re_m"], b["response_re_m"])) < RTOL


def test_a_file_with_hysteretic_and_fractional_axes_sweeps_by_solve():
    """The element models' file (hysteretic, fractional and hydraulic axes): its NFDEP axes
    make the pole-residue sum inexact, so `auto` solves and `modal` is refused."""
    m = am.Model(str(Path(__file__).parents[1] / "data" / "cab_mount_models.toml"))
    assert modal.frequency_dependent(m)
    assert modal.sweep_method(m, "response", 10 * modal.MODAL_MIN_FREQS) == "solve"
    with pytest.raises(ActivemountError, match=r"^method: .* frequency-dependent"):
        modal.check_method(m, "response", "modal")
