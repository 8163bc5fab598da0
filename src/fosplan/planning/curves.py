"""Geometric paths over a path parameter ``s`` in [0, 1]: TCP poses and joint positions.

:class:`CartesianPath` turns the waypoints of a :class:`~fosplan.planning.task.TransportTask`
into a C2 curve of TCP poses; :class:`JointPath` is a C2 cubic spline ``q(s)`` through
joint positions at knots, with the interface toppra expects of a geometric path
(``path(s, order)``, ``dof``, ``path_interval``). :func:`~fosplan.planning.paths.joint_path`
builds the second from the first with inverse kinematics.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike
from scipy.interpolate import CubicSpline
from scipy.spatial.transform import Rotation, RotationSpline

from fosplan.core.checks import (
    as_array,
    check_increasing,
    check_positive,
    kernel_input,
    readonly,
)
from fosplan.core.compiled import NUMBA_AVAILABLE
from fosplan.errors import ShapeError, ValidationError
from fosplan.planning.task import TransportTask

#: The compiled spline kernel can run (:mod:`fosplan.planning.spline_kernel` needs numba).
_HAS_NUMBA = NUMBA_AVAILABLE

__all__ = [
    "DEFAULT_ROTATION_LENGTH_M",
    "CartesianPath",
    "JointPath",
]

logger = logging.getLogger(__name__)

#: Length that one radian of TCP rotation counts for when the path parameter is spread
#: over the waypoints, m/rad (see :class:`CartesianPath`).
DEFAULT_ROTATION_LENGTH_M = 0.1


# -------------------------------------------------------------------- Cartesian path


@dataclass(frozen=True, eq=False)
class CartesianPath:
    """A C2 curve of TCP poses through the waypoints of a task, over ``s`` in [0, 1].

    The waypoints sit at knots ``s_k`` spread in proportion to the pose distance
    ``|p_{k+1} - p_k| + rotation_length_m * angle(R_k^T R_{k+1})``. Positions follow a
    cubic spline through the waypoints (scipy ``CubicSpline``, not-a-knot ends),
    orientations a rotation spline (scipy ``RotationSpline``, C2 in the rotation
    vector). With two waypoints this is the straight line with linear position and
    slerp rotation, both at constant rate in ``s``; with three it is a parabola, with
    four a cubic (via points are passed without stopping).

    Parameters
    ----------
    task : TransportTask
        The waypoints.
    rotation_length_m : float, default ``DEFAULT_ROTATION_LENGTH_M``
        Length that one radian of rotation counts for when spreading the knots, m/rad.
    """

    task: TransportTask
    rotation_length_m: float = DEFAULT_ROTATION_LENGTH_M
    knots: np.ndarray = field(init=False)
    _position: CubicSpline = field(init=False, repr=False)
    _rotation: RotationSpline = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if not isinstance(self.task, TransportTask):
            raise ValidationError(f"task = {self.task!r} must be a TransportTask")
        rho = check_positive("rotation_length_m", self.rotation_length_m, unit="m/rad",
                             strict=False)
        object.__setattr__(self, "rotation_length_m", rho)
        p, R = self.task.positions, self.task.rotations
        steps = np.linalg.norm(np.diff(p, axis=0), axis=1)
        angles = Rotation.from_matrix(np.einsum("kji,kjl->kil", R[:-1], R[1:])).magnitude()
        lengths = steps + rho * angles
        if (lengths <= 0).any():  # only possible for rho = 0 and a pure rotation
            k = int(np.argmax(lengths <= 0))
            raise ValidationError(
                f"waypoints {k} and {k + 1} differ only in orientation; give "
                "rotation_length_m > 0 m/rad"
            )
        knots = np.concatenate([[0.0], np.cumsum(lengths)]) / lengths.sum()
        knots[-1] = 1.0
        object.__setattr__(self, "knots", readonly(knots))
        object.__setattr__(self, "_position", CubicSpline(knots, p, axis=0))
        object.__setattr__(self, "_rotation", RotationSpline(knots, Rotation.from_matrix(R)))

    def _s(self, s: ArrayLike) -> tuple[np.ndarray, bool]:
        a = np.asarray(s, dtype=np.float64)
        if a.ndim > 1:
            raise ShapeError.expected("s", a.shape, "() or (N,)")
        if not np.isfinite(a).all() or (a < -1e-9).any() or (a > 1 + 1e-9).any():
            raise ValidationError(f"s must lie in [0, 1], got range [{a.min():g}, {a.max():g}]")
        return np.clip(np.atleast_1d(a), 0.0, 1.0), a.ndim == 0

    def pose(self, s: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """TCP position and orientation at path parameter ``s``.

        Parameters
        ----------
        s : float or ndarray, shape (N,)
            Path parameter in [0, 1].

        Returns
        -------
        position : ndarray, shape (3,) or (N, 3)
            TCP origin in the base frame, m.
        rotation : ndarray, shape (3, 3) or (N, 3, 3)
            TCP orientation.
        """
        x, scalar = self._s(s)
        p = self._position(x)
        R = self._rotation(x).as_matrix()
        return (p[0], R[0]) if scalar else (p, R)

    def rates(self, s: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Derivatives of the pose with respect to ``s``.

        Returns
        -------
        dp_ds : ndarray, shape (3,) or (N, 3)
            Position derivative, m per unit s.
        omega_s : ndarray, shape (3,) or (N, 3)
            Angular rate, rad per unit s (scipy ``RotationSpline`` first derivative).
        """
        x, scalar = self._s(s)
        v = self._position(x, 1)
        w = self._rotation(x, 1)
        return (v[0], w[0]) if scalar else (v, w)

    def measures(self, n: int = 4001) -> tuple[float, float]:
        """Length of the position curve (m) and total turned angle (rad), by quadrature.

        Both are integrals of the rates over ``s`` (trapezoid rule on ``n`` samples).
        """
        s = np.linspace(0.0, 1.0, int(n))
        v, w = self.rates(s)
        return (float(np.trapezoid(np.linalg.norm(v, axis=1), s)),
                float(np.trapezoid(np.linalg.norm(w, axis=1), s)))


