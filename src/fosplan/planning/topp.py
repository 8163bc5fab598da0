"""The calls into toppra (TOPP-RA) shared by the time-optimal timing and the FOS re-timing.

toppra 0.6.10 (H. Pham and Q.-C. Pham, "A New Approach to Time-Optimal Path
Parameterization Based on Reachability Analysis", IEEE T-RO 34(3), 2018) is imported
lazily, on the first call of a function here: it imports matplotlib.

- :func:`joint_limit_constraints`: joint velocity and acceleration limits as toppra
  constraints (acceleration with interpolation discretization).
- :func:`fixed_constraint`, :func:`cut_constraint`: constraints with given stage
  parameters (a constraint discretised once on a grid; the FOS cuts of
  :mod:`fosplan.planning.retime`).
- :func:`solve_rest_to_rest`: one TOPP-RA solve from ``sd = 0`` to ``sd = 0`` with the
  ``ParametrizeConstAccel`` time law, and :func:`profile_from_velocities`, which turns
  its grid velocities into a :class:`~fosplan.planning.profile.PathProfile`.
"""

from __future__ import annotations

import functools
import logging
from typing import Any, Final

import numpy as np

from fosplan.core.limits import JointLimits
from fosplan.errors import ValidationError
from fosplan.planning.profile import GeometricPath, PathProfile

__all__ = [
    "SOLVERS",
    "constraint_rows",
    "cut_constraint",
    "fixed_constraint",
    "joint_limit_constraints",
    "profile_from_velocities",
    "return_codes",
    "solve_rest_to_rest",
    "solve_rows",
]

logger = logging.getLogger(__name__)


@functools.cache
def _toppra() -> Any:
    """Import toppra lazily (it imports matplotlib) and define the constraint classes."""
    import toppra.algorithm
    import toppra.constraint
    from toppra.constraint import DiscretizationType, LinearConstraint

    class FixedConstraint(LinearConstraint):
        """A linear constraint whose (already discretised) parameters are given."""

        def __init__(self, params: tuple[Any, ...], identical: bool, scheme: Any) -> None:
            super().__init__()
            self._params = params
            self.identical = identical
            self.set_discretization_type(scheme)

        def compute_constraint_params(self, path: Any, gridpoints: Any, *args: Any,
                                      **kwargs: Any) -> tuple[Any, ...]:
            return self._params

    class CutConstraint(LinearConstraint):
        """FOS cuts ``a_i u + b_i x <= beta_i`` per stage (collocation)."""

        def __init__(self, a: np.ndarray, b: np.ndarray, beta: np.ndarray) -> None:
            super().__init__()
            self._a, self._b, self._c = a, b, -beta
            k = a.shape[1]
            self._F = np.eye(k)
            self._g = np.zeros(k)
            self.identical = True
            self.set_discretization_type(DiscretizationType.Collocation)

        def compute_constraint_params(self, path: Any, gridpoints: Any, *args: Any,
                                      **kwargs: Any) -> tuple[Any, ...]:
            return self._a, self._b, self._c, self._F, self._g, None, None

    class LimitsVelocityConstraint(toppra.constraint.JointVelocityConstraint):
        """toppra's joint velocity constraint, built without its constructor's messages.

        ``JointVelocityConstraint.__init__`` formats every joint's limits through
        numpy's array printing (about 1 ms for 7 joints); the scaling search builds a
        pair of constraints per scale it tries. The attributes and the inherited
        ``compute_constraint_params`` are toppra's own (tested against its constructor).
        """

        def __init__(self, vlim: np.ndarray) -> None:
            LinearConstraint.__init__(self)
            self.vlim = np.array(vlim, dtype=float)
            self.dof = self.vlim.shape[0]
            self._format_string = _limits_text("Velocity limit", self.vlim)

    class LimitsAccelerationConstraint(toppra.constraint.JointAccelerationConstraint):
        """toppra's joint acceleration constraint (interpolation), without the messages."""

        def __init__(self, alim: np.ndarray) -> None:
            LinearConstraint.__init__(self)
            self.alim = np.array(alim, dtype=float)
            self.dof = self.alim.shape[0]
            self.set_discretization_type(DiscretizationType.Interpolation)
            self._format_string = _limits_text("Acceleration limit", self.alim)
            self.identical = True

    return (toppra, FixedConstraint, CutConstraint, LimitsVelocityConstraint,
            LimitsAccelerationConstraint)


