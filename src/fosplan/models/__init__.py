"""Models 1-3 of the FOS predictor, fitted from recordings only."""

from fosplan.models.amplitude import (
    AmplitudeModel,
    amplitude_envelope,
    control_feature_names,
    control_features,
    package_features,
)
from fosplan.models.critical import (
    FEATURE_NAMES,
    NearFailure,
    critical_point,
    near_failure,
    waypoint_features,
)
from fosplan.models.fos import FOSModel
from fosplan.models.fos_calibration import (
    CalibrationResult,
    CalibrationStep,
    calibrate_proportional,
    calibration_loss,
    confusion,
    min_fos,
    threshold_sweep,
)
from fosplan.models.loads import Loads, package_loads
from fosplan.models.pseudo_labels import feature_scale, proportional, pseudo_fos
from fosplan.models.static import StaticCurvatureModel, edge_tilt

__all__ = [
    "FEATURE_NAMES",
    "AmplitudeModel",
    "CalibrationResult",
    "CalibrationStep",
    "FOSModel",
    "Loads",
    "NearFailure",
    "StaticCurvatureModel",
    "amplitude_envelope",
    "calibrate_proportional",
    "calibration_loss",
    "confusion",
    "control_feature_names",
    "control_features",
    "critical_point",
    "edge_tilt",
    "feature_scale",
    "min_fos",
    "near_failure",
    "package_features",
    "package_loads",
    "proportional",
    "pseudo_fos",
    "threshold_sweep",
    "waypoint_features",
]
