"""activemount._kernels: the KernelSet of a topology, built once per process, compiled lazily.

What a fresh process compiles (no timings here) is probed in a subprocess with its own empty
NUMBA_CACHE_DIR; the interpreted paths of a KernelSet give the compiled kernels' bits."""

from __future__ import annotations

import importlib
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import random_input, random_models

import activemount
from activemount import Model
from activemount._kernels import INTERPRETED_CALLS
from activemount._kernels.binding import interpreted

from .conftest import load_dense, same_bits


def test_kernel_sets_are_shared_and_complete(top):
    """activemount.kernels(topology) is Model.kernels: the generated constants and functions
    plus every general kernel the runtime and benchmarks call, built once per process."""
    k = activemount.kernels(top)
    assert k is Model(top).kernels is Model(top).with_params().kernels
    gen = importlib.import_module(f"activemount.generated.{top.replace('-', '_')}")
    assert k.coefficients is gen.coefficients and k.OFF_K == gen.OFF_K
    for name in ("coefficients", "compliance", "dof_response", "dynamic_stiffness",
                 "frequency_response", "frequency_response_batch", "response_batch",
                 "cases_batch", "natural_frequencies_batch", "state_space", "simulate_dense",
                 "simulate_modal", "simulate_blocks_zoh", "simulate_blocks_quadratic",
                 "adaptive_blocks_zoh"):
        assert callable(getattr(k, name)), name
    with pytest.raises(activemount.ActivemountError, match="nope"):
        activemount.kernels("nope")


def test_kernel_tag_follows_the_generated_source(tmp_path):
    """A re-derived topology (any change of its generated module's text) gets a new tag, so
    its kernels never load the machine code of the previous derivation."""
    from activemount._kernels import KernelSet

    mod = load_dense(tmp_path)
    tag = KernelSet(mod, cache=False).tag
    assert tag.startswith("dense7_") and KernelSet(mod, cache=False).tag == tag
    path = Path(mod.__file__)
    path.write_text(path.read_text(encoding="utf-8") + "\n# re-derived\n", encoding="utf-8")
    assert KernelSet(mod, cache=False).tag != tag


HEAVY = ("xarray", "pint", "matplotlib", "dask", "distributed", "pandas", "scipy.signal",
         "sympy", "jinja2")

PROBE = r"""
import json, sys
import activemount
imported = [m for m in json.loads(sys.argv[1]) if m in sys.modules]
m = activemount.Model(sys.argv[2])
fr = m.frequency_response(freq=[400.0])
k = m.kernels
compiled = sorted(n for n, v in vars(k).items() if getattr(v, "signatures", None))
gen = sorted(n for n, v in vars(k.module).items() if getattr(v, "signatures", None))
from activemount.studies.hong2024.cases import run_cases
cases = run_cases(m)
after = sorted(n for n, v in vars(k).items() if getattr(v, "signatures", None))
after_gen = sorted(n for n, v in vars(k.module).items() if getattr(v, "signatures", None))
print(json.dumps({"imported_at_import": imported, "compiled": compiled, "generated": gen,
                  "rms": float(fr.rms[0, 0]), "compiled_after_cases": after,
                  "generated_after_cases": after_gen, "cases": len(cases),
                  "scipy_linalg": "scipy.linalg" in sys.modules}))
"""

