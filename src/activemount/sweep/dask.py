"""A sweep's chunks on a Dask cluster: tasks of a few chunks, a bounded number in flight, each
result accepted (checked, written) as it arrives; the cluster session and the dask import.

Only a trusted scheduler may be named: Dask unpickles what the workers send back.  The results
are still checked like local ones (variables, shapes, dtype, finite) before use.
"""

from __future__ import annotations

import contextlib
import gc
import os
import sys
import threading
import time

from ..errors import ActivemountError
from .compute import compute_chunk
from .plan import MALFORMED_FIX

#: chunks per Dask task: as many as fit in this many bytes of results (at least one, at most
#: :data:`DASK_GROUP_MAX`): each task costs its worker, the scheduler and the client ~5 ms of
#: event-loop CPU whatever its size (1.0 s of 12 s of CPU for a 10^8-point sweep in 200 tasks)
DASK_GROUP_BYTES = 64 * 2**20
DASK_GROUP_MAX = 4
#: ``scheduler="local"``: a LocalCluster of worker processes (True) or of workers in this
#: process (False, the default: no interpreter, import or JIT-cache load per worker and no
#: pickling of the chunks; the kernels release the GIL, so the workers compute side by side
#: while this thread checks and writes the finished chunks)
LOCAL_PROCESSES = False
#: Dask settings for a LocalCluster: its HTTP servers (which a private cluster's scheduler and
#: workers start anyway, the scheduler's on every interface at port 8787, or another with a
#: warning when that one is taken) serve no routes, so none of their modules is imported
LOCAL_DASK = {"distributed.scheduler.http.routes": [], "distributed.worker.http.routes": []}
#: ... and for workers in this process: no statistical profiler sampling every thread (and
#: taking the GIL) every 10 ms, slower event-loop and memory watchdogs (they would only
#: sample threads that spend a whole chunk inside a kernel; the result is the same)
IN_PROCESS_DASK = {**LOCAL_DASK, "distributed.worker.profile.enabled": False,
                   "distributed.admin.tick.interval": "1s",
                   "distributed.admin.tick.limit": "30s",
                   "distributed.admin.system-monitor.interval": "5s",
                   "distributed.worker.memory.monitor-interval": "1s"}


def _worker_chunks(threads, jobs):
    """:func:`compute_chunk` of each :class:`ChunkJob` in ``jobs`` on a Dask worker, with
    ``threads`` kernel threads (None: all): a list of the chunks' arrays."""
    if threads:
        import numba

        numba.set_num_threads(max(1, min(int(threads), numba.config.NUMBA_NUM_THREADS)))
    return [compute_chunk(job) for job in jobs]


