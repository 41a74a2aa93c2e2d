"""Measured data: frequency-response functions and test records from a rig.

Every reader returns a :class:`Measurement` — receptances [m/N] over one frequency grid, one
column per (output, input) channel — that :func:`activemount.fit.fit` fits and
:func:`secondary_path_estimate` turns into the FxLMS secondary-path estimate.

Formats (:func:`load_measurement` picks by suffix and content):

- **FRF CSV** — a ``freq_hz`` column and per measured output ``<out>_re, <out>_im`` or
  ``<out>_mag, <out>_phase_deg`` (optionally ``<out>_coh``), from one input (``input``:
  the excitation by default, or an actuator for a measured secondary path).  Mobility
  [m/s/N] or accelerance [m/s^2/N] is converted to receptance with ``quantity=``.
- **Time record CSV/NPY** — a force channel (``force`` or an input's name) and one or more
  response channels named by outputs (``time_s`` or ``fs``): H1 = S_fy / S_ff with Welch
  averaging (``scipy.signal.csd``/``welch``) and the coherence, as a rig's DAQ gives.
- **UFF type 58** (``.uff``, ``.unv``; needs the optional ``pyuff``: ``pip install
  'activemount[measured]'``) — FRF records mapped to outputs and inputs by node:direction
  (:func:`parse_mapping`).
- **activemount sweep** (``.nc``, ``.zarr``) — the response of one parameter set.

Files are untrusted: a missing column, a non-monotonic or repeated frequency, a NaN, an
output the topology lacks or an absurd size is a one-line :class:`ActivemountError` naming
the file and the field, quoting at most a short sanitised snippet.  Nothing is evaluated
(``.npy`` is read with ``allow_pickle=False``).
"""

from __future__ import annotations

import csv
import math
import re
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from .. import validation as vd
from ..atomic import write_text
from ..errors import ActivemountError
from ..validation import snippet, suggest

QUANTITIES = ("receptance", "mobility", "accelerance")
#: Largest file read [bytes] and the largest grids accepted.
MAX_FILE_BYTES = 1 << 30
MAX_FREQUENCIES = 1_000_000
MAX_SAMPLES = 50_000_000
MAX_CHANNELS = 256
FRF_SUFFIXES = {"_re": "re", "_im": "im", "_mag": "mag", "_phase_deg": "phase", "_coh": "coh"}
TIME_COLUMN = "time_s"
FORCE_COLUMN = "force"
#: characters of a file's cell, column or name quoted in an error (validation.snippet)
CELL = 24


def _fail(path, msg: str):
    raise ActivemountError(f"{Path(path).name}: {msg}")


