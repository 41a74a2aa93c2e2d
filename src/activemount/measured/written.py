"""Readers of the FRF files activemount itself writes (``activemount frf --out``), so every
file it writes that ``fit --measured`` could take is accepted back.

``FRF.save`` (:mod:`activemount.model.frf`) writes

- ``.csv``: a ``# activemount frf`` comment line (topology, input, quantity, unit,
  reference), then ``freq_hz`` and per output ``<out>_magnitude [<unit>]``,
  ``<out>_phase_deg`` (the phase relative to the input's ``cos(omega t)``);
- ``.nc``: the variables ``real``, ``imag`` (and ``magnitude``, ``phase_deg``) over
  ``(freq_hz, output)`` (``freq`` before 0.2) with the attributes ``input``, ``quantity``, ``unit``.

Both are read as the complex FRF of the file's input, converted to receptance.  The quantity
comes from the file (a ``quantity`` argument that contradicts it is refused); an apparent
stiffness (N/m, 1/receptance) is inverted; a transmissibility (m/m, an FRF of a displacement,
not of a force) and an element's dynamic stiffness are refused.  A moment input's FRF is per
N*m (``m/(N*m)``).  A CSV without the comment line records no input: ``input`` must be given.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from ..errors import ActivemountError
from ..model.frf import QUANTITIES, frf_dataset_sha256, quantity_unit
from ..model.loads import per_input
from ..validation import snippet
from .files import CELL, check_file, check_finite, check_frequencies, fail, read_csv_columns
from .measurement import Measurement, to_receptance

#: the first comment line of an FRF CSV written by ``activemount frf``
CSV_TAG = "# activemount frf"
#: ``<out>_magnitude [<unit>]``
MAG_COLUMN = re.compile(r"^(?P<out>.+)_magnitude \[(?P<unit>[^\]]*)\]$")
#: unit -> quantity of the FRFs ``activemount frf`` writes of displacements
QUANTITY_OF_UNIT = {quantity_unit(q, iu): q for iu in ("N", "N*m") for q in QUANTITIES
                    if q != "dynamic-stiffness"}  # N/m: an element's k* is refused by name
#: the units of the FRFs of transmitted forces (their receptance: force per unit input)
FORCE_UNITS = tuple(per_input("N", iu) for iu in ("N", "N*m"))


def _quantity(unit: str, recorded: str | None) -> tuple:
    """(quantity, unit of the values read) of a written FRF's unit and recorded quantity.

    A force output's FRF (N/N) is its receptance as is; so is a velocity's or an
    acceleration's, whose unit (m/s/N, m/s^2/N) is a displacement's mobility or accelerance
    unless the file records ``receptance``; a displacement's FRF reads as receptance (m/N,
    m/(N*m)).  None for a unit no written FRF has."""
    moment = "N*m" in unit
    if unit in FORCE_UNITS:
        return "receptance", unit
    kind = QUANTITY_OF_UNIT.get(unit)
    if kind in ("mobility", "accelerance") and recorded == "receptance":
        return "receptance", unit  # the FRF of a velocity or an acceleration output
    if kind is None:
        return None, None
    return _element_or(kind, recorded), "m/(N*m)" if moment else "m/N"


def is_written_csv(header: list[str]) -> bool:
    """Whether a CSV header is that of ``activemount frf --out FILE.csv``.

    Parameters
    ----------
    header : list of str
        The column names.

    Returns
    -------
    bool
    """
    return any(MAG_COLUMN.match(h) for h in header)


def _meta(path: Path) -> dict:
    """The ``key=value`` fields of the CSV's ``# activemount frf`` line ({} without)."""
    with path.open(encoding="utf-8", errors="replace") as fh:
        for line in fh:
            s = line.strip()
            if not s:
                continue
            if not s.startswith("#"):
                return {}
            if s.startswith(CSV_TAG):
                return dict(f.split("=", 1) for f in s[len(CSV_TAG):].split() if "=" in f)
    return {}


