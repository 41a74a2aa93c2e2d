"""activemount.sweep.spec: the SweepSpec's rules, its resolution against a model, the key."""

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import LOAD_CELL

import activemount as am
from activemount.errors import ActivemountError
from activemount.model.loads import Loads
from activemount.studies.hong2024.cases import CASE_LABELS, CASES
from activemount.sweep import ComputeOptions, OrderSweep, SweepSpec, sweep
from activemount.sweep.spec import ResolvedSweep, variables


def test_vary_and_positions_are_normalised_and_idempotent():
    a = SweepSpec({"k_m2z": "1e5:2e6:3", "m_1": 2.0}, positions="P1, P4")
    b = SweepSpec(["k_m2z=1e5:2e6:3", "m_1=2.0"], positions=("P1", "P4"))
    assert a.vary == ("k_m2z=1e5:2e6:3", "m_1=2.0") and a.positions == ("P1", "P4")
    assert a == b and hash(a) == hash(b)
    assert SweepSpec(a.vary).vary == a.vary  # a spec's vary makes the same spec again
    assert SweepSpec(a.vary, positions="").positions is None  # all positions


@pytest.mark.parametrize("kw, message", [
    ({"quantity": "respons"}, "quantity: 'respons' is not one of response, control-force, "
                              "cases, modes (did you mean 'response'?)"),
    ({"sample": "LHS"}, "sample: 'LHS' is not one of grid, random, lhs"),
    ({"dtype": "float16"}, "dtype: 'float16' is not one of float64, float32"),
    ({"complex_as": "polar"}, "complex_as: 'polar' is not one of reim, magphase"),
    ({"count": 5}, "count: only with `sample` random or lhs"),
    ({"sample": "random"}, "count: random sampling needs `count` N with N >= 1"),
    ({"sample": "lhs", "count": 0}, "count: lhs sampling needs `count`"),
    ({"sample": "lhs", "count": True}, "count: lhs sampling needs `count`"),
    ({"force": float("inf")}, "force: must be finite, got inf"),
    ({"vary": ["k_m2z"]}, "vary: expected NAME=START:STOP:N[:log], got 'k_m2z'"),
    ({"vary": ["k_m2z=1:2:3", "k_m2z=3:4:5"]}, "vary: k_m2z is given twice"),
    ({"orders": (2,), "freq": "400"}, "freq: not used with `orders`"),
    ({"orders": (2,), "force": 3.0}, "force: not used with `orders`"),
])
def test_rules_without_a_model_are_one_line_errors_when_made(kw, message):
    kw = {"vary": {"k_m2z": "1e5:2e6:3"}, **kw}
    with pytest.raises(ActivemountError) as exc:
        SweepSpec(**kw)
    assert str(exc.value).startswith(message) and "\n" not in str(exc.value)


def test_resolve_gives_the_definition_in_si(m5):
    r = SweepSpec({"k_m2z": "0.1 kN/mm:2 kN/mm:4:log"}, "100:500:5").resolve(m5)
    assert isinstance(r, ResolvedSweep)
    assert [(v.name, v.start, v.stop, v.n, v.log) for v in r.vary] == \
        [("k_m2z", 1e5, 2e6, 4, True)]
    assert (r.freq.start, r.freq.stop, r.freq.n) == (100.0, 500.0, 5)
    assert r.positions == tuple(m5.outputs) and r.force == 10.0 and r.complex_as == "reim"
    assert "k_m2z" not in r.fixed and r.fixed["m_1"] == m5.params["m_1"]
    assert r.derivation_hash == m5.kernels.DERIVATION_HASH
    modes = SweepSpec({"k_m2z": "1e5:2e6:4"}, quantity="modes").resolve(m5)
    assert modes.positions == () and modes.freq.n == 1
    cases = SweepSpec({"k_m2z": "1e5:2e6:4"}, quantity="cases").resolve(m5)
    assert cases.complex_as == "magphase"  # the forces' default
    orders = SweepSpec({"rpm": "1200:6000:5"}, quantity="control-force",
                       orders=OrderSweep((2, 4))).resolve(m5)
    assert orders.quantity == "order-control" and orders.positions == ()
    assert orders.force == 10.0 and orders.actuator is None  # the key of every rpm sweep


