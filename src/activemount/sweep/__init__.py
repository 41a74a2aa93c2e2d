"""Parameter sweeps: batched generated kernels over chunks, streamed to a verified store.

A sweep is cut into chunks (blocks of the parameter x frequency grid); each chunk runs in the
batched generated kernels (parallel over parameter sets), in process or on a Dask cluster, is
checked (shape, dtype, every value finite) and, with an output, written at once to a chunked,
compressed zarr store with its checksum.  Memory stays bounded by a chunk, an interrupted sweep
resumes from the chunks the store can vouch for, and a ``.nc`` output is written chunk by
chunk beside the store and published when the store is complete.

Modules: ``spec`` (:class:`SweepSpec`, what to compute; the variables and their metadata),
``options`` (:class:`StoreOptions`, :class:`ComputeOptions`), ``plan`` (chunks, memory and
disk guards), ``compute`` (chunk kernels), ``run`` (:func:`sweep`, :func:`run_sweep`,
resume), ``layout`` (dimensions, chunk grid, digests), ``store`` (the zarr store and its
manifest), ``files`` (the output lock, durable writes), ``netcdf`` (.nc export and
verification), ``verify`` (:func:`open_dataset`: every reader's check of a finished
dataset), ``table`` (CSV/Parquet), ``dask`` (Dask tasks and sessions), ``orders`` (rpm as a
sweep axis), ``pages`` (NumPy's huge-page setting while a sweep runs).
"""

from .compute import ChunkJob, compute_chunk, evaluate_chunk, modal_damping_ratios
from .dask import import_dask
from .netcdf import NetcdfStream, export_netcdf, verify_netcdf
from .options import ComputeOptions, StoreOptions
from .orders import OrderSweep
from .pages import small_pages
from .run import SweepRun, run_sweep, sweep
from .spec import ResolvedSweep, SweepSpec
from .verify import open_dataset, verify_dataset

__all__ = ["ChunkJob", "ComputeOptions", "OrderSweep", "ResolvedSweep", "StoreOptions",
           "NetcdfStream", "SweepRun", "SweepSpec", "compute_chunk", "evaluate_chunk", "export_netcdf",
           "import_dask", "modal_damping_ratios", "open_dataset", "run_sweep", "small_pages",
           "sweep", "verify_dataset", "verify_netcdf"]
