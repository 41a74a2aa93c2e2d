"""Time-domain simulation: excitation signals, exact discretisation, scenarios, run settings.

Modules: :mod:`.settings` (:class:`RunSettings`, shared by every time-domain run),
:mod:`.signals` (sine, AM, FM, noise, files; :func:`build_signal`), :mod:`.simulate`
(:func:`discretize`, :func:`simulate`), :mod:`.scenarios` (:func:`run_scenario`: an
excitation with and without a zeroing force).
"""

from .scenarios import ScenarioResult, run_scenario
from .settings import RunSettings
from .signals import SIGNALS, Signal, build_signal
from .simulate import Discretization, SimulationResult, discretize

# (the function simulate() is not re-exported: it would hide its module of the same name)
__all__ = ["SIGNALS", "Discretization", "RunSettings", "ScenarioResult", "Signal",
           "SimulationResult", "build_signal", "discretize", "run_scenario"]