@pytest.mark.parametrize("kw, message", [
    ({"vary": {"k_m2": "1:2:3"}}, "vary: unknown parameter 'k_m2' (did you mean 'k_m2z'?)"),
    ({"positions": "P1,P9"}, "positions: unknown position 'P9'"),
    ({"positions": "P1,P1"}, "positions: a position is given twice"),
    ({"quantity": "cases", "actuator": "f_ac9"}, "actuator: 'f_ac9' is not an actuator"),
    ({"freq": "0:400:3"}, "freq: frequencies must be > 0 Hz"),
    ({"freq": "100:400"}, "freq: expected START:STOP:N[:log], got '100:400'"),
    ({"vary": {"m_1": "-1:2:3"}}, "vary['m_1']: mass must be > 0, got -1"),
    ({"vary": {"rpm": "1200:6000:3"}}, "vary['rpm']: is the engine speed and needs `orders`"),
])
def test_rules_of_the_model_are_one_line_errors_when_resolved(m5, kw, message):
    spec = SweepSpec(**{"vary": {"k_m2z": "1e5:2e6:3"}, **kw})
    with pytest.raises(ActivemountError) as exc:
        spec.resolve(m5)
    assert str(exc.value).startswith(message) and "\n" not in str(exc.value)


def test_cases_need_the_topology_to_declare_them():
    spec = SweepSpec({"k_em1z": "1e5:2e6:2"}, quantity="control-force")
    with pytest.raises(ActivemountError, match=r"needs zeroing cases \(\[\[cases\]\] in the "
                                               r"topology file\) and powertrain-3d has none"):
        spec.resolve(am.Model("powertrain-3d"))


def test_the_key_names_the_result_and_nothing_else(m5):
    base = SweepSpec({"k_m2z": "1e5:2e6:3"}, "100:500:5")
    key = base.resolve(m5).key()
    assert key == SweepSpec(["k_m2z=1e5:2e6:3"], "100:500:5", force=10.0).resolve(m5).key()
    others = [dataclasses.replace(base, **kw) for kw in (
        {"freq": "100:500:6"}, {"positions": "P1"}, {"force": 3.0}, {"dtype": "float32"},
        {"complex_as": "magphase"}, {"quantity": "cases"}, {"vary": {"k_m2z": "1e5:2e6:4"}})]
    keys = {s.resolve(m5).key() for s in others}
    assert len(keys) == len(others) and key not in keys
    assert base.resolve(m5.with_params(m_1=2.5)).key() != key  # a fixed parameter


def test_variables_per_quantity():
    assert variables("response", "reim") == {"response_re_m": ("position",),
                                             "response_im_m": ("position",),
                                             "rms_m": ("position",)}
    assert set(variables("cases", "magphase")) == {"force_amplitude_n", "force_phase_deg",
                                                   "rms_before_m", "rms_after_m"}
    assert variables("modes", "reim") == {"natural_frequency_hz": ("mode",),
                                          "damping_ratio": ("mode",)}
    assert variables("order-response", "reim")["response_re_m"] == ("order", "position")


QUIET = ComputeOptions(progress=False)


@pytest.mark.parametrize("vary,freq,needle", [
    ({"k_m2": "1:2:3"}, "400", "did you mean 'k_m2z'"),
    ({"k_m2z": "2e6:1e5:3"}, "400", "reversed"),
    ({"k_m2z": "1e5:1e5:3"}, "400", "reversed"),
    ({"k_m2z": "1e5:2e6:0"}, "400", "N must be >= 1"),
    ({"k_m2z": "0:2e6:3:log"}, "400", "log scale"),
    ({"k_m2z": "1e5:2e6"}, "400", "START:STOP:N"),
    ({"k_m2z": "1e5:2e6:x"}, "400", "integer"),
    ({"m_1": "-1:2:3"}, "400", "must be > 0"),
    ({"m_1": "1 parsec:2 kg:3"}, "400", "not a mass"),
    ({"k_m2z": "1e5:2e6:3"}, "0:400:3", "> 0 Hz"),
])
def test_bad_ranges(m5, vary, freq, needle):
    with pytest.raises(ActivemountError, match=needle) as exc:
        sweep(m5, SweepSpec(vary, freq), compute=QUIET)
    assert "\n" not in str(exc.value)


