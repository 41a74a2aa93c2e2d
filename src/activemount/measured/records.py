"""Time records from a rig and the H1 estimate of their receptances.

A record holds a force channel (``force`` or an input's name) and one or more response
channels named by outputs, sampled uniformly (a ``time_s`` column or the sampling frequency
``fs``), as a CSV with a header or a 2-D ``.npy`` (read with ``allow_pickle=False``) whose
columns ``channels`` names.  :func:`h1_estimate` gives H1 = S_fy / S_ff with Welch averaging
(``scipy.signal.csd``/``welch``) and the ordinary coherence.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .. import validation as vd
from ..errors import ActivemountError
from ..validation import snippet
from .files import CELL, MAX_CHANNELS, MAX_SAMPLES, check_file, check_finite, fail, read_csv_columns
from .measurement import Measurement, to_receptance

TIME_COLUMN = "time_s"
FORCE_COLUMN = "force"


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
    noverlap : int, optional
        Overlap of the segments (default half a segment).
    window : str
        The window of ``scipy.signal.welch`` (default Hann).

    Returns
    -------
    freq_hz : ndarray (NF,)
        Frequencies [Hz] without the 0 Hz bin (and bins where the force has no power).
    H : ndarray (NF, NCH) complex
        S_fy / S_ff of each response.
    coherence : ndarray (NF, NCH)
        Ordinary coherence, in [0, 1].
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
    """Read a time record (CSV or NPY): the samples of each channel and the sampling rate.

    CSV: a header naming the columns; ``time_s`` (uniform, from 0) or ``fs``.  NPY: a 2-D
    float array whose columns ``channels`` names (``"force,P1,P4"``, optionally with
    ``time_s``).  The force column is ``force`` (the input ``input``, default the first
    excitation) or an input's name (see :func:`time_record_frf`).

    Parameters
    ----------
    path : str or Path
    fs : float, optional
        Sampling frequency [Hz] (needed without a ``time_s`` column; checked against it).
    channels : str, optional
        Comma-separated column names: of every column (``.npy``) or the columns to use (CSV).

    Returns
    -------
    columns : dict
        Channel name -> samples (without ``time_s``).
    names : list of str
        The channel names in file order.
    fs : float
        Sampling frequency [Hz].
    """
    path = check_file(path)
    if path.suffix.lower() == ".npy":
        try:
            arr = np.load(path, allow_pickle=False, mmap_mode="r")
        except ValueError as exc:
            fail(path, f"not a numeric .npy array ({snippet(str(exc), 60)}); save a 2-D float array")
        except OSError:
            fail(path, "not a .npy file; save it with numpy.save")
        if arr.ndim != 2 or arr.dtype.kind not in "fiu":
            fail(path, f"expected a 2-D numeric array (samples x channels), got shape "
                       f"{arr.shape} of {arr.dtype}")
        if arr.shape[0] > MAX_SAMPLES or arr.shape[1] > MAX_CHANNELS:
            fail(path, f"shape {arr.shape} exceeds {MAX_SAMPLES:,} samples or "
                       f"{MAX_CHANNELS} channels")
        if not channels:
            fail(path, "a .npy record has no column names; give `channels` force,POSITION,... "
                       "(one name per column)")
        names = [c.strip() for c in channels.split(",")]
        if len(names) != arr.shape[1]:
            fail(path, f"`channels` names {len(names)} columns, the array has {arr.shape[1]}")
        if len(set(names)) != len(names):
            fail(path, "`channels` names a column twice")
        cols = {n: np.asarray(arr[:, i], dtype=float) for i, n in enumerate(names)}
    else:
        names, cols = read_csv_columns(path)
        if channels:
            want = [c.strip() for c in channels.split(",")]
            for c in want:
                if c not in cols:
                    fail(path, f"`channels`: no column {snippet(c, CELL)}")
            names = [n for n in names if n in want or n == TIME_COLUMN]
            cols = {n: cols[n] for n in names}
    for n in names:
        check_finite(path, n, cols[n])
    nt = next(iter(cols.values())).size
    if nt < 16:
        fail(path, f"{nt} samples; a record needs at least 16")
    if TIME_COLUMN in cols:
        t = cols.pop(TIME_COLUMN)
        names = [n for n in names if n != TIME_COLUMN]
        d = np.diff(t)
        dt = float(np.median(d))
        if not dt > 0 or np.any(np.abs(d - dt) > 1e-3 * dt):
            i = int(np.argmax(np.abs(d - dt))) + 2 if dt > 0 else 2
            fail(path, f"{TIME_COLUMN}: not uniformly increasing (row {i}); give uniform "
                       f"sampling")
        fs_t = 1.0 / dt
        if fs is not None and abs(fs_t - fs) > 1e-3 * fs:
            fail(path, f"{TIME_COLUMN} gives {fs_t:.6g} Hz but `fs` is {fs:g}; drop one")
        fs = fs_t
    if fs is None:
        fail(path, f"no {TIME_COLUMN} column; give it or the sampling frequency `fs`")
    if not (math.isfinite(fs) and fs > 0):
        raise vd.fail("fs", f"must be finite and > 0 Hz, got {fs!r}")
    return cols, names, float(fs)


def time_record_frf(path, model=None, fs: float | None = None, channels: str | None = None,
                    input: str | None = None, quantity: str = "receptance",
                    nperseg: int | None = None) -> Measurement:
    """H1 receptance estimate (with coherence) from a force/response time record.

    Parameters
    ----------
    path : str or Path
        The record (:func:`read_time_record`).
    model : Model, optional
        Checks the channels and names inputs (a force column may be an input's name).
    fs : float, optional
        Sampling frequency [Hz] without a ``time_s`` column.
    channels : str, optional
        Column names (``.npy``) or the columns to use (CSV).
    input : str, optional
        The input the ``force`` column drives (default: the first excitation).
    quantity : {"receptance", "mobility", "accelerance"}
        What the response columns measure (displacement, velocity, acceleration).
    nperseg : int, optional
        Welch segment length (:func:`h1_estimate`).

    Returns
    -------
    Measurement
        With the coherence; validated against ``model`` when given.
    """
    cols, names, fs = read_time_record(path, fs, channels)
    path = Path(path)
    model_inputs = tuple(model.inputs) if model is not None else ()
    force_cols = [n for n in names if n == FORCE_COLUMN or n in model_inputs]
    if len(force_cols) != 1:
        fail(path, f"needs exactly one force column ({FORCE_COLUMN!r} or an input's name), "
                   f"found {len(force_cols)}: {snippet(','.join(force_cols) or 'none', 40)}")
    fc = force_cols[0]
    inp = input if fc == FORCE_COLUMN else fc
    outs = [n for n in names if n != fc]
    if not outs:
        fail(path, "no response column; add one named by a position"
                   + (f" ({', '.join(model.linear_outputs[:2])}, ...)" if model is not None else ""))
    f, H, coh = h1_estimate(cols[fc], np.column_stack([cols[o] for o in outs]), fs, nperseg)
    H = to_receptance(H, f, quantity)
    m = Measurement(f, H, tuple(outs), (inp,) * len(outs), path.name, coh)
    return m.validate(model) if model is not None else m
