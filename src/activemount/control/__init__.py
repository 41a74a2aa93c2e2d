"""Control in the frequency domain: the actuator forces that cancel a response.

- :mod:`.zeroing` — the force of one actuator that zeroes one position (Eq. 24-32):
  :func:`zeroing_force`, over frequency :func:`zeroing_sweep`, and the zeroing cases a
  topology file declares (:func:`declared_cases`).
- :mod:`.least_squares` — several positions and actuators by weighted least squares, with
  force limits and reduced authority (:func:`least_squares_control`).
"""

from .least_squares import LSControlResult, evaluate_objective, least_squares_control
from .zeroing import (
    ControlForce,
    ZeroingCase,
    ZeroingSweep,
    case_of_control,
    declared_cases,
    position_gains,
    zeroing_force,
    zeroing_sweep,
)

__all__ = ["ControlForce", "LSControlResult", "ZeroingCase", "ZeroingSweep", "case_of_control",
           "declared_cases", "evaluate_objective", "least_squares_control", "position_gains",
           "zeroing_force", "zeroing_sweep"]
