"""Objectives and constraints of a mount-system design: a registry of classes, name -> class.

A term is written ``NAME:ARG:ARG...`` and gives a vector of values with their exact
derivatives at a :class:`~.sensitivity.DesignPoint`.  Each is usable as an objective
(``[min:|max:]SPEC``) or a constraint (``SPEC>=V``, ``SPEC<=V``; the mode-placement terms
are constraints by themselves, ``SPEC``):

- ``decoupling:DOF[+DOF...]`` — the kinetic-energy fraction of each DOF in its dominant
  mode (the mode where that DOF holds the largest fraction; the table ``info`` prints), 1
  when decoupled.  Objective: minimise the mean distance from 1, ``mean |1 - e|`` (a
  coupling delta costs ~delta^2, so the optimum is found to ~sqrt(eps); with products of
  inertia a fraction can exceed 1, another DOF's being negative: both sides of 1 count,
  an overshoot is not rewarded).
- ``frequency:MODE`` — one mode's natural frequency [Hz]; ``MODE`` is a 1-based mode number
  (ascending frequency) or a DOF name (its dominant mode).  Objective: minimise.
- ``band:LO:HI[:MODES]`` — each listed mode within LO..HI Hz; ``separation:DF[:MODES]`` —
  consecutive listed modes at least DF Hz apart; ``below:F[:MODES]``, ``above:F[:MODES]`` —
  every listed mode below (above) F Hz.  ``MODES``: ``all`` (default), numbers and ranges
  ``1-6``, ``1+3``, or DOF names ``e_roll+e_z``.  As an objective: the sum of squared
  violations [Hz^2], minimised.
- ``tra:DOF`` — torque-roll-axis alignment of the mode dominated by a body's roll DOF:
  |cos| of the angle between that mode's rotation (the body's roll, pitch, yaw entries) and
  the body's torque roll axis J^-1 t / |J^-1 t| (:func:`activemount.rigid_body.rigid_bodies`;
  the torque axis t of the model given), 1 when the roll mode turns about the TRA.
  Objective: minimise 1 - |cos|.
- ``rms:OUT[+OUT...]:START:STOP:N[:log][@INPUT]`` — the RMS over the frequency grid and the
  outputs of the receptance magnitude |H| of linear outputs to one input (default the first
  excitation) driven with unit amplitude [output unit per input unit]; a transmitted force
  or an acceleration includes its rate part ``(i w Lv - w^2 La) x + Du u`` exactly, in value
  and gradient (:func:`~.sensitivity.receptance_sensitivity`); the outputs share one unit.
  Objective: minimise.
- ``static:NAME[+NAME...][:gravity[=DIR]][:INPUT=VALUE...]`` — static deflections and
  forces (:mod:`.static_terms`).
- ``order:OUT[+OUT...]:ORDER:RPM_LO:RPM_HI:N[@INPUT]`` — the same RMS at engine order ORDER
  over N speeds from RPM_LO to RPM_HI (frequencies ORDER rpm / 60, the input's amplitude the
  same at every speed).  Objective: minimise.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ..errors import ActivemountError
from ..model.outputs import rate_rows
from ..ranges import parse_range
from ..rigid_body import rigid_bodies
from ..validation import snippet, suggest
from .sensitivity import receptance_sensitivity

#: every term class by its name (a class registers itself by defining ``name``)
TERMS: dict[str, type[Term]] = {}
#: the comparison of a constraint spec
_COMPARE = re.compile(r"^(?P<spec>.*?)\s*(?P<op>>=|<=)\s*(?P<bound>[^<>=]+)$")


class Term:
    """Base of every objective/constraint term (see the module docstring for the grammar).

    Parameters
    ----------
    model : Model
        Names (DOFs, outputs, inputs) the arguments are checked against.
    args : sequence of str
        The spec's arguments after ``NAME:``.
    spec : str
        The whole spec, for messages and labels.
    role : {"objective", "constraint"}
        What it is used as (the argument its errors name).
    """

    #: the spec's name
    name: ClassVar[str] = ""
    #: the unit of its values
    unit: ClassVar[str] = ""
    #: objective direction by default ("min" or "max")
    sense: ClassVar[str] = "min"
    #: a constraint by itself (mode placement) rather than a value compared with a bound
    intrinsic: ClassVar[bool] = False
    #: the point's modes are needed (False: only the receptances)
    modal: ClassVar[bool] = True

    def __init_subclass__(cls, **kw):
        super().__init_subclass__(**kw)
        if cls.name:
            TERMS[cls.name] = cls

    def __init__(self, model, args, spec: str, role: str = "objective"):
        self.spec = spec
        self.role = role
        self.dofs = tuple(model.dofs)

    def evaluate(self, point) -> tuple[np.ndarray, np.ndarray]:
        """Values (M,) and their derivatives (M, NVAR) with respect to the varied parameters
        (SI).

        Parameters
        ----------
        point : DesignPoint

        Returns
        -------
        values, jacobian : ndarray
        """
        raise NotImplementedError

    def labels(self, point) -> list[str]:
        """A label per value (for reports).

        Parameters
        ----------
        point : DesignPoint

        Returns
        -------
        list of str
        """
        n = self.evaluate(point)[0].size
        return [self.spec] if n == 1 else [f"{self.spec}[{i}]" for i in range(n)]

    def margins(self, values, jac) -> tuple[np.ndarray, np.ndarray]:
        """An intrinsic constraint's margins g >= 0 and their derivatives.

        Parameters
        ----------
        values, jac : ndarray
            From :meth:`evaluate`.

        Returns
        -------
        g, dg : ndarray
        """
        raise NotImplementedError

    # -- helpers --------------------------------------------------------------------------
    def _dof(self, name: str) -> int:
        if name not in self.dofs:
            raise ActivemountError(f"{self.role}: {snippet(self.spec)}: unknown DOF "
                                   f"{snippet(name)}{suggest(name, self.dofs)}; DOFs: "
                                   f"{', '.join(self.dofs)}")
        return self.dofs.index(name)

    def _modes(self, text: str) -> list:
        """Mode selectors: ints (0-based) or ("dof", i)."""
        if text in ("", "all"):
            return list(range(len(self.dofs)))
        out: list = []
        for tok in text.split("+"):
            tok = tok.strip()
            m = re.fullmatch(r"(\d+)(?:-(\d+))?", tok)
            if m:
                a = int(m.group(1))
                b = int(m.group(2) or a)
                if not 1 <= a <= b <= len(self.dofs):
                    raise ActivemountError(f"{self.role}: {snippet(self.spec)}: modes "
                                           f"{snippet(tok)} outside 1..{len(self.dofs)}")
                out += list(range(a - 1, b))
            else:
                out.append(("dof", self._dof(tok)))
        return out


def _resolve(selectors, ke) -> list[int]:
    """Mode indices of selectors at the current kinetic-energy table (NMODE, NDOF)."""
    out = []
    for s in selectors:
        r = int(np.argmax(ke[:, s[1]])) if isinstance(s, tuple) else s
        if r not in out:
            out.append(r)
    return out


def _number(text: str, what: str, spec: str, role: str) -> float:
    try:
        v = float(text)
    except ValueError:
        v = math.nan
    if not math.isfinite(v):
        raise ActivemountError(f"{role}: {snippet(spec)}: {what} must be a number, got "
                               f"{snippet(text)}")
    return v


class Decoupling(Term):
    """``decoupling:DOF[+DOF...]``: each DOF's kinetic-energy fraction in its dominant mode."""

    name = "decoupling"
    unit = "1"

    def objective_value(self, values, jac):
        """mean |1 - e| and its gradient."""
        d = 1.0 - values
        return float(np.mean(np.abs(d))), -np.sign(d) @ jac / values.size

    def __init__(self, model, args, spec, role="objective"):
        super().__init__(model, args, spec, role)
        if len(args) != 1 or not args[0]:
            raise ActivemountError(f"{self.role}: {snippet(spec)}: expected "
                                   f"decoupling:DOF[+DOF...], e.g. decoupling:{self.dofs[0]}")
        self.index = [self._dof(d.strip()) for d in args[0].split("+")]

    def evaluate(self, point):
        ms = point.modes
        r = [int(np.argmax(ms.ke[:, i])) for i in self.index]
        return (np.array([ms.ke[a, i] for a, i in zip(r, self.index, strict=True)]),
                np.stack([ms.dke[:, a, i] for a, i in zip(r, self.index, strict=True)]))

    def labels(self, point):
        return [f"decoupling:{self.dofs[i]}" for i in self.index]


