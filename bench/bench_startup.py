"""Time to a first answer: whole `activemount` commands in fresh processes.

Run with ``make bench``.  Each command runs in a subprocess, first with an empty
NUMBA_CACHE_DIR (a temporary directory: the first command after an install, every kernel it
uses compiled) and then again with that cache filled (every later command).  The minimum
of ``--repeat`` rounds is reported (the machine may be shared), as wall time and as the
child's user + system CPU time (less sensitive to other load on the machine); JSON in
bench/results/startup.json.  The children import activemount from byte code compiled
beforehand (into a temporary PYTHONPYCACHEPREFIX), as after ``pip install``;
``--no-bytecode`` runs them with PYTHONDONTWRITEBYTECODE=1 instead (every activemount
module compiled from source in every run, as some sandboxes do).  Also the floor every
command pays: starting Python and importing numpy and numba (numba imports scipy.linalg for
its BLAS check on first use, which activemount answers without it).
Not a test.
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _common import write_results

COMMANDS = {
    "--help": ["--help"],
    "sweep --help": ["sweep", "--help"],
    "response": ["response"],
    "cases": ["cases"],
    "simulate": ["simulate"],
}
#: issue 12's targets, whole process [s]: (cold, warm); None where there is none
TARGETS = {"--help": (0.15, 0.15), "sweep --help": (None, None), "response": (4.0, 0.5),
           "cases": (4.0, None), "simulate": (None, None)}
FLOORS = {
    "python": "pass",
    "import numpy+numba+scipy.linalg": "import numpy, numba, scipy.linalg",
    "import activemount": "import activemount",
    # the command line's entry point loads neither numpy nor numba (fails the bench if so)
    "import activemount.cli (no numba)": "import sys, activemount.cli; "
                                         "sys.exit('numba' in sys.modules)",
}


def _run(argv, env) -> tuple[float, float]:
    """(wall [s], the child's user + system CPU [s]) of one run."""
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(argv, env=env, capture_output=True, text=True)
    dt = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(argv)} failed:\n{proc.stderr[-2000:]}")
    return dt, (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)


def _min(a: tuple, b: tuple) -> tuple:
    return tuple(min(x, y) for x, y in zip(a, b, strict=True))


def _verdict(value: float, target: float | None) -> str:
    if target is None:
        return ""
    return f"<= {target:g}: {'met' if value <= target else 'NOT met'}"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=2, help="rounds; the minimum is reported")
    ap.add_argument("--out", default=str(Path(__file__).with_name("results") / "startup.json"))
    ap.add_argument("--no-bytecode", action="store_true",
                    help="children compile activemount from source every run")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="am-pyc-") as pyc:
        base = dict(os.environ)
        if args.no_bytecode:
            base["PYTHONDONTWRITEBYTECODE"] = "1"
        else:
            base.pop("PYTHONDONTWRITEBYTECODE", None)
            base["PYTHONPYCACHEPREFIX"] = pyc
            _compile_package(base)
        _bench(args, base)


def _compile_package(env) -> None:
    """Byte-compile activemount and its generated kernels into env's PYTHONPYCACHEPREFIX."""
    import activemount.generated

    import activemount

    dirs = [str(Path(m.__file__).parent) for m in (activemount, activemount.generated)]
    subprocess.run([sys.executable, "-m", "compileall", "-q", *dirs], env=env, check=True,
                   capture_output=True)


def _bench(args, base_env) -> None:

    inf = (float("inf"), float("inf"))
    cold = {n: inf for n in COMMANDS}
    warm = dict(cold)
    floor = {n: inf for n in FLOORS}
    for _ in range(args.repeat):
        for name, cmd in COMMANDS.items():
            with tempfile.TemporaryDirectory(prefix="am-numba-") as cache:
                env = dict(base_env, NUMBA_CACHE_DIR=cache)
                argv_ = [sys.executable, "-m", "activemount", *cmd]
                cold[name] = _min(cold[name], _run(argv_, env))
                warm[name] = _min(warm[name], _run(argv_, env))
        for name, code in FLOORS.items():
            floor[name] = _min(floor[name], _run([sys.executable, "-c", code], base_env))

    doc = {"repeat": args.repeat, "bytecode": not args.no_bytecode, "targets_s": {n: {"cold": c, "warm": w}
                                                for n, (c, w) in TARGETS.items()},
           "cold_s": {n: v[0] for n, v in cold.items()},
           "cold_cpu_s": {n: v[1] for n, v in cold.items()},
           "warm_s": {n: v[0] for n, v in warm.items()},
           "warm_cpu_s": {n: v[1] for n, v in warm.items()},
           "floor_s": {n: v[0] for n, v in floor.items()},
           "floor_cpu_s": {n: v[1] for n, v in floor.items()},
           "load_average": os.getloadavg()}
    write_results(args.out, doc)
    print(f"first answer, whole process (min of {args.repeat}); cold = empty NUMBA_CACHE_DIR; "
          f"wall and user+sys CPU [s]; load average {os.getloadavg()[0]:.1f} on "
          f"{os.cpu_count()} cores; "
          f"{'from source' if args.no_bytecode else 'byte code compiled beforehand'}")
    print(f"  {'command':<34}{'cold':>8}{'cpu':>7}  {'target':<16}{'warm':>8}{'cpu':>7}  target")
    for name, cmd in COMMANDS.items():
        (cw, cc), (ww, wc) = cold[name], warm[name]
        tc, tw = TARGETS[name]
        print(f"  {'activemount ' + ' '.join(cmd):<34}{cw:>8.2f}{cc:>7.2f}  "
              f"{_verdict(cw, tc):<16}{ww:>8.2f}{wc:>7.2f}  {_verdict(ww, tw)}")
    for name in FLOORS:
        w, c = floor[name]
        print(f"  {name:<34}{'':>8}{'':>7}  {'':<16}{w:>8.2f}{c:>7.2f}")


if __name__ == "__main__":
    main()
