"""Decibels and relative changes: one rule, one place.

Every table that compares a *before* with an *after* (RMS values, amplitudes, forces) reports
the change as a percentage and in decibels through these helpers:

- :func:`change_pct` -- ``100 (after - before) / before``; ``-100`` is a perfect reduction;
  NaN where ``before`` is 0 (no relative change exists).
- :func:`db20` -- ``20 log10`` of an *amplitude* ratio (RMS, magnitude, displacement): the
  dB of every before/after table and of FRF magnitudes.
- :func:`db` -- ``10 log10`` of a *power* ratio (PSD, mean square, energy).
- :func:`change_db` -- the same change as an amplitude level, ``20 log10(after / before)``
  [dB] (the ``change_db`` of the JSON documents beside ``change_pct``).
- :func:`format_change` -- both on one cell, e.g. ``"+12.3 % (+1.0 dB)"``.
- :func:`db_reference` -- the reference of a level in dB (``re 1 m/N``, ``re 1 µm/N``, ...),
  stated on every dB axis and column.

Units are written one way for text and figures (:func:`display_unit`: ``µm``, ``m/s²/N``)
and one way for machine formats (JSON, CSV headers, netCDF attributes: :func:`ascii_unit`,
``um``, ``m/s^2/N``).

Ratios must be >= 0 (a magnitude ratio); 0 gives ``-inf`` dB, a negative or NaN ratio is a
``ValueError``.  Scalars give Python floats, arrays give ndarrays.
"""

from __future__ import annotations

import math

import numpy as np

from derivation.quantities import unit_registry

from .errors import ActivemountError

__all__ = ["ascii_unit", "change_db", "change_pct", "db", "db20", "db_reference", "display_unit",
           "format_change"]

#: ASCII spellings of the unicode in units, for machine formats (and for pint)
_ASCII = (("µ", "u"), ("μ", "u"), ("²", "^2"), ("³", "^3"), ("·", "*"), ("⁻¹", "^-1"))


def _log10(ratio, name: str):
    r = np.asarray(ratio, dtype=float)
    if np.any(np.isnan(r)) or np.any(r < 0):
        raise ValueError(f"{name}: the ratio must be >= 0 (a magnitude or power ratio), "
                         f"got {ratio!r}")
    with np.errstate(divide="ignore"):
        out = np.log10(r)
    return float(out) if out.ndim == 0 else out


def db(ratio):
    """Decibels of a power ratio: ``10 log10(ratio)`` (0 -> -inf)."""
    return 10.0 * _log10(ratio, "db")


def db20(amplitude_ratio):
    """Decibels of an amplitude ratio: ``20 log10(amplitude_ratio)`` (0 -> -inf)."""
    return 20.0 * _log10(amplitude_ratio, "db20")


