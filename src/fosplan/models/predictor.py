"""The FOS predictor: curvature estimate → Model 1 → Model 2 → loads → Model 3 (Fig. 4).

:class:`FOSPredictor` turns a package observation (a pickup point cloud, or θ^s(0)
directly, with the mass estimate and the dimensions) and a joint trajectory into the
FOS of every sample and edge:

1. θ_j^s(0) from the cloud by Eq. 1 (:func:`~fosplan.perception.pickup_curvature`);
2. Model 1: θ_j^s(t) = θ_j^s(0) + κ Δα_j(t), Δα_j the tilt of edge j since the first
   sample (the pickup orientation);
3. Model 2: the envelope A_j(t) from X_j = [m, θ_j(0), l_j] and the TCP motion U(t)
   (limited to [0, the largest training envelope]: the polynomial library
   extrapolates without bound on motions unlike the training ones), and the dynamic
   curvature θ̂_j = θ_j^s + A_j;
4. loads (Eq. 9): L_l,j and L_a from the TCP acceleration and the mass estimate;
5. Model 3: FOS_j(t) = GPR([θ̂_j, A_j, L_l,j, L_a]); in conservative mode its lower
   confidence bound mean − z·std (``fos_model="paper"``, the paper's method); or the
   margin model (``fos_model="margin"``, :mod:`fosplan.models.margin`): a FOS fitted
   to measured margins, monotone in every harmful input, with the packing θ_j^s(0) as
   an input, divided by its calibrated safety factor exp(offset).

Steps 2-5 run as compiled kernels (:mod:`fosplan.models.fos_kernels`) where they apply
(Model 2 on Eq. 4's control features with parsed active terms, the margin model on its
six inputs): a few compiled loops instead of some 1500 small numpy calls for 200
samples and four edges (timed in ``benchmarks/bench_models.py``). The numpy
functions (:func:`motion_features`, :func:`margin_inputs` with
:func:`~fosplan.models.swing_response.swing_overshoot`) are the reference they are
tested against to 1e-9 and the fallback elsewhere. The model constants of the kernels
are taken once per fitted state of the models, the package's once per
:class:`PackageState`.

It is saved as a versioned artifact (JSON + NPZ, :mod:`fosplan.data.artifact`; never
pickle): loading a file of another format version, or one whose arrays were altered,
raises :class:`~fosplan.errors.ArtifactError`.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final, NamedTuple

import numpy as np

from fosplan import __version__
from fosplan.core import GripperSpec, PackageSpec, TcpMotion, Trajectory
from fosplan.core.checks import as_array, check_positive, kernel_input, readonly
from fosplan.core.choices import FosModel
from fosplan.core.compiled import NUMBA_AVAILABLE
from fosplan.core.constants import PAPER_FOS_THRESHOLD
from fosplan.data.recording import N_EDGES, PackageObservation
from fosplan.errors import ArtifactError, ValidationError
from fosplan.models.amplitude import (
    AmplitudeModel,
    channels_of,
    control_features,
    package_features,
)
from fosplan.models.amplitude_inputs import check_control_inputs, default_history
from fosplan.models.amplitude_library import KernelTerms
from fosplan.models.critical import waypoint_features
from fosplan.models.estimator import ArtifactFiles, artifact_number, artifact_part
from fosplan.models.fos import LOWER_BOUND_Z, FOSModel
from fosplan.models.loads import STANDARD_GRAVITY, check_edge_directions, package_loads
from fosplan.models.margin import THETA_CLIP_RAD, MarginModel
from fosplan.models.margin_harm import N_INPUTS_WITH_SWING
from fosplan.models.package_range import PackageRange
from fosplan.models.static import StaticCurvatureModel, edge_tilt
from fosplan.models.swing_response import (
    DEFAULT_SWING_DAMPING,
    DEFAULT_SWING_HZ,
    SWING_MAX_STEP_S,
    swing_overshoot,
)
from fosplan.robot import Robot

if TYPE_CHECKING:
    from fosplan.models.fos_kernels import SplitTerms

__all__ = [
    "DEFAULT_THRESHOLD",
    "FOS_MODELS",
    "PACKAGE_INPUTS",
    "PREDICTOR_ARTIFACT_KIND",
    "FOSPrediction",
    "FOSPredictor",
    "PackageState",
    "PlannerFOS",
    "default_model_dir",
    "margin_inputs",
    "motion_features",
]

logger = logging.getLogger(__name__)

#: ``kind`` of a saved predictor artifact.
PREDICTOR_ARTIFACT_KIND: Final = "fos-predictor"
#: FOS threshold of the paper (Sec. VI-B): a waypoint is safe when FOS >= 1.06.
DEFAULT_THRESHOLD: Final = PAPER_FOS_THRESHOLD
# Gravity in the base frame (z up) of the compiled chain, m/s^2.
_GRAVITY: Final = kernel_input(np.array(STANDARD_GRAVITY, dtype=np.float64))
#: The FOS models a predictor can decide with: the paper's Model 3 (GPR on pseudo-labels)
#: and the margin model fitted to measured margins.
FOS_MODELS: Final = tuple(m.value for m in FosModel)
#: Model 2's package features X_j = [m, θ_j^s(0), l_j] as :meth:`FOSPredictor.beyond_training`
#: names them, with their units.
PACKAGE_INPUTS: Final = (("mass estimate", "kg"), ("initial curvature θ^s(0)", "rad"),
                         ("edge distance l", "m"))


@dataclass(frozen=True, eq=False)
class PackageState:
    """What the predictor needs to know of a held package.

    Parameters
    ----------
    theta0 : ndarray, shape (4,)
        θ_j^s(0) at the pickup orientation, rad.
    mass_kg : float
        Mass estimate, kg.
    edge_distances_m : ndarray, shape (4,)
        l_j, m.
    edge_directions : ndarray, shape (4, 3)
        v_j in the TCP frame.
    name : str
    content_height_m : float, optional
        Height of the content (``PackageSpec.content_m[2]``), m: checked against the
        training packages' (:meth:`FOSPredictor.outside_training`); None: not known.
    """

    theta0: np.ndarray
    mass_kg: float
    edge_distances_m: np.ndarray
    edge_directions: np.ndarray
    name: str = ""
    content_height_m: float | None = None

    def __post_init__(self) -> None:
        th = as_array("theta0", self.theta0, (N_EDGES,), unit="rad")
        object.__setattr__(self, "theta0", readonly(th))
        object.__setattr__(self, "mass_kg", check_positive("mass_kg", self.mass_kg, unit="kg"))
        lj = as_array("edge_distances_m", self.edge_distances_m, (N_EDGES,), unit="m")
        object.__setattr__(self, "edge_distances_m", readonly(lj))
        object.__setattr__(self, "edge_directions",
                           readonly(as_array("edge_directions", self.edge_directions,
                                             (N_EDGES, 3))))
        if self.content_height_m is not None:
            object.__setattr__(self, "content_height_m", check_positive(
                "content_height_m", self.content_height_m, unit="m"))

    @cached_property
    def kernel_inputs(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The package's constants of the compiled FOS chain, computed once per state.

        Returns
        -------
        x_pkg : ndarray, shape (4, 3)
            Model 2's package features X_j = [m, θ_j(0), l_j] (kg, rad, m).
        edges_unit : ndarray, shape (4, 3)
            v_j normalised (the tilt of Model 1, :func:`~fosplan.models.static.edge_tilt`).
        edges : ndarray, shape (4, 3)
            v_j as checked for the loads of Eq. 9
            (:func:`~fosplan.models.loads.check_edge_directions`).

        Raises
        ------
        ValidationError
            As :func:`~fosplan.models.amplitude_inputs.package_features` and the loads
            (an edge distance <= 0, an edge direction not a unit vector of the TCP plane).
        """
        x_pkg = package_features(self.mass_kg, self.theta0, self.edge_distances_m)
        v = np.asarray(self.edge_directions, dtype=np.float64)
        edges = check_edge_directions(v)
        unit = v / np.linalg.norm(v, axis=1, keepdims=True)
        # read-only: the kernels' one compiled variant (kernel_input)
        return kernel_input(x_pkg), kernel_input(unit), kernel_input(edges)

    @classmethod
    def from_observation(cls, observation: PackageObservation,
                         gripper: GripperSpec | None = None,
                         theta0: np.ndarray | None = None) -> PackageState:
        """State from a pickup observation: θ^s(0) from its TCP-frame cloud by Eq. 1.

        Parameters
        ----------
        observation : PackageObservation
            Needs ``point_cloud`` in the ``"tcp"`` frame unless ``theta0`` is given.
        gripper : GripperSpec, optional
            Cup layout (default: the paper's cell).
        theta0 : ndarray, shape (4,), optional
            Use these curvatures instead of estimating them.
        """
        spec = observation.spec
        if theta0 is None:
            if observation.point_cloud is None:
                raise ValidationError(
                    f"the observation of {spec.name!r} carries no point cloud; pass theta0 "
                    "(rad, shape (4,)) or an observation with its pickup cloud")
            if observation.point_cloud_frame != "tcp":
                raise ValidationError(
                    f"point_cloud_frame = {observation.point_cloud_frame!r}; the curvature "
                    "estimate needs the cloud in the TCP frame ('tcp')")
            from fosplan.perception.pickup import pickup_curvature

            est = pickup_curvature(observation.point_cloud, spec,
                                   gripper or GripperSpec.paper_cell())
            theta0 = np.asarray(est.theta, dtype=np.float64)
            if not np.isfinite(theta0).all():
                bad = [j + 1 for j in range(N_EDGES) if not np.isfinite(theta0[j])]
                raise ValidationError(
                    f"the pickup cloud of {spec.name!r} gives no curvature for edge(s) {bad} "
                    "(too few points in the strip); re-image the package")
        return cls(np.asarray(theta0, dtype=np.float64), observation.mass_estimate_kg,
                   spec.edge_distances_m, spec.edge_directions, spec.name,
                   float(spec.content_m[2]))

    @classmethod
    def from_spec(cls, spec: PackageSpec, theta0: np.ndarray,
                  mass_kg: float | None = None) -> PackageState:
        """State from a spec and known θ^s(0) (mass: the spec's unless given)."""
        return cls(np.asarray(theta0, dtype=np.float64),
                   spec.mass_kg if mass_kg is None else mass_kg,
                   spec.edge_distances_m, spec.edge_directions, spec.name,
                   float(spec.content_m[2]))


