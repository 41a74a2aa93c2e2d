"""Helpers of the result objects' views: ``to_dict`` (JSON), ``to_xarray``, ``to_pandas``.

xarray and pandas are imported only inside the views, so ``import activemount`` and a
frequency response never load them.
"""

from __future__ import annotations

import math

import numpy as np

from .errors import ActivemountError
from .units import change_db


def json_float(x):
    """``float(x)``, or None when it is not finite (JSON has no inf/nan)."""
    return None if not math.isfinite(x) else float(x)


def per_position_um(names, values_m) -> dict:
    """Position -> value [µm] of an array [m] (one value per position)."""
    return {n: float(v) * 1e6 for n, v in zip(names, values_m, strict=True)}


def rms_entry(unit: str, before, after) -> dict:
    """The RMS before/after of one output as JSON: ``rms_before_um``, ``rms_after_um`` [µm]
    for a length in m (the keys name their unit), else ``unit`` with ``rms_before``,
    ``rms_after`` in it (N, m/s, m/s^2).  ``before``/``after`` are numbers or sequences
    (lists out; non-finite values as None).

    Parameters
    ----------
    unit : str
        The output's SI unit.
    before, after : float or sequence of float
        [unit].

    Returns
    -------
    dict
    """
    scale = 1e6 if unit == "m" else 1.0

    def conv(v):
        if np.ndim(v) == 0:
            return json_float(float(v) * scale)
        return [json_float(float(x) * scale) for x in v]

    if unit == "m":
        return {"rms_before_um": conv(before), "rms_after_um": conv(after)}
    return {"unit": unit, "rms_before": conv(before), "rms_after": conv(after)}


def units_attr(units) -> dict:
    """The attributes of a per-output variable: ``units`` the outputs' one unit, or a pointer
    to the ``unit`` coordinate when they differ (forces beside displacements).

    Parameters
    ----------
    units : sequence of str
        Every output's SI unit.

    Returns
    -------
    dict
    """
    one = set(units)
    return {"units": one.pop() if len(one) == 1 else "see the unit coordinate"}


def per_position_pct(names, values) -> dict:
    """Position -> % (None where not finite)."""
    return {n: json_float(float(v)) for n, v in zip(names, values, strict=True)}


def per_position_db(names, before, after) -> dict:
    """Position -> level change 20 log10(after / before) [dB] (None where not finite:
    no level, or a perfect cancellation, -inf)."""
    return {n: json_float(float(change_db(b, a)))
            for n, b, a in zip(names, before, after, strict=True)}


def phase_deg(z: complex) -> float:
    """Phase [deg] of a complex number, atan2 convention (in (-180, 180])."""
    return math.degrees(math.atan2(z.imag, z.real))


def xarray():
    """The xarray module (a dependency of activemount, imported on first use)."""
    import xarray as xr

    return xr


def pandas():
    """The pandas module, or a one-line error naming the fix when it is not installed."""
    try:
        import pandas as pd
    except ImportError:
        raise ActivemountError("to_pandas: needs pandas; install it (pip install pandas) or "
                               "use to_xarray()") from None
    return pd


def strings(values) -> np.ndarray:
    """Names as a numpy string array (a clean xarray coordinate)."""
    return np.array([str(v) for v in values])