def _limits_text(title: str, lim: np.ndarray) -> str:
    """The limits as toppra's constraints describe them in their repr (plain floats)."""
    rows = "".join(f"      J{i + 1}: [{lo!r} {hi!r}]\n" for i, (lo, hi) in enumerate(lim.tolist()))
    return f"    {title}: \n{rows}"


def joint_limit_constraints(limits: JointLimits) -> list[Any]:
    """toppra's ``JointVelocityConstraint`` and ``JointAccelerationConstraint`` for ``limits``.

    Parameters
    ----------
    limits : JointLimits
        Velocity (rad/s) and acceleration (rad/s^2) limits, symmetric about 0.

    Returns
    -------
    list
        The velocity constraint and the acceleration constraint (interpolation
        discretization), in that order: a new list of constraint objects shared by
        every call with the same limits (toppra's constructors format the limits
        into their check messages, about 2 ms a pair; the objects hold the limits
        only and are not changed by a solve).
    """
    return list(_joint_limit_constraints(limits.velocity.tobytes(),
                                         limits.acceleration.tobytes()))


@functools.lru_cache(maxsize=32)
def _joint_limit_constraints(velocity: bytes, acceleration: bytes) -> tuple[Any, Any]:
    """The constraints of :func:`joint_limit_constraints`, by the limits' bytes."""
    velocity_constraint, acceleration_constraint = _toppra()[3:5]
    vel = np.frombuffer(velocity, dtype=np.float64)
    acc = np.frombuffer(acceleration, dtype=np.float64)
    if not (np.all(vel > 0) and np.all(acc > 0)):
        # JointLimits holds positive limits; toppra's constructors refuse the others
        raise ValidationError("joint velocity and acceleration limits must be positive, "
                              f"got {vel.tolist()} rad/s and {acc.tolist()} rad/s^2")
    return (velocity_constraint(np.column_stack([-vel, vel])),
            acceleration_constraint(np.column_stack([-acc, acc])))


def fixed_constraint(constraint: Any, path: GeometricPath, grid: np.ndarray) -> Any:
    """``constraint`` discretised once on ``grid``: its parameters no longer recomputed.

    Parameters
    ----------
    constraint : toppra.constraint.LinearConstraint
        The constraint to freeze.
    path : GeometricPath
        The path it is evaluated on.
    grid : ndarray, shape (N,)
        The TOPP-RA grid points in ``s``.

    Returns
    -------
    toppra.constraint.LinearConstraint
        A constraint with the same parameters, discretization and ``identical`` flag.
    """
    fixed = _toppra()[1]
    return fixed(constraint.compute_constraint_params(path, grid), constraint.identical,
                 constraint.get_discretization_type())


def cut_constraint(a: np.ndarray, b: np.ndarray, beta: np.ndarray) -> Any:
    """Linear cuts ``a_i u + b_i x <= beta_i`` per stage as a toppra constraint.

    Parameters
    ----------
    a, b, beta : ndarray, shape (N, k)
        Per stage ``i`` (grid point) ``k`` cuts on ``u = sdd`` and ``x = sd^2`` (both
        1/s^2), collocation discretization; a row ``0 u + 0 x <= 1`` is no cut.

    Returns
    -------
    toppra.constraint.LinearConstraint
    """
    cut = _toppra()[2]
    return cut(a, b, beta)


def return_codes() -> Any:
    """toppra's ``ParameterizationReturnCode`` enum."""
    return _toppra()[0].algorithm.ParameterizationReturnCode


#: Solvers of :func:`solve_rest_to_rest`: the compiled reachability kernel
#: (:mod:`fosplan.planning.reachability`) and toppra's own solver wrappers.
SOLVERS: Final = ("compiled", "seidel", "hotqpoases")


