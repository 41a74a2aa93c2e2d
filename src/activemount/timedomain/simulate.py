"""State-space time simulation (Eq. 33-37): exact discretisation, generated stepping kernels."""

from __future__ import annotations

import contextlib
import functools
import math
import warnings
from dataclasses import dataclass, field

import numpy as np

from .. import validation
from .._kernels.sampling import sample_sines
from .._kernels.stepping import dense_states
from ..errors import ActivemountError
from ..model.outputs import state_maps
from ..model.statespace import StateSpace, state_space
from ..plotting.time import time_plot
from ..topologies import output_labels
from ..validation import check_steps
from ..views import pandas, strings, xarray
from .signals import Sampled, Sine

HOLDS = ("zoh", "quadratic")
#: Modal stepping is used when the eigenvector matrix of Phi is better conditioned than this.
MODAL_COND_MAX = 1e8


def hold_gain(hold: str, freq_hz: float, fs: float) -> float:
    """Amplitude gain of the input hold on a tone at ``freq_hz`` sampled at ``fs``.

    ``zoh`` (a DAC; what ``activemount nlms`` and ``runup`` use, as a controller does): the
    staircase's fundamental is ``sinc(f / fs)`` times the tone (and delayed by half a step);
    ``quadratic`` (the default of ``simulate``): 1 to O((omega dt)^3), so the sampled steady
    state equals the phasor steady state of ``response`` and ``cases``.
    """
    validation.choice(hold, "hold", HOLDS)
    return float(np.sinc(freq_hz / fs)) if hold == "zoh" else 1.0


def hold_note(hold: str, freq_hz: float, fs: float) -> str:
    """One sentence on what the input hold does to a tone at ``freq_hz`` (why ``nlms`` and
    ``simulate`` report slightly different uncontrolled RMS values)."""
    g = float(np.sinc(freq_hz / fs))
    if hold == "zoh":
        return (f"zoh hold (the input held over each step, as a controller's DAC): a "
                f"{freq_hz:g} Hz tone at {fs:g} Hz is scaled by sinc(f/fs) = {g:.5f} "
                f"({100 * (g - 1):+.3f} %), so RMS values sit that much below the phasor "
                f"steady state and the quadratic-hold simulation")
    return (f"quadratic hold: the sampled steady state equals the phasor steady state; a "
            f"zoh hold (as the adaptive runs use) scales a {freq_hz:g} Hz tone by sinc(f/fs) "
            f"= {g:.5f} ({100 * (g - 1):+.3f} %)")


