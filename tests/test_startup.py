"""A fast first answer: what a fresh process imports and compiles (no timings here).

Each probe runs in a subprocess (this process has compiled and imported much more by the
time it runs) with its own empty NUMBA_CACHE_DIR, so it sees a cold first command.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

import activemount
from activemount._kernels import INTERPRETED_CALLS
from activemount._kernels.binding import interpreted
from activemount.timedomain import signals
from activemount.timedomain import simulate as timesim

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


def test_command_table_is_what_the_commands_define():
    """``activemount --help`` lists the command table without importing a command module;
    each command's module defines it (parser and handler), and its docstring's first line is
    the table's summary."""
    import inspect

    from activemount.cli import build_parser, handler
    from activemount.cli.registry import COMMANDS, module_of

    def sub(ap, name):
        action = next(a for a in ap._actions if getattr(a, "choices", None)
                      and name in a.choices)
        return action.choices[name]

    listing = build_parser()
    for name, command in COMMANDS.items():
        assert name in module_of(name).COMMANDS, name
        assert inspect.getdoc(handler(name)).splitlines()[0] == command.summary, name
        own = build_parser(name)
        assert sub(own, name).description, name  # the docstring's paragraphs
        assert sub(listing, name).format_help() != sub(own, name).format_help()
    proc = subprocess.run([sys.executable, "-c", (
        "import sys\nfrom activemount.cli import build_parser\n"
        "from activemount.cli.registry import COMMANDS\n"
        "build_parser().format_help()\n"
        "print(sorted({c.module for c in COMMANDS.values()} & set(sys.modules)))")],
        capture_output=True, text=True, check=True)
    assert proc.stdout.strip() == "[]"


def same_bits(a, b) -> bool:
    """Equal to the bit, the sign of a zero included (it flips a phase of 180 deg to -180
    deg): same dtype, shape, nan positions and bytes elsewhere (a nan's sign and payload,
    which no output shows, may differ)."""
    a, b = np.asarray(a), np.asarray(b)
    if a.dtype != b.dtype or a.shape != b.shape:
        return False
    fa, fb = a.view(float) if a.dtype == complex else a, b.view(float) if b.dtype == complex else b
    nan = np.isnan(fa)
    return np.array_equal(nan, np.isnan(fb)) and fa[~nan].tobytes() == fb[~nan].tobytes()


CLOSED_FORM_TOPOLOGIES = [t for t in activemount.available_topologies()
                          if activemount.kernels(t).HAS_CLOSED_FORM]


@pytest.mark.parametrize("topology", CLOSED_FORM_TOPOLOGIES)
def test_interpreted_closed_form_is_bit_identical(topology):
    """The generated closed form run as plain Python (what ``Model.dof_response`` answers the
    first calls of a process with) gives the compiled kernel's bits exactly, on seeded random
    physical parameters, random complex inputs and frequencies from 1 mHz to 1 MHz."""
    from test_kernels import random_models

    k = activemount.kernels(topology)
    solve = interpreted(k.module.closed_form_solve)
    rng = np.random.default_rng(1212)
    freqs = np.concatenate([[400.0], rng.uniform(1.0, 3000.0, 12), [1e-3, 0.5, 2e4, 1e6]])
    n = 0
    for m in random_models(topology, seed=12, n=8):
        p, c = m.params.array(), m.coefficients
        for f in freqs:
            w = 2 * np.pi * f
            u = rng.normal(size=k.NINPUT) + 1j * rng.normal(size=k.NINPUT)
            want = np.empty(k.NDOF, complex)
            k.dof_response_closed_form(w, p, u, want)
            got = [0j] * k.NDOF
            solve(float(w), c.tolist(), u.tolist(), {}, got)
            assert same_bits(np.array(got), want), (topology, f)
            n += 1
    assert n == 8 * freqs.size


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


def test_sampled_sines_are_the_signal_values():
    """simulate() samples sines in one compiled pass: the values of
    :class:`activemount.signals.Sine` on the row times to the rounding of Sine's own argument
    (<= 2 eps |omega t + phase|, plus 4e-15 for the pass's own error, bounded against mpmath in
    test_timesim) and the sample times k / fs exactly; other signals as they evaluate
    themselves."""
    names = ("W", "f_ac1", "f_x")
    inputs = {"W": signals.sine(10.0, 400.0), "f_ac1": signals.sine(2.5, 1234.5, 0.7),
              "f_x": signals.am(5.0, 400.0, 20.0)}
    for fs, stride, nt in ((15000.0, 2, 6001), (12345.0, 1, 777)):
        rows = stride * (nt - 1) + 3
        timepts, u = timesim._sample_inputs(names, inputs, fs, stride, nt, rows)
        assert np.array_equal(timepts, np.arange(nt) / fs)
        t_rows = np.arange(rows) / (fs * stride)
        for j, n in enumerate(names):
            sig = inputs[n]
            if isinstance(sig, signals.Sine):
                arg = np.abs(2 * np.pi * sig.freq_hz * t_rows + sig.phase)
                bound = sig.amplitude * (2 * np.finfo(float).eps * arg + 4e-15)
                assert np.all(np.abs(u[:, j] - sig(t_rows)) <= bound), n
        assert np.array_equal(u[:, 2], inputs["f_x"](t_rows))


