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
