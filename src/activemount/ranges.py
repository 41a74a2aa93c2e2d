"""The range grammar of sweeps and frequency grids: ``START:STOP:N[:log]``, values with units."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import ActivemountError
from .params import to_si


@dataclass
class Range:
    """START:STOP:N[:log] of one axis (values in SI, or Hz for frequency)."""

    name: str
    start: float
    stop: float
    n: int | None
    log: bool

    def values(self) -> np.ndarray:
        if self.n == 1:
            return np.array([self.start])
        if self.log:
            return np.geomspace(self.start, self.stop, self.n)
        return np.linspace(self.start, self.stop, self.n)


def parse_range(text: str, field_name: str, kind: str | None = None,
                need_n: bool = True) -> Range:
    """Parse ``START:STOP:N[:log]`` (or a single value); values may carry units."""
    parts = [p.strip() for p in str(text).split(":")]
    log = False
    if parts and parts[-1].lower() in ("log", "lin"):
        log = parts.pop().lower() == "log"
    conv = (lambda v: to_si(v, kind, field_name)) if kind else _float(field_name)
    if len(parts) == 1 and parts[0]:
        v = conv(parts[0])
        return _check_range(Range(field_name, v, v, 1, log), field_name)
    if len(parts) not in (2, 3) or (need_n and len(parts) != 3):
        raise ActivemountError(f"{field_name}: expected START:STOP:N[:log], got {text!r}")
    start, stop = conv(parts[0]), conv(parts[1])
    n = None
    if len(parts) == 3:
        try:
            n = int(parts[2])
        except ValueError:
            raise ActivemountError(f"{field_name}: N must be an integer, got {parts[2]!r}") \
                from None
    return _check_range(Range(field_name, start, stop, n, log), field_name)


def _float(field_name):
    def conv(v):
        try:
            x = float(v)
        except ValueError:
            raise ActivemountError(f"{field_name}: {v!r} is not a number") from None
        if not math.isfinite(x):
            raise ActivemountError(f"{field_name}: {v!r} is not finite")
        return x

    return conv


def _check_range(r: Range, field_name: str) -> Range:
    if r.n is not None and r.n <= 0:
        raise ActivemountError(f"{field_name}: N must be >= 1, got {r.n}")
    if r.n is not None and r.n > 1 and not r.start < r.stop:
        raise ActivemountError(f"{field_name}: empty or reversed range {r.start:g}:{r.stop:g}; "
                               f"give START < STOP")
    if r.log and r.start <= 0:
        raise ActivemountError(f"{field_name}: a log scale needs START > 0, got {r.start:g}")
    return r
