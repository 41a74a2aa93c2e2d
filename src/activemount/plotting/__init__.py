"""Plotting: every figure of activemount, drawn from the result objects it is given.

Each plot function is ``<thing>_plot(result, ax=None, ...) -> PlotResult``: it draws on the
caller's Axes (or a new figure), returns what it drew, and saves with ``save=PATH`` through
the one atomic :func:`~activemount.plotting.base.savefig`.  Results are duck-typed (this
package imports no result module); the results' ``.plot()`` methods call these functions.
matplotlib is imported on first use.

- :mod:`.base` — :class:`PlotResult`, :class:`Layout`, :func:`savefig`.
- :mod:`.frequency` — Bode plots of FRFs, frequency responses, transmissibility.
- :mod:`.time` — time traces, RMS bars, RMS change bars, error convergence, spectra.
- :mod:`.sweep` — sweep datasets (lines, maps, scatters), zeroing sweeps over frequency.
- :mod:`.orders` — order cuts, Campbell diagrams, force per order.
- :mod:`.sketch` — the topology sketch (planar, or three views).
- :mod:`.modes` — mode shapes.
- :mod:`.measured` — a fit's measured and fitted curves, a mount's dynamic stiffness.
- :mod:`.design` — a design run's kinetic-energy tables, modes and Pareto front.
"""

from .base import Layout, PlotResult, savefig
from .design import design_plot
from .frequency import bode_plot, frequency_response_plot, transmissibility_plot
from .measured import dynamic_stiffness_plot, fit_plot
from .modes import mode_shapes_plot
from .orders import CampbellOptions, campbell_plot, force_orders_plot, order_cuts_plot
from .sketch import topology_sketch_plot
from .sweep import (
    ColorScale,
    control_force_sweep_plot,
    controlled_response_sweep_plot,
    sweep_map_plot,
    sweep_plot,
)
from .time import (
    change_bars_plot,
    error_convergence_plot,
    rms_bars_plot,
    spectra_plot,
    time_plot,
)

__all__ = ["CampbellOptions", "ColorScale", "Layout", "PlotResult", "bode_plot",
           "campbell_plot", "change_bars_plot", "control_force_sweep_plot",
           "controlled_response_sweep_plot", "design_plot", "dynamic_stiffness_plot",
           "error_convergence_plot",
           "fit_plot", "force_orders_plot",
           "frequency_response_plot", "mode_shapes_plot", "order_cuts_plot", "rms_bars_plot",
           "savefig", "spectra_plot", "sweep_map_plot", "sweep_plot", "time_plot",
           "topology_sketch_plot", "transmissibility_plot"]
