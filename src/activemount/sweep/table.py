"""The flat table of a sweep (CSV or Parquet next to its output), written chunk by chunk."""

from __future__ import annotations

import math
from pathlib import Path

from ..atomic import write_with
from .files import checkpoint, write_error
from .layout import Layout

#: ``table="auto"`` writes a CSV up to this many rows
TABLE_AUTO_ROWS = 1_000_000


def table_rows(lay: Layout) -> int:
    """Rows of the flat table: every combination of the dataset's dimensions."""
    dims = dict(zip(lay.lead_dims, lay.lead_shape, strict=True))
    for v in lay.variables:
        dims.update(zip(v.trail_dims, v.trail_shape, strict=True))
    return math.prod(dims.values())


def write_table(ds, lay: Layout, path: Path, bar) -> None:
    """The flat table of ``ds``, chunk by chunk (bounded memory), to a temp name, fsynced,
    renamed.

    Parameters
    ----------
    ds : xarray.Dataset
        The sweep's dataset (read lazily, a chunk at a time).
    lay : Layout
        Its layout (the chunks the table is written in).
    path : Path
        ``.csv`` or ``.parquet``.
    bar : progress bar
        Updated with the points of every chunk written.
    """
    drop = [c for c in ds.coords if c == "case_target"]

    def frames():
        for i in range(lay.n_chunks):
            sel = dict(zip(lay.lead_dims, lay.region(i), strict=True))
            yield ds.isel(sel).drop_vars(drop).to_dataframe().reset_index()
            bar.update(lay.region_points(i))

    def write_csv(fh):
        for j, df in enumerate(frames()):
            df.to_csv(fh, index=False, header=(j == 0))

    def write_parquet(fh):
        import pyarrow as pa
        import pyarrow.parquet as pq

        writer = None
        for df in frames():
            t = pa.Table.from_pandas(df, preserve_index=False)
            if writer is None:
                writer = pq.ParquetWriter(fh, t.schema)
            writer.write_table(t)
        if writer is not None:
            writer.close()

    def write(fh):
        (write_parquet if path.suffix == ".parquet" else write_csv)(fh)
        checkpoint("table-written")

    try:
        write_with(path, write)
    except OSError as exc:
        raise write_error(exc, path) from None
