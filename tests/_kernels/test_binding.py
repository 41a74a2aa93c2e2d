"""activemount._kernels.binding: plain functions rebound to a topology's generated pieces.

The generated closed forms, coefficients and their Jacobian run as plain Python
(:func:`interpreted`) give the compiled kernels' bits; Numba's cache is keyed per topology
and per file a kernel inlines.  The probes run in subprocesses with their own empty
NUMBA_CACHE_DIR, so they see a cold first command."""

from __future__ import annotations

import os
import sys

import numpy as np
import pytest
from conftest import random_models

import activemount
from activemount._kernels.binding import interpreted

from .conftest import same_bits

# --- Numba's cache: loaded across processes, never across topologies --------------------------

CACHE_PROBE = """
import json, sys
import numpy as np
import activemount as am
out = {}
for name in sys.argv[1:]:
    m = am.Model(name)
    k = m.kernels
    u = np.arange(1.0, k.NINPUT + 1) + 0.5j
    b0 = np.full(k.NDOF, np.nan, complex)
    k.force_vector(m._coef, u, b0)
    st = k.force_vector.stats
    out[name] = {"b0": [[z.real, z.imag] for z in b0], "ref": [[z.real, z.imag] for z in m.B @ u],
                 "tag": k.tag, "hits": sum(st.cache_hits.values()),
                 "misses": sum(st.cache_misses.values())}
print(json.dumps(out))
"""

COLLIDE_PROBE = """
import json, sys
import numpy as np
from activemount._kernels import binding, frequency
n, tag = int(sys.argv[1]), sys.argv[2]
fv = binding.bind({"force_vector": frequency.force_vector},
                  {"NDOF": n, "NINPUT": 1, "OFF_B": 0}, tag)["force_vector"]
b0 = np.full(n, np.nan, complex)
fv(np.arange(1.0, n + 1), np.ones(1, complex), b0)
st = fv.stats
print(json.dumps({"b0": [z.real for z in b0], "hits": sum(st.cache_hits.values())}))
"""

def _probe(code, args, cache_dir, cwd):
    import json
    import subprocess

    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache_dir))
    proc = subprocess.run([sys.executable, "-c", code, *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.splitlines()[-1])


def test_cache_is_loaded_across_processes_and_never_crosses_topologies(tmp_path):
    """paper-5dof and both-active have the same NDOF but different inputs (NINPUT, OFF_B):
    with one shared NUMBA_CACHE_DIR, the first process compiles each topology's
    ``force_vector``, the second (other order) loads both from the cache, and each still
    computes its own B u.  A control binds the same general kernel to two sizes under one
    tag: then the second process does load the first one's machine code (Numba keys on
    source, qualified name and bytecode, not globals) -- the collision the per-topology tag
    prevents."""
    cache = tmp_path / "numba-cache"
    first = _probe(CACHE_PROBE, ["paper-5dof", "both-active"], cache, tmp_path)
    second = _probe(CACHE_PROBE, ["both-active", "paper-5dof"], cache, tmp_path)
    assert first["paper-5dof"]["tag"] != first["both-active"]["tag"]
    for name in ("paper-5dof", "both-active"):
        a, b = first[name], second[name]
        assert (a["misses"], a["hits"]) == (1, 0), (name, a)  # compiled
        assert (b["misses"], b["hits"]) == (0, 1), (name, b)  # loaded from the cache
        assert a["tag"] == b["tag"]
        np.testing.assert_allclose(a["b0"], a["ref"], rtol=1e-15, atol=0)
        assert b["b0"] == a["b0"]
    assert len(first["both-active"]["b0"]) == len(first["paper-5dof"]["b0"])
    assert first["both-active"]["b0"] != first["paper-5dof"]["b0"]
    # control: one tag for two different topologies -> the second gets the first one's code
    small = _probe(COLLIDE_PROBE, ["2", "same"], cache, tmp_path)
    big = _probe(COLLIDE_PROBE, ["3", "same"], cache, tmp_path)
    assert small["b0"] == [1.0, 2.0] and big["hits"] == 1
    assert np.isnan(big["b0"][2]), ("Numba now keys its cache on globals; the per-topology "
                                    "tag is no longer what keeps entries apart")
    fresh = _probe(COLLIDE_PROBE, ["3", "own"], cache, tmp_path)
    assert fresh["b0"] == [1.0, 2.0, 3.0] and fresh["hits"] == 0


def test_online_kernel_cache_is_keyed_on_the_dense_step_it_inlines(tmp_path):
    """Numba's cache watches only a function's own file: the online FxLMS kernel (online.py)
    inlines the dense step of _kernels/stepping.py, so its name carries that file's token,
    and njit_keyed gives a new name, hence a new cache entry, when a keyed file changes."""
    from activemount._kernels import binding, stepping
    from activemount.adaptive import online

    token = binding.source_token(stepping.__file__)[:16]
    assert online.online_fxlms_kernel.py_func.__qualname__ == f"_online_fxlms__{token}"
    src = tmp_path / "helper.py"
    src.write_text("x = 1\n")

    def f(a):
        return a + 1

    first = binding.njit_keyed(f, src)
    src.write_text("x = 2\n")
    second = binding.njit_keyed(f, src)
    assert first.py_func.__qualname__ != second.py_func.__qualname__
    assert first.py_func(1) == second.py_func(1) == 2  # the same code (nothing compiled)


CLOSED_FORM_TOPOLOGIES = [t for t in activemount.available_topologies()
                          if activemount.kernels(t).HAS_CLOSED_FORM]


@pytest.mark.parametrize("topology", CLOSED_FORM_TOPOLOGIES)
def test_interpreted_closed_form_is_bit_identical(topology):
    """The generated closed form run as plain Python (what ``Model.dof_response`` answers the
    first calls of a process with) gives the compiled kernel's bits exactly, on seeded random
    physical parameters, random complex inputs and frequencies from 1 mHz to 1 MHz."""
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
    k = activemount.kernels(topology)
    plain = interpreted(k.module.coefficients)
    for m in [activemount.Model(topology), *random_models(topology, seed=21, n=8)]:
        p = m.params.array()
        want, got = np.empty(k.NCOEF), np.empty(k.NCOEF)
        k.coefficients(p, want)
        plain(p.tolist(), got)
        assert same_bits(got, want)
        assert same_bits(m.coefficients, want)


def test_interpreted_coefficient_jacobian_is_bit_identical():
    """The generated dc/dp (with its ``x**(-2)`` terms) as plain Python is the compiled
    kernel bit for bit on seeded random parameters."""
    k = activemount.kernels("paper-5dof")
    plain = interpreted(k.module.coefficient_jacobian)
    for m in random_models("paper-5dof", seed=22, n=8):
        p = m.params.array()
        want, got = np.empty((k.NPARAM, k.NCOEF)), np.empty((k.NPARAM, k.NCOEF))
        k.coefficient_jacobian(p, want)
        plain(p.tolist(), got)
        assert same_bits(got, want)
