"""Shared test helpers, each used by the tests of more than one module.

Fixtures need no import; a helper is imported by name (``from conftest import run``).
Helpers of one package's tests live in that package's ``conftest.py`` (tests/_kernels/,
tests/adaptive/, tests/measured/, tests/sweep/).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import sympy as sp
import xarray as xr
from hypothesis import strategies as hs

import activemount
import activemount as am
from activemount import Model
from activemount.cli import main
from activemount.timedomain.settings import RunSettings
from derivation.model import derive
from derivation.render import TOPOLOGY_DIR
from derivation.topology import load_topology


# --- the command line, in process -------------------------------------------------------------------
def run(capsys, *argv):
    """Run the CLI in-process: ``code, stdout, stderr = run(capsys, "frf", "--json")``
    (argparse usage errors exit through SystemExit)."""
    try:
        code = main([str(a) for a in argv])
    except SystemExit as exc:
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture
def cli(capsys):
    """:func:`run` bound to ``capsys``: ``code, stdout, stderr = cli("frf", "--json")``."""
    return lambda *argv: run(capsys, *argv)


def cli_json(capsys, *argv) -> dict:
    code = main([*argv, "--json"])
    out, err = capsys.readouterr()
    assert code == 0, err
    return json.loads(out)


def as_json(doc: dict) -> dict:
    """What the CLI prints: strict JSON (no NaN), tuples as lists."""
    return json.loads(json.dumps(doc, allow_nan=False))


def finite(doc) -> bool:
    """Every number in a JSON document is finite (None allowed)."""
    if isinstance(doc, dict):
        return all(finite(v) for v in doc.values())
    if isinstance(doc, list):
        return all(finite(v) for v in doc)
    return not isinstance(doc, float) or math.isfinite(doc)


# --- models the tests share (one per test module) ---------------------------------------------------
@pytest.fixture(scope="module")
def m5():
    return am.Model("paper-5dof")


@pytest.fixture(scope="module")
def mb():
    return am.Model("both-active")


@pytest.fixture(scope="module")
def p3d():
    return am.Model(P3D)


P3D = "powertrain-3d"
#: a user's topology file (not shipped, not the paper): 12 DOF, a force and a torque input,
#: four V mounts (two active), a roll restrictor, a cradle on four bushings
TR4CYL = str(Path(__file__).parent / "data" / "tr4cyl.toml")


@pytest.fixture(scope="module")
def tr4cyl():
    return am.Model(TR4CYL)

#: a test file (not the paper): an engine on a passive and an active mount on a subframe,
#: one excitation and one actuator; load cells under the mounts (the active one's reads the
#: actuator's force: a feedthrough); gravity declared along -z
LOAD_CELL = str(Path(__file__).parent / "data" / "load_cell.toml")


def load_cell_model(seed: int | None = None) -> Model:
    """The load-cell file's model, at seeded random parameters (x 0.6..1.6 of the defaults)
    unless ``seed`` is None."""
    model = Model(LOAD_CELL)
    if seed is None:
        return model
    rng = np.random.default_rng(seed)
    return model.with_params(**{n: model.params[n] * rng.uniform(0.6, 1.6)
                                for n in model.kernels.PARAM_NAMES})


def load_cell_outputs(model, omega: float, u: np.ndarray) -> dict:
    """The load-cell file's outputs at ``omega`` [rad/s] under the inputs ``u`` (F_eng, f_act)
    [N], from the physics written here: x = (K - w^2 M + i w C)^-1 B u (numpy), the mount
    deflections delta = uz(b) - uz(a) with uz = z - pitch x, the force on a mount's b side
    -(k + i w c) delta (the active mount's minus the actuator's force), the acceleration
    -w^2 x."""
    p = model.params
    Z = model.K - omega**2 * model.M + 1j * omega * model.C
    ez, eth, sz = np.linalg.solve(Z, model.B @ u)
    d_front = ez - eth * p["a"] - sz
    d_rear = ez + eth * p["b"] - sz
    f_front = -(p["k_f"] + 1j * omega * p["c_f"]) * d_front
    f_rear = -(p["k_r"] + 1j * omega * p["c_r"]) * d_rear - u[1]
    return {"lc_front": f_front, "lc_rear": f_rear, "lc_total": f_front + f_rear,
            "sub_z": sz, "d_rear": d_rear, "eng_az": -omega**2 * ez,
            "eng_front_z": ez - eth * p["a"]}


SENSORS = ("em1_subframe_z", "em2_subframe_z")
ACTS = ("f_em1", "f_em2")
#: both active mounts of powertrain-3d, the subframe-side sensors
MOUNTS = RunSettings(SENSORS, ACTS)


# --- seeded random physical parameters and the error measure of the kernel tests --------------------
TOPOLOGIES = activemount.available_topologies()
N_SETS = 20


RANGES = {"mass": (0.05, 5.0), "inertia": (1e-3, 0.1), "stiffness": (1e4, 1e7),
          "damping": (1.0, 500.0), "length": (0.01, 0.3),
          # overwritten below with a signed value bounded by the direct terms
          "coupling_stiffness": (1e4, 1e7), "coupling_damping": (1.0, 500.0),
          "inertia_product": (1e-3, 0.1),
          # piezo actuators: stacks from 0.1 to 10 N/V, 0.1 to 10 uF, amplifiers 0.5 to 20 kHz
          "force_per_voltage": (0.1, 10.0), "capacitance": (1e-7, 1e-5),
          "frequency": (500.0, 2e4),
          # element models (hysteretic, fractional, hydraulic)
          "loss_factor": (0.01, 0.5), "fractional_order": (0.1, 0.9),
          "fractional_damping": (10.0, 1e4), "area": (5e-4, 5e-3),
          "compliance": (1e-11, 1e-9)}


def rel_err(got, ref) -> float:
    got, ref = np.asarray(got), np.asarray(ref)
    return float(np.abs(got - ref).max() / max(np.abs(ref).max(), 1e-300))


def random_values(names, kinds, rng) -> dict:
    """Log-uniform values in RANGES; |zx coupling| <= 0.5 sqrt(z x) so K and C stay PSD."""
    kind_of = dict(zip(names, kinds, strict=True))
    vals = {}
    for n in names:
        lo, hi = RANGES[kind_of[n]]
        vals[n] = float(np.exp(rng.uniform(np.log(lo), np.log(hi))))
    for pre in ("k", "c"):
        for mount in ("m2", "m3"):
            zx = f"{pre}_{mount}zx"
            if zx in vals:
                bound = 0.5 * np.sqrt(vals[f"{pre}_{mount}z"] * vals[f"{pre}_{mount}x"])
                vals[zx] = float(rng.uniform(-1.0, 1.0) * bound)  # either sign
    # inertia products of either sign below 0.1 of every moment: J stays diagonally dominant
    inertia = [v for n, v in vals.items() if kind_of[n] == "inertia"]
    for n in names:
        if kind_of[n] == "inertia_product":
            vals[n] = float(rng.uniform(-1.0, 1.0) * 0.1 * min(inertia))
    return vals


def random_models(top: str, seed: int, n: int = N_SETS) -> list[Model]:
    rng = np.random.default_rng(seed)
    base = Model(top)
    k = base.kernels
    out = []
    for _ in range(n):
        vals = random_values(k.PARAM_NAMES, k.PARAM_KINDS, rng)
        if rng.random() < 0.5:
            out.append(base.with_params(**vals))
        else:
            params = activemount.Parameters(k.PARAM_NAMES, k.PARAM_KINDS, vals)
            out.append(Model(top, params))
    return out


def random_input(model: Model, rng) -> tuple[float, dict, np.ndarray]:
    force = float(rng.uniform(1.0, 20.0))
    controls = {a: complex(rng.normal(), rng.normal()) * 5.0 for a in model.actuators}
    return force, controls, model.input_vector(force, controls)


@pytest.fixture(scope="module", params=TOPOLOGIES)
def top(request):
    return request.param


# --- independent numpy paths ------------------------------------------------------------------------
FS = 15000.0


def _independent_path(model, actuator, sensor, f, fs=FS):
    """Secondary path [m/N] by a numpy solve of (K - w^2 M + i w C) q = B_a, then y = L q,
    times the zero-order hold's sinc(f/fs) e^{-i w T/2} (what a DAC-driven controller sees)."""
    w = 2 * np.pi * f
    q = np.linalg.solve(model.K - w**2 * model.M + 1j * w * model.C,
                        model.B[:, model.inputs.index(actuator)])
    y = (model.L @ q)[model.outputs.index(sensor)]
    return y * np.sinc(f / fs) * np.exp(-0.5j * w / fs)