def change_pct(before, after):
    """Relative change ``100 (after - before) / before`` [%]; NaN where ``before == 0``."""
    b = np.asarray(before, dtype=float)
    a = np.asarray(after, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.where(b == 0, np.nan, 100.0 * (a - b) / np.where(b == 0, 1.0, b))
    return float(out) if out.ndim == 0 else out


def change_db(before, after):
    """Level change ``20 log10(after / before)`` [dB] of amplitudes (RMS values); NaN where
    ``before`` is 0 or the ratio is negative or NaN (no level exists), -inf where ``after`` is
    0 (a perfect cancellation)."""
    b = np.asarray(before, dtype=float)
    a = np.asarray(after, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(b == 0, np.nan, a / np.where(b == 0, 1.0, b))
        out = np.where(np.isnan(r) | (r < 0), np.nan, 20.0 * np.log10(np.where(r > 0, r, 1.0)))
        out = np.where(r == 0, -np.inf, out)
    return float(out) if out.ndim == 0 else out


def format_change(before: float, after: float, digits: int = 1) -> str:
    """``"+12.3 % (+1.0 dB)"``: the change in % and the amplitude ratio in dB (``db20``).

    ``"—"`` when ``before`` is 0 or either value is not finite; a zeroed ``after`` reads
    ``"-100.0 % (-inf dB)"``.
    """
    before, after = float(before), float(after)
    if before == 0 or not (math.isfinite(before) and math.isfinite(after)):
        return "—"
    pct = change_pct(before, after)
    ratio = after / before
    if ratio < 0:  # signed values (e.g. a mean that changes sign): no dB exists
        return f"{pct:+.{digits}f} %"
    level = db20(ratio)
    dbs = "-inf" if level == -math.inf else f"{level:+.{digits}f}"
    return f"{pct:+.{digits}f} % ({dbs} dB)"


def display_unit(unit: str) -> str:
    """A unit as text and figures print it: ``um`` -> ``µm``, ``m/s^2/N`` -> ``m/s²/N``,
    ``N*m`` -> ``N·m``.

    Parameters
    ----------
    unit : str
        ASCII (``m/s^2/N``, ``um/N``, ``N*m``) or already unicode.

    Returns
    -------
    str
    """
    out = str(unit).replace("**", "^")
    for uni, asc in _ASCII[2:]:
        out = out.replace(asc, uni)
    # a micro prefix: "um" as a whole unit symbol (um, um/N, mm/um), never inside a word
    return "/".join("µ" + part[1:] if part.startswith("um") and part[2:3] in ("", "^", "*", "(",
                                                                            ")", " ")
                    else part for part in out.split("/"))


def ascii_unit(unit: str) -> str:
    """A unit as machine formats write it (JSON, CSV headers, netCDF ``units``): ``µm`` ->
    ``um``, ``m/s²/N`` -> ``m/s^2/N``, ``N·m`` -> ``N*m``.

    Parameters
    ----------
    unit : str

    Returns
    -------
    str
    """
    out = str(unit)
    for uni, asc in _ASCII:
        out = out.replace(uni, asc)
    return out


def _grouped(unit: str) -> str:
    """``m/s²/N`` -> ``(m/s²)/N``: a compound numerator in parentheses, so that "re 1 ..."
    reads one way."""
    head, sep, tail = unit.rpartition("/")
    return f"({head})/{tail}" if sep and "/" in head and not head.startswith("(") else unit


def db_reference(reference, unit: str) -> tuple[float, str]:
    """The reference of a level in dB, 20 log10(|H| / reference), and how it is stated.

    Parameters
    ----------
    reference : True, None, float or str
        True or None: 1 ``unit``.  A number: that many ``unit``.  A string: a quantity with
        units of the same dimension as ``unit`` (``"1 um/N"``, ``"1e-6 m/N"``,
        ``"1 (mm/s)/N"``; a bare number is in ``unit``).
    unit : str
        The unit of the magnitudes (``m/N``, ``m/s^2/N``, ...).

    Returns
    -------
    value : float
        The reference in ``unit`` (> 0, finite).
    text : str
        ``"re 1 m/N"``, ``"re 1 µm/N"``, ``"re 1 (m/s²)/N"``: stated on every dB axis and
        column.

    Raises
    ------
    ActivemountError
        A reference that is not a positive, finite quantity of the dimension of ``unit``.
    """
    shown = _grouped(display_unit(unit))
    if reference is True or reference is None:
        return 1.0, f"re 1 {shown}"
    fix = f"give a positive quantity in {display_unit(unit)}, e.g. 1 or '1e-6 {ascii_unit(unit)}'"
    if isinstance(reference, bool) or not isinstance(reference, int | float | str):
        raise ActivemountError(f"db: {reference!r} is not a reference level; {fix}")
    if not isinstance(reference, str):
        value, text = float(reference), f"{float(reference):g} {shown}"
    else:
        raw = reference.strip()
        try:
            value, text = float(raw), f"{float(raw):g} {shown}"
        except ValueError:
            ureg = unit_registry()
            try:
                q = ureg.Quantity(ascii_unit(raw).replace("^", "**"))
                value = float(q.to(ascii_unit(unit).replace("^", "**")).magnitude)
            except Exception:  # pint's parse and dimensionality errors: one line
                raise ActivemountError(f"db: {raw!r} is not a reference in "
                                       f"{display_unit(unit)}; {fix}") from None
            mag, _, rest = raw.partition(" ")
            text = f"{mag} {_grouped(display_unit(rest.strip()))}" if rest.strip() else raw
    if not (math.isfinite(value) and value > 0):
        raise ActivemountError(f"db: the reference must be > 0 and finite, got "
                               f"{reference!r}; {fix}")
    return value, f"re {text}"