@dataclass(frozen=True, eq=False)
class FOSPrediction:
    """FOS of every sample and edge of a trajectory.

    Attributes
    ----------
    t : ndarray, shape (T,)
        Sample times, s.
    fos : ndarray, shape (T, 4)
        FOS used for decisions (the mean, or its lower bound in conservative mode).
    mean, std : ndarray, shape (T, 4)
        GPR posterior mean and standard deviation (std NaN when not computed).
    features : ndarray, shape (T, 4, 4)
        Model 3 inputs [θ̂_j, A_j, L_l,j, L_a] (rad, rad, N, N).
    theta_static : ndarray, shape (T, 4)
        Model 1's θ_j^s, rad.
    """

    t: np.ndarray
    fos: np.ndarray
    mean: np.ndarray
    std: np.ndarray
    features: np.ndarray
    theta_static: np.ndarray
    threshold: float = DEFAULT_THRESHOLD

    @property
    def min_fos(self) -> float:
        """Smallest FOS over samples and edges."""
        return float(np.min(self.fos))

    @property
    def argmin(self) -> tuple[int, int]:
        """(sample index, edge index 0..3) of the smallest FOS."""
        i, j = np.unravel_index(int(np.argmin(self.fos)), self.fos.shape)
        return int(i), int(j)

    @property
    def min_time_s(self) -> float:
        """Time of the smallest FOS, s."""
        return float(self.t[self.argmin[0]])

    @property
    def min_edge(self) -> int:
        """Edge (1..4) of the smallest FOS."""
        return self.argmin[1] + 1

    @property
    def safe(self) -> bool:
        """Whether FOS >= threshold at every sample and edge."""
        return self.min_fos >= self.threshold

    def to_dict(self) -> dict[str, Any]:
        return {"min_fos": self.min_fos, "min_time_s": self.min_time_s,
                "min_edge": self.min_edge, "threshold": self.threshold, "safe": self.safe,
                "samples": int(self.t.shape[0])}