# ------------------------------------------------------------------------ joint path


@dataclass(frozen=True, eq=False)
class JointPath:
    """A C2 joint-space path ``q(s)``, ``s`` in [0, 1], with toppra's path interface.

    A cubic spline (scipy ``CubicSpline``, not-a-knot ends) through joint positions at
    knots ``s``. Calling the path as ``path(s, order)`` evaluates ``q``, ``dq/ds`` or
    ``d2q/ds2``; ``dof`` and ``path_interval`` complete what
    ``toppra.interpolator.AbstractGeometricPath`` asks for, so a ``JointPath`` can be
    handed to toppra directly.

    Parameters
    ----------
    s : ndarray, shape (M,)
        Knots, strictly increasing from 0 to 1 (M >= 2).
    q : ndarray, shape (M, n)
        Joint positions at the knots, rad.
    name : str, optional
        Name of the task the path follows.
    cartesian : CartesianPath, optional
        The TCP path that ``q(s)`` was fitted to (the reference for accuracy checks).
    """

    s: np.ndarray
    q: np.ndarray
    name: str = ""
    cartesian: CartesianPath | None = None
    _spline: CubicSpline = field(init=False, repr=False)

    def __post_init__(self) -> None:
        s = np.array(as_array("s", self.s, (None,)))
        if s.shape[0] < 2:
            raise ShapeError(f"s has {s.shape[0]} knot(s); a path needs at least 2")
        if abs(s[0]) > 1e-12 or abs(s[-1] - 1.0) > 1e-12:
            raise ValidationError(f"knots must run from 0 to 1, got [{s[0]:.9g}, {s[-1]:.9g}]")
        check_increasing("knots", s, symbol="s")
        s[0], s[-1] = 0.0, 1.0
        q = as_array("q", self.q, (s.shape[0], None), unit="rad")
        if self.cartesian is not None and not isinstance(self.cartesian, CartesianPath):
            raise ValidationError(f"cartesian = {self.cartesian!r} must be a CartesianPath")
        object.__setattr__(self, "s", readonly(s))
        object.__setattr__(self, "q", q)
        object.__setattr__(self, "_spline", CubicSpline(s, q, axis=0))

    # toppra's AbstractGeometricPath interface -----------------------------------

    def __call__(self, s: ArrayLike, order: int = 0) -> np.ndarray:
        """Joint positions (rad), or their derivatives along ``s`` (rad per unit s^order).

        Parameters
        ----------
        s : float or ndarray, shape (N,)
            Path parameter in [0, 1].
        order : {0, 1, 2, 3}
            Derivative order.

        Returns
        -------
        ndarray, shape (n,) or (N, n)
        """
        if order not in (0, 1, 2, 3):
            raise ValidationError(f"order = {order!r} must be 0, 1, 2 or 3")
        a = np.asarray(s, dtype=np.float64)
        if a.ndim > 1:
            raise ShapeError.expected("s", a.shape, "() or (N,)")
        if a.size and (not np.isfinite(a).all() or a.min() < -1e-9 or a.max() > 1 + 1e-9):
            raise ValidationError(f"s must lie in [0, 1], got range [{a.min():g}, {a.max():g}]")
        return self._spline(np.clip(a, 0.0, 1.0), order)

    def derivatives(self, s: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``path(s, 0)``, ``path(s, 1)`` and ``path(s, 2)`` in one pass.

        Parameters
        ----------
        s : ndarray, shape (N,)
            Path parameter in [0, 1].

        Returns
        -------
        q, dq, ddq : ndarray, shape (N, n)
            Joint positions (rad) and their first and second derivatives along ``s``;
            the values of :meth:`__call__` to round-off, computed by the compiled
            kernel of :mod:`fosplan.planning.spline_kernel` when numba is installed.
        """
        a = np.asarray(s, dtype=np.float64)
        if a.ndim != 1:
            raise ShapeError.expected("s", a.shape, "(N,)")
        if not _HAS_NUMBA:
            return self(a, 0), self(a, 1), self(a, 2)
        if a.size and (not np.isfinite(a).all() or a.min() < -1e-9 or a.max() > 1 + 1e-9):
            raise ValidationError(f"s must lie in [0, 1], got range [{a.min():g}, {a.max():g}]")
        from fosplan.planning.spline_kernel import spline_derivatives

        return spline_derivatives(*self.spline_pieces, np.clip(a, 0.0, 1.0))

    @property
    def spline_pieces(self) -> tuple[np.ndarray, np.ndarray]:
        """The spline as pieces: knots (M,) and coefficients (4, M - 1, n), highest power
        first in powers of ``s - knot`` (scipy's ``PPoly.x`` and ``PPoly.c``), as
        read-only views (the path's own arrays)."""
        return kernel_input(self._spline.x), kernel_input(self._spline.c)

    @property
    def dof(self) -> int:
        """Number of joints n."""
        return int(self.q.shape[1])

    @property
    def path_interval(self) -> np.ndarray:
        """``[0, 1]``: the range of ``s``."""
        return np.array([0.0, 1.0])

    @property
    def waypoints(self) -> tuple[np.ndarray, np.ndarray]:
        """The knots ``s`` (M,) and joint positions ``q`` (M, n), rad."""
        return self.s, self.q

    def eval(self, s: ArrayLike) -> np.ndarray:
        """``path(s, 0)``: joint positions, rad."""
        return self(s, 0)

    def evald(self, s: ArrayLike) -> np.ndarray:
        """``path(s, 1)``: dq/ds, rad."""
        return self(s, 1)

    def evaldd(self, s: ArrayLike) -> np.ndarray:
        """``path(s, 2)``: d2q/ds2, rad."""
        return self(s, 2)

    def __repr__(self) -> str:
        return f"JointPath({self.name!r}, {self.s.shape[0]} knots, {self.dof} joints)"