class Frequency(Term):
    """``frequency:MODE``: one mode's natural frequency [Hz]."""

    name = "frequency"
    unit = "Hz"

    def __init__(self, model, args, spec, role="objective"):
        super().__init__(model, args, spec, role)
        if len(args) != 1 or not args[0]:
            raise ActivemountError(f"{self.role}: {snippet(spec)}: expected frequency:MODE "
                                   f"(a mode number or a DOF name)")
        self.sel = self._modes(args[0])
        if len(self.sel) != 1:
            raise ActivemountError(f"{self.role}: {snippet(spec)}: frequency takes one mode")

    def evaluate(self, point):
        ms = point.modes
        r = _resolve(self.sel, ms.ke)
        return ms.freq_hz[r], ms.dfreq_hz[:, r].T


class _Placement(Term):
    """Mode placement: values are the listed modes' frequencies [Hz]."""

    unit = "Hz"
    intrinsic = True
    #: number of leading numeric arguments
    nnum: ClassVar[int] = 1
    usage: ClassVar[str] = ""

    def __init__(self, model, args, spec, role="objective"):
        super().__init__(model, args, spec, role)
        if not self.nnum <= len(args) <= self.nnum + 1:
            raise ActivemountError(f"{self.role}: {snippet(spec)}: expected {self.usage}")
        self.num = [_number(a, "a frequency [Hz]", spec, self.role) for a in args[:self.nnum]]
        self.sel = self._modes(args[self.nnum] if len(args) > self.nnum else "all")

    def _freqs(self, point):
        ms = point.modes
        r = _resolve(self.sel, ms.ke)
        return ms.freq_hz[r], ms.dfreq_hz[:, r].T

    def evaluate(self, point):
        return self._freqs(point)

    def labels(self, point):
        return [f"mode {r + 1}" for r in _resolve(self.sel, point.modes.ke)]