def _undamped_mode_hz():
    m = am.Model("paper-5dof").with_params(c_m1z=0, c_m2z=0, c_m2x=0, c_m2zx=0, c_m3z=0,
                                           c_b1z=0, c_b2z=0)
    return m, m.modal.modes[0].freq_hz


# --- sweeps -----------------------------------------------------------------------------------------
def interrupt_at_chunk(monkeypatch, n):
    """Make the ``n``-th chunk evaluation in this process
    (``activemount.sweep.compute.evaluate_chunk``) raise KeyboardInterrupt, as Ctrl-C would;
    returns the real function, to put back."""
    from activemount.sweep import compute

    real, calls = compute.evaluate_chunk, {"n": 0}

    def interrupted(*a, **k):
        calls["n"] += 1
        if calls["n"] == n:
            raise KeyboardInterrupt
        return real(*a, **k)

    monkeypatch.setattr(compute, "evaluate_chunk", interrupted)
    return real


def _synthetic_sweep():
    """A dataset shaped as `activemount sweep --out` writes it (no long_name attributes)."""
    k = np.geomspace(1e5, 2e6, 4)
    f = np.geomspace(100.0, 2000.0, 6)  # ratio exactly 20: a log grid on a log axis
    rng = np.random.default_rng(0)
    rms = rng.uniform(1e-8, 1e-6, (4, 6, 2))
    ds = xr.Dataset({"rms_m": (("k_m2z", "freq", "position"), rms, {"units": "m"}),
                     "force_phase_deg": (("k_m2z", "freq"), rng.uniform(-180, 180, (4, 6)),
                                         {"units": "deg"})},
                    coords={"k_m2z": ("k_m2z", k, {"units": "N/m"}),
                            "freq": ("freq", f, {"units": "Hz"}), "position": ["P1", "P4"]},
                    attrs={"title": "activemount sweep of paper-5dof: response"})
    return ds


