"""Runtime model: a topology's generated kernels, its parameters, responses and modes.

A topology (``derivation/topologies/*.toml``) names its DOFs, inputs (excitations and
actuators) and positions; the kernels come from ``generated/`` (rendered by
``make derive``); nothing here imports sympy.  The shipped topologies are those of the
study :mod:`activemount.studies.hong2024` (its module docstring draws the structure).
"""

from __future__ import annotations

import dataclasses
import math
from functools import cached_property

import numpy as np

from .. import validation
from ..errors import ActivemountError
from ..params import KIND_UNITS, Parameters, default_parameters
from ..rigid_body import damped_modes, kinetic_energy_fractions, rigid_bodies
from ..topologies import DEFAULT_TOPOLOGY, check_topology, file_identity, kernels
from ..validation import finite_result, frequency_grid, positive, suggest
from .elements import dynamic_stiffness_grid
from .export import to_statespace
from .loads import (
    Loads,
    declared_frequency,
    excitations,
    input_quantities,
    input_units,
    resolve_loads,
)
from .outputs import RateMaps, frequency_outputs, output_kinds, output_units, rate_maps
from .results import FrequencyResponse, ModalResult, Mode


class Model:
    """A topology's generated kernels bound to a parameter set.

    Parameters
    ----------
    topology : str or path
        Name of a shipped topology (:func:`activemount.topologies.available_topologies`;
        default :data:`activemount.topologies.DEFAULT_TOPOLOGY`) or the path of a topology
        ``.toml`` file, derived on first use (:mod:`activemount.topologies.files`).
    params : Parameters, optional
        Defaults to the topology's defaults (:func:`activemount.params.default_parameters`).

    Raises
    ------
    ActivemountError
        An unknown topology, ``params`` of another topology, a degenerate geometry (a
        position formula dividing by zero), masses (or inertias) more than 1e12 apart, or a
        parameter that overflows the equations of motion.

    Warns
    -----
    RuntimeWarning
        Masses, inertias or stiffnesses more than 1e6 apart (results lose accuracy).

    Examples
    --------
    >>> m = Model()
    >>> fr = m.frequency_response(freq=[m.declared_frequency()])
    >>> bool(fr.rms[0, 0] > 0)
    True
    """

    def __init__(self, topology=DEFAULT_TOPOLOGY, params: Parameters | None = None):
        check_topology(topology)
        #: what was given (a name or a file path): with_params builds from it
        self.source = topology
        self.kernels = kernels(topology)
        self.topology = self.kernels.TOPOLOGY
        k = self.kernels
        self.params = params if params is not None else self.default_parameters()
        if tuple(self.params.names) != tuple(k.PARAM_NAMES):
            raise ActivemountError(f"params: the parameters do not match topology {topology!r}; "
                                   f"give those of {topology} (Model.default_parameters)")
        _ = self._coef  # computes and validates the geometry once (finite M, C, K, Pi, ...)
        self._check_spread()

    # --- metadata -------------------------------------------------------------------------
    @property
    def dofs(self) -> tuple:
        """DOF names (CG coordinates), the order of every matrix and DOF phasor."""
        return self.kernels.DOF_NAMES

    @property
    def inputs(self) -> tuple:
        """Input names (excitations and actuators), the columns of :attr:`B`."""
        return self.kernels.INPUT_NAMES

    @property
    def actuators(self) -> tuple:
        """The inputs of kind ``"actuator"``, in order."""
        k = self.kernels
        return tuple(n for n, kind in zip(k.INPUT_NAMES, k.INPUT_KINDS, strict=True)
                     if kind == "actuator")

    @property
    def excitations(self) -> tuple:
        """The inputs of kind ``"excitation"``, in order (the first is the default load)."""
        return excitations(self)

    @property
    def input_units(self) -> dict:
        """Input name -> its SI unit: ``N`` for a force, ``N*m`` for a moment (a torque, a
        generalised force on a rotation DOF)."""
        return input_units(self.kernels)

    def default_loads(self) -> Loads:
        """The loads of a run that names none: the first excitation alone at its declared
        amplitude and phase (:func:`activemount.model.loads.resolve_loads`)."""
        return resolve_loads(self)

    def declared_frequency(self, loads: Loads | None = None) -> float | None:
        """The frequency [Hz] the topology declares for the first driven excitation that
        declares one, None where none does (then a harmonic run needs ``freq``).

        Parameters
        ----------
        loads : Loads, optional
            The run's loads (default :meth:`default_loads`).

        Returns
        -------
        float or None
        """
        return declared_frequency(self, loads)

    @property
    def outputs(self) -> tuple:
        """Named position names, the rows of :attr:`L` and :attr:`Q`."""
        return self.kernels.OUTPUT_NAMES

    @property
    def output_kinds(self) -> tuple:
        """Kind of every output: displacement, velocity, acceleration, force or deflection."""
        return output_kinds(self.kernels)

    @property
    def output_units(self) -> tuple:
        """SI unit of every output (m, m/s, m/s^2, N)."""
        return output_units(self.kernels)

    @cached_property
    def rate_maps(self) -> RateMaps:
        """Velocity, acceleration and input parts Lv, La, Du of the outputs
        (:mod:`activemount.model.outputs`; zero for displacement outputs)."""
        return rate_maps(self.kernels, self.params.array())

    @property
    def linear_outputs(self) -> tuple:
        """Positions linear in the DOFs (the ones a force at the fundamental can zero)."""
        k = self.kernels
        return tuple(n for n, q in zip(k.OUTPUT_NAMES, k.OUTPUT_IS_QUADRATIC, strict=True)
                     if not q)

    @property
    def output_labels(self) -> dict:
        """Position name -> display label: the kernels' ``OUTPUT_LABELS`` when generated, else
        the labels of the study that covers the topology, else the name."""
        k = self.kernels
        labels = getattr(k, "OUTPUT_LABELS", None) or k.OUTPUT_NAMES
        return dict(zip(k.OUTPUT_NAMES, labels, strict=True))

    @property
    def mount_coordinates(self) -> tuple:
        """Names of the mount coordinates q' = T q (the rows of :meth:`compliance`)."""
        return self.kernels.MOUNT_NAMES

    def to_dict(self) -> dict:
        """The JSON document of ``activemount info``: DOFs, inputs, positions, mount
        coordinates, parameters (SI value, unit, kind) and the modes (:meth:`ModalResult.to_dict`)."""
        k, params = self.kernels, self.params
        return {"topology": self.topology, **self.topology_file, "description": k.DESCRIPTION,
                "derivation_hash": k.DERIVATION_HASH, "dofs": list(self.dofs),
                "inputs": self._inputs_doc(),
                "positions": list(self.outputs),
                "mount_coordinates": list(self.mount_coordinates),
                "parameters": {n: {"value": params[n], "unit": KIND_UNITS[params.kinds[n]],
                                   "kind": params.kinds[n]} for n in params},
                **self.modal.to_dict(),
                "rigid_bodies": [b.to_dict() for b in self.rigid_bodies()]}

    @property
    def topology_file(self) -> dict:
        """A topology file's absolute path and content sha256 (``topology_file``,
        ``topology_sha256``: :func:`activemount.topologies.file_identity`), which its
        results record besides the name; ``{}`` for a shipped topology."""
        return file_identity(self.source, self.kernels)

    def _inputs_doc(self) -> list:
        """Every input: name, kind, quantity (force/moment), SI unit and what it declares."""
        k = self.kernels
        units, quantities = self.input_units, input_quantities(k)
        out = []
        for i, (n, kind) in enumerate(zip(k.INPUT_NAMES, k.INPUT_KINDS, strict=True)):
            entry = {"name": n, "kind": kind, "quantity": quantities[i], "unit": units[n]}
            if kind == "excitation":
                amp = getattr(k, "INPUT_AMPLITUDES", (math.nan,) * k.NINPUT)[i]
                freq = getattr(k, "INPUT_FREQUENCIES_HZ", (math.nan,) * k.NINPUT)[i]
                entry.update({"amplitude": None if math.isnan(amp) else float(amp),
                              "phase_deg": float(getattr(k, "INPUT_PHASES_DEG",
                                                         (0.0,) * k.NINPUT)[i]),
                              "frequency_hz": None if math.isnan(freq) else float(freq)})
            out.append(entry)
        return out

    def rigid_bodies(self) -> list:
        """Bodies with all six DOFs: inertia tensor, torque axis, torque roll axis
        (:func:`activemount.rigid_body.rigid_bodies`)."""
        return rigid_bodies(self)

    def default_parameters(self) -> Parameters:
        """The topology's default parameters in SI (:func:`activemount.params.default_parameters`)."""
        return default_parameters(self.kernels)

    def with_params(self, params: Parameters | None = None, **overrides) -> Model:
        """A model of the same topology with other parameters (values SI or unit strings).

        Parameters
        ----------
        params : Parameters, optional
            The parameter set to start from (default this model's :attr:`params`).
        **overrides
            ``name=value`` replacements on top of it: SI numbers or strings with units such
            as ``"5.46 kN/mm"`` (:meth:`activemount.params.Parameters.replace`).

        Returns
        -------
        Model
            A new model of :attr:`source` (the same topology name or file).

        Raises
        ------
        ActivemountError
            An unknown parameter or a refused value (as :meth:`Parameters.replace`), or a
            model the new values make invalid (as :class:`Model`).
        """
        p = params if params is not None else self.params
        return Model(self.source, p.replace(overrides) if overrides else p)

    def _check_spread(self) -> None:
        """Masses (or inertias) more than 1e12 apart are refused, any group more than 1e6
        apart warns: double precision cannot resolve them in one matrix.  A parameter that
        overflows the equations of motion (M^-1 K, M^-1 C) is refused, named."""
        import warnings

        p = self.params
        spread = validation.parameter_spread(p.names, [p.kinds[n] for n in p.names],
                                             [p[n] for n in p.names])
        notes = []
        for ratio, name, other, group in spread:
            unit = KIND_UNITS[p.kinds[name]]
            times = f"{ratio:.2g} times" if math.isfinite(ratio) else "more than 1e308 times"
            what = (f"{p[name]:g} {unit} is {times} "
                    f"{'smaller' if abs(p[name]) < abs(p[other]) else 'larger'} than {other} "
                    f"= {p[other]:g} {unit}")
            if group in validation.SPREAD_REFUSED and ratio > validation.SPREAD_MAX:
                raise validation.fail(name, f"{what}: {group} values this far apart (> "
                                            f"{validation.SPREAD_MAX:g}) cannot be resolved "
                                            f"in double precision; give a realistic {name}")
            notes.append(f"{name}: {what}; results with {group} values this far apart (> "
                         f"{validation.SPREAD_WARN:g}) lose accuracy (modes at extreme "
                         f"frequencies); check {name}")
        with np.errstate(all="ignore"):
            try:
                ok = np.all(np.isfinite(np.linalg.solve(self.M, np.hstack([self.K, self.C]))))
            except np.linalg.LinAlgError:
                ok = False
        if not ok:
            name = spread[0][1] if spread else max(p.names, key=lambda n: abs(p[n]))
            raise validation.fail(name, f"{p[name]:g} {KIND_UNITS[p.kinds[name]]} overflows "
                                        f"the equations of motion (M^-1 K, M^-1 C are not "
                                        f"finite); give a realistic {name}")
        for note in notes:
            warnings.warn(note, RuntimeWarning, stacklevel=3)

    # --- matrices -------------------------------------------------------------------------
    @cached_property
    def _coef(self) -> np.ndarray:
        c = self.kernels.coefficient_vector(self.params.array())
        if not np.all(np.isfinite(c)):
            k = self.kernels
            lengths = [n for n, kind in zip(k.PARAM_NAMES, k.PARAM_KINDS, strict=True)
                       if kind == "length"]
            raise ActivemountError(
                "parameters: the geometry is degenerate (a position formula or the mount-"
                "coordinate transform Pi divides by zero); check the lengths "
                f"{', '.join(lengths)} (a divisor such as a distance between two points "
                f"must not be 0)")
        return c

    @property
    def coefficients(self) -> np.ndarray:
        """Flat coefficient vector the generated kernels take (M, C, K, B, L, Q, T, Pi at the
        kernels' ``OFF_*`` offsets), a copy."""
        return self._coef.copy()

    def _block(self, off: int, rows: int, cols: int) -> np.ndarray:
        return self._coef[off:off + rows * cols].reshape(rows, cols).copy()

    @property
    def M(self) -> np.ndarray:
        """Mass matrix [kg, kg m^2] in CG coordinates."""
        n = self.kernels.NDOF
        return self._block(self.kernels.OFF_M, n, n)

    @property
    def C(self) -> np.ndarray:
        """Damping matrix [N s/m, ...]."""
        n = self.kernels.NDOF
        return self._block(self.kernels.OFF_C, n, n)

    @property
    def K(self) -> np.ndarray:
        """Stiffness matrix [N/m, ...]."""
        n = self.kernels.NDOF
        return self._block(self.kernels.OFF_K, n, n)

    @property
    def B(self) -> np.ndarray:
        """Generalised force per unit input, (NDOF, NINPUT) (Eq. 6-7 as columns)."""
        return self._block(self.kernels.OFF_B, self.kernels.NDOF, self.kernels.NINPUT)

    @property
    def L(self) -> np.ndarray:
        """Linear part of each named output, (NOUT, NDOF)."""
        return self._block(self.kernels.OFF_L, self.kernels.NOUTPUT, self.kernels.NDOF)

    @property
    def Q(self) -> np.ndarray:
        """Quadratic part of each named output, (NOUT, NDOF, NDOF), symmetric."""
        k = self.kernels
        return self._coef[k.OFF_Q:k.OFF_Q + k.NOUTPUT * k.NDOF * k.NDOF].reshape(
            k.NOUTPUT, k.NDOF, k.NDOF).copy()

    @property
    def T(self) -> np.ndarray:
        """Mount-coordinate transform q' = T q."""
        n = self.kernels.NDOF
        return self._block(self.kernels.OFF_T, n, n)

    @property
    def Pi(self) -> np.ndarray:
        """Inverse transform q = Pi q' (Eq. 9)."""
        n = self.kernels.NDOF
        return self._block(self.kernels.OFF_PI, n, n)

    def dynamic_stiffness(self, omega: float) -> np.ndarray:
        """kappa(omega) = -omega^2 M + i omega C + K (omega in rad/s).

        Parameters
        ----------
        omega : float
            Angular frequency [rad/s] (not checked: 0 gives K).

        Returns
        -------
        ndarray (NDOF, NDOF) complex
            In CG coordinates, [N/m] on the translations.
        """
        out = np.empty((self.kernels.NDOF, self.kernels.NDOF), dtype=np.complex128)
        self.kernels.dynamic_stiffness(float(omega), self.params.array(), out)
        return out

    def compliance(self, omega: float) -> np.ndarray:
        """H' (NDOF x NCOLUMN): mount coordinate j, CG equation ``force_columns[k]`` (Eq. 22).

        Parameters
        ----------
        omega : float
            Angular frequency [rad/s], finite and > 0.

        Returns
        -------
        ndarray (NDOF, NCOLUMN) complex
            ``H'_jk``: response of mount coordinate j per unit generalised force in CG
            equation ``force_columns[k]`` (the columns of ``T kappa^-1``).

        Raises
        ------
        ActivemountError
            ``omega`` not finite and > 0.
        """
        k = self.kernels
        out = np.empty((k.NDOF, k.NCOLUMN), dtype=np.complex128)
        k.compliance(_check_omega(omega), self.params.array(), out)
        return out

    @property
    def force_columns(self) -> tuple:
        """CG equations (by DOF name) whose compliance columns the kernels compute."""
        return tuple(self.dofs[i] for i in self.kernels.FORCE_COLUMNS)

    # --- responses ------------------------------------------------------------------------
    def input_vector(self, force=None, controls: dict | None = None, *,
                     loads=None) -> np.ndarray:
        """Complex input amplitudes: the driven excitations, actuators from ``controls``.

        Parameters
        ----------
        force : float or complex, optional
            Amplitude of the default input, the first excitation (its unit: N, or N m for a
            moment), instead of its declared one; not with ``loads``.
        controls : dict, optional
            Input name -> complex amplitude (normally actuators, [N]; an excitation named here
            takes this value instead); inputs not named are 0.
        loads : Loads, optional
            The driven excitations (:mod:`activemount.model.loads`); default the first
            excitation alone at its declared amplitude (or ``force``).

        Returns
        -------
        ndarray (NINPUT,) complex
            In the order of :attr:`inputs`.

        Raises
        ------
        ActivemountError
            A name in ``controls`` that is not an input (the closest one suggested), or
            loads :func:`~activemount.model.loads.resolve_loads` refuses.
        """
        k = self.kernels
        u = resolve_loads(self, loads, force).vector(self)
        for name, value in (controls or {}).items():
            if name not in k.INPUT_NAMES:
                raise ActivemountError(f"controls: unknown input {name!r}"
                                       f"{suggest(name, k.INPUT_NAMES)}; inputs: "
                                       f"{', '.join(k.INPUT_NAMES)}")
            u[k.INPUT_NAMES.index(name)] = value
        return u

    def frequency_response(self, freq=None, *, omega=None, force=None,
                           controls: dict | None = None, loads=None) -> FrequencyResponse:
        """Steady-state response of every named position.

        Parameters
        ----------
        freq : array_like, optional
            Frequencies [Hz] (give this or ``omega``).
        omega : array_like, optional
            Frequencies [rad/s].
        force : float or complex, optional
            Amplitude of the default input (the first excitation; N, or N m for a moment)
            instead of its declared one; not with ``loads``.
        controls : dict, optional
            Actuator name -> complex force amplitude [N].
        loads : Loads, optional
            The driven excitations, each at its amplitude and phase (default the first
            excitation alone; :func:`activemount.model.loads.resolve_loads`).

        Returns
        -------
        FrequencyResponse
            Every named position at every frequency.

        Raises
        ------
        ActivemountError
            Neither or both of ``freq`` and ``omega``, an empty grid or a frequency not
            finite and > 0, a non-finite ``force``, refused ``loads``, an unknown input in
            ``controls``, or a response that overflows.

        Warns
        -----
        RuntimeWarning
            At a frequency where the dynamic stiffness is near-singular (an undamped
            resonance or a zero-stiffness mode), naming the mode and the remedy.
        """
        w = _omega_grid(freq, omega)
        k = self.kernels
        resolved = resolve_loads(self, loads, force)
        u = self.input_vector(controls=controls, loads=resolved)
        if self.rate_maps.rows:  # velocities, accelerations, damping and actuator forces:
            y1, y0, y2 = frequency_outputs(self, w, u)  # every output from one solve of x
        else:
            y1 = np.empty((w.size, k.NOUTPUT), dtype=np.complex128)
            y0 = np.empty((w.size, k.NOUTPUT))
            y2 = np.empty((w.size, k.NOUTPUT), dtype=np.complex128)
            k.response_grid(w, self.params.array(), self._coef, u, y1, y0, y2)
        _check_finite(y1, y0, y2)
        self._warn_near_singular(w)
        return FrequencyResponse(self.topology, w, k.OUTPUT_NAMES, y1, y0, y2,
                                 dict(zip(k.INPUT_NAMES, u, strict=True)),
                                 k.OUTPUT_IS_QUADRATIC, _requested_hz(freq), force,
                                 k.DERIVATION_HASH, self.topology_file, loads=resolved,
                                 input_units=self.input_units, kinds=self.output_kinds)

    def dynamic_stiffness_condition(self, omega) -> np.ndarray:
        """Condition number of ``Z = K - omega^2 M + i omega C`` per frequency [rad/s], with
        Z's rows and columns scaled to a unit diagonal (units and scale drop out): about
        1e16 at an undamped resonance, where the response is round-off.

        Parameters
        ----------
        omega : float or array_like
            Angular frequencies [rad/s].

        Returns
        -------
        ndarray (NW,)
            The 2-norm condition number per frequency (huge or inf where Z is singular).
        """
        Z = dynamic_stiffness_grid(self, omega)
        d = np.sqrt(np.abs(np.einsum("fii->fi", Z)))
        d[d == 0] = 1.0
        with np.errstate(all="ignore"):
            return np.linalg.cond(Z / d[:, :, None] / d[:, None, :])

    def _warn_near_singular(self, w: np.ndarray) -> None:
        """One warning when the response is solved at a near-singular frequency, naming the
        mode and the parameter to change."""
        import warnings

        cond = self.dynamic_stiffness_condition(w)
        bad = ~(cond <= NEAR_SINGULAR_COND)
        if not bad.any():
            return
        i = int(np.argmax(np.where(bad, np.nan_to_num(cond, nan=np.inf), 0.0)))
        f = float(w[i] / (2 * np.pi))
        modes = self.modal.modes
        r = int(np.argmin([abs(m.freq_hz - f) for m in modes]))
        m = modes[r]
        k = self.kernels
        if m.zero_stiffness:
            cause = f"mode {r + 1} has zero stiffness"
            fix = (f"a non-zero {' or '.join(self.modal.remedies)} removes it"
                   if self.modal.remedies else "give the structure a spring on that mode")
        elif not m.damping_ratio > NEAR_SINGULAR_ZETA:
            undamped = [n for n, kind in zip(k.PARAM_NAMES, k.PARAM_KINDS, strict=True)
                        if kind == "damping" and self.params[n] == 0]
            cause = (f"an undamped resonance of mode {r + 1} ({m.freq_hz:.6g} Hz, zeta "
                     f"{m.damping_ratio:.2g})")
            fix = (f"give damping (a non-zero {', '.join(undamped[:3])}) or move `freq` off "
                   f"{m.freq_hz:.6g} Hz" if undamped else f"move `freq` off {m.freq_hz:.6g} Hz")
        else:
            cause = "the parameters make the system nearly singular"
            fix = "check them and the modes (`Model.modes()`)"
        c = f"{cond[i]:.2g}" if np.isfinite(cond[i]) else "infinite"
        warnings.warn(f"freq: at {f:.6g} Hz the dynamic stiffness K - w^2 M + i w C is "
                      f"near-singular (condition number {c}): {cause}, so the response is "
                      f"not reliable; {fix}", RuntimeWarning, stacklevel=3)

    def dof_response(self, omega: float, force=None, controls=None, *,
                     loads=None) -> np.ndarray:
        """DOF phasors (CG coordinates) at one frequency [rad/s].

        Parameters
        ----------
        omega : float
            Angular frequency [rad/s], finite and > 0.
        force : float or complex, optional
            Amplitude of the default input, as :meth:`input_vector`.
        controls : dict, optional
            Input name -> complex amplitude [N], as :meth:`input_vector`.
        loads : Loads, optional
            The driven excitations, as :meth:`input_vector`.

        Returns
        -------
        ndarray (NDOF,) complex
            ``x = kappa(omega)^-1 B u`` over :attr:`dofs` [m, rad].

        Raises
        ------
        ActivemountError
            ``omega`` not finite and > 0, an unknown input in ``controls``, or a response
            that overflows.
        """
        out = self.kernels.dof_phasors(_check_omega(omega), self.params.array(), self._coef,
                                       self.input_vector(force, controls, loads=loads))
        _check_finite(out)
        return out

    # --- modes ----------------------------------------------------------------------------
    @cached_property
    def modal(self) -> ModalResult:
        """:meth:`modes` with the default tolerance, computed once per model."""
        return self.modes()

    def modes(self, zero_tol: float = 1e-9) -> ModalResult:
        """Modal analysis: undamped modes of (K, M), modal damping estimates, damped poles.

        Zero-stiffness modes are flagged and, where setting one zero-valued stiffness
        parameter removes them, that parameter is named in ``remedies``.  A mode is
        zero-stiffness when no spring acts on its shape: its modal stiffness ``phi' K phi`` is
        below ``zero_tol`` times ``||K||_2 phi' phi`` (see :func:`_zero_stiffness`), whatever
        the masses (a 1e9 kg mass makes a mode slow, not stiffness-free).

        Parameters
        ----------
        zero_tol : float
            Relative modal stiffness below which a mode is zero-stiffness (dimensionless).

        Returns
        -------
        ModalResult
            The modes sorted by frequency, the damped poles [rad/s] and the remedies.

        Raises
        ------
        ActivemountError
            A mass matrix that is not positive definite (or non-finite matrices).
        """
        M, C, K = self.M, self.C, self.K
        lam, phi, zeros = _zero_stiffness(K, M, zero_tol)
        modes = []
        for r in range(lam.size):
            v = phi[:, r]
            v = v / v[np.argmax(np.abs(v))]
            zero = bool(zeros[r])
            wn = 0.0 if zero else np.sqrt(max(lam[r], 0.0))
            zeta = (v @ C @ v) / (2 * wn * (v @ M @ v)) if not zero else float("nan")
            modes.append(Mode(float(wn / (2 * np.pi)), float(zeta), v, bool(zero)))
        shapes = np.array([m.shape for m in modes])
        _, fd, zd = damped_modes(M, C, K, shapes)
        ke = kinetic_energy_fractions(M, shapes)
        modes = [dataclasses.replace(m, damped_freq_hz=float(fd[r]),
                                     pole_damping_ratio=np.nan if m.zero_stiffness
                                     else float(zd[r]),
                                     kinetic_energy_fraction=ke[r])
                 for r, m in enumerate(modes)]
        n = M.shape[0]
        A = np.block([[np.zeros((n, n)), np.eye(n)],
                      [-np.linalg.solve(M, K), -np.linalg.solve(M, C)]])
        poles = np.linalg.eigvals(A)
        poles = poles[np.argsort(np.abs(poles))]
        remedies = []
        if any(m.zero_stiffness for m in modes):
            remedies = self._zero_mode_remedies(zero_tol)
        return ModalResult(self.dofs, modes, poles, remedies)

    def _zero_mode_remedies(self, zero_tol: float) -> list:
        k = self.kernels
        stiff = [n for n, kind in zip(k.PARAM_NAMES, k.PARAM_KINDS, strict=True)
                 if kind == "stiffness"]
        nonzero = [self.params[n] for n in stiff if self.params[n] > 0]
        trial = float(np.median(nonzero)) if nonzero else 1.0
        out = []
        for name in stiff:
            if self.params[name] != 0:
                continue
            other = self.with_params(**{name: trial})
            if not _zero_stiffness(other.K, other.M, zero_tol)[2].any():
                out.append(name)
        return out

    # --- export ---------------------------------------------------------------------------
    def to_statespace(self, kind: str = "control"):
        """The state space x = [q, q_dot] with named signals: a python-control
        ``StateSpace`` (``kind="control"``) or a ``NamedStateSpace`` around a
        ``scipy.signal.StateSpace`` (``kind="scipy"``); see :mod:`activemount.model.export`
        (quadratic outputs warn: their C row is the linear part only).

        Parameters
        ----------
        kind : {"control", "scipy"}
            Which object (:func:`activemount.model.export.to_statespace`).

        Returns
        -------
        control.StateSpace or NamedStateSpace

        Raises
        ------
        ActivemountError
            As :func:`~activemount.model.export.to_statespace`.
        """
        return to_statespace(self, kind)