@dataclass
class Measurement:
    """Measured receptances on one frequency grid.

    Attributes
    ----------
    freq_hz : ndarray (NW,)
        Strictly increasing frequencies [Hz], all > 0.
    frf : ndarray (NW, NCH) complex
        Receptance [m/N] of each channel (displacement of ``outputs[j]`` per unit force of
        ``inputs[j]``), phase relative to the force.
    outputs, inputs : tuple of str
        Channel j's output (a named position) and input (an excitation or an actuator);
        an input of None stands for the topology's first excitation until :meth:`validate`.
    source : str
        File name (for messages).
    coherence : ndarray (NW, NCH) or None
        Ordinary coherence of an H1 estimate (or given in the file).
    """

    freq_hz: np.ndarray
    frf: np.ndarray
    outputs: tuple
    inputs: tuple
    source: str = ""
    coherence: np.ndarray | None = field(default=None, repr=False)

    @property
    def omega(self) -> np.ndarray:
        return 2 * np.pi * self.freq_hz

    @property
    def channels(self) -> list[tuple[str, str]]:
        return list(zip(self.outputs, self.inputs, strict=True))

    def channel(self, output: str, input: str | None = None) -> np.ndarray:
        """Receptance [m/N] of one channel over frequency."""
        for j, (o, i) in enumerate(self.channels):
            if o == output and (input is None or i == input):
                return self.frf[:, j]
        raise ActivemountError(f"{self.source}: no channel {output!r}"
                               + (f" from {input!r}" if input else "")
                               + f"; channels: {', '.join(f'{o}/{i}' for o, i in self.channels)}")

    def validate(self, model) -> Measurement:
        """Check every output and input against ``model``'s topology; fill default inputs."""
        exc = [n for n, kind in zip(model.kernels.INPUT_NAMES, model.kernels.INPUT_KINDS,
                                    strict=True) if kind == "excitation"]
        inputs = tuple(exc[0] if i is None else i for i in self.inputs)
        for o in self.outputs:
            if o not in model.outputs:
                _fail(self.source, f"output {snippet(o, CELL)} is not a position of {model.topology}"
                                   f"{suggest(o, model.outputs)}; positions: "
                                   f"{', '.join(model.outputs)}")
        for i in inputs:
            if i not in model.inputs:
                _fail(self.source, f"input {snippet(i, CELL)} is not an input of {model.topology}"
                                   f"{suggest(i, model.inputs)}; inputs: "
                                   f"{', '.join(model.inputs)}")
        if len(set(zip(self.outputs, inputs, strict=True))) != len(inputs):
            _fail(self.source, "a channel (output, input) appears twice; keep one")
        return replace(self, inputs=inputs)

    def band(self, fmin: float | None = None, fmax: float | None = None) -> Measurement:
        """The frequencies within [fmin, fmax] [Hz]."""
        sel = np.ones(self.freq_hz.size, bool)
        if fmin is not None:
            sel &= self.freq_hz >= fmin
        if fmax is not None:
            sel &= self.freq_hz <= fmax
        if not sel.any():
            raise ActivemountError(f"{self.source}: no frequency within the band "
                                   f"{fmin if fmin is not None else 0:g}-"
                                   f"{fmax if fmax is not None else math.inf:g} Hz")
        coh = None if self.coherence is None else self.coherence[sel]
        return replace(self, freq_hz=self.freq_hz[sel], frf=self.frf[sel], coherence=coh)

    def to_csv(self, path) -> Path:
        """Write the FRF CSV (``freq_hz, <out>_re, <out>_im[, <out>_coh]``) atomically.

        All channels must share one input (the CSV names outputs only).
        """
        if len(set(self.inputs)) > 1:
            raise ActivemountError("to_csv: the channels come from several inputs; write one "
                                   "file per input")
        path = Path(path)
        cols = ["freq_hz"]
        data = [self.freq_hz]
        for j, o in enumerate(self.outputs):
            cols += [f"{o}_re", f"{o}_im"]
            data += [self.frf[:, j].real, self.frf[:, j].imag]
            if self.coherence is not None:
                cols.append(f"{o}_coh")
                data.append(self.coherence[:, j])
        arr = np.column_stack(data)
        head = f"# input = {self.inputs[0] if self.inputs[0] else 'excitation'}; receptance m/N\n"
        text = head + ",".join(cols) + "\n" + "\n".join(
            ",".join(f"{v:.17g}" for v in row) for row in arr) + "\n"
        path.parent.mkdir(parents=True, exist_ok=True)
        write_text(path, text)
        return path


# --- generic checks -----------------------------------------------------------------------

def _check_file(path, arg: str = "path") -> Path:
    path = Path(path)
    if path.is_dir() and path.suffix != ".zarr":
        raise vd.fail(arg, f"{snippet(str(path), 80)} is a folder; give a file")
    if not path.exists():
        raise vd.fail(arg, f"file {snippet(str(path), 80)} does not exist")
    if path.is_file() and path.stat().st_size > MAX_FILE_BYTES:
        _fail(path, f"{path.stat().st_size:,} bytes exceed the {MAX_FILE_BYTES:,}-byte limit; "
                    f"split or decimate the data")
    return path


def check_frequencies(path, f: np.ndarray, column: str = "freq_hz") -> None:
    """Finite, > 0, strictly increasing, no repeats — else a one-line error naming the row."""
    if f.size == 0:
        _fail(path, f"{column}: no rows; give at least one frequency")
    if f.size > MAX_FREQUENCIES:
        _fail(path, f"{column}: {f.size:,} frequencies exceed the {MAX_FREQUENCIES:,} limit")
    bad = np.nonzero(~np.isfinite(f))[0]
    if bad.size:
        _fail(path, f"{column}: row {bad[0] + 1} is not finite; give numbers in Hz")
    bad = np.nonzero(f <= 0)[0]
    if bad.size:
        _fail(path, f"{column}: row {bad[0] + 1} is {f[bad[0]]:g} Hz; frequencies must be > 0")
    d = np.diff(f)
    rep = np.nonzero(d == 0)[0]
    if rep.size:
        _fail(path, f"{column}: {f[rep[0]]:g} Hz appears twice (rows {rep[0] + 1} and "
                    f"{rep[0] + 2}); remove the duplicate")
    dec = np.nonzero(d < 0)[0]
    if dec.size:
        _fail(path, f"{column}: not increasing at row {dec[0] + 2} ({f[dec[0]]:g} then "
                    f"{f[dec[0] + 1]:g} Hz); sort the rows by frequency")


def _check_finite(path, column: str, v: np.ndarray) -> None:
    bad = np.nonzero(~np.isfinite(v))[0]
    if bad.size:
        _fail(path, f"{column}: row {bad[0] + 1} is not finite (NaN or inf); give finite "
                    f"numbers")


