"""Measured FRF files: the FRF CSV, UFF type 58 and activemount sweep datasets.

:func:`load_measurement` reads any supported file (picked by suffix and content), including
the time records of :mod:`.records`, into a :class:`~.measurement.Measurement`:

- **FRF CSV** — a ``freq_hz`` column and per measured output ``<out>_re, <out>_im`` or
  ``<out>_mag, <out>_phase_deg`` (optionally ``<out>_coh``), from one input (``input``:
  the excitation by default, or an actuator for a measured secondary path).  Mobility
  [m/s/N] or accelerance [m/s^2/N] is converted to receptance with ``quantity=``.
- **Time record CSV/NPY** — a force channel and response channels: the H1 estimate
  (:mod:`.records`).
- **UFF type 58** (``.uff``, ``.unv``; needs the optional ``pyuff``: ``pip install
  'activemount[measured]'``) — FRF records mapped to outputs and inputs by node:direction
  (:func:`parse_mapping`).
- **activemount sweep** (``.nc``, ``.zarr``) — the response of one parameter set.

Files are untrusted (:mod:`.files`): nothing is evaluated, every problem is one line naming
the file and the field.
"""

from __future__ import annotations

import json
import math
import re
import tomllib
from dataclasses import replace
from pathlib import Path

import numpy as np

from .. import validation as vd
from ..errors import ActivemountError
from ..sweep.spec import FREQ_DIM, OLD_FREQ_DIM
from ..sweep.verify import open_dataset
from ..validation import snippet, suggest
from .files import CELL, MAX_CHANNELS, check_file, check_finite, check_frequencies, fail, read_csv_columns
from .measurement import QUANTITIES, Measurement, to_receptance
from .records import time_record_frf
from .written import is_written_csv, is_written_nc, read_written_csv, read_written_nc

FRF_SUFFIXES = {"_re": "re", "_im": "im", "_mag": "mag", "_phase_deg": "phase", "_coh": "coh"}


# --- FRF CSV --------------------------------------------------------------------------------

def read_frf_csv(path, input: str | None = None, quantity: str = "receptance") -> Measurement:
    """Read an FRF CSV (see the module docstring).

    Parameters
    ----------
    path : str or Path
    input : str, optional
        The input of every channel (None: the topology's first excitation, filled in by
        :meth:`Measurement.validate`).
    quantity : {"receptance", "mobility", "accelerance"}
        What the columns hold (converted to receptance).

    Returns
    -------
    Measurement
        Not yet validated against a model (:meth:`Measurement.validate`).
    """
    path = check_file(path)
    header, cols = read_csv_columns(path)
    if "freq_hz" not in cols:
        fail(path, f"no freq_hz column (header: {snippet(','.join(header), 60)}); the first "
                   f"column must be freq_hz")
    f = cols["freq_hz"]
    check_frequencies(path, f)
    parts: dict[str, dict[str, np.ndarray]] = {}
    for name in header:
        if name == "freq_hz":
            continue
        for suf, key in FRF_SUFFIXES.items():
            if name.endswith(suf) and len(name) > len(suf):
                parts.setdefault(name[: -len(suf)], {})[key] = cols[name]
                check_finite(path, name, cols[name])
                break
        else:
            fail(path, f"column {snippet(name, CELL)} is not <output>_re, _im, _mag, _phase_deg or "
                       f"_coh; rename or remove it")
    if not parts:
        fail(path, "no FRF columns; add <output>_re,<output>_im (or _mag,_phase_deg)")
    if len(parts) > MAX_CHANNELS:
        fail(path, f"{len(parts)} outputs exceed the limit of {MAX_CHANNELS}")
    outs, frf, coh = [], [], []
    for out, p in parts.items():
        if "re" in p or "im" in p:
            if "mag" in p or "phase" in p:
                fail(path, f"{snippet(out, CELL)}: give either _re/_im or _mag/_phase_deg, not both")
            for k in ("re", "im"):
                if k not in p:
                    fail(path, f"{snippet(out, CELL)}: missing column {snippet(out + '_' + k, CELL)}")
            h = p["re"] + 1j * p["im"]
        elif "mag" in p or "phase" in p:
            for k, suf in (("mag", "_mag"), ("phase", "_phase_deg")):
                if k not in p:
                    fail(path, f"{snippet(out, CELL)}: missing column {snippet(out + suf, CELL)}")
            if np.any(p["mag"] < 0):
                r = int(np.nonzero(p["mag"] < 0)[0][0]) + 1
                fail(path, f"{snippet(out + '_mag', CELL)}: row {r} is negative; magnitudes are >= 0")
            h = p["mag"] * np.exp(1j * np.radians(p["phase"]))
        else:
            fail(path, f"{snippet(out, CELL)}: only a coherence column; add {out}_re,{out}_im")
        if "coh" in p and np.any((p["coh"] < 0) | (p["coh"] > 1)):
            fail(path, f"{snippet(out + '_coh', CELL)}: coherence must lie in [0, 1]")
        outs.append(out)
        frf.append(h)
        coh.append(p.get("coh"))
    H = to_receptance(np.column_stack(frf), f, quantity)
    coherence = None
    if any(c is not None for c in coh):
        coherence = np.column_stack([np.ones_like(f) if c is None else c for c in coh])
    return Measurement(f, H, tuple(outs), (input,) * len(outs), path.name, coherence)