def motion_features(
    static: StaticCurvatureModel,
    amplitude: AmplitudeModel,
    state: PackageState,
    t: np.ndarray,
    tcp: TcpMotion,
    *,
    reference_rotation: np.ndarray | None = None,
    n_waypoints: int | None = None,
    step_s: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Model 3 inputs along a TCP motion, from Models 1 and 2 and the loads.

    Parameters
    ----------
    static, amplitude : StaticCurvatureModel, AmplitudeModel
        Fitted Models 1 and 2.
    state : PackageState
    t : ndarray, shape (T,)
        Sample times, s.
    tcp : TcpMotion
        TCP motion at those samples (base frame, z up).
    reference_rotation : ndarray, shape (3, 3), optional
        Orientation at which θ^s(0) was observed (default: the first sample's).
    n_waypoints, step_s : int, float, optional
        History of Model 2's control features; by default that of its feature set
        (:func:`~fosplan.models.amplitude_inputs.default_history`).

    Returns
    -------
    features : ndarray, shape (T, 4, 4)
        [θ̂_j = θ_j^s + A_j, A_j, L_l,j, L_a] per sample and edge (rad, rad, N, N).
    theta_static : ndarray, shape (T, 4)
        θ_j^s, rad.
    """
    alpha = edge_tilt(tcp.rotation, state.edge_directions)
    ref = alpha[0] if reference_rotation is None else edge_tilt(
        np.asarray(reference_rotation), state.edge_directions)
    ths = static.predict(state.theta0, alpha - ref)                       # Eq. 3
    n_def, step_def = default_history(amplitude.features)
    n_waypoints = n_def if n_waypoints is None else n_waypoints
    step_s = step_def if step_s is None else step_s
    u = control_features(np.asarray(t, dtype=np.float64), tcp, n=int(n_waypoints),
                         step_s=step_s, features=amplitude.features)      # Eq. 4
    x = package_features(state.mass_kg, state.theta0, state.edge_distances_m)
    T = u.shape[0]
    amp = amplitude.predict_clipped(np.repeat(x, T, axis=0), np.tile(u, (N_EDGES, 1)))
    amp = amp.reshape(N_EDGES, T).T                           # Eq. 6, in [0, max training A]
    loads = package_loads(tcp, state.mass_kg, state.edge_directions)     # Eq. 9
    return waypoint_features(ths + amp, amp, loads.lateral, loads.axial), ths


class _Kinematics(NamedTuple):
    """The TCP motion arrays the compiled chain reads (base frame): position (T, 3) m,
    rotation (T, 3, 3), linear velocity (T, 3) m/s, linear acceleration (T, 3) m/s^2."""

    position: np.ndarray
    rotation: np.ndarray
    linear_velocity: np.ndarray
    linear_acceleration: np.ndarray


@dataclass(frozen=True, eq=False)
class _KernelChain:
    """Constants of the compiled FOS chain (:mod:`fosplan.models.fos_kernels`) of one
    predictor: Model 1's κ, Model 2's history, active terms (as parsed and by groups of
    their X part), input box and envelope cap.
    ``key`` identifies the fitted state they were taken from."""

    key: tuple[Any, ...]
    kappa: float
    n_waypoints: int
    step_s: float
    terms: KernelTerms
    split: SplitTerms
    lo: np.ndarray
    hi: np.ndarray
    amp_max: float

    @cached_property
    def model_args(self) -> tuple[Any, ...]:
        """The model's arguments of :func:`~fosplan.models.fos_kernels.motion_inputs`
        (κ to the envelope cap), read-only once (:func:`~fosplan.core.checks.kernel_input`)."""
        k, g, ki, i64 = self.terms, self.split, kernel_input, np.int64
        return (self.kappa, ki(k.column, i64), ki(k.kind, i64), ki(k.harmonic, i64),
                ki(g.u_part, i64), ki(g.x_part, i64), ki(g.start, i64), ki(g.coef),
                ki(self.lo), ki(self.hi), self.amp_max)


def _model_key(static: StaticCurvatureModel, amplitude: AmplitudeModel, n_waypoints: int,
               step_s: float) -> tuple[Any, ...]:
    """What the constants of :class:`_KernelChain` depend on (refits change the ids)."""
    return (id(static), static.kappa_, id(amplitude), id(amplitude.coef_),
            id(amplitude.input_min_), id(amplitude.input_max_), amplitude.amplitude_max_,
            int(n_waypoints), float(step_s))


def _kernel_chain(static: StaticCurvatureModel, amplitude: AmplitudeModel,
                  n_waypoints: int, step_s: float) -> _KernelChain | None:
    """The compiled chain's constants, or None where only the numpy path applies.

    The kernels cover Model 2 on the ``"paper"`` control features with X = [m, θ0, l]
    and parsed active terms; anything else (and a missing numba) takes the reference.
    """
    if not NUMBA_AVAILABLE or amplitude.features != "paper" \
            or amplitude.n_features_x_ != 3:
        return None
    terms = amplitude.kernel_terms()
    if terms is None:
        return None
    from fosplan.models.fos_kernels import split_terms

    split = split_terms(terms.column, terms.products, terms.coef, amplitude.n_features_x_)
    return _KernelChain(_model_key(static, amplitude, n_waypoints, step_s),
                        float(static.kappa_), int(n_waypoints), float(step_s), terms, split,
                        np.ascontiguousarray(amplitude.input_min_, dtype=np.float64),
                        np.ascontiguousarray(amplitude.input_max_, dtype=np.float64),
                        float(amplitude.amplitude_max_))


@dataclass(eq=False)
class FOSPredictor(ArtifactFiles):
    """Curvature → Model 1 → Model 2 → loads → Model 3 for one robot cell.

    Parameters
    ----------
    static : StaticCurvatureModel
        Fitted Model 1.
    amplitude : AmplitudeModel
        Fitted Model 2 (on X of 3 columns and U of 19 n columns).
    fos : FOSModel
        Fitted Model 3.
    threshold : float, default 1.06
        FOS at or above which a sample is safe.
    conservative_z : float or None, default None
        ``None``: decide on the GPR mean (as the paper). A number z: decide on the
        lower confidence bound mean − z·std (z = 1.645: one-sided 95 %).
    n_waypoints, step_s : int, float
        Waypoints of Model 2's control input and their spacing, s (Eq. 4).
    report : dict
        Training figures carried in the artifact (JSON-ready).
    margin : MarginModel, optional
        The margin model (fitted on ``[θ̂, A, L_l, L_a, θ^s(0)]``), when the training
        data carried measured margins.
    margin_offset : float, default 0.0
        Calibrated log safety offset of the margin model: its FOS is divided by
        ``exp(margin_offset)`` (the worst held-out over-prediction, ``docs/fos.md``).
    margin_threshold : float, default 1.0
        Threshold used with the margin model (the offset already holds the margin).
    fos_model : {"paper", "margin"}, default "paper"
        Which model decides (:data:`FOS_MODELS`).
    package_range : PackageRange, optional
        Content heights and edge distances of the training packages
        (:meth:`outside_training`); None (an artifact saved without it): not checked.
    allow_outside_training : bool, default False
        Plan for a package outside ``package_range`` on the models anyway, with a note in
        the plan's reason, instead of refusing it (:meth:`for_planning`).
    """

    static: StaticCurvatureModel
    amplitude: AmplitudeModel
    fos: FOSModel
    threshold: float = DEFAULT_THRESHOLD
    conservative_z: float | None = None
    n_waypoints: int = 5
    step_s: float = 0.02
    report: dict[str, Any] = field(default_factory=dict)
    robot: Robot | None = field(default=None, repr=False)
    margin: MarginModel | None = None
    margin_offset: float = 0.0
    margin_threshold: float = 1.0
    fos_model: str = "paper"
    package_range: PackageRange | None = None
    allow_outside_training: bool = False

    _artifact_kind = PREDICTOR_ARTIFACT_KIND

    def __post_init__(self) -> None:
        check_positive("threshold", self.threshold, unit="(FOS)")
        if self.fos_model not in FOS_MODELS:
            raise ValidationError(f"fos_model = {self.fos_model!r}; valid: "
                                  f"{', '.join(FOS_MODELS)}")
        if self.fos_model == "margin" and self.margin is None:
            raise ValidationError("fos_model = 'margin' but this predictor has no margin "
                                  "model (train it on recordings with measured margins: "
                                  "'fosplan simulate --derate')")
        if self.margin is not None and not hasattr(self.margin, "coef_"):
            raise ValidationError("margin model is not fitted")
        check_positive("margin_threshold", self.margin_threshold, unit="(FOS)")
        if not np.isfinite(self.margin_offset) or self.margin_offset < 0:
            raise ValidationError(f"margin_offset = {self.margin_offset!r} must be a finite "
                                  "log factor >= 0")
        if self.conservative_z is not None:
            check_positive("conservative_z", self.conservative_z, unit="(std)", strict=False)
        for name, model, attr in (("static", self.static, "kappa_"),
                                  ("amplitude", self.amplitude, "coef_"),
                                  ("fos", self.fos, "X_train_")):
            if not hasattr(model, attr):
                raise ValidationError(f"{name} model is not fitted; fit it before building "
                                      "an FOSPredictor")
        expected_u = len(channels_of(self.amplitude.features)) * int(self.n_waypoints)
        if self.amplitude.n_features_u_ != expected_u:
            raise ValidationError(
                f"Model 2 was fitted on {self.amplitude.n_features_u_} control columns; "
                f"n_waypoints = {self.n_waypoints} of the {self.amplitude.features!r} "
                f"features needs {expected_u}")

    def _robot(self) -> Robot:
        if self.robot is None:
            self.robot = Robot()
        return self.robot

    def _chain(self) -> _KernelChain | None:
        """The compiled chain's constants, built once per fitted state of the models."""
        key = _model_key(self.static, self.amplitude, self.n_waypoints, self.step_s)
        cached = self.__dict__.get("_chain_cache")
        if cached is None or cached[0] != key:
            chain = _kernel_chain(self.static, self.amplitude, self.n_waypoints, self.step_s)
            cached = (key, chain)
            self.__dict__["_chain_cache"] = cached
        return cached[1]

    def _fast_features(self, state: PackageState, t: np.ndarray, motion: _Kinematics,
                       reference_rotation: np.ndarray | None
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """:meth:`features` by the compiled kernels, and the times as checked.

        Returns None where the kernels do not apply (:func:`_kernel_chain`), at a gimbal
        lock of the Euler angles (scipy warns there) or when an input is not finite: the
        numpy reference then computes the result, or raises its error.
        """
        chain = self._chain()
        if chain is None:
            return None
        from fosplan.models.fos_kernels import motion_inputs, paper_control

        tt, step = check_control_inputs(t, motion.rotation.shape[0], chain.n_waypoints,
                                        chain.step_s)
        x_pkg, edges_unit, edges = state.kernel_inputs
        if reference_rotation is None:
            ref = np.empty(0)
        else:
            ref = np.ascontiguousarray(edge_tilt(np.asarray(reference_rotation),
                                                 state.edge_directions), dtype=np.float64)
            if ref.shape != (N_EDGES,):
                return None
        # every array read-only: one compiled variant of each kernel (kernel_input)
        ki = kernel_input
        rot, acc = ki(motion.rotation), ki(motion.linear_acceleration)
        u, singular = paper_control(ki(tt), ki(motion.position), rot,
                                    ki(motion.linear_velocity), acc,
                                    chain.n_waypoints, step, True)
        if singular:
            return None
        (kappa, column, kind, harmonic, u_part, x_part, start, coef, lo, hi,
         amp_max) = chain.model_args
        feats, ths = motion_inputs(rot, acc, ki(u), edges_unit, edges, ki(state.theta0),
                                   ki(ref), kappa, x_pkg, column, kind, harmonic, u_part,
                                   x_part, start, coef, lo, hi, amp_max,
                                   float(state.mass_kg), _GRAVITY)
        if not (np.isfinite(feats).all() and np.isfinite(ths).all()):
            return None
        return feats, ths, tt

    def _fast_margin(self, state: PackageState, tt: np.ndarray, motion: _Kinematics,
                     feats: np.ndarray) -> np.ndarray | None:
        """The margin model's FOS (T, 4) by the compiled kernels, or None (reference)."""
        margin = self.margin
        if margin is None or getattr(margin, "n_inputs_", None) != N_INPUTS_WITH_SWING:
            return None
        from fosplan.models.fos_kernels import margin_log_fos, swing_equilibrium, swing_psi

        c = float(margin.reference_force_n)
        if not (math.isfinite(c) and c > 0):
            return None
        _, _, edges = state.kernel_inputs
        ki = kernel_input  # one compiled variant whoever holds the motion's arrays
        eq = swing_equilibrium(ki(motion.rotation), ki(motion.linear_acceleration), _GRAVITY)
        psi = swing_psi(ki(tt), eq, 2.0 * math.pi * DEFAULT_SWING_HZ, DEFAULT_SWING_DAMPING,
                        SWING_MAX_STEP_S)
        weight = math.log1p(float(state.mass_kg) * abs(_GRAVITY[2]) / c)
        log_fos = margin_log_fos(ki(feats), ki(state.theta0), eq, psi, edges,
                                 ki(margin.coef_), float(margin.intercept_), weight, c,
                                 THETA_CLIP_RAD)
        return np.exp(log_fos) * float(np.exp(-self.margin_offset))

    # -- prediction -------------------------------------------------------------

    def features(self, state: PackageState, t: np.ndarray, tcp: TcpMotion,
                 reference_rotation: np.ndarray | None = None
                 ) -> tuple[np.ndarray, np.ndarray]:
        """Model 3 inputs along a TCP motion (:func:`motion_features`).

        By the compiled chain where it applies (the same values to 1e-9, tested), else
        by :func:`motion_features`, the reference.
        """
        if isinstance(tcp, TcpMotion):
            fast = self._fast_features(state, t, _Kinematics(
                tcp.position, tcp.rotation, tcp.linear_velocity, tcp.linear_acceleration),
                reference_rotation)
            if fast is not None:
                return fast[0], fast[1]
        return motion_features(self.static, self.amplitude, state, t, tcp,
                               reference_rotation=reference_rotation,
                               n_waypoints=int(self.n_waypoints), step_s=self.step_s)

    def predict_motion(self, state: PackageState, t: np.ndarray, tcp: TcpMotion, *,
                       return_std: bool | None = None,
                       reference_rotation: np.ndarray | None = None) -> FOSPrediction:
        """FOS along a TCP motion (see :meth:`predict`)."""
        motion = None if not isinstance(tcp, TcpMotion) else _Kinematics(
            tcp.position, tcp.rotation, tcp.linear_velocity, tcp.linear_acceleration)
        return self._predict(state, t, motion, lambda: tcp, return_std, reference_rotation)

    def _predict(self, state: PackageState, t: np.ndarray, motion: _Kinematics | None,
                 make_tcp: Callable[[], TcpMotion], return_std: bool | None,
                 reference_rotation: np.ndarray | None) -> FOSPrediction:
        """:meth:`predict_motion` by the compiled chain where it applies, else in numpy.

        ``motion`` holds the arrays the kernels read (None: numpy only); ``make_tcp``
        gives the :class:`TcpMotion` of the reference path, built only when it runs.
        """
        fast = None if motion is None else self._fast_features(state, t, motion,
                                                               reference_rotation)
        tcp = None
        if fast is None:
            tcp = make_tcp()
            feats, ths = motion_features(self.static, self.amplitude, state, t, tcp,
                                         reference_rotation=reference_rotation,
                                         n_waypoints=int(self.n_waypoints),
                                         step_s=self.step_s)
        else:
            feats, ths, _ = fast
        if self.fos_model == "margin":
            assert self.margin is not None  # checked in __post_init__
            mean = None if fast is None or motion is None else self._fast_margin(
                state, fast[2], motion, feats)
            if mean is None:
                tcp = make_tcp() if tcp is None else tcp
                x = margin_inputs(feats, state.theta0,
                                  swing_overshoot(t, tcp, state.edge_directions))
                mean = (self.margin.predict(x, state.mass_kg)
                        * float(np.exp(-self.margin_offset)))
            return FOSPrediction(np.asarray(t, dtype=np.float64), mean, mean,
                                 np.full(feats.shape[:2], np.nan), feats, ths,
                                 self.active_threshold)
        want_std = self.conservative_z is not None if return_std is None else return_std
        if want_std:
            mean, std = self.fos.predict(feats, return_std=True)
        else:
            mean, std = self.fos.predict(feats), np.full(feats.shape[:2], np.nan)
        fos = mean if self.conservative_z is None else mean - self.conservative_z * std
        return FOSPrediction(np.asarray(t, dtype=np.float64), fos, mean, std, feats, ths,
                             self.active_threshold)

    @property
    def active_threshold(self) -> float:
        """The threshold of the deciding model (``threshold`` or ``margin_threshold``)."""
        return self.margin_threshold if self.fos_model == "margin" else self.threshold

    def predict(self, state: PackageState, trajectory: Trajectory, *,
                times: np.ndarray | None = None,
                return_std: bool | None = None) -> FOSPrediction:
        """FOS of every sample and edge of a joint trajectory.

        Parameters
        ----------
        state : PackageState
        trajectory : Trajectory
            Joint trajectory of the cell's robot (iiwa 7), starting at the pickup pose.
        times : ndarray, shape (T,), optional
            Where to evaluate, s (default: the trajectory's own samples).
        return_std : bool, optional
            Compute the GPR standard deviation (default: only in conservative mode).

        Returns
        -------
        FOSPrediction
            ``fos`` of shape (T, 4), its minimum and where it occurs.
        """
        if not isinstance(trajectory, Trajectory):
            raise ValidationError(f"trajectory must be a Trajectory, got "
                                  f"{type(trajectory).__name__}")
        if times is None:
            t, q, qd, qdd = trajectory.t, trajectory.q, trajectory.qd, trajectory.qdd
        else:
            t = as_array("times", times, (None,), unit="s")
            q, qd, qdd = trajectory.sample(t)
        return self.predict_joint(state, t, q, qd, qdd, return_std=return_std)

    def predict_joint(self, state: PackageState, t: np.ndarray, q: np.ndarray,
                      qd: np.ndarray, qdd: np.ndarray, *, return_std: bool | None = None,
                      reference_rotation: np.ndarray | None = None) -> FOSPrediction:
        """FOS from joint samples: t (T,), q, qd, qdd (T, 7), rad, rad/s, rad/s^2."""
        pos, rot, twist, acc = self._robot().tcp_kinematics(q, qd, qdd)
        motion = _Kinematics(pos, rot, np.ascontiguousarray(twist[:, :3]),
                             np.ascontiguousarray(acc[:, :3]))

        def make_tcp() -> TcpMotion:
            return TcpMotion(position=pos, rotation=rot, linear_velocity=twist[:, :3],
                             angular_velocity=twist[:, 3:], linear_acceleration=acc[:, :3],
                             angular_acceleration=acc[:, 3:])

        return self._predict(state, t, motion, make_tcp, return_std, reference_rotation)

    def at_rest(self, state: PackageState, q: np.ndarray,
                q_reference: np.ndarray | None = None) -> np.ndarray:
        """FOS per edge held still in joint configuration ``q`` (shape (4,)).

        ``q_reference`` is the pickup configuration (tilts are measured from it;
        default ``q`` itself, i.e. no tilt).
        """
        qq = np.asarray(q, dtype=np.float64).reshape(1, -1)
        z = np.zeros_like(qq)
        ref = None
        if q_reference is not None:
            _, ref = self._robot().tcp_pose(np.asarray(q_reference, dtype=np.float64))
        return self.predict_joint(state, np.zeros(1), qq, z, z,
                                  reference_rotation=ref).fos[0]

    def beyond_training(self, state: PackageState) -> tuple[str, ...]:
        """The package inputs above the largest value of the training data.

        The inputs are Model 2's package features X_j = [m, θ_j^s(0), l_j] (the mass
        estimate, the initial curvature of each edge and its edge distance), and the
        largest training values those of its training rows (``amplitude.input_max_``).
        Only the upper side is checked: a heavier package, a looser packing (larger
        θ^s(0)) and a longer overhang all load the cups more, while below the training
        range a package is lighter, tighter or shorter.

        Parameters
        ----------
        state : PackageState

        Returns
        -------
        tuple of str
            One description per input above its training maximum, naming the value,
            the bound, the unit and the edge (1-4), e.g. ``"the mass estimate 2.37 kg
            exceeds the training data's 1.88 kg"``; empty inside the range.
        """
        x_pkg = state.kernel_inputs[0]
        top = np.asarray(self.amplitude.input_max_, dtype=np.float64)[:x_pkg.shape[1]]
        out = []
        for c, (what, unit) in enumerate(PACKAGE_INPUTS):
            j = int(np.argmax(x_pkg[:, c]))
            value = float(x_pkg[j, c])
            if value > top[c]:
                edge = "" if c == 0 else f" of edge {j + 1}"
                out.append(f"the {what}{edge} {value:.4g} {unit} exceeds the training "
                           f"data's {top[c]:.4g} {unit}")
        return tuple(out)

    def outside_training(self, state: PackageState) -> tuple[str, ...]:
        """What of the package lies outside the training packages where no model input
        accounts for it: a content higher, or an edge distance shorter, than any training
        package's (:meth:`fosplan.models.package_range.PackageRange.outside`).

        Empty when the predictor carries no ``package_range`` (an artifact saved without
        it), and the height is not checked when the state does not know it.
        """
        if self.package_range is None:
            return ()
        return self.package_range.outside(state.content_height_m, state.edge_distances_m)

    def for_planning(self, state: PackageState) -> PlannerFOS:
        """The planner's view: ``fos(t, q, qd, qdd) -> (T, 4)`` and ``at_rest(q)``.

        A package outside the training packages' range (:meth:`outside_training`) is
        refused: the returned function's ``refusal`` names what lies outside, and the
        planner returns INFEASIBLE with it instead of planning. With
        ``allow_outside_training`` it is planned on the models anyway and the ``note``
        says so.

        With the paper's Model 3 deciding on its mean (``fos_model="paper"``,
        ``conservative_z=None``) and a package above the training range
        (:meth:`beyond_training`), the planner decides on the lower bound mean −
        :data:`~fosplan.models.fos.LOWER_BOUND_Z` std instead, at the same threshold:
        there the GPR mean reverts towards its prior and plans fast transports that
        drop (``benchmarks/novel_packages.py``, ``docs/fos.md``), while the std grows
        with the distance from the training data. The returned function's ``note``
        says so, and the planner adds it to the plan's reason. The margin model and
        the lower bound are used as they are.
        """
        who = state.name or "package"
        outside = "; ".join(self.outside_training(state))
        notes: list[str] = []
        if outside and not self.allow_outside_training:
            refusal = (f"refused: {outside}; the FOS models were trained on no such package "
                       "and cannot vouch for a speed: retrain them on such packages, or "
                       "plan on them anyway (allow_outside_training, fosplan plan "
                       "--allow-outside-training)")
            logger.warning("%s: %s", who, refusal)
            return PlannerFOS(self, state, refusal=refusal)
        if outside:
            notes.append(f"planned outside the training packages: {outside}")
            logger.warning("%s: %s", who, notes[-1])
        view = self
        beyond = self.beyond_training(state)
        if beyond and self.fos_model == "paper" and self.conservative_z is None:
            notes.append(f"decided on Model 3's lower bound (mean - {LOWER_BOUND_Z:g} std), "
                         f"not its mean: {'; '.join(beyond)}")
            logger.warning("%s: %s", who, notes[-1])
            view = self.with_options(conservative_z=LOWER_BOUND_Z)
        return PlannerFOS(view, state, "; ".join(notes))

    # -- persistence ------------------------------------------------------------

    def to_artifact(self) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        """Parameters and arrays of the artifact that ``save`` writes.

        Returns
        -------
        params : dict
            Options, report and each model's parameters (``model1``-``model3``, ``margin``).
        arrays : dict of str to ndarray
            Each model's arrays, prefixed ``m2_``, ``m3_`` and ``m4_`` (margin model).
        """
        p1, _ = self.static.to_artifact()
        p2, a2 = self.amplitude.to_artifact()
        p3, a3 = self.fos.to_artifact()
        params = {"fosplan_version": __version__, "model1": p1,
                  "model2": p2, "model3": p3, "threshold": self.threshold,
                  "conservative_z": self.conservative_z, "n_waypoints": int(self.n_waypoints),
                  "step_s": self.step_s, "report": self.report, "fos_model": self.fos_model}
        if self.package_range is not None:
            params["package_range"] = self.package_range.to_params()
        arrays = {f"m2_{k}": v for k, v in a2.items()} | {f"m3_{k}": v for k, v in a3.items()}
        if self.margin is not None:
            p4, a4 = self.margin.to_artifact()
            params["margin"] = {"model": p4, "offset": self.margin_offset,
                                "threshold": self.margin_threshold}
            arrays |= {f"m4_{k}": v for k, v in a4.items()}
        return params, arrays

    @classmethod
    def default(cls) -> FOSPredictor:
        """The model shipped with fosplan (``src/fosplan/models/default``).

        Trained on the virtual cell's training campaign (seed 0) with seed 0; rebuilt by
        ``make default-model``. Retrain on your own cell's recordings for real use.
        """
        path = default_model_dir()
        if not (path / "model.json").is_file():
            raise ArtifactError(path, "the embedded default model is missing from this "
                                "installation; rebuild it with 'make default-model' or pass "
                                "--model MODEL_DIR")
        return cls.load(path)

    @classmethod
    def from_artifact(cls, params: dict[str, Any], arrays: dict[str, np.ndarray]
                      ) -> FOSPredictor:
        """Rebuild a predictor from :meth:`to_artifact` output (what ``load`` reads).

        Raises
        ------
        ArtifactError
            Malformed fields, a model's own artifact error, or an option out of range (FOS
            thresholds (0, 10], offset and z [0, 10], n_waypoints [1, 50], step_s (0, 1] s).
        """
        w, num, fos = "<FOSPredictor artifact>", artifact_number, {"upper": 10.0, "lower": 0.0}
        try:
            margin, offset, mthr, z = None, 0.0, 1.0, params.get("conservative_z")
            if params.get("margin") is not None:
                mp = params["margin"]
                margin = MarginModel.from_artifact(mp["model"], artifact_part(arrays, "m4_"))
                offset = float(num(w, mp, "offset", **fos))
                mthr = float(num(w, mp, "threshold", **fos, open_lower=True))
            if params.get("package_range") is None:
                logger.warning(
                    "this predictor carries no range of its training packages (saved before "
                    "fosplan stored one): a package higher or with shorter edges than every "
                    "training package is planned, not refused; retrain it ('fosplan train') "
                    "or add the range (benchmarks/package_range.py)")
            return cls(StaticCurvatureModel.from_artifact(params["model1"], {}),
                       AmplitudeModel.from_artifact(params["model2"], artifact_part(arrays, "m2_")),
                       FOSModel.from_artifact(params["model3"], artifact_part(arrays, "m3_")),
                       threshold=float(num(w, params, "threshold", **fos, open_lower=True)),
                       conservative_z=None if z is None else float(
                           num(w, params, "conservative_z", **fos)),
                       n_waypoints=num(w, params, "n_waypoints", lower=1, upper=50, integer=True),
                       step_s=float(num(w, params, "step_s", lower=0, upper=1, open_lower=True)),
                       report=dict(params.get("report") or {}), margin=margin,
                       margin_offset=offset, margin_threshold=mthr,
                       fos_model=str(params.get("fos_model", "paper")),
                       package_range=None if params.get("package_range") is None
                       else PackageRange.from_params(params["package_range"]))
        except ArtifactError:
            raise
        except (KeyError, TypeError, ValueError) as exc:
            raise ArtifactError(w, f"malformed predictor parameters: {exc!r}") from None

    def with_options(self, *, threshold: float | None = None,
                     conservative_z: float | str | None = "keep",
                     fos_model: str | None = None,
                     allow_outside_training: bool | None = None) -> FOSPredictor:
        """A copy with another threshold, conservative mode (``None``: the mean), model or
        rule for packages outside the training range (``None``: keep each).

        ``threshold`` sets the threshold of the deciding model (``fos_model``'s).
        """
        z = self.conservative_z if conservative_z == "keep" else conservative_z
        model = self.fos_model if fos_model is None else fos_model
        thr, mthr = self.threshold, self.margin_threshold
        if threshold is not None:
            if model == "margin":
                mthr = threshold
            else:
                thr = threshold
        return FOSPredictor(self.static, self.amplitude, self.fos, threshold=thr,
                            conservative_z=z, n_waypoints=self.n_waypoints, step_s=self.step_s,
                            report=self.report, robot=self.robot, margin=self.margin,
                            margin_offset=self.margin_offset, margin_threshold=mthr,
                            fos_model=model, package_range=self.package_range,
                            allow_outside_training=(self.allow_outside_training
                                                    if allow_outside_training is None
                                                    else bool(allow_outside_training)))

    def describe(self) -> Mapping[str, Any]:
        """Short JSON-ready summary of the three models."""
        return {"kappa": self.static.kappa_,
                "model2_active_terms": len(self.amplitude.active_terms_),
                "model3_train_points": int(self.fos.n_train_), "threshold": self.threshold,
                "conservative_z": self.conservative_z, "fos_model": self.fos_model,
                "margin_offset": self.margin_offset if self.margin is not None else None,
                "margin_threshold": (self.margin_threshold if self.margin is not None
                                     else None),
                "package_range": (self.package_range.to_params()
                                  if self.package_range is not None else None)}


def margin_inputs(features: np.ndarray, theta0: np.ndarray,
                  overshoot: np.ndarray) -> np.ndarray:
    """The margin model's inputs: Model 3's four, θ_j^s(0) and the swing overshoot.

    Parameters
    ----------
    features : ndarray, shape (T, 4, 4)
        Model 3 inputs (:func:`motion_features`), rad, rad, N, N.
    theta0 : ndarray, shape (4,)
        Observed initial static curvature per edge, rad.
    overshoot : ndarray, shape (T, 4)
        Swing beyond the quasi-static angle toward each edge, rad
        (:func:`~fosplan.models.swing_response.swing_overshoot`).

    Returns
    -------
    ndarray, shape (T, 4, 6)
    """
    f = np.asarray(features, dtype=np.float64)
    th = np.broadcast_to(np.asarray(theta0, dtype=np.float64), f.shape[:2])
    sw = np.asarray(overshoot, dtype=np.float64)
    if sw.shape != f.shape[:2]:
        raise ValidationError(f"overshoot has shape {sw.shape}; expected {f.shape[:2]}")
    return np.concatenate([f, th[..., None], sw[..., None]], axis=-1)


def default_model_dir() -> Path:
    """Folder of the embedded default predictor artifact."""
    return Path(__file__).resolve().parent / "default"


@dataclass(frozen=True, eq=False)
class PlannerFOS:
    """An :class:`FOSPredictor` bound to one package, in the planner's calling convention.

    ``note`` is what the planner adds to the plan's reason (empty: nothing), e.g. that
    the decision rule changed for a package beyond the training range; ``refusal``
    (non-empty) makes the planner refuse the package with it as the reason
    (:meth:`FOSPredictor.for_planning`).
    """

    predictor: FOSPredictor
    state: PackageState
    note: str = ""
    refusal: str = ""

    @property
    def threshold(self) -> float:
        return self.predictor.active_threshold

    @property
    def history_s(self) -> float:
        """How far back the FOS at a sample depends on the motion, s (Model 2's waypoints)."""
        return float(self.predictor.n_waypoints - 1) * self.predictor.step_s + 1e-9

    def __call__(self, t: np.ndarray, q: np.ndarray, qd: np.ndarray,
                 qdd: np.ndarray) -> np.ndarray:
        """FOS of shape (T, 4) at joint samples (tilts measured from the first sample)."""
        return self.predictor.predict_joint(self.state, t, q, qd, qdd).fos

    def at_rest(self, q: np.ndarray, q_reference: np.ndarray | None = None) -> np.ndarray:
        """FOS per edge held still at ``q`` (tilt from ``q_reference``), shape (4,)."""
        return self.predictor.at_rest(self.state, q, q_reference)
