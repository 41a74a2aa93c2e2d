"""Mount-system design optimisation with exact gradients from the derivation.

Vary any parameters (rates, damping, positions, inclination angles, masses) within bounds
to meet objectives and constraints on decoupling (modal kinetic-energy fractions), mode
placement and receptance RMS; gradients are exact (:mod:`.sensitivity`: eigenvalue and
eigenvector derivatives from dK/dp, dM/dp; receptance derivatives from the FRF Jacobian).

Modules: :mod:`.variables` (varied parameters, bounds, log space), :mod:`.sensitivity`
(exact derivatives), :mod:`.terms` (objectives and constraints, a registry name -> class; :mod:`.static_terms`
the static deflections and forces),
:mod:`.optimize` (:class:`DesignSettings`, :func:`optimize`: scipy with multi-starts, or a
pymoo NSGA-II Pareto front), :mod:`.results` (:class:`DesignResult`); the figure is
:func:`activemount.plotting.design.design_plot`.
"""

from .optimize import DESIGN_EXTRA, METHODS, DesignExtraMissing, DesignSettings, optimize
from .results import DesignResult, GoalReport
from .sensitivity import DesignPoint, ModalSensitivity, design_point, modal_sensitivity
from .static_terms import StaticValue
from .terms import TERMS, Goal, Term, parse_goal
from .variables import Variable, design_variables, expand_vary

__all__ = ["DESIGN_EXTRA", "METHODS", "TERMS", "DesignExtraMissing", "DesignPoint",
           "DesignResult", "DesignSettings", "Goal", "GoalReport", "ModalSensitivity",
           "StaticValue", "Term", "Variable", "design_point", "design_variables",
           "expand_vary", "modal_sensitivity", "optimize", "parse_goal"]