# --- UFF type 58 ----------------------------------------------------------------------------

_MAP_ITEM = re.compile(r"^(@?)\s*(-?\d+)\s*:\s*([+-]?\d+)\s*=\s*([A-Za-z_][A-Za-z0-9_]*)$")


def parse_mapping(spec) -> dict:
    """UFF node:direction mapping from a TOML file or an inline option.

    File::

        [outputs]          # response node:direction -> position
        "101:3" = "P1"
        [inputs]           # reference node:direction -> input (default: the excitation)
        "1:3" = "W"

    Inline: ``101:3=P1,104:3=P4,@1:3=W`` (``@`` marks a reference node).  Directions are
    matched by magnitude; a negative direction in the file flips the sign of the record.

    Parameters
    ----------
    spec : str, Path, dict or None
        A TOML file, the inline form, or the parsed tables (None: no mapping).

    Returns
    -------
    dict
        ``{"outputs": {(node, dir): position}, "inputs": {(node, dir): input}}``.
    """
    out = {"outputs": {}, "inputs": {}}
    if spec is None:
        return out
    if isinstance(spec, dict):
        raw = spec
        where = "mapping"
    elif Path(str(spec)).is_file():
        p = Path(str(spec))
        if p.stat().st_size > 1 << 20:
            fail(p, "mapping file larger than 1 MiB")
        try:
            raw = tomllib.loads(p.read_text(encoding="utf-8"))
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
            fail(p, f"not valid TOML ({snippet(str(exc).splitlines()[0], 60)}); write "
                    f"[outputs] \"NODE:DIR\" = \"POSITION\" lines")
        where = p.name
    else:
        raw = {"outputs": {}, "inputs": {}}
        for item in str(spec).split(","):
            item = item.strip()
            m = _MAP_ITEM.match(item)
            if not m:
                raise ActivemountError(f"mapping: {snippet(item, CELL)} is not NODE:DIR=NAME (or "
                                       f"@NODE:DIR=INPUT), e.g. 101:3=POSITION,@1:3=INPUT")
            table = "inputs" if m.group(1) else "outputs"
            raw[table][f"{m.group(2)}:{m.group(3)}"] = m.group(4)
        where = "mapping"
    for key in raw:
        if key not in ("outputs", "inputs"):
            raise ActivemountError(f"{where}: unknown table {snippet(key, CELL)}; use [outputs] and "
                                   f"[inputs]")
    for table in ("outputs", "inputs"):
        entries = raw.get(table, {})
        if not isinstance(entries, dict):
            raise ActivemountError(f"{where}: [{table}] must be a table of \"NODE:DIR\" = NAME")
        for k, v in entries.items():
            m = re.match(r"^\s*(-?\d+)\s*:\s*([+-]?\d+)\s*$", str(k))
            if not m or not isinstance(v, str):
                raise ActivemountError(f"{where}: [{table}] {snippet(k, CELL)} = {snippet(v, CELL)}: write "
                                       f"\"NODE:DIR\" = \"NAME\"")
            out[table][(int(m.group(1)), abs(int(m.group(2))))] = v
    if not out["outputs"]:
        raise ActivemountError(f"{where}: maps no response node to a position; add e.g. "
                               f"101:3=POSITION")
    return out


