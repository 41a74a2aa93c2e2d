"""What a generated topology module (``activemount.generated.<topology>``) provides.

The general numerics of :mod:`.frequency` and :mod:`.timestep` are written once against the
names below and compiled per topology with the topology's values in their place (see
:mod:`.binding`).  Here they are placeholders, so that the runtime modules lint and read as
ordinary Python; calling an unbound kernel raises.

Sizes and layout are compile-time constants of every bound kernel: loops over ``NDOF`` have
fixed trip counts.  The generated functions are straight-line code from the derivation.
"""

from __future__ import annotations

# --- constants: metadata, sizes and the layout of the coefficient vector c --------------------
#: names a generated module must define (values differ per topology)
CONSTANTS = ("TOPOLOGY", "DESCRIPTION", "DERIVATION_HASH", "PARAM_NAMES",
             "PARAM_KINDS", "PARAM_DEFAULTS", "DOF_NAMES", "INPUT_NAMES", "INPUT_KINDS",
             "OUTPUT_NAMES", "OUTPUT_IS_QUADRATIC", "MOUNT_NAMES", "FORCE_COLUMNS", "NPARAM",
             "NDOF", "NINPUT", "NOUTPUT", "NCOLUMN", "NSTATE", "OFF_M", "OFF_C", "OFF_K",
             "OFF_B", "OFF_L", "OFF_Q", "OFF_T", "OFF_PI", "NCOEF", "HAS_CLOSED_FORM",
             "DOF_BODY", "DOF_AXIS", "WBLOCK", "BLOCK_HEAD", "BLOCK_STRIDE", "NBLOCK")
#: names every generated module defines, their values when a module lacks them (a module
#: without element models: no frequency-dependent or hydraulic axes)
OPTIONAL_CONSTANTS = {"NFDEP": 0, "FDEP_MODEL": (), "FDEP_AXES": (), "HYDRAULIC_AXES": (),
                      "OFF_F": 0, "OFF_H": 0, "OFF_Y": 0}

NDOF = 0  # degrees of freedom q (CG coordinates)
NINPUT = 0  # inputs u: excitations, then actuators
NOUTPUT = 0  # named outputs y (positions)
NCOLUMN = 0  # CG equations some input loads (FORCE_COLUMNS)
NSTATE = 0  # 2 NDOF: x = [q, q_dot]
NCOEF = 0  # length of c
WBLOCK = 0  # frequencies per block of the sweep (lanes of sweep_solve_lane, output_phasors_lane)
#: the sweep's block array blk (NBLOCK,): blk[r WBLOCK + t] is row r of lane t; rows 0 and 1
#: the frequencies and the growth, then BLOCK_STRIDE rows for every output o from row
#: BLOCK_HEAD + BLOCK_STRIDE o (Re y1, Im y1, y0, Re y2, Im y2)
BLOCK_HEAD = BLOCK_STRIDE = NBLOCK = 0
SENSITIVITY_NNZ = 0  # non-zero entries of dc/dp
FORCE_COLUMNS = ()  # CG equations some input loads (columns of the compliance matrix)
#: whether the module has the closed forms (Laplace expansion, small topologies only); without
#: them the KernelSet binds the numeric-elimination variants of compliance and dof_response
HAS_CLOSED_FORM = True
DOF_BODY = ()  # body of every DOF
DOF_AXIS = ()  # axis (x, y, z, roll, pitch, yaw) of every DOF
# c holds dense row-major blocks: M, C, K (NDOF, NDOF), B (NDOF, NINPUT), L (NOUTPUT, NDOF),
# Q (NOUTPUT, NDOF, NDOF), T and Pi (NDOF, NDOF), starting at these offsets (laid out M, C, K,
# L, Q, T, Pi, B: only OFF_B and NCOEF depend on NINPUT)
OFF_M = OFF_C = OFF_K = OFF_B = OFF_L = OFF_Q = OFF_T = OFF_PI = 0
#: frequency-dependent axes (hysteretic 1, fractional 2): F (NFDEP, 4 + NDOF) holds per axis
#: its model code, k, its second and third parameters and its deflection per DOF g; H (NOUTPUT, NFDEP) the
#: coefficient of each axis's extra force (k*(w) - k) g.x in every output
NFDEP = 0
FDEP_MODEL = ()
FDEP_AXES = ()  # element.axis of every frequency-dependent axis
#: (element.axis, fluid DOFs) of every hydraulic axis; Y (NHYDRAULIC, 5) at OFF_Y holds its
#: A_p, C1, C2, A_t, A_d
HYDRAULIC_AXES = ()
OFF_F = OFF_H = OFF_Y = 0