_NUM = hs.one_of(hs.sampled_from(["0", "1", "-1", "1e5", "2e6", "1e308", "-1e308", "1e-300",
                                  "nan", "inf", "-inf", "", " ", "x", "1e5 N/m", "2 kN/mm",
                                  "3 kg", "0x10", "1_000"]),
                 hs.floats(allow_nan=True, allow_infinity=True).map(repr))
_N = hs.sampled_from(["1", "2", "3", "0", "-2", "1.5", "x", "1000000000000", ""])
_RANGE = hs.one_of(
    hs.builds(lambda a, b, n, s: f"{a}:{b}:{n}{s}", _NUM, _NUM, _N,
              hs.sampled_from(["", ":log", ":lin", ":LOG", ":foo", ":"])),
    hs.builds(lambda a, b: f"{a}:{b}", _NUM, _NUM), _NUM,
    hs.text(alphabet=":0123456789.eE-+ logkNm/", max_size=16))


# --- topology files: a user's file, a hostile-input base, the paper's derived models ----------------
#: a two-body planar-in-3D system: an engine block (z, pitch) on two mounts on a subframe (z)
TINY = """
name = "tiny-user"
description = "a test topology written by tests/conftest.py"

[parameters]
m_e = { kind = "mass", default = "20 kg" }
J_e = { kind = "inertia", default = "0.4 kg*m**2" }
m_s = { kind = "mass", default = "5 kg" }
k_1 = { kind = "stiffness", default = "200 N/mm" }
k_2 = { kind = "stiffness", default = "150 N/mm" }
k_b = { kind = "stiffness", default = "800 N/mm" }
c_1 = { kind = "damping", default = "100 N*s/m" }
c_2 = { kind = "damping", default = "80 N*s/m" }
c_b = { kind = "damping", default = "300 N*s/m" }
a = { kind = "length", default = "200 mm" }
b = { kind = "length", default = "250 mm" }

[[bodies]]
name = "engine"
mass = "m_e"
inertia = "J_e"
dofs = { z = "e_z", pitch = "e_pitch" }

[[bodies]]
name = "sub"
mass = "m_s"
dofs = { z = "s_z" }

[points]
front = { body = "engine", x = "a" }
rear = { body = "engine", x = "-b" }
s_front = { body = "sub", x = "a" }
s_rear = { body = "sub", x = "-b" }
s_mid = { body = "sub" }

[[elements]]
name = "m1"
a = "front"
b = "s_front"
kz = "k_1"
cz = "c_1"

[[elements]]
name = "m2"
a = "rear"
b = "s_rear"
kz = "k_2"
cz = "c_2"

[[elements]]
name = "bush"
a = "s_mid"
b = "ground"
kz = "k_b"
cz = "c_b"

[[excitations]]
name = "F"
point = "front"
direction = "z"

[[actuators]]
name = "f_1"
element = "m1"
direction = "z"

[outputs]
front_z = "uz(front)"
rear_z = "uz(rear)"
sub_z = "uz(s_mid)"
"""


