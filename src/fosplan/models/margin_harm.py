"""Harm features of the margin model: inputs a waypoint's FOS cannot rise with.

From the Model 3 inputs x = [θ̂_j, A_j, L_l,j, L_a] (rad, rad, N, N) of a waypoint
and edge, the package mass m (kg) and a reference force C (N, the gripper's nominal
total pull-off force) :func:`margin_features` forms F = 12 *harm* features, each >= 0
and non-decreasing in its harmful direction (:data:`MARGIN_FEATURE_NAMES`):

====  ================  ===============================================  ===============
k     name              φ_k                                              harmful when
====  ================  ===============================================  ===============
1     seal_erosion      −log cos(clip(θ̂, 0, 1.45))                      θ̂ grows (>= 0)
2     peel              max(θ̂, 0)                                       θ̂ grows
3     oscillation       max(A, 0)                                        A grows
4     axial_load        log1p(max(L_a, 0) / C)                           L_a grows
5     lateral_load      log1p(|L_l| / C)                                 |L_l| grows
6     seal_axial        φ1 · φ4 (axial pull on an eroded seal)           θ̂ or L_a grows
7     weight            log1p(m g / C), g = 9.80665 m/s^2                 m grows
8     peel_axial        φ2 · φ4                                          θ̂ or L_a grows
9     packing           max(θ^s(0), 0) (0 without the fifth input)       θ^s(0) grows
10    packing_axial     φ9 · φ4                                          θ^s(0) or L_a
11    swing             max(swing overshoot, 0) (0 without the sixth)    the swing grows
12    swing_axial       φ11 · φ4                                         swing or L_a
====  ================  ===============================================  ===============

The products are of two factors that are both >= 0 and non-decreasing, so they are
too. φ7 is constant within an experiment: it stands for the moments of the weight
about the seal that the point-mass loads of Eq. 9 leave out
(:mod:`fosplan.models.loads`); the fit sets its weight to 0 when the data do not want
it.
"""

from __future__ import annotations

import logging
import math
from typing import Final

import numpy as np

from fosplan.core.checks import check_positive
from fosplan.data.recording import N_EDGES
from fosplan.errors import ShapeError, ValidationError
from fosplan.models.critical import N_FEATURES
from fosplan.models.loads import STANDARD_GRAVITY

__all__ = [
    "DEFAULT_REFERENCE_FORCE_N",
    "INPUT_WIDTHS",
    "MARGIN_FEATURE_NAMES",
    "N_INPUTS_WITH_PACKING",
    "N_INPUTS_WITH_SWING",
    "N_MARGIN_FEATURES",
    "THETA_CLIP_RAD",
    "check_experiment",
    "harm_features",
    "margin_features",
]

logger = logging.getLogger(__name__)

#: Nominal total pull-off force of the paper cell's gripper, N (the default C).
DEFAULT_REFERENCE_FORCE_N: Final = 122.1
#: Curvature at which the seal-erosion feature −log cos θ̂ stops growing, rad (it is
#: 2.5 there; at π/2 it would be infinite).
THETA_CLIP_RAD: Final = 1.45
#: Names of the harm features of :func:`margin_features`, in column order.
MARGIN_FEATURE_NAMES: Final[tuple[str, ...]] = (
    "seal_erosion", "peel", "oscillation", "axial_load", "lateral_load", "seal_axial",
    "weight", "peel_axial", "packing", "packing_axial", "swing", "swing_axial",
)
#: Inputs per waypoint and edge: Model 3's four, optionally followed by the edge's
#: observed initial static curvature θ_j^s(0) (rad), which carries the packing.
N_INPUTS_WITH_PACKING: Final = N_FEATURES + 1
#: ... and then the swing beyond the quasi-static angle toward the edge (rad,
#: :func:`fosplan.models.swing_response.swing_overshoot`).
N_INPUTS_WITH_SWING: Final = N_FEATURES + 2
#: The valid numbers of inputs per waypoint and edge (4, 5 or 6).
INPUT_WIDTHS: Final = (N_FEATURES, N_INPUTS_WITH_PACKING, N_INPUTS_WITH_SWING)
#: Number of harm features F.
N_MARGIN_FEATURES: Final = len(MARGIN_FEATURE_NAMES)
_GRAVITY: Final = abs(float(STANDARD_GRAVITY[2]))  # m/s^2


