"""Execute the notebooks in notebooks/ top to bottom (the `make notebooks` target).

    python tools/run_notebooks.py [NOTEBOOK.ipynb ...] [--timeout S] [--out DIR] [--strip]

Every ``notebooks/*.ipynb`` by default.  Each notebook runs in a fresh kernel of *this*
interpreter (a kernelspec written to a temporary directory points at ``sys.executable``, so
no ``ipykernel install`` is needed and no user kernelspec can substitute another Python),
with the notebook's folder as working directory and no outputs written back to it.
``--out DIR`` saves the executed copies (with outputs) there; ``--strip`` rewrites the given
notebooks with their outputs and execution counts removed (the committed form) and exits.
Exit status 1 when a notebook fails: the failing cell's source and its error are printed.

tests/test_notebooks.py imports :func:`execute` from here, so the test suite and
`make notebooks` run the notebooks identically.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import re
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
NOTEBOOK_DIR = ROOT / "notebooks"
KERNEL_NAME = "activemount-notebooks"
CELL_TIMEOUT_S = 300
_ANSI = re.compile(r"\x1b\[[0-9;]*[A-Za-z]")


def notebooks() -> list[Path]:
    """Every notebook in notebooks/, in name order."""
    return sorted(NOTEBOOK_DIR.glob("*.ipynb"))


@dataclass
class Outcome:
    """Result of executing one notebook.

    Attributes
    ----------
    path : Path
    ok : bool
    seconds : float
        Wall time including kernel start [s].
    message : str
        Empty on success; else the failing cell (index and source) and its error.
    nb : nbformat.NotebookNode or None
        The executed notebook (with outputs).
    """

    path: Path
    ok: bool
    seconds: float
    message: str = ""
    nb: object = None


@contextlib.contextmanager
def kernel_manager():
    """An AsyncKernelManager (what nbclient drives; a blocking one loses the cell timeout)
    whose kernel is ``sys.executable -m ipykernel_launcher``."""
    from jupyter_client.kernelspec import KernelSpecManager
    from jupyter_client.manager import AsyncKernelManager

    with tempfile.TemporaryDirectory(prefix="am-kernels-") as tmp:
        spec = Path(tmp) / KERNEL_NAME
        spec.mkdir()
        (spec / "kernel.json").write_text(json.dumps({
            "argv": [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"],
            "display_name": f"activemount ({sys.executable})",
            "language": "python",
            "env": {"PYDEVD_DISABLE_FILE_VALIDATION": "1"},
        }), encoding="utf-8")
        ksm = KernelSpecManager(kernel_dirs=[tmp])
        yield AsyncKernelManager(kernel_name=KERNEL_NAME, kernel_spec_manager=ksm)


def _failure(nb, exc: Exception, path: Path) -> str:
    """Message naming the failing cell (its index and source) and the error."""
    index, error = None, None
    for i, c in enumerate(nb.cells):
        errors = [o for o in c.get("outputs", []) if o.get("output_type") == "error"]
        if c.cell_type == "code" and errors:
            index, error = i, errors[0]
            break
    if index is None:  # a timeout or a dead kernel: the last cell that started
        started = [i for i, c in enumerate(nb.cells)
                   if c.cell_type == "code" and c.get("execution_count") is not None]
        index = started[-1] if started else None
    if error is not None:
        what = f"{error.get('ename', '')}: {error.get('evalue', '')}"
        tb = _ANSI.sub("", "\n".join(error.get("traceback", [])))
    else:
        lines = str(exc).strip().splitlines()
        what = f"{type(exc).__name__}: {lines[0] if lines else ''}"
        tb = ""
    where = f"cell {index}" if index is not None else "before the first cell"
    source = nb.cells[index].source if index is not None else ""
    msg = f"{path.name}: {where} failed with {what}\n--- cell {index} source ---\n{source}"
    return msg + (f"\n--- traceback ---\n{tb.strip()}" if tb else "")


def execute(path, timeout: int = CELL_TIMEOUT_S) -> Outcome:
    """Run one notebook top to bottom in a fresh kernel; never writes to ``path``.

    Parameters
    ----------
    path : str or Path
        The ``.ipynb`` file.
    timeout : int
        Per-cell time limit [s].
    """
    import nbformat
    from nbclient import NotebookClient

    path = Path(path).resolve()
    nb = nbformat.read(path, as_version=4)
    t0 = time.perf_counter()
    with kernel_manager() as km:
        client = NotebookClient(nb, km=km, timeout=timeout, allow_errors=False,
                                extra_arguments=["--IPKernelApp.log_level=ERROR"],
                                resources={"metadata": {"path": str(path.parent)}})
        try:
            client.execute()
        except Exception as exc:  # CellExecutionError, CellTimeoutError, DeadKernelError, ...
            return Outcome(path, False, time.perf_counter() - t0, _failure(nb, exc, path), nb)
    return Outcome(path, True, time.perf_counter() - t0, "", nb)


def strip(path) -> bool:
    """Remove outputs, execution counts and execution timings in place; True if the file
    changed."""
    import nbformat

    path = Path(path)
    nb = nbformat.read(path, as_version=4)
    changed = nb.metadata.pop("widgets", None) is not None
    for cell in nb.cells:
        changed |= cell.metadata.pop("execution", None) is not None
        if cell.cell_type == "code":
            changed |= bool(cell.outputs) or cell.execution_count is not None
            cell.outputs = []
            cell.execution_count = None
    if changed:
        nbformat.write(nb, path)
    return changed


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("notebooks", nargs="*", type=Path, help="default: notebooks/*.ipynb")
    p.add_argument("--timeout", type=int, default=CELL_TIMEOUT_S, help="per cell [s]")
    p.add_argument("--out", type=Path, help="write the executed notebooks (with outputs) here")
    p.add_argument("--strip", action="store_true", help="strip outputs in place and exit")
    args = p.parse_args(argv)
    paths = args.notebooks or notebooks()
    if not paths:
        print(f"no notebooks in {NOTEBOOK_DIR}", file=sys.stderr)
        return 1
    missing = [str(q) for q in paths if not Path(q).is_file()]
    if missing:
        print(f"no such notebook: {', '.join(missing)}", file=sys.stderr)
        return 2
    if args.strip:
        for q in paths:
            print(f"{q}: {'stripped' if strip(q) else 'already clean'}")
        return 0
    failed, total = 0, 0.0
    for q in paths:
        out = execute(q, args.timeout)
        total += out.seconds
        print(f"{'ok  ' if out.ok else 'FAIL'} {out.seconds:6.1f} s  {out.path.name}", flush=True)
        if not out.ok:
            failed += 1
            print(out.message, file=sys.stderr)
        if args.out is not None and out.nb is not None:
            import nbformat

            args.out.mkdir(parents=True, exist_ok=True)
            nbformat.write(out.nb, args.out / out.path.name)
    print(f"{len(paths) - failed}/{len(paths)} notebooks ran in {total:.1f} s")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
