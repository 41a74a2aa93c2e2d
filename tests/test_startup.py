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
from activemount import signals, timesim
from activemount._kernels import INTERPRETED_CALLS
from activemount._kernels.binding import interpreted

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
    creation plus one response compile the response kernel and the generated pieces it
    calls (coefficients for Model's geometry check, output maps) and nothing else: no batch,
    cases, modal, time-stepping or closed-form kernel.  The paper's Cases 1-4 after it
    compile nothing more (their DOF gains come from the interpreted closed form), and none
    of it imports scipy.linalg (Numba's BLAS check is answered without it)."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"))
    proc = subprocess.run([sys.executable, "-c", PROBE, json.dumps(HEAVY), topology],
                          env=env, cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    got = json.loads(proc.stdout.splitlines()[-1])
    assert got["imported_at_import"] == []
    # the response kernel, the block solver it calls (a separate kernel: its own fastmath
    # flags) and the generated coefficient and output maps
    assert got["compiled"] == ["coefficients", "frequency_response", "output_phasors",
                               "solve_sym_block"]
    assert got["generated"] == ["coefficients", "coefficients_mck", "output_phasors"]
    assert got["rms"] > 0
    assert got["cases"] == 4
    assert got["compiled_after_cases"] == got["compiled"]
    assert got["generated_after_cases"] == got["generated"]
    assert got["scipy_linalg"] is False


def test_family_parser_is_the_whole_parsers_subcommand():
    """``activemount CMD`` builds only CMD's family of subcommands: each has the same options,
    defaults and help as in the whole parser."""
    from activemount.cli import COMMANDS, FAMILIES, build_parser

    def sub(ap, name):
        action = next(a for a in ap._actions if getattr(a, "choices", None)
                      and name in a.choices)
        return action.choices[name]

    whole = build_parser()
    assert set(COMMANDS) == {n for f in FAMILIES for n in f.COMMANDS}
    for name in COMMANDS:
        own = build_parser(name)
        assert sub(own, name).format_help() == sub(whole, name).format_help(), name
        assert ([(a.dest, a.default, a.choices) for a in sub(own, name)._actions]
                == [(a.dest, a.default, a.choices) for a in sub(whole, name)._actions]), name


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
            assert np.array_equal(np.array(got), want), (topology, f)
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
