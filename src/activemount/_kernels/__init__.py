"""General numeric kernels, compiled per topology against its generated pieces.

``generated/<topology>.py`` (rendered by ``make derive``) holds only what depends on the
topology: sizes and names, the coefficient kernel (M, C, K, B, outputs, T, Pi), the closed
forms, the output maps and the unrolled stepping bodies.  The loops and solvers here are
written once (:mod:`.frequency`, :mod:`.timestep`) and bound to a topology by
:class:`KernelSet`; :mod:`.filters` needs no plant; :mod:`.stepping` holds the dense
state step the time kernels and the online FxLMS loop inline.
"""

from __future__ import annotations

import functools
import sys
from pathlib import Path

import numpy as np

from . import frequency, interface, timestep
from .binding import bind, interpreted, kernels_of, source_token

#: exported name -> (general kernel, {slot: generated function}) bound more than once
VARIANTS = {
    "simulate_blocks_zoh": ("simulate_blocks", {"blocks_taps": "blocks_taps_zoh",
                                                "blocks_step": "blocks_step_zoh"}),
    "simulate_blocks_quadratic": ("simulate_blocks", {"blocks_taps": "blocks_taps_quadratic",
                                                      "blocks_step": "blocks_step_quadratic"}),
    "adaptive_blocks_zoh": ("adaptive_blocks", {"blocks_taps": "blocks_taps_zoh",
                                                "blocks_step": "blocks_step_zoh"}),
}
#: general kernels used only through a variant
_VARIANT_ONLY = ("simulate_blocks", "adaptive_blocks")
#: kernels bound in a closed-form and a numeric variant, exported under the plain name
_SOLVES = ("compliance", "dof_response")
_CLOSED = "_closed_form"
#: calls of :meth:`KernelSet.dof_phasors` per process answered by the closed form run as plain
#: Python (15-30 us each for 5-6 DOFs, measured) before the compiled kernel takes over (compiling it
#: costs seconds, loading it from the cache milliseconds)
INTERPRETED_CALLS = 1000
#: blocks of WBLOCK frequencies per process that :meth:`KernelSet.response_grid` runs through its
#: Python loop around the compiled block solver (10-30 us a block, measured) before it compiles
#: ``frequency_response`` (1.5-2 s; loading it from the cache takes 25 ms): 16384 frequencies
PY_BLOCKS = 1024
#: CPython's float-complex arithmetic is Numba's (the real operand made complex: x (a + bi) =
#: (x a - 0 b) + (x b + 0 a) i, as tests/_kernels/ checks bit for bit); from 3.14 CPython
#: computes x a + x b i, so kernels are not run as Python there
PLAIN_IS_NUMBA = sys.version_info < (3, 14)
_SOURCES = tuple(sorted(Path(__file__).parent.glob("*.py")))


def _cython_blas_present() -> bool:
    """Whether SciPy's ``linalg/cython_blas`` extension is installed (without importing it)."""
    from importlib.machinery import EXTENSION_SUFFIXES
    from importlib.util import find_spec

    spec = find_spec("scipy")
    if spec is None or not spec.submodule_search_locations:
        return False
    return any((Path(d) / "linalg" / f"cython_blas{suffix}").is_file()
               for d in spec.submodule_search_locations for suffix in EXTENSION_SUFFIXES)


def _import_arraymath_lightly() -> None:
    """Import ``numba.np.arraymath`` with its BLAS check answered from the file system.

    Numba's first compile or cache load imports ``numba.np.arraymath``, whose import-time
    check that a BLAS exists imports ``scipy.linalg.cython_blas``, so all of
    ``scipy.linalg`` (0.2-0.4 s of a 0.8 s warm ``activemount response``: its array-API layer
    imports ``numpy.f2py``, ``numpy.testing``, ``numpy.fft``, ...).  The check only answers
    "is it installed"; here that is the extension file's presence plus Numba's own LP64 /
    ILP64 check.  The BLAS and LAPACK functions themselves are still imported by Numba,
    through ``scipy.linalg``, when a kernel that calls one is compiled or loaded (the modal
    and state-space kernels).  Any surprise in Numba's internals: the plain import.
    """
    if "numba.np.arraymath" in sys.modules:
        return
    try:
        import numba.np.linalg as nl

        heavy, width = nl.ensure_blas, nl._check_lapack_int_width
    except (ImportError, AttributeError):
        return

    def light():
        if not _cython_blas_present():
            return heavy()
        return width()

    nl.ensure_blas = light
    try:
        import numba.np.arraymath  # noqa: F401  (binds and calls the light check)
    finally:
        nl.ensure_blas = heavy


