"""A fast first answer: what a fresh process imports and compiles (no timings here).

Each probe runs in a subprocess (this process has compiled and imported much more by the
time it runs) with its own empty NUMBA_CACHE_DIR, so it sees a cold first command.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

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
print(json.dumps({"imported_at_import": imported, "compiled": compiled, "generated": gen,
                  "rms": float(fr.rms[0, 0])}))
"""


@pytest.mark.parametrize("topology", ["paper"])
def test_model_and_response_compile_only_what_they_use(tmp_path, topology):
    """``import activemount`` pulls in none of the heavy optional libraries, and Model
    creation plus one response compile the response kernel and the generated pieces it
    calls (coefficients for Model's geometry check, output maps) and nothing else: no batch,
    cases, modal, time-stepping or closed-form kernel."""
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
