"""Sheet-state estimation from the line sensors: look-up table, estimator, calibration, slip."""

from mts_core.estimation.estimator import Estimate, Estimator, EstimatorConfig
from mts_core.estimation.lut import LineTable, LutError, load_lut, load_profile_csv, save_lut

__all__ = [
    "Estimate",
    "Estimator",
    "EstimatorConfig",
    "LineTable",
    "LutError",
    "load_lut",
    "load_profile_csv",
    "save_lut",
]
