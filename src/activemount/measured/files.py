"""Untrusted measurement files: size limits, checks and the CSV column reader.

Every reader of :mod:`activemount.measured` goes through these: a missing file, an absurd
size, a non-monotonic or repeated frequency, a NaN or a malformed CSV is a one-line
:class:`~activemount.errors.ActivemountError` naming the file and the field, quoting at most a
short sanitised snippet of what the file holds.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from .. import validation as vd
from ..errors import ActivemountError
from ..validation import snippet

#: Largest file read [bytes] and the largest grids accepted.
MAX_FILE_BYTES = 1 << 30
MAX_FREQUENCIES = 1_000_000
MAX_SAMPLES = 50_000_000
MAX_CHANNELS = 256
#: characters of a file's cell, column or name quoted in an error (validation.snippet)
CELL = 24


def fail(path, msg: str):
    """Raise the one-line error ``"<file name>: <msg>"``.

    Parameters
    ----------
    path : str or Path
        The file the message is about (only its name is shown).
    msg : str
        What is wrong and the fix.

    Raises
    ------
    ActivemountError
        Always.
    """
    raise ActivemountError(f"{Path(path).name}: {msg}")


def check_file(path, arg: str = "path") -> Path:
    """An existing file (or ``.zarr`` folder) within :data:`MAX_FILE_BYTES`.

    Parameters
    ----------
    path : str or Path
    arg : str
        The argument name errors start with.

    Returns
    -------
    Path
    """
    path = Path(path)
    if path.is_dir() and path.suffix != ".zarr":
        raise vd.fail(arg, f"{snippet(str(path), 80)} is a folder; give a file")
    if not path.exists():
        raise vd.fail(arg, f"file {snippet(str(path), 80)} does not exist")
    if path.is_file() and path.stat().st_size > MAX_FILE_BYTES:
        fail(path, f"{path.stat().st_size:,} bytes exceed the {MAX_FILE_BYTES:,}-byte limit; "
                   f"split or decimate the data")
    return path


def check_frequencies(path, f: np.ndarray, column: str = "freq_hz") -> None:
    """Finite, > 0, strictly increasing, no repeats — else a one-line error naming the row.

    Parameters
    ----------
    path : str or Path
        The file (for messages).
    f : ndarray
        The frequencies [Hz].
    column : str
        The column or field named in messages.
    """
    if f.size == 0:
        fail(path, f"{column}: no rows; give at least one frequency")
    if f.size > MAX_FREQUENCIES:
        fail(path, f"{column}: {f.size:,} frequencies exceed the {MAX_FREQUENCIES:,} limit")
    bad = np.nonzero(~np.isfinite(f))[0]
    if bad.size:
        fail(path, f"{column}: row {bad[0] + 1} is not finite; give numbers in Hz")
    bad = np.nonzero(f <= 0)[0]
    if bad.size:
        fail(path, f"{column}: row {bad[0] + 1} is {f[bad[0]]:g} Hz; frequencies must be > 0")
    d = np.diff(f)
    rep = np.nonzero(d == 0)[0]
    if rep.size:
        fail(path, f"{column}: {f[rep[0]]:g} Hz appears twice (rows {rep[0] + 1} and "
                   f"{rep[0] + 2}); remove the duplicate")
    dec = np.nonzero(d < 0)[0]
    if dec.size:
        fail(path, f"{column}: not increasing at row {dec[0] + 2} ({f[dec[0]]:g} then "
                   f"{f[dec[0] + 1]:g} Hz); sort the rows by frequency")


def check_finite(path, column: str, v: np.ndarray) -> None:
    """Every value of ``v`` finite, else a one-line error naming ``column`` and the row.

    Parameters
    ----------
    path : str or Path
        The file (for messages).
    column : str
    v : ndarray
    """
    bad = np.nonzero(~np.isfinite(v))[0]
    if bad.size:
        fail(path, f"{column}: row {bad[0] + 1} is not finite (NaN or inf); give finite "
                   f"numbers")


def read_csv_columns(path: Path) -> tuple[list[str], dict[str, np.ndarray]]:
    """Header names and float columns of a CSV (``#`` comment lines skipped).

    Parameters
    ----------
    path : Path
        A file checked by :func:`check_file`.

    Returns
    -------
    header : list of str
        Column names in file order (unique, non-empty).
    columns : dict
        Name -> float ndarray.
    """
    try:
        with path.open(newline="", encoding="utf-8") as fh:
            rows = csv.reader(line for line in fh if line.strip() and not line.lstrip().startswith("#"))
            try:
                header = [h.strip() for h in next(rows)]
            except StopIteration:
                fail(path, "empty file; give a header line and data rows")
            if len(header) > MAX_CHANNELS * 5 + 2:
                fail(path, f"{len(header)} columns exceed the limit of {MAX_CHANNELS * 5 + 2}")
            seen = set()
            for h in header:
                if not h:
                    fail(path, "the header has an empty column name; name every column")
                if h in seen:
                    fail(path, f"column {snippet(h, CELL)} appears twice in the header; rename one")
                seen.add(h)
            cols: list[list[str]] = [[] for _ in header]
            for r, row in enumerate(rows, start=2):
                if len(row) != len(header):
                    fail(path, f"row {r - 1} has {len(row)} fields, the header "
                               f"{len(header)}; give one value per column")
                if r > MAX_SAMPLES + 1:
                    fail(path, f"more than {MAX_SAMPLES:,} rows; decimate the record")
                for c, v in zip(cols, row, strict=True):
                    c.append(v)
    except UnicodeDecodeError:
        fail(path, "not a UTF-8 text file; give a CSV file")
    except csv.Error as exc:
        fail(path, f"not a valid CSV file ({snippet(str(exc), 60)})")
    out = {}
    for name, values in zip(header, cols, strict=True):
        try:
            out[name] = np.array(values, dtype=float)
        except ValueError:
            for r, v in enumerate(values, 1):
                try:
                    float(v)
                except ValueError:
                    fail(path, f"{snippet(name, CELL)}: row {r} is {snippet(v, CELL)}, not a number")
    return header, out