def _dask_tasks(chunk_nbytes: int, todo: list, nworkers: int) -> list:
    """``todo`` cut into the chunk lists of Dask tasks, in order: single chunks for the first
    ``nworkers`` and the last ``2 * nworkers`` tasks (the first results arrive, and the last
    ones are written, without waiting for a group), groups in between (as many chunks of
    ``chunk_nbytes`` as fit in :data:`DASK_GROUP_BYTES`, at most :data:`DASK_GROUP_MAX`)."""
    group = max(1, min(DASK_GROUP_MAX, DASK_GROUP_BYTES // max(1, chunk_nbytes)))
    head, tail = nworkers, max(0, len(todo) - 2 * nworkers)
    tasks = [[i] for i in todo[:head]]
    tasks += [todo[k:min(k + group, tail)] for k in range(head, tail, group)]
    return tasks + [[i] for i in todo[max(head, tail):]]


def import_dask() -> None:
    """Import dask.distributed (0.2 s of CPU, ~90 collections of the cyclic collector) with
    the collector paused, as a command does before its model loads; :func:`run_dask` imports
    it otherwise.  A failed import is reported there, not here.

    The import holds the GIL throughout, so a thread overlapping it with the model's load
    gains nothing on the critical path and loses to GIL hand-offs (measured: 0.03-0.1 s
    later to the first chunk than importing it in turn); the collections it triggers only
    walk the new modules' objects, which live until the process ends (0.03 s).

    Returns
    -------
    None
    """
    if "distributed" in sys.modules:
        return
    enabled = gc.isenabled()
    gc.disable()
    try:
        with contextlib.suppress(Exception), _libyaml():
            import distributed  # noqa: F401
    finally:
        if enabled:
            gc.enable()


@contextlib.contextmanager
def _libyaml():
    """``yaml.safe_load`` through libyaml's ``CSafeLoader`` (the same safe constructors),
    while dask and distributed read their YAML configuration as they import: PyYAML's pure
    Python parser takes 14 ms of the import's 0.18 s for ``distributed.yaml`` and
    ``dask.yaml``, libyaml 1.6 ms.  Without libyaml, nothing changes."""
    try:
        import yaml
    except ImportError:  # dask needs it; its import reports that
        yield
        return
    fast = getattr(yaml, "CSafeLoader", None)
    saved = yaml.safe_load
    if fast is not None:
        yaml.safe_load = lambda stream: yaml.load(stream, Loader=fast)
    try:
        yield
    finally:
        yaml.safe_load = saved


def run_dask(plan, todo: list, accept, scheduler: str, workers: int | None,
             seconds: dict) -> threading.Thread:
    """Chunks ``todo`` of ``plan`` on a Dask cluster, a bounded number in flight, each handed
    to ``accept(i, arrays)`` as it finishes.

    ``seconds`` gets the time to import dask.distributed and to start (or reach) the cluster.
    Returns the thread closing the client (and a LocalCluster) once every chunk is accepted:
    join it when the last writes are done.
    """
    t0 = time.perf_counter()
    import_dask()
    try:
        import distributed
    except ImportError:
        raise ActivemountError("scheduler: needs dask.distributed (pip install "
                               "'activemount[dask]')") from None
    seconds["dask_import"] = time.perf_counter() - t0
    import dask

    with dask.config.set(IN_PROCESS_DASK if scheduler == "local" and not LOCAL_PROCESSES
                         else LOCAL_DASK if scheduler == "local" else {}):
        return _dask_session(distributed, scheduler, workers, plan, todo, accept, seconds)


def _connect(distributed, scheduler: str, workers: int | None):
    """(client, the LocalCluster or None for a remote scheduler)."""
    if scheduler == "local":
        cluster = distributed.LocalCluster(
            n_workers=int(workers or os.cpu_count() or 1), threads_per_worker=1,
            processes=LOCAL_PROCESSES,
            dashboard_address=None,  # and its HTTP server on loopback only
            scheduler_kwargs={"dashboard_address": "127.0.0.1:0"})
        return distributed.Client(cluster), cluster
    try:
        return distributed.Client(scheduler, timeout="10s"), None
    except (OSError, ValueError, TypeError) as exc:
        msg = " ".join(str(exc).split())[:200]
        raise ActivemountError(f"scheduler: cannot reach {scheduler!r} ({msg})") from None


def _dask_session(distributed, scheduler, workers, plan, todo, accept, seconds):
    t0 = time.perf_counter()
    client, cluster = _connect(distributed, scheduler, workers)
    seconds["cluster_start"] = time.perf_counter() - t0
    lay = plan.layout
    # a LocalCluster's workers share this machine's cores: cores / workers kernel threads
    # each (a parallel kernel releases the GIL, so workers in this process run side by side
    # too, without a thread team's barriers per chunk); a remote worker's cores are its own
    threads = max(1, (os.cpu_count() or 1) // int(workers or os.cpu_count() or 1)) \
        if cluster is not None else None
    try:
        nw = max(1, len(client.scheduler_info().get("workers", {})) or int(workers or 1))
        pending = _dask_tasks(lay.chunk_nbytes, list(todo), nw)
        futures = {}
        flight = 0  # chunks submitted and not yet accepted

        def submit():
            nonlocal flight
            chunks = pending.pop(0)
            flight += len(chunks)
            jobs = [plan.job(i) for i in chunks]
            fut = client.submit(_worker_chunks, threads, jobs, pure=False)
            futures[fut] = chunks
            return fut

        def room() -> bool:  # a task queued behind each running one, ~2 chunks per worker
            return bool(pending) and (len(futures) < nw + 1
                                      or flight + len(pending[0]) <= 2 * nw)

        # results are fetched by the client's event loop as tasks finish; the next tasks are
        # submitted before this one's chunks are checked and written, so the workers keep
        # their queue
        first = []
        while room():
            first.append(submit())
        ac = distributed.as_completed(first, with_results=True)
        for fut, results in ac:
            chunks = futures.pop(fut)
            fut.release()
            flight -= len(chunks)
            while room():
                ac.add(submit())
            if not isinstance(results, list) or len(results) != len(chunks):
                raise ActivemountError(f"sweep: chunks {chunks} came back malformed "
                                       f"({type(results).__name__} of "
                                       f"{len(results) if isinstance(results, list) else '?'})"
                                       f"{MALFORMED_FIX}")
            for i, arrays in zip(chunks, results, strict=True):
                accept(i, arrays)
    except BaseException:
        _close_dask(client, cluster)
        raise
    # every chunk is accepted: the cluster shuts down (0.01-0.04 s of its event loop) while
    # the store finishes the last writes (threads waiting on the disk)
    closing = threading.Thread(target=_close_dask, args=(client, cluster, True), daemon=True,
                               name="activemount-dask-close")
    closing.start()
    return closing


def _close_dask(client, cluster, quiet: bool = False) -> None:
    """Close the client, then the LocalCluster (``cluster``, or None for a remote one).

    ``quiet``: after a complete run a failure to close changes no result (Dask logs it).
    """
    with contextlib.suppress(Exception) if quiet else contextlib.nullcontext():
        try:
            client.close()
        finally:
            if cluster is not None:
                cluster.close()