def test_numba_power_is_numbas_literal_power():
    """A real base to a literal power run as plain Python (:func:`interpreted` rewrites
    ``x**n`` to :func:`numba_power`) gives Numba's compiled bits: integer n the unrolled
    product of squares, inverted for n < 0, and the float exponents LLVM simplifies (2.0,
    -1.0, 0.5) as it does, any other float exponent as C pow; CPython's own ``x**2`` (C
    ``pow``) differs from it in the last bit for some of these x, so the rewrite is what
    makes them equal."""
    from numba import njit

    def powers(x, out):
        out[0] = x**2
        out[1] = x**(-2)
        out[2] = x**3
        out[3] = x ** -1
        out[4] = x**5
        out[5] = -x**4 + (x + 1.0)**2
        out[6] = x**0
        out[7] = x**7
        out[8] = x**(2) * x ** (-3) - x**2.0
        out[9] = x**-1.0 + x**0.5 - abs(x)**(-0.5) + x**3.0 + abs(x)**1.5

    compiled = njit(error_model="numpy")(powers)
    plain = interpreted(compiled)
    assert plain.__code__ is not powers.__code__
    rng = np.random.default_rng(5)
    xs = np.concatenate([rng.uniform(-3.0, 3.0, 4000),
                         np.exp(rng.uniform(-700.0, 700.0, 2000)) * rng.choice([-1, 1], 2000),
                         [5e-324, -2.5e-310, 1e155, 1e-155, 1.0, -1.0, 0.5, np.inf, -np.inf,
                          np.nan]])
    want, got = np.empty(10), np.empty(10)
    cpython_differs = compared = 0
    with np.errstate(all="ignore"):
        for x in xs.tolist():
            try:
                compiled(x, want)
                raised = False
            except ZeroDivisionError:  # 0**(-n): Numba's inversion raises too
                raised = True
            try:
                plain(x, got)
            except ArithmeticError:  # where the kernel raised or returned inf/nan
                assert raised or not np.all(np.isfinite(want)), x
                continue
            assert not raised, x
            assert same_bits(got, want), x
            compared += 1
            cpython_differs += abs(x) < 3.0 and x**2 != want[0]
    assert compared > 4500  # the 4000 in (-3, 3) and most of the rest
    assert cpython_differs > 0


@pytest.mark.parametrize("topology", activemount.available_topologies())
def test_interpreted_coefficients_are_bit_identical(topology):
    """The generated coefficients as plain Python (what Model builds its geometry from,
    :meth:`KernelSet.coefficient_vector`) are the compiled ``coefficients`` bit for bit, on the
    defaults and seeded random physical parameters."""
    from test_kernels import random_models

    k = activemount.kernels(topology)
    plain = interpreted(k.module.coefficients)
    for m in [activemount.Model(topology), *random_models(topology, seed=21, n=8)]:
        p = m.params.array()
        want, got = np.empty(k.NCOEF), np.empty(k.NCOEF)
        k.coefficients(p, want)
        plain(p.tolist(), got)
        assert same_bits(got, want)
        assert same_bits(m.coefficients, want)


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


def test_interpreted_coefficient_jacobian_is_bit_identical():
    """The generated dc/dp (with its ``x**(-2)`` terms) as plain Python is the compiled
    kernel bit for bit on seeded random parameters."""
    from test_kernels import random_models

    k = activemount.kernels("paper-5dof")
    plain = interpreted(k.module.coefficient_jacobian)
    for m in random_models("paper-5dof", seed=22, n=8):
        p = m.params.array()
        want, got = np.empty((k.NPARAM, k.NCOEF)), np.empty((k.NPARAM, k.NCOEF))
        k.coefficient_jacobian(p, want)
        plain(p.tolist(), got)
        assert same_bits(got, want)


@pytest.mark.parametrize("topology", activemount.available_topologies())
def test_response_grid_blocks_are_the_kernel_bit_for_bit(topology):
    """:meth:`KernelSet.response_grid`'s small-grid path (the compiled block solver in a
    Python loop, the force vector and the pivoting re-solves as plain Python) gives
    ``frequency_response``'s bits exactly, on seeded random parameters and inputs, grids of
    1 to 3 blocks and partial blocks, from 0.1 Hz to 100 kHz."""
    from test_kernels import random_input, random_models

    k = activemount.kernels(topology)
    rng = np.random.default_rng(1213)
    for i, m in enumerate(random_models(topology, seed=13, n=6)):
        _, _, u = random_input(m, rng)
        nw = (1, 5, k.WBLOCK, k.WBLOCK + 1, 2 * k.WBLOCK + 7, 3 * k.WBLOCK)[i]
        omega = 2 * np.pi * np.exp(rng.uniform(np.log(0.1), np.log(1e5), nw))
        _assert_blocks_equal_kernel(k, omega, m.params.array(), m.coefficients, u)


def test_response_grid_blocks_re_solve_a_zero_pivot_as_the_kernel():
    """At an exactly zero pivot of the symmetric elimination (test_kernels'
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
