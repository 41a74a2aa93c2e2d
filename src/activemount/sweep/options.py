"""How a sweep runs: where its result goes (:class:`StoreOptions`) and where its chunks are
computed (:class:`ComputeOptions`), each checked when made."""

from __future__ import annotations

import os
import re
import warnings
from dataclasses import dataclass
from pathlib import Path

from .. import validation
from ..errors import ActivemountError

TABLES = ("auto", "csv", "parquet", "none")
OUT_SUFFIXES = (".zarr", ".nc")
#: parameter sets x frequencies evaluated per chunk (one task, one zarr chunk per variable)
CHUNK_POINTS = 500_000


@dataclass(frozen=True)
class StoreOptions:
    """Where a sweep's result goes.

    Parameters
    ----------
    out : str or Path, optional
        ``FILE.zarr`` (the chunked, compressed store itself) or ``FILE.nc`` (netCDF4, exported
        from a verified store ``FILE.nc.parts.zarr`` at the end).  Chunks are written as they
        finish, so memory stays bounded and running the same sweep again resumes; the
        returned dataset is then read lazily from ``out``.  None: the result in memory.
    overwrite : bool
        Replace an existing ``out`` (and its table) of another sweep.
    table : {"auto", "csv", "parquet", "none"}
        Also write a flat table next to ``out`` (auto: CSV up to 10^6 rows).
    chunk_points : int
        Parameter sets x frequencies per chunk (fewer if a chunk would need more than
        :data:`activemount.sweep.plan.CHUNK_BYTES`).
    """

    out: str | Path | None = None
    overwrite: bool = False
    table: str = "auto"
    chunk_points: int = CHUNK_POINTS

    def __post_init__(self):
        validation.choice(self.table, "table", TABLES)
        validation.integer(self.chunk_points, "chunk_points", minimum=1)
        object.__setattr__(self, "out", _check_out(self.out))

    @property
    def table_path(self) -> Path | None:
        """The flat table's file next to ``out`` (None without ``out`` or with no table)."""
        if self.out is None or self.table == "none":
            return None
        return self.out.with_suffix(".parquet" if self.table == "parquet" else ".csv")


def out_paths(out: Path) -> tuple[Path, Path]:
    """(the final output, the store the chunks stream into)."""
    if out.suffix == ".zarr":
        return out, out
    return out, out.with_name(out.name + ".parts.zarr")


def _check_out(out) -> Path | None:
    """``out`` as a Path, checked before any work: suffix, folder, writability."""
    if out is None:
        return None
    p = Path(out)
    if p.suffix not in OUT_SUFFIXES or not p.stem:
        raise ActivemountError(f"out: {p.name!r} must end in .zarr (the chunked store) or "
                               f".nc (netCDF4)")
    if p.suffix == ".nc" and p.is_dir():
        raise ActivemountError(f"out: {str(p)!r} is a folder; give a file name")
    if p.suffix == ".zarr" and p.exists() and not p.is_dir():
        raise ActivemountError(f"out: {str(p)!r} is a file, not a zarr store; choose "
                               f"another name")
    probe = p.parent
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir():
        raise ActivemountError(f"out: {str(probe)!r} is a file, not a folder; choose another "
                               f"path")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise ActivemountError(f"out: cannot write in {str(probe)!r}; choose a writable "
                               f"folder")
    return p


@dataclass(frozen=True)
class ComputeOptions:
    """Where a sweep's chunks are computed.

    Parameters
    ----------
    scheduler : str, optional
        Dask scheduler address (trusted only: Dask unpickles what comes back), or ``"local"``
        for a LocalCluster of ``workers`` workers in this process (capped to the cores unless
        ``force_workers``); None: in this process.
    workers : int, optional
        Kernel threads in process (capped to Numba's), or the LocalCluster's workers; for a
        remote cluster the chunks in flight.
    force_workers : bool
        Allow a LocalCluster more workers than this machine has cores.
    progress : bool
        A progress bar on stderr.
    """

    scheduler: str | None = None
    workers: int | None = None
    force_workers: bool = False
    progress: bool = True

    def __post_init__(self):
        _check_scheduler(self.scheduler)
        w = self.workers
        if w is not None and (isinstance(w, bool) or int(w) != w or w < 1):
            raise ActivemountError(f"workers: must be >= 1, got {w}")

    def capped_workers(self) -> int | None:
        """Kernel threads (in process) or LocalCluster processes, capped to this machine's
        cores (a LocalCluster: unless ``force_workers``; threads never exceed Numba's pool),
        with a warning when capped.  A remote cluster's workers are its own: ``workers``
        only sizes the chunks in flight.

        Returns
        -------
        int or None
            None when ``workers`` is not set.
        """
        workers, scheduler = self.workers, self.scheduler
        if workers is None:
            return None
        if scheduler is None:
            import numba

            limit = int(numba.config.NUMBA_NUM_THREADS)
            if workers > limit:
                warnings.warn(f"workers: {workers} capped to the {limit} kernel threads of "
                              f"this machine (NUMBA_NUM_THREADS; in process `force_workers` "
                              f"cannot raise it)", RuntimeWarning, stacklevel=3)
                return limit
            return int(workers)
        cores = os.cpu_count() or 1
        if scheduler == "local" and workers > cores and not self.force_workers:
            warnings.warn(f"workers: {workers} capped to the {cores} cores of this machine "
                          f"(`force_workers` keeps {workers})", RuntimeWarning, stacklevel=3)
            return cores
        return int(workers)


_ADDRESS = re.compile(r"^(?:(?:tcp|tls|ws|wss|ucx|inproc)://)?"
                      r"(?:\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.-]+)(?::\d{1,5})?/?$")


def _check_scheduler(scheduler: str | None) -> None:
    """A one-line error unless ``scheduler`` is ``local`` or a plausible Dask address."""
    if scheduler is None or scheduler == "local":
        return
    if not _ADDRESS.match(scheduler) or "://" not in scheduler and ":" not in scheduler:
        raise ActivemountError(f"scheduler: {scheduler!r} is not a Dask scheduler address; "
                               f"give tcp://HOST:PORT (a trusted scheduler) or local")