@pytest.mark.parametrize("topology", ["paper"])
def test_model_and_response_compile_only_what_they_use(tmp_path, topology):
    """``import activemount`` pulls in none of the heavy optional libraries, and Model
    creation plus one response compile only the block solver of the response kernel (the
    coefficients, the force vector and the loop around the solver run as plain Python,
    :meth:`KernelSet.response_grid`) and nothing else: no batch, cases, modal,
    time-stepping or closed-form kernel, no generated function on its own.  The paper's
    Cases 1-4 after it compile nothing more (their DOF gains come from the interpreted
    closed form), and none of it imports scipy.linalg (Numba's BLAS check is answered
    without it)."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"))
    proc = subprocess.run([sys.executable, "-c", PROBE, json.dumps(HEAVY), topology],
                          env=env, cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    got = json.loads(proc.stdout.splitlines()[-1])
    assert got["imported_at_import"] == []
    # the block solver (a separate kernel: its own fastmath flags, so compiled to keep its bits)
    assert got["compiled"] == ["solve_sym_block"]
    assert got["generated"] == []
    assert got["rms"] > 0
    assert got["cases"] == 4
    assert got["compiled_after_cases"] == got["compiled"]
    assert got["generated_after_cases"] == got["generated"]
    assert got["scipy_linalg"] is False


def test_dof_phasors_interpreted_then_compiled():
    """``KernelSet.dof_phasors``: the interpreted closed form while few calls were made, the
    compiled kernel after :data:`INTERPRETED_CALLS` of them, and the kernel (with the numbers
    of ``p``) where CPython refuses the arithmetic (here a zero determinant from zero
    coefficients): the same bits every way."""
    m = activemount.Model("paper-5dof")
    k = m.kernels
    p, c, u = m.params.array(), m.coefficients, m.input_vector(10.0, {"f_ac1": 2 - 1j})
    w = 2 * np.pi * 400.0
    want = np.empty(k.NDOF, complex)
    k.dof_response_closed_form(w, p, u, want)
    saved = k._py_calls
    try:
        k._py_calls = 0
        if not k.dof_response.signatures:
            assert np.array_equal(k.dof_phasors(w, p, c, u), want)
            assert k._py_calls == 1
        with pytest.raises(ZeroDivisionError):
            interpreted(k.module.closed_form_solve)(w, [0.0] * k.NCOEF, u.tolist(), {},
                                                    [0j] * k.NDOF)
        assert np.array_equal(k.dof_phasors(w, p, np.zeros(k.NCOEF), u), want)
        k._py_calls = INTERPRETED_CALLS
        assert np.array_equal(k.dof_phasors(w, p, c, u), want)
        assert k._py_calls == INTERPRETED_CALLS and k.dof_response.signatures
    finally:
        k._py_calls = saved


COEFFICIENTS_PROBE = r"""
import sys
import numpy as np
import activemount
from activemount._kernels import INTERPRETED_CALLS
k = activemount.kernels("paper-5dof")
p = activemount.Model("paper-5dof").params.array()
assert k._py_coefficients == 1 and not k.coefficients.signatures
if sys.argv[1] == "degenerate":
    p[k.PARAM_NAMES.index("l_s2")] = -p[k.PARAM_NAMES.index("l_s1")]
else:
    k._py_coefficients = INTERPRETED_CALLS
