"""Frequency-dependent element models (hysteretic, fractional) in every frequency-domain
solver, against an independent path: the Kelvin-Voigt twin of the same file (its own
derivation, the ordinary solver) with, at each frequency, the stiffness and damping that give
the same complex stiffness (hysteretic: c = eta k / w; fractional: k + c w^a cos(a pi/2),
c w^(a-1) sin(a pi/2)), on seeded random parameters.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import activemount as am
from activemount.model import Model
from activemount.model.frf import element_dynamic_stiffness

DATA = Path(__file__).parent.parent / "data"
MODELS = DATA / "cab_mount_models.toml"
#: the same structure with plain Kelvin-Voigt axes whose rates the test sets per frequency
TWIN_EDITS = (
    ('name = "cab-mount-models"', 'name = "cab-mount-models-kv"'),
    ('model = { z = "hysteretic" }\n', ''),
    ('etaz = "eta_mz"', 'cz = "c_mz_eq"'),
    ('model = { x = "fractional" }\n', ''),
    ('kx = "k_mx"\nkz = "k_mz"\ncx = "cf_mx"\nalphax = "alpha_mx"',
     'kx = "k_mx_eq"\nkz = "k_mz"\ncx = "c_mx_eq"'),
    ('eta_mz = { kind = "loss_factor", default = 0.15 }',
     'eta_mz = { kind = "loss_factor", default = 0.15 }\n'
     'c_mz_eq = { kind = "damping", default = 1.0 }\n'
     'k_mx_eq = { kind = "stiffness", default = 1.0 }\n'
     'c_mx_eq = { kind = "damping", default = 1.0 }'),
)
#: both paths solve the same complex linear system by partially pivoted elimination in double
#: precision; kappa's condition number here stays below ~1e6, so 1e-8 of the largest entry
#: leaves a wide margin over round-off while any missing term (a loss factor of 0.01 changes
#: the responses by percent) fails it
TOL = 1e-8


@pytest.fixture(scope="module")
def twin(tmp_path_factory) -> Path:
    text = MODELS.read_text()
    for old, new in TWIN_EDITS:
        assert old in text, old
        text = text.replace(old, new)
    path = tmp_path_factory.mktemp("twin") / "cab_mount_models_kv.toml"
    path.write_text(text)
    return path


def _random(model: Model, rng) -> dict:
    draw = {"loss_factor": (0.02, 0.4), "fractional_order": (0.15, 0.85),
            "fractional_damping": (500.0, 2e4), "stiffness": (5e4, 3e5)}
    out = {}
    for name, kind in zip(model.params.names, model.params.kinds.values(), strict=True):
        if kind in draw and name in ("eta_mz", "alpha_mx", "cf_mx", "k_mx", "k_mz"):
            lo, hi = draw[kind]
            out[name] = float(rng.uniform(lo, hi))
    return out


def _twin_at(twin_model: Model, vals: dict, w: float) -> Model:
    k_mx, c, a = vals["k_mx"], vals["cf_mx"], vals["alpha_mx"]
    return twin_model.with_params(
        **{n: v for n, v in vals.items() if n in twin_model.params.names},
        c_mz_eq=vals["eta_mz"] * vals["k_mz"] / w,
        k_mx_eq=k_mx + c * w**a * np.cos(a * np.pi / 2),
        c_mx_eq=c * w ** (a - 1) * np.sin(a * np.pi / 2))


def _rel(got, ref) -> float:
    return float(np.abs(np.asarray(got) - ref).max() / np.abs(ref).max())


@pytest.fixture(scope="module")
def pair(twin):
    return Model(MODELS), Model(twin)


def test_generated_constants_name_the_axes(pair):
    k = pair[0].kernels
    assert k.NFDEP == 2 and k.FDEP_MODEL == (1, 2) and k.FDEP_AXES == ("mf.z", "mr.x")
    assert not k.HAS_CLOSED_FORM  # rational closed forms cannot hold (i w)^alpha
    assert k.DOF_NAMES[-2:] == ("sf_track", "sf_decoupler")
    assert pair[1].kernels.NFDEP == 0


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_dynamic_stiffness_and_responses_match_the_twin(pair, seed):
    rng = np.random.default_rng(seed)
    base, twin_base = pair
    vals = _random(base, rng)
    model = base.with_params(**vals)
    freq = np.geomspace(2.0, 300.0, 11)
    fr = model.frequency_response(freq=freq)
    for i, f in enumerate(freq):
        w = 2 * np.pi * f
        ref = _twin_at(twin_base, vals, w)
        assert _rel(model.dynamic_stiffness(w), ref.dynamic_stiffness(w)) < TOL
        fr_ref = ref.frequency_response(freq=[f])
        assert _rel(fr.y1[i], fr_ref.y1[0]) < TOL
        assert _rel(fr.rms[i], fr_ref.rms[0]) < TOL


def test_batched_sweep_kernel_matches_the_single_set_one(pair):
    """response_batch (the sweep's kernel, parallel over sets) against frequency_response of
    each set: the frequency-dependent path runs inside the batched kernels too."""
    rng = np.random.default_rng(7)
    base = pair[0]
    k = base.kernels
    sets = [base.with_params(**_random(base, rng)) for _ in range(4)]
    P = np.array([s.params.array() for s in sets])
    omega = 2 * np.pi * np.geomspace(3.0, 250.0, 19)
    u = base.input_vector(10.0)
    positions = np.arange(k.NOUTPUT, dtype=np.int64)
    shape = (len(sets), omega.size, positions.size)
    re, im, rms = np.empty(shape), np.empty(shape), np.empty(shape)
    k.response_batch(omega, P, u, positions, re, im, rms)
    y1 = np.empty((omega.size, k.NOUTPUT), dtype=np.complex128)
    y0, y2 = np.empty((omega.size, k.NOUTPUT)), np.empty_like(y1)
    for s, m in enumerate(sets):
        k.frequency_response(omega, m.params.array(), u, y1, y0, y2)
        assert _rel(re[s] + 1j * im[s], y1) < TOL
        fr = m.frequency_response(omega=omega, force=10.0)  # displacement outputs: no rate part
        lin = [i for i, kind in enumerate(m.output_kinds) if kind == "displacement"]
        assert _rel(rms[s][:, lin], fr.rms[:, lin]) < TOL


def test_hysteretic_loss_changes_the_response(pair):
    """The check above can fail: without the loss factor the response differs by far more
    than the tolerance."""
    base = pair[0]
    f = [40.0]
    a = base.with_params(eta_mz=0.3).frequency_response(freq=f).y1
    b = base.with_params(eta_mz=0.0).frequency_response(freq=f).y1
    assert _rel(a, b) > 1e3 * TOL


def test_negative_loss_and_alpha_outside_the_unit_interval_refused(pair):
    base = pair[0]
    with pytest.raises(am.ActivemountError, match="eta_mz"):
        base.with_params(eta_mz=-0.1)
    for bad in (0.0, 1.0, 1.5):
        with pytest.raises(am.ActivemountError, match="alpha_mx.*0, 1"):
            base.with_params(alpha_mx=bad)


# --- hydraulic mount: the inertia track against a lumped fluid network ------------------------
def _network_stiffness(v: dict, w: np.ndarray, decoupler: bool) -> np.ndarray:
    """k*(w) of the hydraulic mount as an acoustic network, computed independently of the
    derivation: the piston pumps the volume velocity i w A_p d into the upper chamber (a
    compliance C1 to the reference), which drains through the track (inertance m_t / A_t^2,
    resistance R_t / A_t^2) — in parallel with the decoupler when there is one — into the
    lower chamber (C2); the mount's force is k d + i w c d + A_p p1."""
    def branch(m, R, A):
        return 1j * w * m / A**2 + R / A**2

    z = branch(v["m_tr"], v["R_tr"], v["A_tr"])
    if decoupler:
        zd = branch(v["m_dc"], v["R_dc"], v["A_dc"])
        z = z * zd / (z + zd)
    z_below = z + 1 / (1j * w * v["C_2"])
    p1_per_q = 1 / (1j * w * v["C_1"] + 1 / z_below)
    return v["k_s"] + 1j * w * v["c_s"] + v["A_p"] ** 2 * 1j * w * p1_per_q


@pytest.mark.parametrize("seed", [11, 12, 13])
def test_hydraulic_dynamic_stiffness_matches_the_network(pair, seed):
    """The element's dynamic stiffness (frf's dynamic-stiffness, from the derived fluid DOFs)
    against the network: both are exact, so to round-off (1e-9 of the largest value)."""
    rng = np.random.default_rng(seed)
    base = pair[0]
    names = ("m_tr", "R_tr", "A_p", "A_tr", "C_1", "C_2", "m_dc", "R_dc", "A_dc", "k_s", "c_s")
    vals = {n: base.params[n] * float(rng.uniform(0.5, 2.0)) for n in names}
    model = base.with_params(**vals)
    f = np.geomspace(0.5, 200.0, 60)
    got = element_dynamic_stiffness(model, "sf", f)
    ref = _network_stiffness(vals, 2 * np.pi * f, decoupler=True)
    z = list(got.outputs).index("sf.z")
    assert _rel(got.values[:, z], ref) < 1e-9


def test_hydraulic_notch_and_peak_at_their_closed_forms(pair):
    """Without the decoupler and with little track resistance, |k*| has its notch at
    w_n^2 = (k S + A_p^2 A_t^2 / (C1 C2)) / (m_t (k + A_p^2 / C1)) and its peak at the
    track resonance w_p^2 = S / m_t, S = A_t^2 (1/C1 + 1/C2) (the undamped closed forms;
    the small damping moves them by well under the 0.5 % grid-and-damping tolerance)."""
    base = pair[0]
    v = {n: base.params[n] for n in ("k_s", "A_p", "A_tr", "C_1", "C_2", "m_tr")}
    model = base.with_params(R_tr=0.05, c_s=0.0, R_dc=1e9)  # a decoupler that does not flow
    S = v["A_tr"] ** 2 * (1 / v["C_1"] + 1 / v["C_2"])
    wn = np.sqrt((v["k_s"] * S + v["A_p"] ** 2 * v["A_tr"] ** 2 / (v["C_1"] * v["C_2"]))
                 / (v["m_tr"] * (v["k_s"] + v["A_p"] ** 2 / v["C_1"])))
    wp = np.sqrt(S / v["m_tr"])
    assert wn < wp  # the notch comes first
    f = np.linspace(0.5 * wn, 1.5 * wp, 40001) / (2 * np.pi)
    got = element_dynamic_stiffness(model, "sf", f)
    mag = np.abs(got.values[:, list(got.outputs).index("sf.z")])
    notch = 2 * np.pi * f[np.argmin(mag[f < wp / (2 * np.pi)])]
    peak = 2 * np.pi * f[np.argmax(mag)]
    assert abs(notch / wn - 1) < 5e-3 and abs(peak / wp - 1) < 5e-3


def test_hysteretic_and_fractional_element_stiffness_closed_forms(pair):
    m = pair[0]
    f = np.geomspace(1.0, 500.0, 30)
    w = 2 * np.pi * f
    mf = element_dynamic_stiffness(m, "mf", f)
    ref = m.params["k_mz"] * (1 + 1j * m.params["eta_mz"])
    assert _rel(mf.values[:, list(mf.outputs).index("mf.z")], np.full(f.size, ref)) < 1e-12
    mr = element_dynamic_stiffness(m, "mr", f)
    a = m.params["alpha_mx"]
    ref = m.params["k_mx"] + m.params["cf_mx"] * (1j * w) ** a
    assert _rel(mr.values[:, list(mr.outputs).index("mr.x")], ref) < 1e-12


def test_time_domain_refuses_frequency_dependent_axes(pair):
    with pytest.raises(am.ActivemountError, match="topology: .*mf.z \\(hysteretic\\)"):
        am.state_space(pair[0], "linear")


def test_cli_frequency_domain_runs_and_time_domain_refuses_in_one_line(cli):
    code, out, err = cli("response", "--topology", MODELS, "--freq", "40", "--json")
    assert code == 0, err
    doc = json.loads(out)
    assert doc["topology"] == "cab-mount-models"
    code, out, err = cli("simulate", "--topology", MODELS, "--freq", "40")
    assert code == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and "hysteretic" in err