#: scaled condition number of the dynamic stiffness above which a response warns (it keeps
#: fewer than ~6 significant digits), and the modal damping below which the mode is called
#: undamped in that warning
NEAR_SINGULAR_COND = 1e10
NEAR_SINGULAR_ZETA = 1e-3


def _zero_stiffness(K: np.ndarray, M: np.ndarray, zero_tol: float):
    """``(lam, phi, zero)``: eigenpairs of ``K phi = lam M phi`` (``phi' M phi = 1``) and which
    modes no spring acts on, ``phi' K phi = lam <= zero_tol ||K||_2 phi' phi``.

    The test compares each mode's stiffness with the stiffness scale itself, so it does not
    depend on the masses (comparing eigenvalues with the largest one labels the slow mode of
    a heavy mass as stiffness-free).
    """
    import scipy.linalg as sla

    try:
        lam, phi = sla.eigh(K, M)
    except (np.linalg.LinAlgError, ValueError):
        raise ActivemountError("parameters: the mass matrix is not positive definite (or the "
                               "matrices are not finite); check the masses and inertias in "
                               "`Model.params`") from None
    scale = np.linalg.norm(K, 2) * np.einsum("ir,ir->r", phi, phi)
    return lam, phi, lam <= zero_tol * scale


def _check_finite(*arrays) -> None:
    """A response must be finite: an overflow is an error, never a number that is printed."""
    finite_result(*arrays)


def _check_omega(omega) -> float:
    return positive(omega, "omega", "rad/s")


def _requested_hz(freq) -> np.ndarray | None:
    """The frequencies [Hz] as given (validated by :func:`_omega_grid`), or None."""
    return None if freq is None else np.atleast_1d(np.asarray(freq, dtype=float)).copy()


def _omega_grid(freq, omega) -> np.ndarray:
    if (freq is None) == (omega is None):
        raise ActivemountError("freq: give exactly one of `freq` [Hz] or `omega` [rad/s]")
    if freq is not None:
        return np.ascontiguousarray(2 * np.pi * frequency_grid(freq, "freq"))
    return frequency_grid(omega, "omega", "rad/s")