def _verify_nc(path: Path, ds) -> None:
    """Refuse an FRF netCDF whose content does not hash to the ``content_sha256`` it records."""
    want = str(ds.attrs.get("content_sha256", ""))
    if not want:
        fail(path, "records no content_sha256 (not written by this version's `FRF.save`, "
                   "i.e. `activemount frf`); write it again, or pass `no_verify` to read it "
                   "anyway")
    try:
        got = frf_dataset_sha256(ds)
    except (KeyError, IndexError, ValueError, TypeError):
        fail(path, "not shaped as an `activemount frf` netCDF (real, imag over frequency and "
                   "output); write it again with `FRF.save`")
    if got != want:
        fail(path, "its data do not hash to its content_sha256: the file changed after "
                   "`activemount frf` wrote it; write it again, or pass `no_verify` to read it "
                   "anyway")


def _element_or(kind: str | None, recorded: str | None) -> str | None:
    """An element's dynamic stiffness has an apparent stiffness's unit: the file says which."""
    return "dynamic-stiffness" if kind == "apparent-stiffness" and \
        recorded == "dynamic-stiffness" else kind


def _receptance(path, frf: np.ndarray, f: np.ndarray, quantity: str, given: str | None):
    if quantity == "transmissibility":
        fail(path, "holds a transmissibility (m/m: output over a reference displacement), not "
                   "an FRF of a force; write the receptance of the force instead")
    if given not in (None, "receptance") and given != quantity:
        raise ActivemountError(f"quantity: {Path(path).name} holds {quantity}, not {given}; "
                               f"drop `quantity` (the file says what it holds)")
    if quantity == "dynamic-stiffness":  # an element's k*, not an FRF of the system
        fail(path, "holds an element's dynamic stiffness (force across it over its "
                   "deflection), not an FRF of an input; write the receptance instead")
    if quantity == "apparent-stiffness":
        if np.any(frf == 0):
            fail(path, "an apparent stiffness of 0 has no receptance; give the receptance")
        return 1.0 / frf
    return to_receptance(frf, f, quantity)


def _inputs(path, recorded: str | None, input: str | None, n: int) -> tuple:
    if recorded and input is not None and input != recorded:
        raise ActivemountError(f"input: {Path(path).name} holds the FRF of "
                               f"{snippet(recorded, CELL)}, not {snippet(input, CELL)}; drop "
                               f"`input` or give {snippet(recorded, CELL)}")
    chosen = recorded or input
    if chosen is None:
        fail(path, "an `activemount frf` CSV without its '# activemount frf' line records no "
                   "input; give `input` (the input the FRF was computed for)")
    return (chosen,) * n