def check_experiment(name: str, x: object) -> np.ndarray:
    """One experiment's inputs as a float array; NaN and ±inf pass (missing rows).

    Parameters
    ----------
    name : str
        Argument name for the error message.
    x : array_like, shape (T, 4, W)
        Inputs per sample and edge, W in :data:`INPUT_WIDTHS`: ``[θ̂, A, L_l, L_a]``
        (rad, rad, N, N), then optionally θ^s(0) (rad) and the swing overshoot (rad).

    Returns
    -------
    ndarray, shape (T, 4, W)
        ``x`` as float64.

    Raises
    ------
    ValidationError
        When ``x`` is not numeric.
    ShapeError
        When ``x`` is not (T, 4, W) with W in :data:`INPUT_WIDTHS`.
    """
    try:
        a = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValidationError(f"{name} is not numeric: {exc}") from None
    if a.ndim != 3 or a.shape[1] != N_EDGES or a.shape[2] not in INPUT_WIDTHS:
        raise ShapeError.expected(name, a.shape, f"(T, {N_EDGES}, {N_FEATURES}) with features "
                                  "[theta (rad), amplitude (rad), lateral (N), axial (N)], "
                                  f"or (T, {N_EDGES}, {N_INPUTS_WITH_PACKING}) with theta0 "
                                  f"(rad), or (T, {N_EDGES}, {N_INPUTS_WITH_SWING}) with "
                                  "theta0 and the swing overshoot (rad)")
    return a


def harm_features(x: np.ndarray, mass_kg: float, reference_force_n: float) -> np.ndarray:
    """Harm features φ of validated inputs (no checks: see :func:`margin_features`).

    Parameters
    ----------
    x : ndarray, shape (..., W)
        Inputs as checked by :func:`check_experiment`, W in :data:`INPUT_WIDTHS`.
    mass_kg : float
        Package mass m, kg (> 0).
    reference_force_n : float
        Reference force C, N (> 0).

    Returns
    -------
    ndarray, shape (..., 12)
        φ in :data:`MARGIN_FEATURE_NAMES` order; NaN where an input is not finite.
    """
    theta, amp, lateral, axial = (x[..., k] for k in range(N_FEATURES))
    seal = -np.log(np.cos(np.clip(theta, 0.0, THETA_CLIP_RAD)))
    axial_n = np.log1p(np.maximum(axial, 0.0) / reference_force_n)
    out = np.empty((*x.shape[:-1], N_MARGIN_FEATURES))
    out[..., 0] = seal
    out[..., 1] = np.maximum(theta, 0.0)
    out[..., 2] = np.maximum(amp, 0.0)
    out[..., 3] = axial_n
    out[..., 4] = np.log1p(np.abs(lateral) / reference_force_n)
    out[..., 5] = seal * axial_n
    out[..., 6] = math.log1p(mass_kg * _GRAVITY / reference_force_n)
    out[..., 7] = np.maximum(theta, 0.0) * axial_n
    # the packing: the edge's observed initial curvature (0 when not given)
    theta0 = (np.maximum(x[..., N_FEATURES], 0.0) if x.shape[-1] > N_FEATURES
              else np.zeros(x.shape[:-1]))
    out[..., 8] = theta0
    out[..., 9] = theta0 * axial_n
    swing = (np.maximum(x[..., N_FEATURES + 1], 0.0) if x.shape[-1] > N_FEATURES + 1
             else np.zeros(x.shape[:-1]))
    out[..., 10] = swing
    out[..., 11] = swing * axial_n
    # clip(-inf) and max(-inf, 0) would turn a missing input into a finite feature.
    out[~np.isfinite(x).all(axis=-1)] = np.nan
    return out


def margin_features(
    features: np.ndarray, mass_kg: float,
    reference_force_n: float = DEFAULT_REFERENCE_FORCE_N,
) -> np.ndarray:
    """Harm features φ of every waypoint and edge of one experiment.

    Parameters
    ----------
    features : ndarray, shape (T, 4, W)
        Model 3 inputs ``[θ̂_j, A_j, L_l,j, L_a]`` per sample and edge, rad, rad, N, N
        (:func:`~fosplan.models.predictor.motion_features`), optionally followed by
        θ^s(0) and the swing overshoot, rad (W in :data:`INPUT_WIDTHS`). Rows holding
        NaN or ±inf give NaN features.
    mass_kg : float
        Package mass m, kg (> 0).
    reference_force_n : float
        Reference force C, N (> 0): the gripper's nominal total pull-off force.

    Returns
    -------
    ndarray, shape (T, 4, 12)
        φ in :data:`MARGIN_FEATURE_NAMES` order (dimensionless, except peel,
        oscillation, packing and swing in rad); each >= 0 and non-decreasing in its
        harmful input.
    """
    x = check_experiment("features", features)
    m = check_positive("mass_kg", mass_kg, unit="kg")
    c = check_positive("reference_force_n", reference_force_n, unit="N")
    return harm_features(x, m, c)
