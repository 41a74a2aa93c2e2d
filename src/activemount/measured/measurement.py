"""The Measurement: measured receptances on one frequency grid, one column per channel.

Every reader of :mod:`activemount.measured` returns one; :func:`activemount.measured.fit`
fits it and :func:`activemount.measured.secondary_path_estimate` turns it into an FxLMS
secondary-path estimate.  Mobility and accelerance convert to receptance with
:func:`to_receptance`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from .. import validation as vd
from ..atomic import write_text
from ..errors import ActivemountError
from ..model.loads import per_input
from ..validation import snippet, suggest
from .files import CELL, fail

QUANTITIES = ("receptance", "mobility", "accelerance")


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
    unit : str or None
        The unit of ``frf`` when the file states it (``m/N``; ``N/N`` for a transmitted
        force, ``m/s^2/N`` for an acceleration; per ``N*m`` for a moment input), checked
        against each channel's output kind and input by :meth:`validate`; None: the file
        states none (its values are taken in each channel's own unit).
    """

    freq_hz: np.ndarray
    frf: np.ndarray
    outputs: tuple
    inputs: tuple
    source: str = ""
    coherence: np.ndarray | None = field(default=None, repr=False)
    unit: str | None = None

    @property
    def omega(self) -> np.ndarray:
        """Angular frequencies 2 pi f [rad/s]."""
        return 2 * np.pi * self.freq_hz

    @property
    def channels(self) -> list[tuple[str, str]]:
        """The (output, input) pair of each column."""
        return list(zip(self.outputs, self.inputs, strict=True))

    def channel(self, output: str, input: str | None = None) -> np.ndarray:
        """Receptance [m/N] of one channel over frequency.

        Parameters
        ----------
        output : str
            The measured position.
        input : str, optional
            The input (default: the first channel of ``output``).

        Returns
        -------
        ndarray (NW,) complex
        """
        for j, (o, i) in enumerate(self.channels):
            if o == output and (input is None or i == input):
                return self.frf[:, j]
        raise ActivemountError(f"{self.source}: no channel {output!r}"
                               + (f" from {input!r}" if input else "")
                               + f"; channels: {', '.join(f'{o}/{i}' for o, i in self.channels)}")

    def validate(self, model) -> Measurement:
        """Check every output and input against ``model``'s topology; fill default inputs.

        Parameters
        ----------
        model : Model

        Returns
        -------
        Measurement
            A copy whose inputs of None are the topology's first excitation.
        """
        exc = [n for n, kind in zip(model.kernels.INPUT_NAMES, model.kernels.INPUT_KINDS,
                                    strict=True) if kind == "excitation"]
        inputs = tuple(exc[0] if i is None else i for i in self.inputs)
        for o in self.outputs:
            if o not in model.outputs:
                fail(self.source, f"output {snippet(o, CELL)} is not a position of {model.topology}"
                                  f"{suggest(o, model.outputs)}; positions: "
                                  f"{', '.join(model.outputs)}")
        for i in inputs:
            if i not in model.inputs:
                fail(self.source, f"input {snippet(i, CELL)} is not an input of {model.topology}"
                                  f"{suggest(i, model.inputs)}; inputs: "
                                  f"{', '.join(model.inputs)}")
        if len(set(zip(self.outputs, inputs, strict=True))) != len(inputs):
            fail(self.source, "a channel (output, input) appears twice; keep one")
        if self.unit is not None:
            for o, i in zip(self.outputs, inputs, strict=True):
                want = channel_unit(model, o, i)
                if want != self.unit:
                    fail(self.source, f"holds {self.unit}, but {o} per unit {i} is in {want} "
                                      f"({model.output_kinds[model.outputs.index(o)]}); "
                                      f"measure the output the file names, or name the "
                                      f"output that was measured")
        return replace(self, inputs=inputs)

    def band(self, fmin: float | None = None, fmax: float | None = None) -> Measurement:
        """The frequencies from fmin to fmax [Hz], both included.

        Parameters
        ----------
        fmin, fmax : float, optional
            Band edges [Hz] (None: unbounded).

        Returns
        -------
        Measurement
        """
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

        Parameters
        ----------
        path : str or Path

        Returns
        -------
        Path
            The file written.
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


def channel_unit(model, output: str, input: str) -> str:
    """The unit of a model FRF channel: ``m/N`` for a displacement per force, the output
    kind's SI unit per the input's otherwise (``N/N`` for a transmitted force,
    ``m/s^2/(N*m)`` for an acceleration per moment).

    Parameters
    ----------
    model : Model
    output, input : str
        An output and an input of ``model``.

    Returns
    -------
    str
    """
    return per_input(model.output_units[model.outputs.index(output)],
                     model.input_units.get(input, "N"))


def to_receptance(frf: np.ndarray, freq_hz: np.ndarray, quantity: str) -> np.ndarray:
    """Receptance [m/N] from receptance, mobility (v/F = i w H) or accelerance (-w^2 H).

    Parameters
    ----------
    frf : ndarray (NW, NCH) complex
        The measured FRF in ``quantity``.
    freq_hz : ndarray (NW,)
    quantity : {"receptance", "mobility", "accelerance"}

    Returns
    -------
    ndarray (NW, NCH) complex
    """
    vd.choice(quantity, "quantity", QUANTITIES)
    w = (2 * np.pi * freq_hz)[:, None]
    if quantity == "mobility":
        return frf / (1j * w)
    if quantity == "accelerance":
        return frf / -(w**2)
    return frf


def band_hz(band, arg: str = "band") -> tuple[float, float]:
    """A frequency band (LO, HI) [Hz] with 0 <= LO < HI.

    Parameters
    ----------
    band : pair of float
    arg : str
        The argument name errors start with.

    Returns
    -------
    tuple of float
    """
    try:
        lo, hi = band
    except (TypeError, ValueError):
        raise vd.fail(arg, f"expected (LO, HI) [Hz], got {snippet(band)}") from None
    lo, hi = vd.finite(lo, arg, "Hz"), vd.finite(hi, arg, "Hz")
    if not (0 <= lo < hi):
        raise vd.fail(arg, f"need 0 <= LO < HI [Hz], got {lo:g}:{hi:g}")
    return lo, hi
