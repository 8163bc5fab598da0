"""What the two FOS refinements share: their status, their result types and their start.

Both refinements (:func:`~fosplan.planning.retime.retime`, TOPP-RA with FOS cuts, and
:func:`~fosplan.planning.sqp.sqp`, the paper's linearised QPs) start from the
time-optimal timing of a path and end in a :class:`RefineStatus`: SUCCESS (FOS >=
threshold at every output sample and edge), INFEASIBLE (the package cannot be held
even at rest) or NOT_CONVERGED. Their results (:class:`RetimeResult`,
:class:`SQPResult`) share the checks of :class:`RefinementOutcome`;
:func:`checked_start` validates what both are given.
"""

from __future__ import annotations

import enum
import logging
from dataclasses import dataclass
from typing import Any

from fosplan.core.limits import JointLimits
from fosplan.core.trajectory import Trajectory
from fosplan.errors import ValidationError
from fosplan.planning.fos import FOSFunction
from fosplan.planning.outcome import TimedOutcome
from fosplan.planning.profile import GeometricPath, PathProfile
from fosplan.planning.timing import TimingResult, time_optimal

__all__ = [
    "RefineStatus",
    "RefinementOutcome",
    "RetimeIteration",
    "RetimeResult",
    "SQPHorizon",
    "SQPResult",
    "checked_start",
]

logger = logging.getLogger(__name__)


class RefineStatus(enum.Enum):
    """Outcome of an FOS refinement (``retime`` or ``sqp``).

    See :func:`~fosplan.planning.retime.retime` and :func:`~fosplan.planning.sqp.sqp`.
    """

    #: FOS >= threshold at every output sample and edge, joint limits respected.
    SUCCESS = "success"
    #: The package cannot be held even at rest somewhere the refinement must pass.
    INFEASIBLE = "infeasible"
    #: The iterations ran out (or the solver failed) before FOS >= threshold.
    NOT_CONVERGED = "not_converged"


class RefinementOutcome(TimedOutcome):
    """Checks and properties shared by the results of both refinements (no fields).

    Subclasses are frozen dataclasses with ``status`` (:class:`RefineStatus`) and
    ``trajectory`` (Trajectory or None).
    """

    STATUS_TYPE = RefineStatus

    status: RefineStatus
    trajectory: Trajectory | None

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.status is RefineStatus.SUCCESS and self.trajectory is None:
            raise ValidationError(f"a successful {type(self).__name__} needs a trajectory")


# ------------------------------------------------------------------ retime


@dataclass(frozen=True)
class RetimeIteration:
    """One iteration of :func:`~fosplan.planning.retime.retime`.

    Attributes
    ----------
    duration_s : float
        Duration of the iterate, s.
    min_fos : float
        Smallest predicted FOS over its samples and edges.
    cuts : int
        FOS cuts in TOPP-RA when the iterate was computed.
    phase : str
        ``"initial"``, ``"cut"`` or ``"relax"``.
    """

    duration_s: float
    min_fos: float
    cuts: int
    phase: str


@dataclass(frozen=True, eq=False)
class RetimeResult(RefinementOutcome):
    """Result of :func:`~fosplan.planning.retime.retime`.

    Attributes
    ----------
    status : RefineStatus
    reason : str
        What happened, with the numbers.
    trajectory : Trajectory or None
        SUCCESS: samples every ``dt``, at rest at both ends, checked against the limits,
        with the predicted FOS (T, 4) attached. NOT_CONVERGED: the best iterate (for
        inspection; its FOS is below the threshold somewhere). None when infeasible.
    profile : PathProfile or None
        The time law of ``trajectory``.
    min_fos : float
        Smallest FOS of ``trajectory`` over samples and edges (NaN without one).
    iterations : int
        TOPP-RA solves after the initial trajectory (cut and relax iterations).
    fos_evaluations : int
        Calls of the FOS function.
    history : tuple of RetimeIteration
        Every iterate, in order.
    compute_time_s : float
        Wall time, s.
    """

    status: RefineStatus
    reason: str
    trajectory: Trajectory | None
    profile: PathProfile | None
    min_fos: float
    iterations: int
    fos_evaluations: int
    history: tuple[RetimeIteration, ...] = ()
    compute_time_s: float = 0.0