def read_written_csv(path, input: str | None = None, quantity: str | None = None
                     ) -> Measurement:
    """Read the CSV of ``activemount frf --out FILE.csv`` back as receptances.

    Parameters
    ----------
    path : str or Path
    input : str, optional
        The input of the FRF: checked against the one the file records (needed if it
        records none).
    quantity : str, optional
        Checked against the file's unit (``"receptance"``, the reader's default, is no
        claim).

    Returns
    -------
    Measurement
        Not yet validated against a model (:meth:`Measurement.validate`).
    """
    path = check_file(path)
    meta = _meta(path)
    header, cols = read_csv_columns(path)
    if not header or header[0] != "freq_hz":
        fail(path, "the first column must be freq_hz")
    f = cols["freq_hz"]
    check_frequencies(path, f)
    outs, units, values = [], set(), []
    rest = header[1:]
    if len(rest) % 2:
        fail(path, "expected <out>_magnitude [unit], <out>_phase_deg pairs after freq_hz")
    for mag_name, ph_name in zip(rest[::2], rest[1::2], strict=True):
        m = MAG_COLUMN.match(mag_name)
        if not m or ph_name != f"{m.group('out')}_phase_deg":
            fail(path, f"column {snippet(mag_name, CELL)}/{snippet(ph_name, CELL)} is not an "
                       f"<out>_magnitude [unit], <out>_phase_deg pair")
        mag, ph = cols[mag_name], cols[ph_name]
        check_finite(path, mag_name, mag)
        check_finite(path, ph_name, ph)
        if np.any(mag < 0):
            fail(path, f"{snippet(mag_name, CELL)}: row {int(np.nonzero(mag < 0)[0][0]) + 1} "
                       f"is negative; magnitudes are >= 0")
        outs.append(m.group("out"))
        units.add(m.group("unit"))
        values.append(mag * np.exp(1j * np.radians(ph)))
    kind, stored = _quantity(next(iter(units)), meta.get("quantity")) if len(units) == 1 \
        else (None, None)
    if kind is None:
        fail(path, f"units {', '.join(sorted(units))}: expected one of "
                   f"{', '.join((*QUANTITY_OF_UNIT, *FORCE_UNITS))} for every output")
    if meta.get("quantity") not in (None, kind):
        fail(path, f"its comment line says {snippet(meta['quantity'], CELL)}, its columns "
                   f"{kind}; the file was edited")
    if len(set(outs)) != len(outs):
        fail(path, "an output appears twice; remove the duplicate")
    frf = _receptance(path, np.column_stack(values), f, kind, quantity)
    return Measurement(f, frf, tuple(outs), _inputs(path, meta.get("input"), input, len(outs)),
                       path.name, unit=stored)


def is_written_nc(ds) -> bool:
    """Whether an opened dataset is that of ``activemount frf --out FILE.nc``.

    Parameters
    ----------
    ds : xarray.Dataset

    Returns
    -------
    bool
    """
    return {"real", "imag"} <= set(ds.data_vars) and "output" in ds.dims


def read_written_nc(path, ds, input: str | None = None, quantity: str | None = None,
                    verify: bool = True) -> Measurement:
    """Read the netCDF of ``activemount frf --out FILE.nc`` (already opened) as receptances.

    Parameters
    ----------
    path : str or Path
        The file (for messages).
    ds : xarray.Dataset
        Its dataset.
    verify : bool
        Check the file's ``content_sha256`` (:func:`~activemount.model.frf.frf_dataset_sha256`)
        first; a file without one, or whose content does not hash to it, is refused.
    input : str, optional
        Checked against the file's ``input`` attribute.
    quantity : str, optional
        Checked against the file's ``quantity`` attribute.

    Returns
    -------
    Measurement
        Not yet validated against a model.
    """
    path = Path(path)
    if verify:
        _verify_nc(path, ds)
    kind = str(ds.attrs.get("quantity", ""))
    got, stored = _quantity(str(ds.attrs.get("unit", "")), kind)
    if got != kind:
        fail(path, f"attributes quantity {snippet(kind, CELL)} and unit "
                   f"{snippet(str(ds.attrs.get('unit', '')), CELL)} do not match an "
                   f"`activemount frf` file")
    fdim = "freq" if "freq" in ds["real"].dims else "freq_hz"  # frf files of 0.1.0: freq
    for name in ("real", "imag"):
        if ds[name].dims != (fdim, "output"):
            fail(path, f"{name}: dimensions {ds[name].dims}, expected (freq_hz, output)")
    f = np.asarray(ds[fdim].values, dtype=float)
    check_frequencies(path, f, fdim)
    re_, im_ = (np.asarray(ds[n].values, dtype=float) for n in ("real", "imag"))
    check_finite(path, "real", re_.ravel())
    check_finite(path, "imag", im_.ravel())
    outs = tuple(str(o) for o in ds["output"].values)
    frf = _receptance(path, re_ + 1j * im_, f, kind, quantity)
    recorded = str(ds.attrs.get("input", "")) or None
    return Measurement(f, frf, outs, _inputs(path, recorded, input, len(outs)), path.name,
                       unit=stored)
