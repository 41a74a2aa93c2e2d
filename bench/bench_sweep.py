"""Whole-command time of a 10^7-point sweep, cold (empty JIT cache) and warm.

Run with ``make bench``.  `activemount sweep` of paper-5dof over 1000 values of k_m2z x
10000 frequencies (response at P1 and P4), once with NUMBA_CACHE_DIR pointing at an empty
folder (every kernel compiles) and once warm; the compile time is the difference of the
first-call times reported by a tiny sweep in each environment.  JSON in
bench/results/sweep.json.  Not a test.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

BIG = ["--vary", "k_m2z=1e5:2e6:1000", "--freq", "10:2000:10000", "--positions", "P1,P4",
       "--no-progress", "--json"]
TINY = ["--vary", "k_m2z=1e5:2e6:2", "--freq", "400", "--no-progress", "--json"]


def run(args, env, out=None):
    cmd = [sys.executable, "-m", "activemount", "sweep", "-t", "paper-5dof", *args]
    if out:
        cmd += ["--out", str(out), "--overwrite"]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env)
    dt = time.perf_counter() - t0
    if proc.returncode:
        raise SystemExit(proc.stderr)
    return dt, json.loads(proc.stdout)


def main():
    res = {}
    with tempfile.TemporaryDirectory() as cold_cache, tempfile.TemporaryDirectory() as tmp:
        env_cold = dict(os.environ, NUMBA_CACHE_DIR=cold_cache)
        res["tiny_cold_s"], _ = run(TINY, env_cold)       # compiles everything once
        res["tiny_warm_s"], _ = run(TINY, dict(os.environ))
        res["compile_s"] = res["tiny_cold_s"] - res["tiny_warm_s"]
        with tempfile.TemporaryDirectory() as cold2:
            env2 = dict(os.environ, NUMBA_CACHE_DIR=cold2)
            res["big_cold_s"], doc = run(BIG, env2)
        res["big_warm_s"], doc = run(BIG, dict(os.environ))
        res["big_warm_with_netcdf_s"], _ = run(BIG, dict(os.environ), Path(tmp) / "big.nc")
        res["points"] = doc["points"]
        res["kernel_and_assembly_s"] = doc["seconds"]
    res["points_per_s_warm"] = res["points"] / res["big_warm_s"]
    out = Path(__file__).with_name("results") / "sweep.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(res, indent=2) + "\n")
    print(f"`activemount sweep`, {res['points']:,} points (1000 sets x 10000 frequencies, "
          f"P1 and P4), whole command:")
    print(f"  cold (empty JIT cache)        {res['big_cold_s']:8.2f} s")
    print(f"  warm                          {res['big_warm_s']:8.2f} s "
          f"({res['points_per_s_warm']:,.0f} points/s; in-process part "
          f"{res['kernel_and_assembly_s']:.2f} s)")
    print(f"  warm, writing netCDF + no CSV {res['big_warm_with_netcdf_s']:8.2f} s")
    print(f"  compile time (tiny sweep cold - warm) {res['compile_s']:.2f} s")


if __name__ == "__main__":
    main()
