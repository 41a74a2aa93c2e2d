"""Measured data: rig files read into measurements, model parameters fitted to them, one
mount identified from a chirp test, and measured FxLMS secondary paths.

Modules: :mod:`.files` (checks of untrusted files), :mod:`.measurement` (the Measurement),
:mod:`.records` (time records and the H1 estimate), :mod:`.frf` (FRF CSV, UFF 58, sweep
datasets; :func:`load_measurement`), :mod:`.written` (the FRF files ``activemount frf``
writes, read back), :mod:`.secondary` (measured secondary paths),
:mod:`.jacobian` (model receptances and their exact derivatives), :mod:`.fit` (least-squares
identification), :mod:`.identify` (single-mount identification); their figures are in
:mod:`activemount.plotting.measured`.
"""

from .fit import FitResult, FitSettings, fit, parse_bounds, parse_weights
from .frf import (
    load_measurement,
    parse_mapping,
    read_dataset,
    read_frf_csv,
    read_sweep,
    read_uff,
)
from .identify import IdentifySettings, MountIdentification, half_power, identify_mount
from .jacobian import model_frf
from .measurement import Measurement, band_hz, to_receptance
from .records import h1_estimate, read_time_record, time_record_frf
from .secondary import (
    FIR,
    MeasuredSecondaryPath,
    load_secondary_paths,
    read_fir,
    secondary_path_estimate,
)

__all__ = ["FIR", "FitResult", "FitSettings", "IdentifySettings", "MeasuredSecondaryPath", "Measurement",
           "MountIdentification", "band_hz", "fit", "h1_estimate", "half_power", "identify_mount",
           "load_measurement", "load_secondary_paths", "model_frf", "parse_bounds",
           "parse_mapping", "parse_weights", "read_fir", "read_dataset", "read_frf_csv", "read_sweep",
           "read_time_record", "read_uff", "secondary_path_estimate", "time_record_frf",
           "to_receptance"]