class Band(_Placement):
    """``band:LO:HI[:MODES]``: each listed mode within LO..HI Hz."""

    name = "band"
    nnum = 2
    usage = "band:LO:HI[:MODES] (Hz)"

    def __init__(self, model, args, spec, role="objective"):
        super().__init__(model, args, spec, role)
        if not 0 <= self.num[0] < self.num[1]:
            raise ActivemountError(f"{self.role}: {snippet(spec)}: need 0 <= LO < HI")

    def margins(self, values, jac):
        lo, hi = self.num
        return np.concatenate([values - lo, hi - values]), np.vstack([jac, -jac])


class Below(_Placement):
    """``below:F[:MODES]``: every listed mode below F Hz."""

    name = "below"
    usage = "below:F[:MODES] (Hz)"

    def margins(self, values, jac):
        return self.num[0] - values, -jac


class Above(_Placement):
    """``above:F[:MODES]``: every listed mode above F Hz."""

    name = "above"
    usage = "above:F[:MODES] (Hz)"

    def margins(self, values, jac):
        return values - self.num[0], jac


class Separation(_Placement):
    """``separation:DF[:MODES]``: consecutive listed modes (by frequency) DF Hz apart."""

    name = "separation"
    usage = "separation:DF[:MODES] (Hz)"

    def __init__(self, model, args, spec, role="objective"):
        super().__init__(model, args, spec, role)
        if len(_resolve(self.sel, np.eye(len(self.dofs)))) < 2 and not any(
                isinstance(s, tuple) for s in self.sel):
            raise ActivemountError(f"{self.role}: {snippet(spec)}: needs two modes or more")

    def evaluate(self, point):
        f, df = self._freqs(point)
        order = np.argsort(f)
        f, df = f[order], df[order]
        return np.diff(f), np.diff(df, axis=0)

    def margins(self, values, jac):
        return values - self.num[0], jac

    def labels(self, point):
        ms = point.modes
        r = np.array(_resolve(self.sel, ms.ke))
        r = r[np.argsort(ms.freq_hz[r])]
        return [f"modes {a + 1}-{b + 1}" for a, b in zip(r[:-1], r[1:], strict=True)]