# ------------------------------------------------------------------ sqp


@dataclass(frozen=True)
class SQPHorizon:
    """One horizon of :func:`~fosplan.planning.sqp.sqp`.

    Attributes
    ----------
    knots : int
        Horizon N (intervals of ``h``).
    duration_s : float
        ``N h``, s.
    success : bool
        A trajectory with FOS >= threshold and within the limits was found.
    iterations : int
        QP solves at this horizon.
    min_fos : float
        Best (largest) minimum FOS over the output samples and edges of the iterates
        at this horizon.
    reason : str
    """

    knots: int
    duration_s: float
    success: bool
    iterations: int
    min_fos: float
    reason: str


@dataclass(frozen=True, eq=False)
class SQPResult(RefinementOutcome):
    """Result of :func:`~fosplan.planning.sqp.sqp`.

    Attributes
    ----------
    status : RefineStatus
    reason : str
    trajectory : Trajectory or None
        SUCCESS: the shortest feasible horizon's trajectory, samples every ``dt``,
        checked against the limits, with its predicted FOS (T, 4) attached.
    min_fos : float
        Smallest FOS of ``trajectory`` (NaN without one).
    knot_step_s : float
        ``h``, s.
    horizons : tuple of SQPHorizon
        Every horizon tried, in order.
    iterations : int
        QP solves in total.
    problem_builds : int
        CVXPY problems constructed (1: built once, re-solved with new parameters).
    fos_evaluations : int
        Calls of the FOS function.
    initial_stretch : float
        Uniform time scale applied to the time-optimal trajectory for the start.
    compute_time_s : float
        Wall time, s.
    """

    status: RefineStatus
    reason: str
    trajectory: Trajectory | None
    min_fos: float
    knot_step_s: float
    horizons: tuple[SQPHorizon, ...]
    iterations: int
    problem_builds: int
    fos_evaluations: int
    initial_stretch: float
    compute_time_s: float = 0.0


# ------------------------------------------------------------------ the start


def checked_start(path: GeometricPath, limits: JointLimits, fos: FOSFunction,
                  initial: TimingResult | None, *, need_sample: bool,
                  **timing: Any) -> TimingResult:
    """The time-optimal timing a refinement starts from, validated with the FOS function.

    Parameters
    ----------
    path : GeometricPath
        The joint path to refine.
    limits : JointLimits
        Joint velocity (rad/s) and acceleration (rad/s^2) limits.
    fos : FOSFunction
        The FOS function (only checked to be callable).
    initial : TimingResult or None
        The time-optimal timing of ``path`` under ``limits``; computed with
        :func:`~fosplan.planning.timing.time_optimal` when None.
    need_sample : bool
        The refinement uses ``initial.sample`` (the output samples with ``s``).
    **timing
        Keyword arguments of :func:`~fosplan.planning.timing.time_optimal`, when it
        is called.

    Returns
    -------
    TimingResult
        A successful timing with a profile (and a sample if ``need_sample``).

    Raises
    ------
    ValidationError
        ``fos`` is not callable, ``initial`` is not a TimingResult or did not succeed.
    """
    if not callable(fos):
        raise ValidationError(f"fos = {fos!r} is not callable as fos(t, q, qd, qdd)")
    if initial is None:
        initial = time_optimal(path, limits, **timing)
    if not isinstance(initial, TimingResult):
        raise ValidationError(f"initial = {initial!r} must be a TimingResult")
    if (not initial.success or initial.profile is None
            or (need_sample and initial.sample is None)):
        raise ValidationError(f"initial timing did not succeed: {initial.reason}")
    return initial