class KernelSet:
    """One topology's kernels: its generated constants and functions plus the general kernels.

    Attributes are those of the generated module (``NDOF``, ``OFF_K``, ``PARAM_NAMES``,
    ``coefficients``, ...) and the compiled general kernels (``frequency_response``,
    ``frequency_response_batch``, ``response_batch``, ``cases_batch``,
    ``natural_frequencies_batch``, ``dynamic_stiffness``, ``compliance``, ``dof_response``
    (the closed form when ``HAS_CLOSED_FORM``, else numeric elimination; both variants are
    also there as ``compliance_numeric``, ``compliance_closed_form``, ...),
    ``state_space``, ``simulate_dense``, ``simulate_modal``, ``simulate_blocks_zoh``,
    ``simulate_blocks_quadratic``, ``adaptive_blocks_zoh``, ...), all taking the flat
    parameter vector p in ``PARAM_NAMES`` order (SI).  Kernels compile on first call and are
    cached on disk by Numba.

    Parameters
    ----------
    module : module or namespace
        A generated topology module, or any object with the names of :mod:`.interface`.
    tag : str, optional
        Cache identity; by default the module name and a token over its source and the
        runtime kernel sources.
    cache : bool
        Numba's on-disk cache.
    """

    def __init__(self, module, *, tag: str | None = None, cache: bool = True):
        name = getattr(module, "__name__", type(module).__name__)
        closed = getattr(module, "HAS_CLOSED_FORM", False)
        functions = tuple(n for n in interface.FUNCTIONS
                          if closed or n not in interface.CLOSED_FORM_FUNCTIONS)
        missing = [n for n in interface.CONSTANTS + functions if not hasattr(module, n)]
        if missing:
            raise RuntimeError(f"{name}: generated kernels lack {', '.join(missing)}; "
                               f"regenerate them with `make derive`")
        _import_arraymath_lightly()
        if tag is None:
            token = source_token(module.__file__, *_SOURCES)[:16]
            tag = f"{name.rpartition('.')[2]}_{token}"
        self.module = module
        self.tag = tag
        namespace = {n: getattr(module, n) for n in interface.CONSTANTS + functions}
        namespace.update({n: getattr(module, n, v)
                          for n, v in interface.OPTIONAL_CONSTANTS.items()})
        namespace.update({n: getattr(module, n) for n in interface.OPTIONAL_FUNCTIONS
                          if hasattr(module, n)})
        for n, v in getattr(module, "__dict__", {}).items():  # further topology constants
            if n.isupper() and not n.startswith("_"):
                namespace.setdefault(n, v)
        for n, v in namespace.items():
            setattr(self, n, v)
        self.PIVOT_GROWTH2 = frequency.PIVOT_GROWTH2
        general = kernels_of(frequency, timestep)
        bound = bind(general, namespace, tag, variants=VARIANTS, cache=cache)
        for n, fn in bound.items():
            if n not in _VARIANT_ONLY and (closed or not n.endswith(_CLOSED)):
                setattr(self, n, fn)
        # the closed form where the topology has one, else numeric elimination
        for n in _SOLVES:
            setattr(self, n, bound[n + (_CLOSED if closed else "_numeric")])
        self._closed = closed
        self._py_calls = 0
        self._py = {}
        self._py_coefficients = 0
        self._py_blocks = 0

    def _plain(self, name: str):
        """Kernel or generated function ``name`` as plain Python (:func:`.binding.interpreted`),
        built once."""
        if name not in self._py:
            self._py[name] = interpreted(getattr(self, name))
        return self._py[name]

    def _ran_plain(self, name: str, *args) -> bool:
        """Run generated function ``name`` on ``args`` as plain Python unless its kernel is
        compiled already; False (nothing to trust in the outputs) when it is compiled or
        CPython refuses what the kernel computes (a division by zero)."""
        if getattr(self, name).signatures:
            return False
        try:
            self._plain(name)(*args)
        except (ArithmeticError, ValueError):
            return False
        return True

    def coefficient_vector(self, p) -> np.ndarray:
        """``coefficients(p, c)``'s c (NCOEF,) for one parameter vector p.  The first
        :data:`INTERPRETED_CALLS` calls of a process, unless the kernel is compiled already,
        run the generated code as plain Python (the same bits, tests/_kernels/; 10-150 us
        a call); the rest, and whatever CPython refuses (a division by zero), the compiled
        kernel."""
        c = np.empty(self.NCOEF)
        p = np.asarray(p, dtype=float)
        if self._py_coefficients < INTERPRETED_CALLS:
            self._py_coefficients += 1
            if self._ran_plain("coefficients", p.tolist(), c):
                return c
        self.coefficients(p, c)
        return c

    def jacobian_matrix(self, p) -> np.ndarray:
        """``coefficient_jacobian(p, dc)``'s dc (NPARAM, NCOEF) for one parameter vector p:
        as plain Python unless the kernel is compiled already (a one-off use, such as the
        planar sketch's attribution of stiffness to elements, does not wait 8-30 s for the
        largest generated function to compile); the compiled kernel where CPython refuses
        and for every call once it is compiled (``fit``).  Either writes every entry."""
        dc = np.empty((self.NPARAM, self.NCOEF))
        p = np.asarray(p, dtype=float)
        if not self._ran_plain("coefficient_jacobian", p, dc):
            self.coefficient_jacobian(p, dc)
        return dc

    def response_grid(self, omega, p, c, u, y1, y0, y2) -> int:
        """``frequency_response(omega, p, u, y1, y0, y2)`` given also c = ``coefficients(p)``:
        the same bits.  For the first :data:`PY_BLOCKS` blocks of frequencies of a process
        (unless ``frequency_response`` is compiled already) only its block solver
        ``solve_sym_block`` is compiled: the loop over blocks, the force vector and the
        partial-pivoting re-solves run as plain Python (:func:`.binding.interpreted` of
        ``force_vector``, ``solve_lu``, ``output_phasors``; CPython's complex arithmetic is
        Numba's), so a first answer does not wait for ``frequency_response`` to compile.
        Frequency-dependent axes (``NFDEP``) always take the compiled kernel.  Returns the
        number of frequencies re-solved with pivoting."""
        blocks = -(-omega.shape[0] // self.WBLOCK)
        if (PLAIN_IS_NUMBA and self._py_blocks + blocks <= PY_BLOCKS and not self.NFDEP
                and not self.frequency_response.signatures):
            self._py_blocks += blocks
            try:
                return self._response_blocks(omega, c, u, y1, y0, y2)
            except (ArithmeticError, ValueError):
                pass
        return self.frequency_response(omega, p, u, y1, y0, y2)

    def _response_blocks(self, omega, c, u, y1, y0, y2) -> int:
        """:func:`.frequency.frequency_sweep_set` (mode 0) with solve_sym_block compiled and
        the rest as Python (:meth:`response_grid`)."""
        nd, no, nl = self.NDOF, self.NOUTPUT, self.WBLOCK
        h, st = self.BLOCK_HEAD, self.BLOCK_STRIDE
        c = np.ascontiguousarray(c, dtype=float)  # the kernel's own signature
        cl = c.tolist()
        b0 = [0j] * nd
        self._plain("force_vector")(cl, np.asarray(u, complex).tolist(), b0)
        b0a = np.array(b0, dtype=np.complex128)
        nw = omega.shape[0]
        nb = -(-nw // nl)
        blk = np.zeros(self.NBLOCK)  # rows the lanes skip stay 0, as in the kernel
        rows = blk.reshape(h + st * no, nl)
        out = np.empty((nb, st * no, nl))
        lanes = np.arange(nl)
        nfb = 0
        for j in range(nb):
            w0 = j * nl
            m = min(nl, nw - w0)
            rows[0] = omega[w0 + np.minimum(lanes, m - 1)]
            self.solve_sym_block(c, b0a, blk)
            for t in np.flatnonzero(~(rows[1, :m] <= self.PIVOT_GROWTH2)):
                nfb += 1
                x = [0j] * nd
                self._plain("solve_lu")(float(omega[w0 + t]), cl, b0, {}, [0j] * nd, x)
                z1, z0, z2 = [0j] * no, [0.0] * no, [0j] * no
                self._plain("output_phasors")(cl, x, z1, z0, z2)
                rows[h::st, t] = [z.real for z in z1]
                rows[h + 1::st, t] = [z.imag for z in z1]
                rows[h + 2::st, t] = z0
                rows[h + 3::st, t] = [z.real for z in z2]
                rows[h + 4::st, t] = [z.imag for z in z2]
            out[j] = rows[h:]
        flat = out.transpose(0, 2, 1).reshape(nb * nl, st * no)[:nw]  # column st o + r
        y1.real[:], y1.imag[:], y0[:] = flat[:, 0::st], flat[:, 1::st], flat[:, 2::st]
        y2.real[:], y2.imag[:] = flat[:, 3::st], flat[:, 4::st]
        return nfb

    def dof_phasors(self, omega: float, p, c, u) -> np.ndarray:
        """``dof_response``'s DOF phasors x = kappa(omega)^-1 B u (NDOF,) complex for the
        parameter vector p, its coefficients c (``coefficients(p)``) and inputs u.

        The first :data:`INTERPRETED_CALLS` calls of a process, unless the kernel is compiled
        already, run the generated closed form as plain Python (:func:`.binding.interpreted`:
        the same bits, no compilation, so a one-frequency command such as ``cases`` never
        compiles it); the rest, and whatever CPython refuses (a division by zero, an
        overflow), the compiled ``dof_response``.
        """
        out = np.empty(self.NDOF, dtype=np.complex128)
        if (self._closed and PLAIN_IS_NUMBA and self._py_calls < INTERPRETED_CALLS
                and not self.dof_response.signatures):
            self._py_calls += 1
            x = [0j] * self.NDOF
            try:
                self._plain("closed_form_solve")(float(omega), np.asarray(c, float).tolist(),
                                                 np.asarray(u, complex).tolist(), {}, x)
            except (ArithmeticError, ValueError):
                pass
            else:
                out[:] = x
                return out
        self.dof_response(omega, p, u, out)
        return out

    def __repr__(self) -> str:
        return f"<KernelSet {self.TOPOLOGY!r} ({self.tag})>"


def kernel_set(module) -> KernelSet:
    """The :class:`KernelSet` of a generated topology module, one per process and module
    (:func:`activemount.topologies.kernels` finds the module of a name or a file)."""
    return _kernel_set(module.__name__)


@functools.cache
def _kernel_set(name: str) -> KernelSet:
    return KernelSet(sys.modules[name])


__all__ = ["KernelSet", "kernel_set"]
