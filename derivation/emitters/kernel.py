"""``kernel_spec``: every emitter run on one derived model, assembled into its KernelSpec."""

from __future__ import annotations

import dataclasses
import keyword
import re

import sympy as sp

from .. import lanes
from ..closed_form import closed_form
from ..model import SymbolicModel
from ..sensitivity import coefficient_sensitivities
from ..spec import KERNEL_TEMPLATE, ROOT, KernelSpec, docstring_text
from ..topology import TopologyError
from .coefficients import coefficient_functions, jacobian_functions
from .constants import constant_sections, sweep_block_section
from .frequency import closed_form_functions, output_functions, sweep_functions
from .geometry import element_rates_kernel, geometry_kernel
from .layout import Layout, force_columns
from .outputs import output_kernels
from .stepping import block_functions

#: the helpers of the runtime module (``spec.RUNTIME_HELPERS``) generated code may call
HELPER_NAMES = (*lanes.PAIR_HELPERS, "add_square_upper", "add_sym_outer_upper")
#: the functions (and constants) of :mod:`math` generated code may call: what the SymPy
#: printer writes for the expression grammar's functions (``derivation.expr.FUNCTIONS``) and
#: for their derivatives; the module imports those its lines use
MATH_NAMES = ("acos", "asin", "atan", "atan2", "cos", "cosh", "exp", "log", "pi", "sin", "sinh",
              "sqrt", "tan", "tanh")
#: names of generated code a topology's parameters and DOFs may not take
RESERVED = {"p", "c", "u", "x", "adj", "omega", "w2", "det", "inv_det", "out", "np", "njit",
            "prange", "complex", "acc", "y0", "y1", "y2", "params", "s", "w", "i", "j", "k",
            "nan", "math", *HELPER_NAMES, *MATH_NAMES}
RESERVED_PATTERN = re.compile(r"^((kap|mnr|cse)_\d.*|b\d+|OFF_.*|N[A-Z]+)$")


def check_names(model: SymbolicModel) -> None:
    """Refuse a parameter or DOF name that would collide with a name of generated code.

    Parameters
    ----------
    model : SymbolicModel
        The derived model.

    Raises
    ------
    TopologyError
        One line naming the file and the name.
    """
    topo = model.topology
    for name in list(topo.parameters) + list(topo.dofs):
        if (not name.isidentifier() or keyword.iskeyword(name) or name in RESERVED
                or RESERVED_PATTERN.match(name)):
            raise TopologyError(f"{topo.path.name}: name {name!r} is reserved or not an "
                                f"identifier in generated code; rename it")


def kernel_spec(model: SymbolicModel, base: KernelSpec | None = None) -> KernelSpec:
    """The typed template input for one topology, its derivation hash not yet filled in
    (``derivation.render.module_spec`` fills it).

    Parameters
    ----------
    model : SymbolicModel
        The derived model.
    base : KernelSpec, optional
        The spec of the topology's ``base``: every function whose derived code equals the
        base's goes to ``shared`` (imported from the base module) instead of ``functions``.

    Returns
    -------
    KernelSpec
    """
    topo = model.topology
    check_names(model)
    layout = Layout.of(model)
    columns = force_columns(model)
    closed = ()
    if model.closed_form_feasible:  # Laplace expansion grows exponentially with NDOF
        cf = closed_form(model)
        assert cf.columns == columns
        closed = closed_form_functions(model, layout, cf)
    phasors, values = output_functions(model, layout)
    geo_section, geo_fn = geometry_kernel(model)
    out_section, *out_fns = output_kernels(model)
    sens = coefficient_sensitivities(model, [(idx, e) for idx, e, _ in layout.entries])
    functions = (*coefficient_functions(model, layout), *jacobian_functions(model, layout, sens),
                 *closed, phasors, values, *sweep_functions(model, layout, columns),
                 *block_functions(model), geo_fn, element_rates_kernel(model), *out_fns)
    spec = KernelSpec(
        topology=topo.name,
        topology_file=(str(topo.path.relative_to(ROOT)) if topo.path.is_relative_to(ROOT)
                       else topo.path.name),
        template=f"derivation/templates/{KERNEL_TEMPLATE}",
        docstring=docstring_text(f"Topology-dependent Numba kernels of `{topo.name}`: "
                                 f"{topo.description}."),
        sympy_version=sp.__version__, derivation_hash="",
        sections=(*constant_sections(model, layout, columns, len(sens)),
                  sweep_block_section(model), geo_section, out_section),
        functions=functions)
    if base is not None:
        spec = spec.sharing(base)
    return dataclasses.replace(spec, helpers=_helpers_called(spec.functions),
                               math_names=_math_called(spec.functions))


def _helpers_called(functions) -> tuple[str, ...]:
    """The RUNTIME_HELPERS names that the lines of ``functions`` call, sorted."""
    text = "\n".join(ln.expr for fn in functions
                     for ln in fn.inputs + fn.intermediates + fn.outputs)
    return tuple(sorted(h for h in HELPER_NAMES if re.search(rf"\b{h}\(", text)))


def _math_called(functions) -> tuple[str, ...]:
    """The :data:`MATH_NAMES` that the lines (and results) of ``functions`` use, sorted: an
    angle parameter in an element's axes prints as ``cos(theta)``, which the module must
    import from :mod:`math`."""
    text = "\n".join([ln.expr for fn in functions
                      for ln in fn.inputs + fn.intermediates + fn.outputs]
                     + [fn.result for fn in functions])
    return tuple(sorted(m for m in MATH_NAMES if re.search(rf"(?<![\w.]){m}\b", text)))