# --- generated functions -----------------------------------------------------------------------
#: names a generated module must define (the closed forms only when HAS_CLOSED_FORM)
CLOSED_FORM_FUNCTIONS = ("closed_form_det_adj", "closed_form_solve")
FUNCTIONS = ("coefficients", "closed_form_det_adj", "closed_form_solve", "output_phasors",
             "sweep_constants", "sweep_solve_lane", "output_phasors_lane", "output_values",
             "blocks_modes", "blocks_shapes", "blocks_positions",
             "blocks_taps_zoh", "blocks_step_zoh", "blocks_taps_quadratic",
             "blocks_step_quadratic")
#: generated functions a module may define (the KernelSet exposes them when present)
OPTIONAL_FUNCTIONS = ("coefficient_jacobian", "geometry", "element_rates", "output_rates",
                      "element_maps")


class UnboundKernelError(RuntimeError):
    """A runtime kernel was called as plain Python instead of through a KernelSet."""


def _unbound(*_args):
    raise UnboundKernelError("general kernels run bound to a topology: use "
                             "activemount.kernels(topology) or Model(...).kernels")


def coefficients(p, c):
    """Fill c (NCOEF,) with M, C, K, B, L, Q, T, Pi for the parameter vector p (NPARAM,), SI."""
    _unbound()


def geometry(p, g):
    """Fill g (NGEOMETRY,) with point offsets, element axes and load directions (sketches)."""
    _unbound()


def element_rates(p, r):
    """Fill r (18 NELEMENT,) with every element's own stiffness (3, 3) then damping (3, 3)."""
    _unbound()


def coefficient_jacobian(p, dc):
    """Fill dc (NPARAM, NCOEF) with dc/dp, derived symbolically (derivation/sensitivity.py)."""
    _unbound()


def closed_form_det_adj(omega, c, adj):
    """det(kappa(omega)); the adjugate columns FORCE_COLUMNS into adj (NDOF, NCOLUMN) complex."""
    _unbound()


def closed_form_solve(omega, c, u, adj, x):
    """DOF phasors x (NDOF,) for inputs u (NINPUT,) by the closed form (adj: work array)."""
    _unbound()


def output_phasors(c, x, y1, y0, y2):
    """Fundamental y1, mean y0 and 2nd harmonic y2 (NOUTPUT,) of the outputs for phasors x."""
    _unbound()


def sweep_constants(c, b0):
    """The coefficients of c (and parts of b0 = B u) the two lane functions read, one tuple."""
    _unbound()


def sweep_solve_lane(k, w):
    """(g, Re x_0, Im x_0, ..., Re x_n-1, Im x_n-1): kappa(w) x = b0 solved by symmetric
    elimination without pivoting in real arithmetic (k from sweep_constants), straight-line
    code inlined into the loop over a block's frequencies (g: largest |multiplier|^2, nan for
    a non-finite solution)."""
    _unbound()


def output_phasors_lane(k, x, blk, t):
    """Re y1, Im y1, y0, Re y2, Im y2 of output o into blk[(BLOCK_HEAD + BLOCK_STRIDE o + r)
    WBLOCK + t], r = 0..4,
    for the tuple x of sweep_solve_lane (:func:`output_phasors` in real arithmetic, inlined
    likewise; structurally zero rows are not written)."""
    _unbound()


def output_values(c, q, y, k):
    """Instantaneous outputs for displacements q (a tuple of NDOF floats) into row k of y."""
    _unbound()


def blocks_modes(Ab):
    """The 2x2 modal blocks Ab (NDOF, 2, 2) as a tuple (register-resident stepping)."""
    _unbound()


def blocks_shapes(Vb):
    """The mode shapes Vb (NDOF, NSTATE) as a tuple."""
    _unbound()


def blocks_positions(v, s):
    """The displacements q = Vb s (tuple of NDOF floats) from the modal state tuple s."""
    _unbound()


def blocks_taps_zoh(Gb):
    """Input taps Gb (1, NSTATE, NINPUT) of the zero-order hold as a tuple."""
    _unbound()


def blocks_step_zoh(a, g, s, u, k):
    """Modal state tuple at step k + 1 (zero-order hold, input row k)."""
    _unbound()


def blocks_taps_quadratic(Gb):
    """Input taps Gb (3, NSTATE, NINPUT) of the quadratic hold as a tuple."""
    _unbound()


def blocks_step_quadratic(a, g, s, u, k):
    """Modal state tuple at step k + 1 (quadratic hold, input rows 2k, 2k + 1, 2k + 2)."""
    _unbound()


# --- slots filled per variant of a general kernel (see binding.VARIANTS) ------------------------
blocks_taps = _unbound  # blocks_taps_zoh or blocks_taps_quadratic
blocks_step = _unbound  # blocks_step_zoh or blocks_step_quadratic