class TorqueRollAxis(Term):
    """``tra:DOF``: alignment of the roll mode's rotation with the torque roll axis."""

    name = "tra"
    unit = "1"

    def __init__(self, model, args, spec, role="objective"):
        super().__init__(model, args, spec, role)
        if len(args) != 1 or not args[0]:
            raise ActivemountError(f"{self.role}: {snippet(spec)}: expected tra:DOF (a "
                                   f"body's roll DOF)")
        dof = self._dof(args[0].strip())
        for rb in rigid_bodies(model):
            if self.dofs[dof] == rb.dofs[3]:
                self.roll = dof
                self.rot = [self.dofs.index(d) for d in rb.dofs[3:]]
                self.t = np.asarray(rb.torque_axis, float)
                return
        raise ActivemountError(f"{self.role}: {snippet(spec)}: {args[0]} is not the roll DOF "
                               f"of a body with six DOFs")

    def evaluate(self, point):
        ms = point.modes
        r = int(np.argmax(ms.ke[:, self.roll]))
        rot = np.ix_(self.rot, self.rot)
        J, dJ = point.M[rot], point.dM[:, rot[0], rot[1]]
        a = np.linalg.solve(J, self.t)
        da = -np.linalg.solve(J, np.einsum("vij,j->iv", dJ, a)).T  # (NVAR, 3)
        th, dth = ms.phi[self.rot, r], ms.dphi[:, self.rot, r]
        nth, na = np.linalg.norm(th), np.linalg.norm(a)
        c = th @ a / (nth * na)
        dc = ((dth @ a + da @ th) / (nth * na)
              - c * (dth @ th / nth**2 + da @ a / na**2))
        s = 1.0 if c >= 0 else -1.0
        return np.array([abs(c)]), (s * dc)[None, :]

    def objective_value(self, values, jac):
        """1 - |cos| and its gradient."""
        return float(1.0 - values[0]), -jac[0]


class ResponseRms(Term):
    """``rms:OUT[+OUT...]:START:STOP:N[:log][@INPUT]``: RMS receptance magnitude."""

    name = "rms"
    modal = False
    usage: ClassVar[str] = "rms:OUT[+OUT...]:START:STOP:N[:log][@INPUT]"

    def _grid(self, grid: str) -> np.ndarray:
        """The frequencies [Hz] of the grid text."""
        return parse_range(grid, self.role).values()

    def __init__(self, model, args, spec, role="objective"):
        super().__init__(model, args, spec, role)
        text = ":".join(args)
        text, _, inp = text.partition("@")
        outs, _, grid = text.partition(":")
        if not outs or not grid:
            raise ActivemountError(f"{self.role}: {snippet(spec)}: expected {self.usage}")
        k = model.kernels
        linear = model.linear_outputs
        self.outputs = []
        for o in outs.split("+"):
            o = o.strip()
            if o not in linear:
                raise ActivemountError(f"{self.role}: {snippet(spec)}: unknown or quadratic "
                                       f"output {snippet(o)}{suggest(o, linear)}; linear "
                                       f"outputs: {', '.join(linear[:6])}, ...")
            self.outputs.append(k.OUTPUT_NAMES.index(o))
        freq = self._grid(grid)
        if not (np.all(np.isfinite(freq)) and np.all(freq > 0)):
            raise ActivemountError(f"{self.role}: {snippet(spec)}: frequencies must be > 0 Hz")
        self.omega = 2 * np.pi * freq
        ex = [n for n, kd in zip(k.INPUT_NAMES, k.INPUT_KINDS, strict=True)
              if kd == "excitation"]
        inp = inp.strip() or ex[0]
        if inp not in k.INPUT_NAMES:
            raise ActivemountError(f"{self.role}: {snippet(spec)}: unknown input "
                                   f"{snippet(inp)}{suggest(inp, k.INPUT_NAMES)}")
        self.input = inp
        self.input_index = k.INPUT_NAMES.index(inp)
        #: whether an output has a rate part (exact in value and gradient, not the map L)
        self.rated = bool(set(self.outputs) & set(rate_rows(model.kernels)))
        units = {model.output_units[j] for j in self.outputs}
        if len(units) > 1:
            raise ActivemountError(f"{self.role}: {snippet(spec)}: the outputs have different "
                                   f"units ({', '.join(sorted(units))}); give outputs of one "
                                   f"kind")

    def evaluate(self, point):
        # force, velocity, acceleration outputs: with (i w Lv - w^2 La) x + Du u
        H, J = receptance_sensitivity(point, self.omega, self.outputs, self.input_index)
        ms = np.mean(np.abs(H) ** 2)
        rms = math.sqrt(ms)
        dms = np.mean(2 * np.real(np.conj(H)[:, :, None] * J), axis=(0, 1))
        return np.array([rms]), (dms / (2 * rms))[None, :]


class OrderRms(ResponseRms):
    """``order:OUT[+OUT...]:ORDER:RPM_LO:RPM_HI:N[@INPUT]``: RMS receptance at an engine
    order over a speed range."""

    name = "order"
    usage = "order:OUT[+OUT...]:ORDER:RPM_LO:RPM_HI:N[@INPUT]"

    def _grid(self, grid: str) -> np.ndarray:
        parts = grid.split(":")
        if len(parts) != 4:
            raise ActivemountError(f"{self.role}: {snippet(self.spec)}: expected {self.usage}")
        order = _number(parts[0], "ORDER", self.spec, self.role)
        if not order > 0:
            raise ActivemountError(f"{self.role}: {snippet(self.spec)}: ORDER must be > 0")
        rpm = parse_range(":".join(parts[1:]), self.role).values()
        return order * rpm / 60.0