@dataclass
class Discretization:
    """x_{k+1} = Phi x_k + sum_t G[t] u[stride k + t] at sampling frequency ``fs`` [Hz].

    Attributes
    ----------
    fs : float
        Sampling frequency [Hz].
    hold : {"zoh", "quadratic"}
        The input hold the discretisation is exact for.
    Phi : ndarray (NS, NS)
        State transition over one step.
    G : ndarray (NG, NS, NINPUT)
        Input matrices of the input rows one step takes (one for ``zoh``, three for
        ``quadratic``).
    stride : int
        Input rows per step (1 ``zoh``, 2 ``quadratic``: the mid-step sample).
    blocks : (Ab, Gb, Vb, Winv) or None
        The real modal 2x2 block form (None when ill-conditioned).
    eig : (lam, V) or None
        ``np.linalg.eig(Phi)``, for the complex modal form.
    """

    fs: float
    hold: str
    Phi: np.ndarray
    G: np.ndarray
    stride: int
    blocks: tuple | None = field(default=None, repr=False)  # (Ab, Gb, Vb, Winv)
    #: ``np.linalg.eig(Phi)``, for the complex modal form (built on first use)
    eig: tuple | None = field(default=None, repr=False, compare=False)
    _modal: list = field(default_factory=list, init=False, repr=False, compare=False)

    @property
    def dt(self) -> float:
        return 1.0 / self.fs

    @property
    def modal(self) -> tuple | None:
        """(lam, Gm, Vq, Vinv_rows) of complex modal stepping, None when ill-conditioned;
        computed on first use (only ``method="modal"`` steps with it)."""
        if not self._modal:
            with one_blas_thread():
                eig = self.eig if self.eig is not None else np.linalg.eig(self.Phi)
                self._modal.append(_modal(self.Phi, self.G, self.Phi.shape[0] // 2, eig))
        return self._modal[0]


def discretize(ss: StateSpace, fs: float, hold: str = "quadratic") -> Discretization:
    """Exact discretisation by the matrix exponential of an augmented matrix.

    ``hold="zoh"``: the input is held constant over each step (a DAC; equals
    scipy.signal.cont2discrete(method="zoh")).  ``hold="quadratic"``: the input is the
    quadratic through its values at t_k, t_k + dt/2 and t_k + dt — exact for piecewise-
    quadratic inputs and accurate to O((omega dt)^3) for smooth ones, so the sampled response
    matches the continuous-time steady state (a ZOH staircase attenuates a sine by
    sinc(f/fs), about 1.2e-3 at 400 Hz and 15 kHz).

    Parameters
    ----------
    ss : StateSpace
        The continuous-time state space (:func:`activemount.model.statespace.state_space`).
    fs : float
        Sampling frequency [Hz].
    hold : {"quadratic", "zoh"}
        The input hold.

    Returns
    -------
    Discretization
    """
    from scipy.linalg import expm  # first: one_blas_thread also sets SciPy's OpenBLAS

    validation.choice(hold, "hold", HOLDS)
    fs = validation.positive(fs, "fs", "Hz")
    with one_blas_thread():
        return _discretize(ss, fs, hold, expm)


def _discretize(ss: StateSpace, fs: float, hold: str, expm) -> Discretization:
    dt = 1.0 / fs
    ns, ni = ss.B.shape
    if hold == "zoh":
        big = np.zeros((ns + ni, ns + ni))  # [[A, B], [0, 0]] dt
        big[:ns, :ns] = ss.A
        big[:ns, ns:] = ss.B
        big *= dt
        E = expm(big)
        Phi, G, stride = E[:ns, :ns], E[:ns, ns:][None], 1
    else:
        # [[A h, B h, 0, 0], [0, 0, I, 0], [0, 0, 0, I], [0, 0, 0, 0]]: blocks give
        # M_m = int_0^1 e^{A h (1 - s)} B h s^m / m! ds, m = 0, 1, 2.
        big = np.zeros((ns + 3 * ni, ns + 3 * ni))
        big[:ns, :ns] = ss.A * dt
        big[:ns, ns:ns + ni] = ss.B * dt
        for m in (1, 2):
            big[ns + (m - 1) * ni: ns + m * ni, ns + m * ni: ns + (m + 1) * ni] = np.eye(ni)
        E = expm(big)
        Phi = E[:ns, :ns]
        M0, M1, M2 = (E[:ns, ns + m * ni: ns + (m + 1) * ni] for m in range(3))
        # u(s) = a0 + a1 s + a2 s^2 through u(0), u(1/2), u(1)
        G = np.stack([M0 - 3 * M1 + 4 * M2, 4 * M1 - 8 * M2, -M1 + 4 * M2])
        stride = 2
    if not (np.all(np.isfinite(Phi)) and np.all(np.isfinite(G))):
        raise validation.fail("fs", f"{fs:g} Hz is too low to discretise this model (steps of "
                                    f"{dt:g} s, far beyond its slowest mode); raise `fs`")
    eig = np.linalg.eig(Phi)  # one eigen-decomposition for both modal forms
    G = np.ascontiguousarray(G)
    return Discretization(float(fs), hold, Phi, G, stride,
                          _real_blocks(Phi, G, ss.A.shape[0] // 2, eig), eig)


@contextlib.contextmanager
def one_blas_thread():
    """OpenBLAS on one thread in this thread for the block (``openblas_set_num_threads_local``,
    OpenBLAS >= 0.3.27, in every OpenBLAS this process has loaded: NumPy's and SciPy's).

    The discretisation's matrices are 16 x 16: OpenBLAS's worker threads only wake, spin and
    compete with the stepping kernel for the cores (measured on 2 shared cores: expm and eig
    11 ms instead of 0.6 ms, and the kernel after them 13 ms instead of 1.2 ms).  Elsewhere
    (no OpenBLAS, an older one, not Linux) a no-op.  The results do not depend on the thread
    count (these sizes never split).
    """
    libs = _openblas_local_setters()
    old = [f(1) for f in libs]
    try:
        yield
    finally:
        for f, n in zip(libs, old, strict=True):
            f(n)


@functools.cache
def _openblas_local_setters() -> tuple:
    import ctypes

    try:
        with open("/proc/self/maps") as fh:
            paths = sorted({line.split(maxsplit=5)[5].strip() for line in fh
                            if "openblas" in line.lower() and line.count(" ") >= 5})
    except OSError:
        return ()
    out = []
    for path in paths:
        try:
            f = ctypes.CDLL(path).openblas_set_num_threads_local
        except (OSError, AttributeError):
            continue
        f.argtypes, f.restype = [ctypes.c_int], ctypes.c_int
        out.append(f)
    return tuple(out)


def _real_blocks(Phi, G, ndof, eig=None):
    """Real block-diagonal form Phi = W blockdiag(Ab) W^-1 with NDOF 2x2 blocks.

    A complex pair a +- ib with eigenvector vr +- i vi gives the block [[a, b], [-b, a]] in the
    basis [vr, vi]; real eigenvalues are paired into diagonal blocks.  ``None`` when the basis
    is ill-conditioned (cond > MODAL_COND_MAX).  ``eig``: ``np.linalg.eig(Phi)`` if known.
    """
    lam, V = eig if eig is not None else np.linalg.eig(Phi)
    if not np.all(np.isfinite(V)):
        return None
    tol = 1e-12
    real = [r for r in range(lam.size) if abs(lam[r].imag) <= tol * max(abs(lam[r]), 1e-300)]
    cplx = [r for r in range(lam.size) if lam[r].imag > tol * max(abs(lam[r]), 1e-300)]
    if len(real) % 2 or 2 * len(cplx) + len(real) != lam.size:
        return None
    cols, blocks = [], []
    for r in cplx:
        a, b = lam[r].real, lam[r].imag
        cols += [V[:, r].real, V[:, r].imag]
        blocks.append([[a, b], [-b, a]])
    for i in range(0, len(real), 2):
        r1, r2 = real[i], real[i + 1]
        cols += [V[:, r1].real, V[:, r2].real]
        blocks.append([[lam[r1].real, 0.0], [0.0, lam[r2].real]])
    W = np.column_stack(cols)
    if np.linalg.cond(W) > MODAL_COND_MAX:
        return None
    Winv = np.linalg.inv(W)
    Ab = np.ascontiguousarray(np.array(blocks, dtype=float))
    Gb = np.ascontiguousarray(np.einsum("rs,tsi->tri", Winv, G))
    Vb = np.ascontiguousarray(W[:ndof])
    return Ab, Gb, Vb, Winv


def _modal(Phi, G, ndof, eig=None):
    lam, V = eig if eig is not None else np.linalg.eig(Phi)
    if not np.all(np.isfinite(V)) or np.linalg.cond(V) > MODAL_COND_MAX:
        return None
    Vinv = np.linalg.inv(V)
    keep, weight = [], []
    used = np.zeros(lam.size, bool)
    for r in range(lam.size):
        if used[r]:
            continue
        used[r] = True
        if abs(lam[r].imag) <= 1e-12 * max(abs(lam[r]), 1e-300):
            keep.append(r)
            weight.append(1.0)
            continue
        # its conjugate partner
        partner = np.argmin(np.where(used, np.inf, np.abs(lam - lam[r].conjugate())))
        used[partner] = True
        r_pos = r if lam[r].imag > 0 else partner
        keep.append(r_pos)
        weight.append(2.0)
    keep = np.array(keep)
    w = np.array(weight)
    lam_k = np.ascontiguousarray(lam[keep])
    Gm = np.ascontiguousarray(np.einsum("rs,tsi->tri", Vinv[keep], G).astype(np.complex128))
    Vq = np.ascontiguousarray(V[:ndof, keep] * w[None, :])
    return lam_k, Gm, Vq, np.ascontiguousarray(Vinv[keep])


@dataclass
class SimulationResult:
    """Sampled response of every named position.

    Attributes
    ----------
    topology : str
    timepts : ndarray (NT,)
        Sample times [s].
    outputs, inputs : tuple of str
        The named positions and inputs.
    y : ndarray (NT, NOUT)
        Positions [m].
    u : ndarray (NT, NINPUT)
        Inputs at the sample times [N].
    fs : float
        Sampling frequency [Hz].
    hold : {"zoh", "quadratic"}
        The input hold.
    method : {"blocks", "modal", "dense"}
        How the states were stepped.
    state_end : ndarray
        The final state (x = [q, q_dot]; ``modal``: the modal coordinates).
    units : tuple of str
        SI unit of every output (m, m/s, m/s^2, N); empty for all m.
    """

    topology: str
    timepts: np.ndarray
    outputs: tuple
    inputs: tuple
    y: np.ndarray
    u: np.ndarray
    fs: float
    hold: str
    method: str
    state_end: np.ndarray = field(repr=False)
    #: SI unit of every output (empty: all m)
    units: tuple = ()

    def __getitem__(self, name: str) -> np.ndarray:
        return self.y[:, self.outputs.index(name)]

    @property
    def output_units(self) -> tuple:
        """SI unit of every output (m, m/s, m/s^2, N)."""
        return tuple(self.units) or ("m",) * len(self.outputs)

    def window(self, t_start: float, t_stop: float | None = None) -> slice:
        """Sample slice of [t_start, t_stop) [s].

        Parameters
        ----------
        t_start : float
            Start [s].
        t_stop : float or None
            Stop [s]; None: the end of the run.

        Returns
        -------
        slice
        """
        end = float(self.timepts[-1])
        t_stop = end + 0.5 / self.fs if t_stop is None else t_stop
        t_start, t_stop = validation.window(t_start, t_stop, end, tol=1.0 / self.fs + 1e-12)
        i0 = int(math.ceil(t_start * self.fs - 1e-9))
        i1 = int(math.ceil(t_stop * self.fs - 1e-9))
        return slice(i0, i1)

    def rms(self, t_start: float, t_stop: float | None = None) -> np.ndarray:
        """RMS [m] of every position over [t_start, t_stop).

        Parameters
        ----------
        t_start : float
            Start [s].
        t_stop : float or None
            Stop [s]; None: the end of the run.

        Returns
        -------
        ndarray (NOUT,)
        """
        sl = self.window(t_start, t_stop)
        return np.sqrt(np.mean(self.y[sl] ** 2, axis=0))

    # --- views ----------------------------------------------------------------------------
    def to_dict(self) -> dict:
        """The run as JSON: settings, sample times [s], every position [m] and input [N] as
        lists over time (large: 15 kHz x 4 s is 60 751 samples per series)."""
        units = self.output_units
        doc = {"topology": self.topology, "fs_hz": self.fs,
               "duration_s": float(self.timepts[-1]), "hold": self.hold,
               "method": self.method, "time_s": self.timepts.tolist(),
               "positions_m": {n: self.y[:, j].tolist() for j, n in enumerate(self.outputs)
                               if units[j] == "m"},
               "inputs_n": {n: self.u[:, i].tolist() for i, n in enumerate(self.inputs)}}
        other = {n: {"unit": units[j], "values": self.y[:, j].tolist()}
                 for j, n in enumerate(self.outputs) if units[j] != "m"}
        if other:  # forces, velocities, accelerations: each with its unit
            doc["outputs"] = other
        return doc

    def to_xarray(self):
        """An ``xarray.Dataset``: ``y`` [m] over dims ``time`` x ``output`` and ``u`` [N] over
        ``time`` x ``input``; coordinate ``time`` [s]."""
        xr = xarray()
        return xr.Dataset(
            {"y": (("time", "output"), self.y,
                   {"units": "m" if set(self.output_units) == {"m"} else
                    "see the unit coordinate"}),
             "u": (("time", "input"), self.u, {"units": "N"})},
            coords={"time": ("time", self.timepts, {"units": "s"}),
                    "output": ("output", strings(self.outputs)),
                    "unit": ("output", strings(self.output_units)),
                    "input": ("input", strings(self.inputs))},
            attrs={"topology": self.topology, "fs_hz": self.fs, "hold": self.hold,
                   "method": self.method})

    def to_pandas(self):
        """A ``pandas.DataFrame`` of the positions [m], index ``time_s``, one column each."""
        pd = pandas()
        return pd.DataFrame(self.y, index=pd.Index(self.timepts, name="time_s"),
                            columns=list(self.outputs))

    def plot(self, ax=None, **kw):
        """Time traces per position with the topology's labels
        (:func:`activemount.plotting.time.time_plot`).

        Parameters
        ----------
        ax : Axes or array of Axes, optional
            Where to draw (default: a new figure).
        **kw
            Options of :func:`~activemount.plotting.time.time_plot`.

        Returns
        -------
        PlotResult
        """
        kw.setdefault("labels", output_labels(self.topology))
        return time_plot(self, ax=ax, **kw)


def simulate(model, inputs: dict, duration: float, fs: float = 15000.0, hold: str = "quadratic",
             method: str = "auto", disc: Discretization | None = None) -> SimulationResult:
    """Simulate from rest.

    Parameters
    ----------
    model : Model
    inputs : dict
        Input name (an excitation or actuator of the topology) -> callable f(t) [N] (see
        :mod:`activemount.timedomain.signals`) or an array of samples at the step times (``hold="zoh"``
        only).
    duration : float
        [s]; the last sample is at ``floor(duration fs) / fs``.
    fs : float
        Sampling frequency [Hz] (default 15 kHz as in the paper).
    hold : {"quadratic", "zoh"}
    method : {"auto", "blocks", "modal", "dense"}
        ``blocks``: real modal 2x2 blocks with the state in registers (fastest); ``modal``:
        complex modal coordinates; ``dense``: x_{k+1} = Phi x_k + ... .  ``auto`` takes
        ``blocks`` when the eigenvectors of Phi are well conditioned, else ``dense``.
    """
    k = model.kernels
    fs = validation.positive(fs, "fs", "Hz")
    duration = validation.positive(duration, "duration", "s")
    for name, sig in inputs.items():
        if name not in k.INPUT_NAMES:
            raise ActivemountError(f"inputs: unknown input {name!r}"
                                   f"{validation.suggest(name, k.INPUT_NAMES)}; inputs: "
                                   f"{', '.join(k.INPUT_NAMES)}")
        top = getattr(sig, "max_freq_hz", None)
        validation.sampling_rate(fs, top)
        if top is not None and not _is_sampled(sig):
            # the discretisation is exact for the held input; the hold itself changes a tone's
            # amplitude by 1 - sinc(f/fs) (ZOH) or about (omega dt)^4 / 1000 (quadratic hold,
            # measured: 8e-7 at 400 Hz and 15 kHz)
            wdt = 2 * np.pi * top / fs
            err = 1 - np.sinc(top / fs) if hold == "zoh" else wdt**4 / 1000
            if err > 1e-4:
                warnings.warn(f"fs: at {fs:g} Hz the input hold changes the {top:g} Hz "
                              f"excitation by about {err:.1e} (relative); raise `fs` for "
                              f"continuous-time accuracy", RuntimeWarning, stacklevel=2)
    modal_result = model.modal
    if modal_result.zero_stiffness:
        fix = modal_result.remedies
        warnings.warn(
            f"{model.topology}: zero-stiffness mode; the time response drifts"
            + (f" (a non-zero {' or '.join(fix)} removes the mode)" if fix else ""),
            RuntimeWarning, stacklevel=2)
    nt = check_steps(duration, fs)
    disc = disc or discretize(state_space(model, "linear"), fs, hold)
    if abs(disc.fs - fs) > 1e-9 * fs or disc.hold != hold:
        raise ActivemountError("disc: the discretisation does not match `fs` and `hold`; "
                               "discretize at the same ones")
    rows = disc.stride * (nt - 1) + disc.G.shape[0]
    timepts, u = _sample_inputs(k.INPUT_NAMES, inputs, fs, disc.stride, nt, rows)
    y = np.empty((nt, k.NOUTPUT))
    c = model.coefficients
    validation.choice(method, "method", ("auto", "blocks", "modal", "dense"))
    if method == "auto":
        method = "blocks" if disc.blocks is not None else "dense"
    if method in ("blocks", "modal") and getattr(disc, method) is None:
        raise ActivemountError(f"method: {method} stepping is ill-conditioned here; use dense")
    if method == "blocks":
        Ab, Gb, Vb, Winv = disc.blocks
        s_end = np.empty(2 * k.NDOF)
        kern = k.simulate_blocks_zoh if hold == "zoh" else k.simulate_blocks_quadratic
        kern(Ab, Gb, Vb, c, u, np.zeros(2 * k.NDOF), y, s_end)
        state = np.linalg.solve(Winv, s_end)  # back to x = [q, q_dot]
    elif method == "modal":
        lam, Gm, Vq, _ = disc.modal
        z_end = np.empty(lam.size, np.complex128)
        k.simulate_modal(lam, Gm, Vq, disc.stride, c, u, np.zeros(lam.size, np.complex128), y,
                         z_end)
        state = z_end
    else:
        x_end = np.empty(2 * k.NDOF)
        k.simulate_dense(disc.Phi, disc.G, disc.stride, c, u, np.zeros(2 * k.NDOF), y, x_end)
        state = x_end
    if model.rate_maps.rows:
        rate_outputs(model, disc, u, y)
    if not (np.isfinite(y.sum()) or np.all(np.isfinite(y))):  # the sum: one cheap pass
        raise ActivemountError("simulation diverged (non-finite response); check the model's "
                               "modes with `Model.modes()`")
    return SimulationResult(model.topology, timepts, k.OUTPUT_NAMES, k.INPUT_NAMES, y,
                            u[::disc.stride][:nt], fs, hold, method, state, model.output_units)


def rate_outputs(model, disc, u: np.ndarray, y: np.ndarray, every: bool = False) -> None:
    """Overwrite the velocity, acceleration and force outputs in ``y`` from the state.

    The stepping kernels evaluate the displacement map L q at every sample; an output with a
    velocity, acceleration or input part (:func:`activemount.model.outputs.state_maps`) is
    ``Cq q + Cv q_dot + D u`` at the sample: the state x = [q, q_dot] of every step from one
    dense run of the same discretisation, the input at the sample (the held row).  Exact at
    the samples, no differencing; the displacement outputs are left as they were unless
    ``every``.

    Parameters
    ----------
    model : Model
        The model simulated.
    disc : Discretization
        Its discretisation (dense ``Phi``, ``G``, ``stride``).
    u : ndarray (rows, NINPUT)
        The input rows the run stepped with (a controller's forces included).
    y : ndarray (NT, NOUTPUT)
        The run's outputs, updated in place on the rate outputs' columns.
    every : bool
        Recompute every output (L q + q^T Q q for the displacements), for a run whose kernel
        evaluated modified output maps (:func:`sensor_maps`).
    """
    n, nt = model.kernels.NDOF, y.shape[0]
    rows, Cq, Cv, D = state_maps(model)
    rows = list(rows)
    X = np.empty((nt, 2 * n))
    dense_states(np.ascontiguousarray(disc.Phi), np.ascontiguousarray(disc.G), disc.stride,
                 np.ascontiguousarray(u), np.zeros(2 * n), X)
    held = u[::disc.stride][:nt]
    if every:
        q = X[:, :n]
        y[:, :] = q @ model.L.T + np.einsum("ti,oij,tj->to", q, model.Q, q)
    if rows:
        y[:, rows] = X[:, :n] @ Cq[rows].T + X[:, n:] @ Cv[rows].T + held @ D[rows].T


def sensor_maps(model, disc, errs, feedthrough: bool = False) -> tuple | None:
    """Output maps for a fused adaptive kernel whose error sensors include a force, velocity
    or acceleration output, or None when all are displacements.

    The kernel reads its errors as ``L' q'`` with ``q' = Vb' s`` (s the modal state); with
    ``Vb'`` row i the sensor's full state map ``(Cq W[:n] + Cv W[n:])`` and ``L'`` picking
    row i for that sensor (at an entry the generated map reads), every error's state part is
    exact.  A sensor's feedthrough from the inputs (``D = Du + La M^-1 B``: an element's force
    including its own actuator, a body's acceleration under an input) is the kernel's
    ``feed`` argument, added to the error from the input held up to the sample
    (:func:`activemount._kernels.timestep.adaptive_blocks`).  The other outputs of such a run
    are recomputed from the state afterwards (:func:`rate_outputs` with ``every``).

    Parameters
    ----------
    model : Model
        The plant.
    disc : Discretization
        Its zero-order-hold discretisation (``blocks``).
    errs : sequence of int
        The error sensors' output indices.
    feedthrough : bool
        Accept sensors with a feedthrough (the caller's secondary path knows where the
        kernel reads it: :func:`activemount.adaptive.secondary.secondary_path`); else they
        are refused.

    Returns
    -------
    tuple of (ndarray, ndarray, ndarray) or None
        The coefficient vector, ``Vb'`` and ``feed`` (NE, NINPUT) to pass to the kernel.

    Raises
    ------
    ActivemountError
        A sensor with feedthrough (without ``feedthrough``), or more sensors than DOFs.
    """
    rows, Cq, Cv, D = state_maps(model)
    if not set(rows) & set(int(e) for e in errs):
        return None
    k = model.kernels
    n = k.NDOF
    W = np.linalg.inv(disc.blocks[3])
    L = model.L
    Lp, Vp, used = np.zeros((k.NOUTPUT, n)), np.zeros((n, 2 * n)), set()
    for e in (int(e) for e in errs):
        name = k.OUTPUT_NAMES[e]
        if np.any(D[e] != 0) and not feedthrough:
            raise ActivemountError(f"error_sensor: {name} includes a feedthrough from the "
                                   f"inputs (the force of an input declared on its element, "
                                   f"or an acceleration), which this loop cannot read; use "
                                   f"the force of a passive element or a displacement")
        free = [i for i in np.flatnonzero(L[e]) if i not in used]
        if not np.any(L[e]):
            raise ActivemountError(f"error_sensor: {name} has no displacement part, where the "
                                   f"compiled loop reads its sensors; use a force, deflection "
                                   f"or displacement output")
        if not free:
            raise ActivemountError(f"error_sensor: too many error sensors for {name}'s "
                                   f"output map; give fewer sensors")
        used.add(free[0])
        Lp[e, free[0]] = 1.0
        Vp[free[0]] = Cq[e] @ W[:n] + Cv[e] @ W[n:]
    c = model.coefficients
    c[k.OFF_L:k.OFF_L + k.NOUTPUT * n] = Lp.ravel()
    c[k.OFF_Q:k.OFF_Q + k.NOUTPUT * n * n] = 0.0
    feed = np.ascontiguousarray(D[np.asarray(errs, np.int64)])
    return c, np.ascontiguousarray(Vp), feed


def no_feedthrough(model, n_sensors: int) -> np.ndarray:
    """The fused adaptive kernel's ``feed`` argument for sensors without feedthrough: zeros
    (NE, NINPUT).

    Parameters
    ----------
    model : Model
    n_sensors : int

    Returns
    -------
    ndarray
    """
    return np.zeros((n_sensors, model.kernels.NINPUT))


def _sample_inputs(names, inputs: dict, fs: float, stride: int, nt: int, rows: int):
    """The sample times (nt,) [s] and the input rows u (rows, NINPUT) [N] at ``stride fs``.

    Sines are sampled with the sample times in one compiled pass
    (:func:`activemount._kernels.sampling.sample_sines`, the same operations as
    :class:`~activemount.timedomain.signals.Sine`); any other callable on the row times, arrays as given
    (zero-order hold only).
    """
    u = np.zeros((rows, len(names)))
    sines = [(names.index(n), s) for n, s in inputs.items() if type(s) is Sine]
    timepts = np.empty(nt)
    sample_sines(float(fs * stride), np.array([s.amplitude for _, s in sines], float),
                 np.array([2 * np.pi * s.freq_hz for _, s in sines], float),
                 np.array([s.phase for _, s in sines], float),
                 np.array([c for c, _ in sines], np.int64), u, float(fs), timepts)
    t_rows = None
    for name, sig in inputs.items():
        col = names.index(name)
        if type(sig) is Sine:
            continue
        if callable(sig):
            if t_rows is None:
                t_rows = np.arange(rows) / (fs * stride)
            u[:, col] = sig(t_rows)
        else:
            arr = np.asarray(sig, dtype=float)
            if stride != 1 or arr.shape != (nt,):
                raise ActivemountError(f"inputs: the sampled array of {name} needs `hold` "
                                       f"'zoh' and {nt} samples")
            u[:, col] = arr
    return timepts, u


def _is_sampled(sig) -> bool:
    return isinstance(sig, Sampled)
