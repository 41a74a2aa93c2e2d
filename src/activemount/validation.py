"""One place for every input rule of the library, raising errors in API terms.

Each check takes the *argument name* the caller's API uses (``freq_hz``, ``positions``,
``actuator``, ...) and raises :class:`~activemount.errors.ActivemountError` with that name in
``exc.arg``; the message reads ``"<arg>: <what is wrong>; <the fix>"``.  The command line maps
argument names to its flags in one table (``activemount.cli.flags``); nothing here knows a flag.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Iterable, Sequence

import numpy as np

from derivation import quantities
from derivation.quantities import QuantityError, snippet

from .errors import ActivemountError


def suggest(name: str, choices: Iterable[str]) -> str:
    """``" (did you mean 'x'?)"`` for the closest of ``choices`` (case-insensitive, difflib
    ratio >= 0.5), or ``""``."""
    import difflib

    choices = [str(c) for c in choices]
    lower = {c.lower(): c for c in choices}
    close = difflib.get_close_matches(str(name).lower(), list(lower), n=1, cutoff=0.5)
    return f" (did you mean {lower[close[0]]!r}?)" if close else ""


def fail(arg: str, message: str) -> ActivemountError:
    """The error for argument ``arg``: ``raise fail("freq_hz", "must be > 0, got -1")``.

    ``arg`` may name one entry (``"weights['P1']"``: ``exc.arg`` is ``"weights"``) or be a
    label such as a file name (then ``exc.arg`` is the label).
    """
    err = ActivemountError(f"{arg}: {message}")
    if err.arg is None:
        err.arg = arg
    return err


def number(value, arg: str) -> float:
    """``float(value)`` or an error naming ``arg`` (strings, None, arrays are refused)."""
    if isinstance(value, bool) or isinstance(value, str):
        raise fail(arg, f"must be a number, got {snippet(value)}")
    try:
        v = float(value)
    except (TypeError, ValueError, OverflowError):
        raise fail(arg, f"must be a number, got {snippet(value)}") from None
    return v


def number_list(text, arg: str) -> tuple:
    """``"2,4"`` -> ``(2.0, 4.0)``: comma-separated finite numbers."""
    items = [x.strip() for x in str(text).split(",")]
    if not all(items):
        raise fail(arg, f"expected comma-separated numbers, got {snippet(text)}")
    try:
        vals = tuple(float(x) for x in items)
    except ValueError:
        raise fail(arg, f"expected comma-separated numbers, got {snippet(text)}") from None
    if not all(math.isfinite(v) for v in vals):
        raise fail(arg, f"numbers must be finite, got {snippet(text)}")
    return vals


def finite(value, arg: str, unit: str = "") -> float:
    """A finite float."""
    v = number(value, arg)
    if not math.isfinite(v):
        raise fail(arg, f"must be finite{_unit(unit)}, got {snippet(value)}")
    return v


def positive(value, arg: str, unit: str = "") -> float:
    """A finite float > 0."""
    v = number(value, arg)
    if not (math.isfinite(v) and v > 0):
        raise fail(arg, f"must be finite and > 0{_unit(unit)}, got {snippet(value)}")
    return v


def nonnegative(value, arg: str, unit: str = "") -> float:
    """A finite float >= 0."""
    v = number(value, arg)
    if not (math.isfinite(v) and v >= 0):
        raise fail(arg, f"must be finite and >= 0{_unit(unit)}, got {snippet(value)}")
    return v


def fraction(value, arg: str, note: str = "") -> float:
    """A float in [0, 1] (``note``: what the ends mean, e.g. ``"1 healthy, 0 failed"``)."""
    v = number(value, arg)
    if not (0.0 <= v <= 1.0):
        why = f" ({note})" if note else ""
        raise fail(arg, f"must be in [0, 1]{why}, got {snippet(value)}")
    return v


def interval(value, arg: str, lo: float, hi: float, closed: str = "(]", unit: str = "") -> float:
    """A finite float in the interval ``lo``..``hi``, ``closed`` saying which ends belong to it
    (``"(]"``, ``"[)"``, ``"[]"``, ``"()"``); e.g. a leakage factor in (0, 1]."""
    v = finite(value, arg, unit)
    ok_lo = v >= lo if closed[0] == "[" else v > lo
    ok_hi = v <= hi if closed[1] == "]" else v < hi
    if not (ok_lo and ok_hi):
        raise fail(arg, f"must be in {closed[0]}{lo:g}, {hi:g}{closed[1]}{_unit(unit)}, got "
                        f"{snippet(value)}")
    return v


def in_range(value, arg: str, lo: float, hi: float, unit: str = "") -> float:
    """A finite float with lo <= value <= hi."""
    v = finite(value, arg, unit)
    if not (lo <= v <= hi):
        raise fail(arg, f"must be between {lo:g} and {hi:g}{_unit(unit)}, got {v:g}")
    return v


def integer(value, arg: str, minimum: int | None = None, maximum: int | None = None,
            strict: bool = False) -> int:
    """An int within optional bounds (integral floats accepted unless ``strict``)."""
    if isinstance(value, bool) or (strict and not isinstance(value, numbers.Integral)):
        raise fail(arg, f"must be an integer, got {snippet(value)}")
    try:
        v = int(value)
    except (TypeError, ValueError, OverflowError):
        raise fail(arg, f"must be an integer, got {snippet(value)}") from None
    if isinstance(value, float) and v != value:
        raise fail(arg, f"must be an integer, got {value!r}")
    low = minimum is not None and v < minimum
    high = maximum is not None and v > maximum
    if (low or high) and minimum is not None and maximum is not None:
        raise fail(arg, f"must be an integer in [{minimum}, {maximum}], got {v}")
    if low:
        raise fail(arg, f"must be an integer >= {minimum}, got {v}")
    if high:
        raise fail(arg, f"must be an integer <= {maximum}, got {v}")
    return v


def choice(value, arg: str, choices: Sequence[str]) -> str:
    """One of ``choices`` (with a suggestion when it is not)."""
    if value not in choices:
        raise fail(arg, f"{snippet(value)} is not one of {', '.join(map(str, choices))}"
                        f"{suggest(str(value), choices)}")
    return value


def frequency_grid(freq_hz, arg: str = "freq_hz", unit: str = "Hz") -> np.ndarray:
    """A non-empty 1-D float array of finite frequencies > 0 (in ``unit``)."""
    try:
        f = np.atleast_1d(np.asarray(freq_hz, dtype=float))
    except (TypeError, ValueError):
        raise fail(arg, f"must be numbers, got {snippet(freq_hz)}") from None
    if f.ndim != 1 or f.size == 0:
        raise fail(arg, "must be a non-empty 1-D sequence of frequencies")
    if not np.all(np.isfinite(f)) or np.any(f <= 0):
        raise fail(arg, f"every frequency must be finite and > 0{_unit(unit)}")
    return np.ascontiguousarray(f)


#: why a quadratic output cannot be a target of a force at the fundamental
QUADRATIC_NOTE = "(a horizontal trend: no force at the fundamental cancels it)"


def position(model, name, arg: str = "position", linear: bool = False,
             noun: str = "position", note: str = QUADRATIC_NOTE) -> int:
    """Index of output ``name`` of ``model`` (``linear``: refuse a quadratic output, saying
    ``note``).  ``noun`` is what the caller calls an output (``"output"`` for an FRF)."""
    j = _index(model, name, arg, noun, linear)
    if linear and model.kernels.OUTPUT_IS_QUADRATIC[j]:
        raise _quadratic(model, (name,), arg, noun, note)
    return j


def positions(model, names, arg: str = "positions", linear: bool = False,
              allow_empty: bool = False, noun: str = "position",
              note: str = QUADRATIC_NOTE) -> tuple:
    """A tuple of distinct output names of ``model`` (a comma string or a sequence);
    ``linear``: every one linear in the motion (the quadratic ones are named together)."""
    items = _names(names)
    if not items and not allow_empty:
        choices = _linear(model) if linear else model.outputs
        raise fail(arg, f"give at least one {noun} ({', '.join(choices)})")
    idx = [_index(model, n, arg, noun, linear) for n in items]
    quad = [n for n, j in zip(items, idx, strict=True) if model.kernels.OUTPUT_IS_QUADRATIC[j]]
    if linear and quad:
        raise _quadratic(model, quad, arg, noun, note)
    if len(set(items)) != len(items):
        raise fail(arg, f"{_article(noun)} {noun} is given twice in {','.join(items)}; give "
                        f"distinct {noun}s")
    return items


def displacement_outputs(model, names, arg: str, why: str) -> tuple:
    """Refuse the outputs among ``names`` with a velocity, acceleration or input part
    (``model.rate_maps``): a computation that reads the displacement map L alone (``why``
    says which) cannot use them."""
    rows = set(getattr(getattr(model, "rate_maps", None), "rows", ()))
    bad = [n for n in names if model.outputs.index(n) in rows]
    if bad:
        ok = [o for j, o in enumerate(model.outputs) if j not in rows]
        raise fail(arg, f"{', '.join(bad)} {'is a' if len(bad) == 1 else 'are'} velocity, "
                        f"acceleration or force output{'s' if len(bad) > 1 else ''}; {why} "
                        f"reads displacement outputs only ({', '.join(ok[:6])}"
                        f"{', ...' if len(ok) > 6 else ''})")
    return tuple(names)


def same_unit(model, names, arg: str, why: str) -> str:
    """The one SI unit of the outputs ``names`` (``why`` says what adds them up, e.g. a
    least-squares objective); outputs of different units are refused by name."""
    units = {n: model.output_units[model.outputs.index(n)] for n in names}
    if len(set(units.values())) > 1:
        listed = ", ".join(f"{n} [{u}]" for n, u in units.items())
        raise fail(arg, f"{listed} have different units, which {why} cannot add; give "
                        f"{arg} of one kind (forces, or displacements, ...)")
    return next(iter(units.values()), "m")


def _index(model, name, arg: str, noun: str, linear: bool) -> int:
    outs = tuple(model.outputs)
    if name not in outs:
        listed = f"linear {noun}s: {', '.join(_linear(model))}" if linear else \
            f"{noun}s: {', '.join(outs)}"
        raise fail(arg, f"unknown {noun} {snippet(name)}{suggest(str(name), outs)}; {listed}")
    return outs.index(name)


def _linear(model) -> list:
    return [o for o, q in zip(model.outputs, model.kernels.OUTPUT_IS_QUADRATIC, strict=True)
            if not q]


def _quadratic(model, names, arg: str, noun: str, note: str) -> ActivemountError:
    verb = "is" if len(names) == 1 else "are"
    return fail(arg, f"{', '.join(names)} {verb} quadratic in the motion {note}; choose a "
                     f"linear {noun}: {', '.join(_linear(model))}")


def actuator(model, name, arg: str = "actuator", default_first: bool = False) -> str:
    """An actuator of ``model`` (``default_first``: ``None`` gives the model's first)."""
    acts = tuple(model.actuators)
    if not acts:
        raise fail("model", f"topology {model.topology} has no actuator; choose a topology "
                            f"with one")
    if name is None and default_first:
        return acts[0]
    if name not in acts:
        raise fail(arg, f"{snippet(name)} is not an actuator of {model.topology}"
                        f"{suggest(str(name), acts)}; actuators: {', '.join(acts)}")
    return name


def actuators(model, names, arg: str = "actuators", default_all: bool = False) -> tuple:
    """A tuple of distinct actuators of ``model``; ``None`` gives every actuator
    (``default_all``) or the first."""
    if names is None:
        first = actuator(model, None, arg, default_first=True)  # raises: no actuator
        return tuple(model.actuators) if default_all else (first,)
    items = _names(names)
    if not items:
        raise fail(arg, f"give at least one actuator ({', '.join(model.actuators)})")
    for n in items:
        actuator(model, n, arg)
    if len(set(items)) != len(items):
        raise fail(arg, f"an actuator is given twice in {','.join(items)}; give distinct "
                        f"actuators")
    return items


def window(t_start, t_stop, duration: float, arg: str = "window",
           duration_arg: str = "duration", tol: float = 0.0,
           fs: float | None = None) -> tuple[float, float]:
    """A time window ``(t_start, t_stop)`` in s of a run of ``duration`` s (t_stop None: the end).

    A window ending after ``duration + tol`` is the run's fault (``duration_arg``: make it
    longer), not the window's.  With ``fs`` [Hz] the window must hold at least one sample.
    """
    a = finite(t_start, arg, "s")
    b = float(duration) if t_stop is None else finite(t_stop, arg, "s")
    if not 0 <= a < b:
        raise fail(arg, f"need 0 <= start < stop, got {a:g}:{b:g}")
    if b > duration + tol:
        raise fail(duration_arg, f"{duration:g} s is shorter than the RMS window end ({b:g} s); "
                                 f"make `{duration_arg}` at least {b:g} s")
    if fs is not None and math.ceil(b * fs - 1e-9) <= math.ceil(a * fs - 1e-9):
        raise fail(arg, f"{a:g}:{b:g} s holds no sample at {fs:g} Hz; make it at least "
                        f"{1 / fs:.3g} s long or raise `fs`")
    return a, b


def start_time(value, duration: float, arg: str = "switch_on") -> float:
    """A time in [0, duration) [s], e.g. when a controller switches on."""
    v = finite(value, arg, "s")
    if not 0 <= v < duration:
        raise fail(arg, f"must be in [0, duration), got {snippet(value)}")
    return v


def sampling_rate(fs, max_freq_hz: float | None = None, arg: str = "fs",
                  what: str = "excitation frequency") -> float:
    """A sampling frequency [Hz] > 0 and at least twice ``max_freq_hz`` (``what`` names it)."""
    fs = positive(fs, arg, "Hz")
    if max_freq_hz is not None and fs < 2 * max_freq_hz:
        need = 2.5 * max_freq_hz
        need = f"{math.ceil(need):d}" if need < 1e15 else f"{need:.3g}"
        raise fail(arg, f"{fs:g} Hz is below twice the highest {what} ({max_freq_hz:g} Hz); "
                        f"use `{arg}` {need} or more")
    return fs


def parameter_value(name: str, kind: str, value: float, arg: str | None = None) -> float:
    """Physical range of one parameter by its kind (:func:`derivation.quantities.validate`,
    the rules in ``derivation.quantities.KIND_RULES``)."""
    try:
        return quantities.validate(name, kind, value, arg)
    except QuantityError as exc:
        raise fail(exc.field, exc.reason) from None


#: parameter kinds whose values sit in one matrix together (units alike), and which side of
#: the group may be an outlier: any (a tiny mass is a mode at 1e152 Hz, a huge one a nearly
#: singular mass matrix) or only the high one (a tiny stiffness is a near-zero spring, which
#: the zero-stiffness test handles; a huge one makes the system stiff).  Beyond
#: ``SPREAD_WARN`` results lose accuracy; beyond ``SPREAD_MAX`` a mass matrix cannot hold the
#: values in double precision (refused).
SPREAD_GROUPS = {"mass": (("mass",), "any"), "inertia": (("inertia",), "any"),
                 "stiffness": (("stiffness", "coupling_stiffness"), "high")}
SPREAD_WARN, SPREAD_MAX = 1e6, 1e12
#: groups whose spread is refused above SPREAD_MAX (the others only warn)
SPREAD_REFUSED = ("mass", "inertia")


def parameter_spread(names, kinds, values) -> list[tuple]:
    """``(ratio, outlier, other, group)`` for each group of :data:`SPREAD_GROUPS` whose
    non-zero magnitudes span more than :data:`SPREAD_WARN`: ``outlier`` is the value farthest
    (in decades) from the group's median and ``other`` the one at the other end (for a
    high-side group: the largest value against the median one)."""
    out = []
    for group, (members, side) in SPREAD_GROUPS.items():
        vals = {n: abs(float(v)) for n, k, v in zip(names, kinds, values, strict=True)
                if k in members and v != 0 and math.isfinite(v)}
        if len(vals) < 2:
            continue
        lo, hi = min(vals, key=vals.get), max(vals, key=vals.get)
        if side == "high":
            ordered = sorted(vals, key=vals.get)
            mid = ordered[(len(ordered) - 1) // 2]
            ratio, outlier, other = vals[hi] / vals[mid], hi, mid
        else:
            logs = np.log10(list(vals.values()))
            centre = float(np.median(logs))
            outlier = max((lo, hi), key=lambda n: abs(math.log10(vals[n]) - centre))
            ratio, other = vals[hi] / vals[lo], hi if outlier == lo else lo
        if ratio > SPREAD_WARN:
            out.append((ratio, outlier, other, group))
    return out


def finite_result(*values, what: str = "response",
                  cause: str = "the frequency or the force is out of range for this model",
                  fix: str = "use a smaller `freq` or `force`") -> None:
    """Every number of a result (arrays, scalars, complex) must be finite: an overflow is a
    one-line error naming the inputs to change, never an inf or NaN that is printed or
    written."""
    for v in values:
        a = np.asarray(v)
        if a.dtype.kind in "fc" and not np.all(np.isfinite(a)):
            raise ActivemountError(f"{what} is not finite (floating-point overflow): {cause}; "
                                   f"{fix}")


def _names(names) -> tuple:
    if names is None:
        return ()
    if isinstance(names, str):
        return tuple(n.strip() for n in names.split(",") if n.strip())
    return tuple(names)


def _article(noun: str) -> str:
    return "an" if noun[:1] in "aeiou" else "a"


def _unit(unit: str) -> str:
    return f" {unit}" if unit else ""


def is_number(text: str) -> bool:
    """Whether ``float(text)`` reads ``text`` (a CSV cell, a header guess)."""
    try:
        float(text)
    except ValueError:
        return False
    return True


def first_line(text, limit: int = 120) -> str:
    """The first line of an untrusted message (a library's error about a file), printable
    and at most ``limit`` characters: what an error may quote of it."""
    line = str(text).strip().splitlines()[0] if str(text).strip() else ""
    line = "".join(ch if ch.isprintable() else "?" for ch in line)
    return line if len(line) <= limit else line[: limit - 3] + "..."


#: the largest simulation held in memory at once (samples); about 5 GB of outputs
MAX_STEPS = 50_000_000


def check_steps(duration: float, fs: float) -> int:
    """Number of samples of a run, or a one-line error when it would not fit in memory."""
    steps = duration * fs + 1e-9
    if not steps < MAX_STEPS:  # also inf (and a count too large for an int)
        count = f"{math.floor(steps) + 1:,}" if math.isfinite(steps) else "infinitely many"
        raise ActivemountError(f"fs/duration: {count} samples exceed the {MAX_STEPS:,} "
                               f"limit; lower `fs` or `duration`")
    return int(math.floor(steps)) + 1