@dataclass
class Goal:
    """A term used as an objective or a constraint.

    Attributes
    ----------
    term : Term
    role : str
        ``"objective"`` or ``"constraint"``.
    sense : str
        Objective: ``"min"`` or ``"max"``.
    op : str or None
        Constraint: ``">="``, ``"<="`` or None (intrinsic).
    bound : float or None
    """

    term: Term
    role: str
    sense: str = "min"
    op: str | None = None
    bound: float | None = None

    @property
    def spec(self) -> str:
        t = self.term.spec
        return f"{t}{self.op}{self.bound:g}" if self.op else t

    def objective(self, values, jac) -> tuple[float, np.ndarray]:
        """The scalar minimised (a ``max`` objective negated) and its gradient.

        Parameters
        ----------
        values, jac : ndarray
            From the term's ``evaluate``.

        Returns
        -------
        float, ndarray (NVAR,)
        """
        if self.term.intrinsic:
            g, dg = self.term.margins(values, jac)
            v = np.minimum(g, 0.0)
            f, df = float(np.sum(v**2)), 2 * v @ dg
        elif hasattr(self.term, "objective_value"):
            f, df = self.term.objective_value(values, jac)
        else:
            f, df = float(np.mean(values)), np.mean(jac, axis=0)
        return (-f, -df) if self.sense == "max" else (f, df)

    def value(self, values, jac) -> float:
        """The objective's reported value (not negated).

        Parameters
        ----------
        values, jac : ndarray

        Returns
        -------
        float
        """
        f, _ = self.objective(values, jac)
        return -f if self.sense == "max" else f

    def margins(self, values, jac) -> tuple[np.ndarray, np.ndarray]:
        """Constraint margins g >= 0 (one per value or bound) and their derivatives.

        Parameters
        ----------
        values, jac : ndarray

        Returns
        -------
        g, dg : ndarray
        """
        if self.term.intrinsic:
            return self.term.margins(values, jac)
        if self.op == ">=":
            return values - self.bound, jac
        return self.bound - values, -jac


def parse_goal(spec: str, model, role: str) -> Goal:
    """A :class:`Goal` from its text (module docstring).

    Parameters
    ----------
    spec : str
        ``[min:|max:]NAME:ARGS`` for an objective; ``NAME:ARGS>=V``, ``NAME:ARGS<=V`` or an
        intrinsic ``NAME:ARGS`` for a constraint.
    model : Model
    role : {"objective", "constraint"}

    Returns
    -------
    Goal

    Raises
    ------
    ActivemountError
        An unknown term (the closest suggested), bad arguments, a comparison on an objective,
        or a constraint that needs one and has none.
    """
    text = str(spec).strip()
    op = bound = None
    m = _COMPARE.match(text)
    if m:
        if role == "objective":
            raise ActivemountError(f"objective: {snippet(text)}: an objective takes no "
                                   f"comparison; make it a `constraint`")
        text, op = m.group("spec").strip(), m.group("op")
        bound = _number(m.group("bound").strip(), "the bound", spec, role)
    sense = None
    head, _, rest = text.partition(":")
    if role == "objective" and head in ("min", "max"):
        sense, text = head, rest
        head, _, rest = text.partition(":")
    cls = TERMS.get(head)
    if cls is None:
        raise ActivemountError(f"{role}: unknown term {snippet(head)}{suggest(head, TERMS)}; "
                               f"terms: {', '.join(TERMS)}")
    term = cls(model, rest.split(":") if rest else [], text, role)
    if role == "constraint" and op is None and not term.intrinsic:
        raise ActivemountError(f"constraint: {snippet(text)} needs a bound, e.g. "
                               f"{text}>=0.9 or {text}<=1")
    if role == "constraint" and op is not None and term.intrinsic:
        raise ActivemountError(f"constraint: {snippet(spec)}: {head} is a constraint by "
                               f"itself; drop {op}{bound:g}")
    return Goal(term, role, sense or term.sense, op, bound)


__all__ = ["TERMS", "Above", "Band", "Below", "Decoupling", "Frequency", "Goal", "OrderRms",
           "ResponseRms", "Separation", "Term", "TorqueRollAxis", "parse_goal"]