#: UFF ordinate specific data types: 8 displacement, 11 velocity, 12 acceleration.
_UFF_QUANTITY = {8: "receptance", 11: "mobility", 12: "accelerance"}


def _pyuff():
    try:
        import pyuff
    except ImportError:
        raise ActivemountError("reading UFF files needs pyuff: pip install "
                               "'activemount[measured]'") from None
    return pyuff


def read_uff(path, mapping, quantity: str | None = None) -> Measurement:
    """FRF records (type 58, function type 4) of a UFF file, mapped by :func:`parse_mapping`.

    The quantity comes from each record's ordinate data type (8 displacement, 11 velocity,
    12 acceleration) unless ``quantity`` overrides it; values are taken as SI.

    Parameters
    ----------
    path : str or Path
        A ``.uff``/``.unv`` file (needs ``pyuff``).
    mapping : str, Path or dict
        Node:direction -> position and input (:func:`parse_mapping`).
    quantity : {"receptance", "mobility", "accelerance"}, optional
        Overrides the records' ordinate data types.

    Returns
    -------
    Measurement
        Inputs of unmapped reference nodes are None (the excitation).
    """
    path = check_file(path)
    pyuff = _pyuff()
    mp = parse_mapping(mapping)
    try:
        uff = pyuff.UFF(str(path))
        types = list(uff.get_set_types())
        idx = [i for i, t in enumerate(types) if int(t) == 58]
        if not idx:
            fail(path, "no type-58 (function at nodal DOF) records")
        sets = uff.read_sets(idx)
    except ActivemountError:
        raise
    except Exception as exc:  # pyuff raises many types on a malformed file
        fail(path, f"not a readable UFF file ({type(exc).__name__}: {snippet(str(exc), 40)})")
    if isinstance(sets, dict):
        sets = [sets]
    outs, ins, cols, grid = [], [], [], None
    found = []
    for r, s in enumerate(sets, 1):
        try:
            node, rdir = int(s["rsp_node"]), int(s["rsp_dir"])
            ref, fdir = int(s["ref_node"]), int(s["ref_dir"])
            ftype = int(s.get("func_type", 4))
            x = np.asarray(s["x"], dtype=float)
            data = np.asarray(s["data"])
        except (KeyError, TypeError, ValueError):
            fail(path, f"record {r}: missing or malformed node, direction or data fields")
        found.append(f"{node}:{abs(rdir)}")
        name = mp["outputs"].get((node, abs(rdir)))
        if name is None or ftype != 4:
            continue
        if not np.iscomplexobj(data):
            fail(path, f"record {r} ({node}:{rdir}): real data; an FRF record is complex")
        if data.shape != x.shape or data.ndim != 1:
            fail(path, f"record {r} ({node}:{rdir}): {data.size} values for {x.size} "
                       f"frequencies")
        check_frequencies(path, x, f"record {r} ({node}:{rdir}) frequencies")
        check_finite(path, f"record {r} ({node}:{rdir})", data)
        if grid is None:
            grid = x
        elif grid.shape != x.shape or not np.allclose(grid, x, rtol=1e-9, atol=0):
            fail(path, f"record {r} ({node}:{rdir}) has another frequency grid than the "
                       f"first mapped record; export all records on one grid")
        q = quantity or _UFF_QUANTITY.get(int(s.get("ordinate_spec_data_type", 8)), None)
        if q is None:
            fail(path, f"record {r} ({node}:{rdir}): ordinate data type "
                       f"{s.get('ordinate_spec_data_type')} is not displacement (8), velocity "
                       f"(11) or acceleration (12); give `quantity`")
        sign = (1 if rdir >= 0 else -1) * (1 if fdir >= 0 else -1)
        cols.append(sign * to_receptance(data[:, None], x, q)[:, 0])
        outs.append(name)
        ins.append(mp["inputs"].get((ref, abs(fdir))))
    if not cols:
        shown = ", ".join(sorted(set(found))[:6])
        fail(path, f"no FRF record (function type 4) matches the mapping; response nodes in "
                   f"the file: {snippet(shown, 60)}")
    return Measurement(grid, np.column_stack(cols), tuple(outs), tuple(ins), path.name)


# --- activemount sweeps ---------------------------------------------------------------------