def to_receptance(frf: np.ndarray, freq_hz: np.ndarray, quantity: str, where: str = "") -> np.ndarray:
    """Receptance [m/N] from receptance, mobility (v/F = i w H) or accelerance (-w^2 H)."""
    vd.choice(quantity, "quantity", QUANTITIES)
    w = (2 * np.pi * freq_hz)[:, None]
    if quantity == "mobility":
        return frf / (1j * w)
    if quantity == "accelerance":
        return frf / -(w**2)
    return frf


# --- CSV ------------------------------------------------------------------------------------

def _read_csv_columns(path: Path) -> tuple[list[str], dict[str, np.ndarray]]:
    """Header names and float columns of a CSV (``#`` comment lines skipped)."""
    try:
        with path.open(newline="", encoding="utf-8") as fh:
            rows = csv.reader(line for line in fh if line.strip() and not line.lstrip().startswith("#"))
            try:
                header = [h.strip() for h in next(rows)]
            except StopIteration:
                _fail(path, "empty file; give a header line and data rows")
            if len(header) > MAX_CHANNELS * 5 + 2:
                _fail(path, f"{len(header)} columns exceed the limit of {MAX_CHANNELS * 5 + 2}")
            seen = set()
            for h in header:
                if not h:
                    _fail(path, "the header has an empty column name; name every column")
                if h in seen:
                    _fail(path, f"column {snippet(h, CELL)} appears twice in the header; rename one")
                seen.add(h)
            cols: list[list[str]] = [[] for _ in header]
            for r, row in enumerate(rows, start=2):
                if len(row) != len(header):
                    _fail(path, f"row {r - 1} has {len(row)} fields, the header "
                                f"{len(header)}; give one value per column")
                if r > MAX_SAMPLES + 1:
                    _fail(path, f"more than {MAX_SAMPLES:,} rows; decimate the record")
                for c, v in zip(cols, row, strict=True):
                    c.append(v)
    except UnicodeDecodeError:
        _fail(path, "not a UTF-8 text file; give a CSV file")
    except csv.Error as exc:
        _fail(path, f"not a valid CSV file ({snippet(str(exc), 60)})")
    out = {}
    for name, values in zip(header, cols, strict=True):
        try:
            out[name] = np.array(values, dtype=float)
        except ValueError:
            for r, v in enumerate(values, 1):
                try:
                    float(v)
                except ValueError:
                    _fail(path, f"{snippet(name, CELL)}: row {r} is {snippet(v, CELL)}, not a number")
    return header, out