BASE = """
name = "base"
description = "one rotated mount"
[parameters]
m = { kind = "mass", default = 10.0 }
J = { kind = "inertia", default = 0.2 }
k = { kind = "stiffness", default = "100 N/mm" }
[[bodies]]
name = "body"
mass = "m"
inertia = { xx = "J", yy = "J", zz = "J" }
dofs = { x = "ex", y = "ey", z = "ez", roll = "rx", pitch = "ry", yaw = "rz" }
[points]
p = { body = "body", x = 0.1, y = 0.0, z = 0.2 }
[[elements]]
name = "mount"
a = "p"
b = "ground"
axes = [[1, 0, 0], [0, 1, 0], [0, 0, 1]]
kx = "k"
ky = "k"
kz = "k"
[[excitations]]
name = "F"
point = "p"
direction = "z"
[outputs]
P = "uz(p)"
"""


def edit(old: str, new: str, text: str = BASE) -> str:
    assert text.count(old) == 1, old
    return text.replace(old, new)


TOPOLOGY_FILES = {"paper": "paper.toml", "paper-5dof": "paper-5dof.toml",
                  "both-active": "both-active.toml"}


def S(name: str) -> sp.Symbol:
    return sp.Symbol(name, real=True)


@pytest.fixture(scope="module")
def models():
    return {name: derive(load_topology(TOPOLOGY_DIR / f)) for name, f in TOPOLOGY_FILES.items()}


def _random_values(model, rng) -> dict:
    ranges = {"mass": (0.05, 5.0), "inertia": (1e-3, 0.1), "stiffness": (1e4, 1e7),
              "damping": (1.0, 500.0), "length": (0.01, 0.3),
              "coupling_stiffness": (1e4, 1e7), "coupling_damping": (1.0, 500.0)}
    vals = {}
    for sym in model.params:
        kind = model.topology.parameters[str(sym)]
        lo, hi = ranges[kind]
        vals[sym] = float(np.exp(rng.uniform(np.log(lo), np.log(hi))))
    for pre in ("k", "c"):
        for mount in ("m2", "m3"):
            z, x = vals[S(f"{pre}_{mount}z")], vals[S(f"{pre}_{mount}x")]
            vals[S(f"{pre}_{mount}zx")] = float(rng.uniform(-0.5, 0.5) * np.sqrt(z * x))
    return vals