def read_sweep(path, isel: dict | None = None, verify: bool = True) -> Measurement:
    """Receptances of one parameter set of an ``activemount sweep --quantity response`` dataset.

    The dataset is netCDF4 ``.nc`` or the zarr store ``.zarr``
    (:func:`activemount.sweep.store.open_dataset`): the response phasor (``response_re_m``,
    ``response_im_m``, or ``response_amp_m``, ``response_phase_deg`` with ``--complex
    magphase``; float64 or float32) over the attribute ``force_n``.  A store the sweep has
    not finished (attribute ``complete`` 0) is refused.

    Parameters
    ----------
    path : str or Path
    isel : dict, optional
        Dimension -> index selecting one parameter set of a sweep that holds several.
    verify : bool
        Check the dataset's checksums first (:func:`activemount.sweep.open_dataset`);
        False reads a damaged one anyway, with a warning.

    Returns
    -------
    Measurement
        One channel per swept position, from the topology's excitation.
    """
    path = check_file(path)
    if path.suffix == ".zarr":
        try:
            import zarr  # noqa: F401
        except ImportError:
            raise ActivemountError("path: reading .zarr sweeps needs zarr: pip install zarr") \
                from None
    unfinished = ("the sweep store is not finished (complete = 0); run the same sweep "
                  "(`run_sweep`, same arguments) again to finish it")
    if path.is_dir() and _store_attrs(path).get("complete", 1) != 1:
        fail(path, unfinished)  # (an unfinished store has no consolidated metadata)
    ds = open_dataset(path, verify=verify)  # a damaged dataset: one line naming the chunk
    with ds:
        if ds.attrs.get("complete", 1) != 1:
            fail(path, unfinished)
        pairs = (("response_re_m", "response_im_m"), ("response_amp_m", "response_phase_deg"))
        pair = next((pr for pr in pairs if all(v in ds.data_vars for v in pr)), None)
        if pair is None:
            fail(path, "no response_re_m/response_im_m (or response_amp_m/"
                       "response_phase_deg) variables; sweep the quantity "
                       "'response'")
        fdim = next((d for d in (FREQ_DIM, OLD_FREQ_DIM) if d in ds.coords), None)
        if fdim is None or "position" not in ds.coords:  # freq: a sweep of activemount 0.1.0
            fail(path, f"needs {FREQ_DIM} and position coordinates (an activemount sweep)")
        try:
            force = float(ds.attrs.get("force_n", float("nan")))
        except (TypeError, ValueError):
            force = float("nan")
        if not (math.isfinite(force) and force != 0):
            fail(path, "attribute force_n is missing or 0; cannot normalise to m/N")
        a_, b_ = ds[pair[0]], ds[pair[1]]
        if isel:
            a_, b_ = a_.isel(isel), b_.isel(isel)
        extra = {d: n for d, n in a_.sizes.items() if d not in (fdim, "position")}
        many = {d: n for d, n in extra.items() if n > 1}
        if many:
            fail(path, f"holds {int(np.prod(list(many.values())))} parameter sets "
                       f"({', '.join(f'{d}: {n}' for d, n in many.items())}); select one "
                       f"(read_sweep(..., isel={{...}}))")
        a_ = a_.squeeze(list(extra)).transpose(fdim, "position")
        b_ = b_.squeeze(list(extra)).transpose(fdim, "position")
        f = np.asarray(ds[fdim].values, dtype=float)
        check_frequencies(path, f, fdim)
        x, y = np.asarray(a_.values, float), np.asarray(b_.values, float)
        Y = x + 1j * y if pair[0] == "response_re_m" else x * np.exp(1j * np.radians(y))
        H = Y / force
        check_finite(path, "response", H.ravel())
        outs = tuple(str(p) for p in ds["position"].values)
    return Measurement(f, H, outs, (None,) * len(outs), path.name)


def read_dataset(path, verify: bool = True, input: str | None = None,
                 quantity: str | None = None) -> Measurement:
    """A ``.nc`` or ``.zarr`` measurement: the FRF file of ``activemount frf --out FILE.nc``
    (:func:`activemount.measured.written.read_written_nc`) or a sweep dataset
    (:func:`read_sweep`, verified unless ``verify`` is False).

    Parameters
    ----------
    path : str or Path
    verify : bool
        Check a sweep dataset's checksums, or an FRF file's content hash, first.
    input, quantity : str, optional
        Checked against what an FRF file records.

    Returns
    -------
    Measurement
        Not yet validated against a model.
    """
    path = check_file(path)
    if path.suffix.lower() == ".nc" and (ds := _written_nc(path)) is not None:
        with ds:
            return read_written_nc(path, ds, input, quantity, verify=verify)
    return read_sweep(path, verify=verify)