def read_frf_csv(path, input: str | None = None, quantity: str = "receptance") -> Measurement:
    """Read an FRF CSV (see the module docstring); outputs are checked by :meth:`validate`."""
    path = _check_file(path)
    header, cols = _read_csv_columns(path)
    if "freq_hz" not in cols:
        _fail(path, f"no freq_hz column (header: {snippet(','.join(header), 60)}); the first "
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
                _check_finite(path, name, cols[name])
                break
        else:
            _fail(path, f"column {snippet(name, CELL)} is not <output>_re, _im, _mag, _phase_deg or "
                        f"_coh; rename or remove it")
    if not parts:
        _fail(path, "no FRF columns; add <output>_re,<output>_im (or _mag,_phase_deg)")
    if len(parts) > MAX_CHANNELS:
        _fail(path, f"{len(parts)} outputs exceed the limit of {MAX_CHANNELS}")
    outs, frf, coh = [], [], []
    for out, p in parts.items():
        if "re" in p or "im" in p:
            if "mag" in p or "phase" in p:
                _fail(path, f"{snippet(out, CELL)}: give either _re/_im or _mag/_phase_deg, not both")
            for k in ("re", "im"):
                if k not in p:
                    _fail(path, f"{snippet(out, CELL)}: missing column {snippet(out + '_' + k, CELL)}")
            h = p["re"] + 1j * p["im"]
        elif "mag" in p or "phase" in p:
            for k, suf in (("mag", "_mag"), ("phase", "_phase_deg")):
                if k not in p:
                    _fail(path, f"{snippet(out, CELL)}: missing column {snippet(out + suf, CELL)}")
            if np.any(p["mag"] < 0):
                r = int(np.nonzero(p["mag"] < 0)[0][0]) + 1
                _fail(path, f"{snippet(out + '_mag', CELL)}: row {r} is negative; magnitudes are >= 0")
            h = p["mag"] * np.exp(1j * np.radians(p["phase"]))
        else:
            _fail(path, f"{snippet(out, CELL)}: only a coherence column; add {out}_re,{out}_im")
        if "coh" in p and np.any((p["coh"] < 0) | (p["coh"] > 1)):
            _fail(path, f"{snippet(out + '_coh', CELL)}: coherence must lie in [0, 1]")
        outs.append(out)
        frf.append(h)
        coh.append(p.get("coh"))
    H = to_receptance(np.column_stack(frf), f, quantity)
    coherence = None
    if any(c is not None for c in coh):
        coherence = np.column_stack([np.ones_like(f) if c is None else c for c in coh])
    return Measurement(f, H, tuple(outs), (input,) * len(outs), path.name, coherence)


# --- time records -> H1 ---------------------------------------------------------------------

def h1_estimate(force, responses, fs: float, nperseg: int | None = None,
                noverlap: int | None = None, window: str = "hann"):
    """H1 estimate S_fy / S_ff with Welch averaging, and the ordinary coherence.

    Parameters
    ----------
    force : (NT,) array
        Input force samples [N].
    responses : (NT, NCH) array
        Response samples.
    fs : float
        Sampling frequency [Hz].
    nperseg : int, optional
        Segment length (default: the largest power of two giving >= 8 segments at 50 %
        overlap, at most 2**16).

    Returns
    -------
    freq_hz (NF,), H (NF, NCH) complex, coherence (NF, NCH) — without the 0 Hz bin.
    """
    from scipy import signal

    x = np.asarray(force, dtype=float)
    y = np.asarray(responses, dtype=float)
    if y.ndim == 1:
        y = y[:, None]
    n = x.size
    if nperseg is None:
        nperseg = int(min(2**16, 2 ** max(3, math.floor(math.log2(max(n, 16) / 4.5)))))
    nperseg = int(nperseg)
    if not 8 <= nperseg <= n // 2:
        raise ActivemountError(f"nperseg: {nperseg} must be in [8, {n // 2}] (at least two "
                               f"segments of the {n}-sample record)")
    noverlap = nperseg // 2 if noverlap is None else int(noverlap)
    kw = {"fs": fs, "window": window, "nperseg": nperseg, "noverlap": noverlap,
          "detrend": False}
    f, pxx = signal.welch(x, **kw)
    _, pxy = signal.csd(x[:, None], y, axis=0, **kw)
    _, pyy = signal.welch(y, axis=0, **kw)
    keep = f > 0
    f, pxx, pxy, pyy = f[keep], pxx[keep], pxy[keep], pyy[keep]
    with np.errstate(divide="ignore", invalid="ignore"):
        H = pxy / pxx[:, None]
        coh = np.abs(pxy) ** 2 / (pxx[:, None] * pyy)
    ok = pxx > 1e-30 * pxx.max() if pxx.size and pxx.max() > 0 else np.zeros(f.size, bool)
    if not ok.any():
        raise ActivemountError("the force channel carries no power; check the force column")
    return f[ok], H[ok], np.clip(np.nan_to_num(coh[ok]), 0.0, 1.0)


def read_time_record(path, fs: float | None = None, channels: str | None = None):
    """Read a time record (CSV or NPY): (samples by channel name, fs [Hz], force column).

    CSV: a header naming the columns; ``time_s`` (uniform, from 0) or ``fs``.  NPY: a 2-D
    float array whose columns ``channels`` names (``"force,P1,P4"``, optionally with
    ``time_s``).  The force column is ``force`` (the input ``input``, default the first
    excitation) or an input's name (see :func:`time_record_frf`).
    """
    path = _check_file(path)
    if path.suffix.lower() == ".npy":
        try:
            arr = np.load(path, allow_pickle=False, mmap_mode="r")
        except ValueError as exc:
            _fail(path, f"not a numeric .npy array ({snippet(str(exc), 60)}); save a 2-D float array")
        except OSError:
            _fail(path, "not a .npy file; save it with numpy.save")
        if arr.ndim != 2 or arr.dtype.kind not in "fiu":
            _fail(path, f"expected a 2-D numeric array (samples x channels), got shape "
                        f"{arr.shape} of {arr.dtype}")
        if arr.shape[0] > MAX_SAMPLES or arr.shape[1] > MAX_CHANNELS:
            _fail(path, f"shape {arr.shape} exceeds {MAX_SAMPLES:,} samples or "
                        f"{MAX_CHANNELS} channels")
        if not channels:
            _fail(path, "a .npy record has no column names; give `channels` force,POSITION,... "
                        "(one name per column)")
        names = [c.strip() for c in channels.split(",")]
        if len(names) != arr.shape[1]:
            _fail(path, f"`channels` names {len(names)} columns, the array has {arr.shape[1]}")
        if len(set(names)) != len(names):
            _fail(path, "`channels` names a column twice")
        cols = {n: np.asarray(arr[:, i], dtype=float) for i, n in enumerate(names)}
    else:
        names, cols = _read_csv_columns(path)
        if channels:
            want = [c.strip() for c in channels.split(",")]
            for c in want:
                if c not in cols:
                    _fail(path, f"`channels`: no column {snippet(c, CELL)}")
            names = [n for n in names if n in want or n == TIME_COLUMN]
            cols = {n: cols[n] for n in names}
    for n in names:
        _check_finite(path, n, cols[n])
    nt = next(iter(cols.values())).size
    if nt < 16:
        _fail(path, f"{nt} samples; a record needs at least 16")
    if TIME_COLUMN in cols:
        t = cols.pop(TIME_COLUMN)
        names = [n for n in names if n != TIME_COLUMN]
        d = np.diff(t)
        dt = float(np.median(d))
        if not dt > 0 or np.any(np.abs(d - dt) > 1e-3 * dt):
            i = int(np.argmax(np.abs(d - dt))) + 2 if dt > 0 else 2
            _fail(path, f"{TIME_COLUMN}: not uniformly increasing (row {i}); give uniform "
                        f"sampling")
        fs_t = 1.0 / dt
        if fs is not None and abs(fs_t - fs) > 1e-3 * fs:
            _fail(path, f"{TIME_COLUMN} gives {fs_t:.6g} Hz but `fs` is {fs:g}; drop one")
        fs = fs_t
    if fs is None:
        _fail(path, f"no {TIME_COLUMN} column; give it or the sampling frequency `fs`")
    if not (math.isfinite(fs) and fs > 0):
        raise vd.fail("fs", f"must be finite and > 0 Hz, got {fs!r}")
    return cols, names, float(fs)


def time_record_frf(path, model=None, fs: float | None = None, channels: str | None = None,
                    input: str | None = None, quantity: str = "receptance",
                    nperseg: int | None = None) -> Measurement:
    """H1 receptance estimate (with coherence) from a force/response time record."""
    cols, names, fs = read_time_record(path, fs, channels)
    path = Path(path)
    model_inputs = tuple(model.inputs) if model is not None else ()
    force_cols = [n for n in names if n == FORCE_COLUMN or n in model_inputs]
    if len(force_cols) != 1:
        _fail(path, f"needs exactly one force column ({FORCE_COLUMN!r} or an input's name), "
                    f"found {len(force_cols)}: {snippet(','.join(force_cols) or 'none', 40)}")
    fc = force_cols[0]
    inp = input if fc == FORCE_COLUMN else fc
    outs = [n for n in names if n != fc]
    if not outs:
        _fail(path, "no response column; add one named by a position"
                    + (f" ({', '.join(model.linear_outputs[:2])}, ...)" if model is not None else ""))
    f, H, coh = h1_estimate(cols[fc], np.column_stack([cols[o] for o in outs]), fs, nperseg)
    H = to_receptance(H, f, quantity)
    m = Measurement(f, H, tuple(outs), (inp,) * len(outs), path.name, coh)
    return m.validate(model) if model is not None else m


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
            _fail(p, "mapping file larger than 1 MiB")
        try:
            raw = tomllib.loads(p.read_text(encoding="utf-8"))
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
            _fail(p, f"not valid TOML ({snippet(str(exc).splitlines()[0], 60)}); write "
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
    """
    path = _check_file(path)
    pyuff = _pyuff()
    mp = parse_mapping(mapping)
    try:
        uff = pyuff.UFF(str(path))
        types = list(uff.get_set_types())
        idx = [i for i, t in enumerate(types) if int(t) == 58]
        if not idx:
            _fail(path, "no type-58 (function at nodal DOF) records")
        sets = uff.read_sets(idx)
    except ActivemountError:
        raise
    except Exception as exc:  # pyuff raises many types on a malformed file
        _fail(path, f"not a readable UFF file ({type(exc).__name__}: {snippet(str(exc), 40)})")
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
            _fail(path, f"record {r}: missing or malformed node, direction or data fields")
        found.append(f"{node}:{abs(rdir)}")
        name = mp["outputs"].get((node, abs(rdir)))
        if name is None or ftype != 4:
            continue
        if not np.iscomplexobj(data):
            _fail(path, f"record {r} ({node}:{rdir}): real data; an FRF record is complex")
        if data.shape != x.shape or data.ndim != 1:
            _fail(path, f"record {r} ({node}:{rdir}): {data.size} values for {x.size} "
                        f"frequencies")
        check_frequencies(path, x, f"record {r} ({node}:{rdir}) frequencies")
        _check_finite(path, f"record {r} ({node}:{rdir})", data)
        if grid is None:
            grid = x
        elif grid.shape != x.shape or not np.allclose(grid, x, rtol=1e-9, atol=0):
            _fail(path, f"record {r} ({node}:{rdir}) has another frequency grid than the "
                        f"first mapped record; export all records on one grid")
        q = quantity or _UFF_QUANTITY.get(int(s.get("ordinate_spec_data_type", 8)), None)
        if q is None:
            _fail(path, f"record {r} ({node}:{rdir}): ordinate data type "
                        f"{s.get('ordinate_spec_data_type')} is not displacement (8), velocity "
                        f"(11) or acceleration (12); give `quantity`")
        sign = (1 if rdir >= 0 else -1) * (1 if fdir >= 0 else -1)
        cols.append(sign * to_receptance(data[:, None], x, q)[:, 0])
        outs.append(name)
        ins.append(mp["inputs"].get((ref, abs(fdir))))
    if not cols:
        shown = ", ".join(sorted(set(found))[:6])
        _fail(path, f"no FRF record (function type 4) matches the mapping; response nodes in "
                    f"the file: {snippet(shown, 60)}")
    return Measurement(grid, np.column_stack(cols), tuple(outs), tuple(ins), path.name)


# --- activemount sweeps ---------------------------------------------------------------------

def read_sweep(path, isel: dict | None = None) -> Measurement:
    """Receptances of one parameter set of an ``activemount sweep --quantity response`` dataset
    (netCDF4 ``.nc`` or the zarr store ``.zarr``, :func:`activemount.store.open_dataset`):
    the response phasor (``response_re_m``, ``response_im_m``, or ``response_amp_m``,
    ``response_phase_deg`` with ``--complex magphase``; float64 or float32) over the
    attribute ``force_n``.  A store the sweep has not finished (attribute ``complete`` 0)
    is refused."""
    from ..sweep.store import open_dataset

    path = _check_file(path)
    if path.suffix == ".zarr":
        try:
            import zarr  # noqa: F401
        except ImportError:
            raise ActivemountError("path: reading .zarr sweeps needs zarr: pip install zarr") \
                from None
    unfinished = ("the sweep store is not finished (complete = 0); run the same sweep "
                  "(`run_sweep`, same arguments) again to finish it")
    if path.is_dir() and _store_attrs(path).get("complete", 1) != 1:
        _fail(path, unfinished)  # (an unfinished store has no consolidated metadata)
    try:
        ds = open_dataset(path)
    except Exception as exc:  # untrusted file: one line, never a traceback
        _fail(path, f"not a readable sweep dataset ({type(exc).__name__}: {snippet(str(exc), 40)})")
    with ds:
        if ds.attrs.get("complete", 1) != 1:
            _fail(path, unfinished)
        pairs = (("response_re_m", "response_im_m"), ("response_amp_m", "response_phase_deg"))
        pair = next((pr for pr in pairs if all(v in ds.data_vars for v in pr)), None)
        if pair is None:
            _fail(path, "no response_re_m/response_im_m (or response_amp_m/"
                        "response_phase_deg) variables; sweep the quantity "
                        "'response'")
        if "freq" not in ds.coords or "position" not in ds.coords:
            _fail(path, "needs freq and position coordinates (an activemount sweep)")
        try:
            force = float(ds.attrs.get("force_n", float("nan")))
        except (TypeError, ValueError):
            force = float("nan")
        if not (math.isfinite(force) and force != 0):
            _fail(path, "attribute force_n is missing or 0; cannot normalise to m/N")
        a_, b_ = ds[pair[0]], ds[pair[1]]
        if isel:
            a_, b_ = a_.isel(isel), b_.isel(isel)
        extra = {d: n for d, n in a_.sizes.items() if d not in ("freq", "position")}
        many = {d: n for d, n in extra.items() if n > 1}
        if many:
            _fail(path, f"holds {int(np.prod(list(many.values())))} parameter sets "
                        f"({', '.join(f'{d}: {n}' for d, n in many.items())}); select one "
                        f"(read_sweep(..., isel={{...}}))")
        a_ = a_.squeeze(list(extra)).transpose("freq", "position")
        b_ = b_.squeeze(list(extra)).transpose("freq", "position")
        f = np.asarray(ds["freq"].values, dtype=float)
        check_frequencies(path, f, "freq")
        x, y = np.asarray(a_.values, float), np.asarray(b_.values, float)
        Y = x + 1j * y if pair[0] == "response_re_m" else x * np.exp(1j * np.radians(y))
        H = Y / force
        _check_finite(path, "response", H.ravel())
        outs = tuple(str(p) for p in ds["position"].values)
    return Measurement(f, H, outs, (None,) * len(outs), path.name)


def _store_attrs(path: Path) -> dict:
    """The root attributes (``.zattrs``, at most 1 MiB of JSON) of a zarr store, else {}."""
    import json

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
    """
    path = _check_file(path)
    suf = path.suffix.lower()
    if input is not None and model is not None and input not in model.inputs:
        raise ActivemountError(f"input: {snippet(input, CELL)} is not an input of {model.topology}"
                               f"{suggest(input, model.inputs)}; inputs: "
                               f"{', '.join(model.inputs)}")
    if suf in (".uff", ".unv"):
        m = read_uff(path, mapping, None if quantity == "receptance" else quantity)
        if input is not None:
            m = replace(m, inputs=tuple(input if i is None else i for i in m.inputs))
    elif suf in (".nc", ".zarr"):
        m = read_sweep(path)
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
        if "freq_hz" in names or any(n.endswith(suf) for n in names for suf in FRF_SUFFIXES):
            m = read_frf_csv(path, input, quantity)
        else:
            return time_record_frf(path, model, fs, channels, input, quantity, nperseg)
    else:
        raise ActivemountError(f"path: {path.name}: unknown format {snippet(suf, CELL)}; give "
                               f".csv (FRF or time record), .npy, .uff/.unv, .nc or .zarr")
    return m.validate(model) if model is not None else m


# --- measured secondary paths ---------------------------------------------------------------

@dataclass
class FIR:
    """A measured secondary path as FIR taps at the controller's sampling rate.

    ``taps`` (NTAP, NSENSOR): impulse response from the actuator command (held by the DAC) to
    each sensor sample, ``h[0]`` the direct term.
    """

    taps: np.ndarray
    sensors: tuple
    source: str = ""

    def response(self, freq_hz, fs: float) -> np.ndarray:
        """sum_n h[n] e^{-i w n / fs}, (NF, NSENSOR)."""
        n = np.arange(self.taps.shape[0])
        w = 2 * np.pi * np.atleast_1d(np.asarray(freq_hz, float)) / fs
        return np.exp(-1j * np.outer(w, n)) @ self.taps


def read_fir(path, sensors: tuple = ()) -> FIR:
    """FIR taps: a CSV with one column per sensor (header = position names; a ``tap`` index
    column is ignored) or a 1-D/2-D ``.npy`` (columns = ``sensors``)."""
    path = _check_file(path)
    if path.suffix.lower() == ".npy":
        try:
            arr = np.load(path, allow_pickle=False)
        except (ValueError, OSError) as exc:
            _fail(path, f"not a numeric .npy array ({snippet(str(exc), 60)})")
        if arr.ndim == 1:
            arr = arr[:, None]
        if arr.ndim != 2 or arr.dtype.kind not in "fiu" or arr.shape[0] > 1_000_000:
            _fail(path, f"expected FIR taps (NTAP,) or (NTAP, NSENSOR), got shape {arr.shape}")
        if len(sensors) != arr.shape[1]:
            _fail(path, f"{arr.shape[1]} FIR column(s) for {len(sensors)} error sensor(s); "
                        f"give one column per sensor")
        names = tuple(sensors)
        taps = np.asarray(arr, float)
    else:
        header, cols = _read_csv_columns(path)
        names = tuple(h for h in header if h != "tap")
        if not names:
            _fail(path, f"no FIR column; name one column per error sensor"
                        f"{' (' + ', '.join(sensors) + ')' if sensors else ''}")
        taps = np.column_stack([cols[n] for n in names])
    for j, n in enumerate(names):
        _check_finite(path, n, taps[:, j])
    if not np.any(taps):
        _fail(path, "all FIR taps are zero")
    return FIR(taps, names, path.name)


def _interp_frf(m: Measurement, output: str, input: str, freq_hz) -> np.ndarray:
    """Receptance of one channel at ``freq_hz``: log-magnitude and unwrapped phase linear in f."""
    h = m.channel(output, input)
    f = np.atleast_1d(np.asarray(freq_hz, float))
    lo, hi = m.freq_hz[0], m.freq_hz[-1]
    out_of = f[(f < lo * (1 - 1e-12)) | (f > hi * (1 + 1e-12))]
    if out_of.size:
        _fail(m.source, f"reference {out_of[0]:g} Hz is outside the measured {lo:g}-{hi:g} Hz; "
                        f"measure the secondary path over the reference frequencies")
    if np.any(h == 0):
        _fail(m.source, f"{output}: a zero FRF value cannot be interpolated in magnitude/phase")
    if m.freq_hz.size == 1:
        return np.full(f.size, h[0])
    mag = np.interp(f, m.freq_hz, np.log(np.abs(h)))
    ph = np.interp(f, m.freq_hz, np.unwrap(np.angle(h)))
    return np.exp(mag + 1j * ph)


def secondary_path_estimate(sources: dict, sensors, actuators, freq_hz, fs: float) -> np.ndarray:
    """The FxLMS secondary-path estimate S^ from measurements, (NE, NA, NC) complex [m/N].

    Parameters
    ----------
    sources : dict
        Actuator name -> :class:`Measurement` (a continuous-time FRF from the actuator force,
        interpolated over frequency; the zero-order hold's sinc(w T/2) e^{-i w T/2} is applied,
        as for the model-based estimate) or :class:`FIR` (taps at ``fs``, which already
        include the hold).
    sensors, actuators : sequence of str
    freq_hz : sequence of float
        Reference components [Hz].
    fs : float
        Controller sampling frequency [Hz].
    """
    f = np.asarray(freq_hz, float)
    S = np.empty((len(sensors), len(actuators), f.size), complex)
    wt = 2 * np.pi * f / fs
    hold = np.sinc(wt / (2 * np.pi)) * np.exp(-0.5j * wt)
    for a, act in enumerate(actuators):
        if act not in sources:
            raise ActivemountError(f"sources: no measured path for actuator {act}; "
                                   f"give {act}=FILE")
        src = sources[act]
        for s, sen in enumerate(sensors):
            if isinstance(src, FIR):
                if sen not in src.sensors:
                    _fail(src.source, f"no FIR column for error sensor {sen}; columns: "
                                      f"{', '.join(src.sensors)}")
                S[s, a] = src.response(f, fs)[:, src.sensors.index(sen)]
            else:
                S[s, a] = _interp_frf(src, sen, act, f) * hold
    return S


def load_secondary_paths(secondary_path: str, model, actuators, sensors, **read_opts) -> dict:
    """``FILE`` (the single actuator) or ``A=FILE[,B=FILE]``: actuator -> Measurement (FRF
    files, read with ``input`` = the actuator) or FIR (``*.fir.csv``, ``*.npy``)."""
    items = [x.strip() for x in str(secondary_path).split(",") if x.strip()]
    if not items:
        raise ActivemountError("secondary_path: give FILE or ACTUATOR=FILE[,...]")
    pairs = {}
    for it in items:
        name, sep, file = it.partition("=")
        if sep and name in model.inputs:
            pairs[name] = file
        elif len(items) == 1 and len(actuators) == 1:
            pairs[actuators[0]] = it
        else:
            raise ActivemountError(f"secondary_path: {snippet(it, CELL)}: with several actuators "
                                   f"write ACTUATOR=FILE for each, e.g. {actuators[0]}=s1.csv")
    out = {}
    for act, file in pairs.items():
        if act not in actuators:
            raise ActivemountError(f"secondary_path: {act} is not a driven actuator "
                                   f"({', '.join(actuators)})")
        p = _check_file(file, "secondary_path")
        if p.suffix.lower() == ".npy" or p.name.lower().endswith(".fir.csv"):
            out[act] = read_fir(p, tuple(sensors))
        else:
            out[act] = load_measurement(p, model, input=act, **read_opts)
    return out


@dataclass(frozen=True, eq=False)
class MeasuredSecondaryPath:
    """A measured FxLMS secondary-path estimate: ``FxLMS(measured_path=...)``.

    Called as ``(sensors, actuators, freq_hz, fs) -> S^ (NE, NA, NC)``
    (:func:`secondary_path_estimate` of ``sources``).

    Attributes
    ----------
    sources : dict
        Actuator -> :class:`Measurement` or :class:`FIR`.
    spec : str
        What was read (``FILE`` or ``A=FILE,...``), for reports.
    """

    sources: dict
    spec: str = ""

    @classmethod
    def load(cls, secondary_path: str, model, error_sensor=None, actuator=None,
             **read_opts) -> MeasuredSecondaryPath:
        """Read ``FILE`` or ``A=FILE[,B=FILE]`` (:func:`load_secondary_paths`) for the error
        sensor(s) and actuator(s) of a run (default: those of
        :func:`activemount.adaptive.run_adaptive`)."""
        from .. import validation

        sensors = (model.linear_outputs[:1] if error_sensor is None else
                   validation.positions(model, error_sensor, "error_sensor", linear=True))
        acts = validation.actuators(model, actuator, "actuator")
        return cls(load_secondary_paths(secondary_path, model, acts, sensors, **read_opts),
                   str(secondary_path))

    def __call__(self, sensors, actuators, freq_hz, fs) -> np.ndarray:
        return secondary_path_estimate(self.sources, sensors, actuators, freq_hz, fs)