got = k.coefficient_vector(p)
assert k.coefficients.signatures
want = np.empty(k.NCOEF)
k.coefficients(p, want)
assert np.array_equal(np.isnan(got), np.isnan(want))
assert got[~np.isnan(got)].tobytes() == want[~np.isnan(want)].tobytes()
print(int(np.all(np.isfinite(got))), k._py_coefficients)
"""


@pytest.mark.parametrize("case", ["degenerate", "budget"])
def test_coefficient_vector_interpreted_then_compiled(case):
    """:meth:`KernelSet.coefficient_vector` in a fresh process: plain Python for Model's call
    (nothing compiled), then the compiled kernel where CPython divides by zero (l_s1 + l_s2 =
    0: the kernel's inf/nan, which Model refuses with its degenerate-geometry error) or
    after :data:`INTERPRETED_CALLS` calls; the kernel's bits either way."""
    proc = subprocess.run([sys.executable, "-c", COEFFICIENTS_PROBE, case], capture_output=True,
                          text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    finite, calls = map(int, proc.stdout.split())
    assert (finite, calls) == ((0, 2) if case == "degenerate" else (1, INTERPRETED_CALLS))


@pytest.mark.parametrize("topology", activemount.available_topologies())
def test_response_grid_blocks_are_the_kernel_bit_for_bit(topology):
    """:meth:`KernelSet.response_grid`'s small-grid path (the compiled block solver in a
    Python loop, the force vector and the pivoting re-solves as plain Python) gives
    ``frequency_response``'s bits exactly, on seeded random parameters and inputs, grids of
    1 to 3 blocks and partial blocks, from 0.1 Hz to 100 kHz."""
    k = activemount.kernels(topology)
    rng = np.random.default_rng(1213)
    for i, m in enumerate(random_models(topology, seed=13, n=6)):
        _, _, u = random_input(m, rng)
        nw = (1, 5, k.WBLOCK, k.WBLOCK + 1, 2 * k.WBLOCK + 7, 3 * k.WBLOCK)[i]
        omega = 2 * np.pi * np.exp(rng.uniform(np.log(0.1), np.log(1e5), nw))
        _assert_blocks_equal_kernel(k, omega, m.params.array(), m.coefficients, u)


def test_response_grid_blocks_re_solve_a_zero_pivot_as_the_kernel():
    """At an exactly zero pivot of the symmetric elimination (test_frequency.py's
    test_sweep_flags_an_exact_zero_pivot) the small-grid path re-solves that frequency with
    partial pivoting as plain Python: the kernel's bits and count of re-solves."""
    m = activemount.Model("paper-5dof").with_params(c_m1z=0.0, c_m2z=0.0, m_1=1.0,
                                                    k_m1z=3.0e6, k_m2z=1.0e6)
    w0 = 2000.0
    omega = np.array([0.5 * w0, w0, 1.5 * w0, w0])
    nfb = _assert_blocks_equal_kernel(m.kernels, omega, m.params.array(), m.coefficients,
                                      m.input_vector(10.0, {"f_ac1": 1.5 - 0.5j}))
    assert nfb == 2


def test_response_grid_python_blocks_then_compiled():
    """:meth:`KernelSet.response_grid` of a fresh kernel set runs its first
    :data:`PY_BLOCKS` blocks through the Python loop (only the block solver compiled), then
    ``frequency_response``: the same bits both ways."""
    from activemount._kernels import PY_BLOCKS, KernelSet

    m = activemount.Model("paper")
    k = KernelSet(m.kernels.module)  # its own, uncompiled dispatchers
    omega = 2 * np.pi * np.linspace(10.0, 2000.0, 3 * k.WBLOCK + 2)
    p, c, u = m.params.array(), m.coefficients, m.input_vector(10.0, {"f_ac1": 1j})
    shape = (omega.size, k.NOUTPUT)
    first = np.empty(shape, complex), np.empty(shape), np.empty(shape, complex)
    k.response_grid(omega, p, c, u, *first)
    assert k._py_blocks == 4 and not k.frequency_response.signatures
    assert k.solve_sym_block.signatures
    k._py_blocks = PY_BLOCKS - 3
    then = np.empty(shape, complex), np.empty(shape), np.empty(shape, complex)
    k.response_grid(omega, p, c, u, *then)
    assert k.frequency_response.signatures and k._py_blocks == PY_BLOCKS - 3
    for a, b in zip(first, then, strict=True):
        assert same_bits(a, b)


def _assert_blocks_equal_kernel(k, omega, p, c, u) -> int:
    shape = (omega.size, k.NOUTPUT)
    want = np.empty(shape, complex), np.empty(shape), np.empty(shape, complex)
    got = np.empty(shape, complex), np.empty(shape), np.empty(shape, complex)
    nfb = k.frequency_response(omega, p, u, *want)
    assert k._response_blocks(omega, c, u, *got) == nfb
    for g, w in zip(got, want, strict=True):
        assert same_bits(g, w)
    return nfb


@pytest.mark.parametrize("name", ["paper", "powertrain-3d"])
def test_jacobian_matrix_is_the_compiled_jacobian_to_the_bit(name):
    """KernelSet.jacobian_matrix runs coefficient_jacobian as plain Python until it is
    compiled (the sketch's one-off use): the same bits as the compiled kernel."""
    model = activemount.Model(name)
    k = model.kernels
    p = model.params.array() * np.random.default_rng(3).uniform(0.8, 1.2, k.NPARAM)
    plain = k._plain("coefficient_jacobian")
    dc_py = np.zeros((k.NPARAM, k.NCOEF))
    plain(p, dc_py)
    np.testing.assert_array_equal(k.jacobian_matrix(p), dc_py)
    if name == "paper":  # compiled once here (7 s); powertrain-3d's 28 s compile is skipped
        dc = np.zeros_like(dc_py)
        k.coefficient_jacobian(p, dc)
        assert np.array_equal(dc, dc_py)