def test_the_runtime_sweep_imports_no_study():
    code = ("import importlib, pkgutil, sys, activemount.sweep as s; "
            "[importlib.import_module(m.name) for m in pkgutil.iter_modules(s.__path__, "
            "'activemount.sweep.')]; "
            "print(sorted(m for m in sys.modules if m.startswith('activemount.studies')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == "[]"


def test_cases_sweep_uses_the_declared_cases_and_labels():
    ds = sweep(am.Model("paper-5dof"), SweepSpec(["k_m2z=1e5:2e6:2"], "400", quantity="cases"),
               compute=ComputeOptions(progress=False))
    assert list(ds["case"].values) == sorted(CASES)
    assert list(ds["case_target"].values) == [CASES[c] for c in sorted(CASES)]
    assert ds.attrs["case_labels"] == json.dumps(CASE_LABELS)
    assert np.isfinite(ds["rms_after_m"].values).all()


def test_a_topology_without_cases_is_a_one_line_error(cli):
    code, out, err = cli("sweep", "-t", "powertrain-3d", "--quantity", "cases", "--vary",
                         "k_em1z=1e5:2e6:2", "--freq", "400", "--no-progress")
    assert code == 2 and out == ""
    assert err.strip().count("\n") == 0 and "has none" in err and "Traceback" not in err


def test_sweep_drives_the_loads_it_is_given():
    """``loads`` on a user topology (a force and a moment, a quarter period apart): the
    stored RMS is the model's response to both at every grid point (1e-12: the same
    kernels, batched); the default (no loads, no freq) is the declared input and frequency,
    and the key of a default sweep does not change (stores of earlier sweeps resume)."""
    v4 = am.Model(str(Path(__file__).parents[1] / "data" / "v4_cradle.toml"))
    drives = ["F_2nd=10", "T_roll=50 N*m@90"]
    quiet = ComputeOptions(progress=False)
    ds = sweep(v4, SweepSpec({"theta_f": "20 deg:60 deg:2"}, "80:120:2", loads=drives),
               compute=quiet)
    for i, v in enumerate(ds["theta_f"].values):
        ref = v4.with_params(theta_f=float(v)).frequency_response(
            freq=[80.0, 120.0], loads=Loads.parse(drives)).rms
        assert np.allclose(ds["rms_m"].values[i], ref, rtol=1e-12, atol=0)
    spec = SweepSpec({"theta_f": "20 deg:60 deg:2"}).resolve(v4)
    assert spec.freq.start == 100.0 and spec.force == 10.0 and spec.loads == ()
    m5 = am.Model()
    assert SweepSpec({"k_m1z": "2e6:3e6:2"}).resolve(m5).key() == SweepSpec(
        {"k_m1z": "2e6:3e6:2"}, "400", force=10.0).resolve(m5).key()
    with pytest.raises(ActivemountError, match="force"):
        SweepSpec({"theta_f": "20 deg:60 deg:2"}, force=3.0, loads=drives).resolve(v4)


def test_zeroing_lanes_refuse_force_targets_and_positions(tmp_path):
    """The compiled zeroing lanes (cases, control-force) read the displacement map alone: a
    declared case whose target is a transmitted force, or a force position, is refused by
    name (activemount control solves them); a response sweep takes them."""
    text = (Path(LOAD_CELL).read_text()
            + '\n[[cases]]\ntarget = "lc_total"\nactuator = "f_act"\nlabel = "total force"\n')
    path = tmp_path / "load_cell_cases.toml"
    path.write_text(text)
    model = am.Model(str(path))
    with pytest.raises(ActivemountError, match="^quantity: lc_total is a velocity, "
                                               "acceleration or force output; cases"):
        SweepSpec({"k_r": "1e5:2e5:2"}, "40", quantity="cases").resolve(model)
    spec = SweepSpec({"k_r": "1e5:2e5:2"}, "40", positions=("lc_total",))
    assert spec.resolve(model).positions == ("lc_total",)
