"""Engine orders: rpm profiles, the order excitation, order-tracking control and analysis.

Modules: :mod:`.profiles` (:class:`RpmProfile`, :class:`OrderExcitation`,
:class:`OrderTrack`, :func:`order_label`), :mod:`.steady` (secondary paths at the order
frequencies and their tables, the least-squares optimum per rpm), :mod:`.kernel` (the fused
Numba kernel, its numpy reference, the plant), :mod:`.control` (the order controllers: the
registry :data:`ALGORITHMS` of classes), :mod:`.analysis` (tracked DFT, Campbell data),
:mod:`.results` (:class:`RunupResult`), :mod:`.runup` (:func:`run_runup`).
"""

from .analysis import campbell, default_window_revs, tracked_dft
from .control import (
    ALGORITHMS,
    BroadbandFxLMS,
    NoControl,
    OptimalControl,
    OrderController,
    OrderFxLMS,
    controller_class,
)
from .profiles import OrderExcitation, OrderTrack, RpmProfile, order_label
from .results import RunupResult, write_netcdf
from .runup import run_runup
from .steady import OrderOptimum, order_optimum

__all__ = ["ALGORITHMS", "BroadbandFxLMS", "NoControl", "OptimalControl", "OrderController",
           "OrderExcitation", "OrderFxLMS", "OrderOptimum", "OrderTrack", "RpmProfile",
           "RunupResult", "campbell", "controller_class", "default_window_revs", "order_label",
           "order_optimum", "run_runup", "tracked_dft", "write_netcdf"]