def solve_rest_to_rest(constraints: list[Any], path: GeometricPath, grid: np.ndarray, *,
                       solver_wrapper: str = "compiled") -> tuple[Any, Any]:
    """One TOPP-RA solve of ``path`` on ``grid`` from rest to rest.

    Parameters
    ----------
    constraints : list of toppra constraints
        What the solve respects (canonical linear constraints for "compiled").
    path : GeometricPath
        The path to time.
    grid : ndarray, shape (N,)
        Grid points in ``s``.
    solver_wrapper : {"compiled", "seidel", "hotqpoases"}, default "compiled"
        "compiled": the reachability analysis of :mod:`fosplan.planning.reachability`
        on the constraints' own parameters (the same velocities as "seidel", to 1e-14
        on the shipped paths, about 25 times faster); otherwise the toppra solver
        wrapper of that name (toppra's own algorithm, the reference).

    Returns
    -------
    sd : ndarray, shape (N,) or None
        toppra's path velocities at the grid points, 1/s (None when it failed).
    code : ParameterizationReturnCode
        toppra's return code (see :func:`return_codes`).
    """
    if solver_wrapper not in SOLVERS:
        raise ValidationError(f"solver_wrapper = {solver_wrapper!r} is not one of {SOLVERS}")
    toppra = _toppra()[0]
    if solver_wrapper == "compiled":
        return solve_rows(constraint_rows(constraints, path, grid), grid)
    instance = toppra.algorithm.TOPPRA(constraints, path, gridpoints=grid,
                                       solver_wrapper=solver_wrapper,
                                       parametrizer="ParametrizeConstAccel")
    _, sd, _ = instance.compute_parameterization(0.0, 0.0)  # rest to rest
    return sd, instance.problem_data.return_code


def constraint_rows(constraints: list[Any], path: GeometricPath, grid: np.ndarray
                    ) -> tuple[np.ndarray, ...]:
    """The rows and bounds of toppra constraints on ``grid``, for :func:`solve_rows`.

    Parameters
    ----------
    constraints : list of toppra canonical linear constraints
    path : GeometricPath
    grid : ndarray, shape (N,)

    Returns
    -------
    tuple of ndarray
        ``(A, B, C, low, high)`` of :func:`fosplan.planning.reachability.stage_rows`.
    """
    from fosplan.planning.reachability import stage_rows

    grid = np.asarray(grid, dtype=np.float64)
    params = [c.compute_constraint_params(path, grid) for c in constraints]
    return stage_rows(params, [bool(c.identical) for c in constraints], grid.shape[0])


def solve_rows(rows: tuple[np.ndarray, ...], grid: np.ndarray, *,
               cuts: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
               ) -> tuple[Any, Any]:
    """One compiled TOPP-RA solve, rest to rest, of the rows of :func:`constraint_rows`.

    Parameters
    ----------
    rows : tuple of ndarray
        ``(A, B, C, low, high)`` on ``grid``.
    grid : ndarray, shape (N,)
        Grid points in ``s``.
    cuts : tuple of ndarray, optional
        ``(a, b, beta)`` of shape (N, k): further rows ``a u + b x <= beta`` (the
        collocation cuts of :func:`cut_constraint`, without building the constraint).

    Returns
    -------
    sd, code
        As :func:`solve_rest_to_rest`.
    """
    from fosplan.planning.reachability import OK, UNCONTROLLABLE, reachability

    A, B, C, low, high = rows
    if cuts is not None:
        a, b, beta = cuts
        A, B, C = np.hstack([A, a]), np.hstack([B, b]), np.hstack([C, -beta])
    sd, state = reachability(A, B, C, low, high, np.asarray(grid, dtype=np.float64))
    codes = _toppra()[0].algorithm.ParameterizationReturnCode
    code = (codes.Ok if state == OK else codes.FailUncontrollable
            if state == UNCONTROLLABLE else codes.ErrUnknown)
    return (sd if state == OK else None), code


def profile_from_velocities(grid: np.ndarray, sd: Any) -> PathProfile | str:
    """The :class:`PathProfile` of toppra's grid velocities, or why they are unusable.

    toppra reaches ``sd = 0`` at both ends up to round-off; the profile is rest to rest
    exactly (negative round-off is clipped to 0 as well).

    Parameters
    ----------
    grid : ndarray, shape (N,)
        Grid points in ``s``.
    sd : array_like, shape (N,)
        Path velocities at the grid points, 1/s.

    Returns
    -------
    PathProfile or str
        The profile, or the reason (non-finite or otherwise invalid velocities).
    """
    sd = np.asarray(sd, dtype=np.float64)
    if not np.isfinite(sd).all():
        return "toppra returned non-finite path velocities"
    sd = np.maximum(sd, 0.0)
    sd[0] = sd[-1] = 0.0
    try:
        return PathProfile(grid, sd)
    except ValidationError as exc:
        return f"toppra's velocities are unusable: {exc}"