def _written_nc(path: Path):
    """The dataset of an ``activemount frf --out FILE.nc`` file, else None (a sweep's)."""
    import xarray as xr

    try:
        ds = xr.open_dataset(path, engine="scipy")
    except Exception:  # not netCDF-3: a sweep's netCDF4 (verified by read_sweep) or foreign
        return None
    if is_written_nc(ds):
        return ds
    ds.close()
    return None


def _store_attrs(path: Path) -> dict:
    """The root attributes (``.zattrs``, at most 1 MiB of JSON) of a zarr store, else {}."""
    p = path / ".zattrs"
    try:
        if p.is_file() and p.stat().st_size <= 1 << 20:
            raw = json.loads(p.read_text(encoding="utf-8"))
            return raw if isinstance(raw, dict) else {}
    except (OSError, ValueError):
        pass
    return {}


# --- dispatch -------------------------------------------------------------------------------

def load_measurement(path, model=None, *, input: str | None = None,
                     quantity: str = "receptance", mapping=None, fs: float | None = None,
                     channels: str | None = None, nperseg: int | None = None) -> Measurement:
    """Read any supported file (see the module docstring), validated against ``model``.

    FRF CSVs have a ``freq_hz`` column; other CSVs and ``.npy`` are time records.

    Parameters
    ----------
    path : str or Path
        ``.csv`` (FRF or time record), ``.npy``, ``.uff``/``.unv``, ``.nc`` or ``.zarr``.
    model : Model, optional
        Checks outputs and inputs and fills the default input.
    input : str, optional
        The input of FRF and time-record channels (default: the first excitation; an
        actuator for a measured secondary path).
    quantity : {"receptance", "mobility", "accelerance"}
        What the file holds (converted to receptance m/N).
    mapping : str, dict or path, optional
        UFF node:direction -> position (:func:`parse_mapping`).
    fs : float, optional
        Time records without ``time_s``: the sampling frequency [Hz].
    channels : str, optional
        Time records: the column names (``.npy``) or the columns to use.
    nperseg : int, optional
        Time records: the Welch segment length.

    Returns
    -------
    Measurement
    """
    path = check_file(path)
    suf = path.suffix.lower()
    vd.choice(quantity, "quantity", QUANTITIES)
    if input is not None and model is not None and input not in model.inputs:
        raise ActivemountError(f"input: {snippet(input, CELL)} is not an input of {model.topology}"
                               f"{suggest(input, model.inputs)}; inputs: "
                               f"{', '.join(model.inputs)}")
    if suf in (".uff", ".unv"):
        m = read_uff(path, mapping, None if quantity == "receptance" else quantity)
        if input is not None:
            m = replace(m, inputs=tuple(input if i is None else i for i in m.inputs))
    elif suf in (".nc", ".zarr"):
        m = read_dataset(path, input=input, quantity=quantity)
    elif suf == ".npy":
        return time_record_frf(path, model, fs, channels, input, quantity, nperseg)
    elif suf == ".csv":
        with path.open(encoding="utf-8", errors="replace") as fh:
            head = ""
            for line in fh:
                if line.strip() and not line.lstrip().startswith("#"):
                    head = line
                    break
        names = [h.strip() for h in head.split(",")]
        if is_written_csv(names):  # `activemount frf --out FILE.csv`
            m = read_written_csv(path, input, quantity)
        elif "freq_hz" in names or any(n.endswith(suf) for n in names for suf in FRF_SUFFIXES):
            m = read_frf_csv(path, input, quantity)
        else:
            return time_record_frf(path, model, fs, channels, input, quantity, nperseg)
    else:
        raise ActivemountError(f"path: {path.name}: unknown format {snippet(suf, CELL)}; give "
                               f".csv (FRF or time record), .npy, .uff/.unv, .nc or .zarr")
    return m.validate(model) if model is not None else m
