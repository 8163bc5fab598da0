"""Transport tasks (TCP waypoints) and their geometric paths in Cartesian and joint space.

A :class:`TransportTask` is a list of TCP poses in the robot base frame: the first is
the start, the last the goal, any in between are via points. :class:`CartesianPath`
turns it into a C2 curve of poses over a path parameter ``s`` in [0, 1];
:func:`joint_path` follows that curve with inverse kinematics, every solve seeded by
the previous solution so that the arm stays on one IK branch, and fits a C2 cubic
spline ``q(s)`` through the solutions: a :class:`JointPath`, which has the interface
toppra expects of a geometric path (``path(s, order)``, ``dof``, ``path_interval``).

The task file format (``docs/planning.md``)::

    {"name": "tau1",
     "description": "optional free text",
     "waypoints": [{"position_m": [x, y, z], "rpy_deg": [roll, pitch, yaw]}, ...]}

``rpy_deg`` are extrinsic x-y-z angles (``Rotation.from_euler("xyz", rpy, degrees=True)``)
of the TCP frame, whose z axis points out of the suction face.
"""

from __future__ import annotations

import enum
import json
import logging
import math
import os
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from scipy.interpolate import CubicSpline
from scipy.spatial.transform import Rotation, RotationSpline

from fosplan.core._checks import as_array, check_positive, readonly
from fosplan.core.io import atomic_write
from fosplan.errors import FileFormatError, ShapeError, ValidationError
from fosplan.robot import Robot

__all__ = [
    "DEFAULT_ROTATION_LENGTH_M",
    "POSITION_BOUND_M",
    "CartesianPath",
    "JointPath",
    "JointPathResult",
    "PathStatus",
    "TransportTask",
    "joint_path",
    "list_tasks",
    "load_task",
    "resolve_task",
]

logger = logging.getLogger(__name__)

#: Largest |coordinate| a task position may have, m. The iiwa 7 reaches about 0.8 m
#: from its shoulder; a value beyond 2 m is a unit mistake (millimetres), not a pose.
POSITION_BOUND_M = 2.0

#: Largest |angle| in ``rpy_deg``, deg.
_ANGLE_BOUND_DEG = 360.0

#: Length that one radian of TCP rotation counts for when the path parameter is spread
#: over the waypoints, m/rad (see :class:`CartesianPath`).
DEFAULT_ROTATION_LENGTH_M = 0.1

#: Waypoint keys and what they hold (used in error messages).
_WAYPOINT_KEYS = {
    "position_m": "TCP position x, y, z in the base frame, m",
    "rpy_deg": "TCP orientation, extrinsic x-y-z angles, deg",
}
_TASK_KEYS = {"name", "description", "waypoints"}
_NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")

#: Two consecutive waypoints closer than this (m and rad) coincide.
_SAME_POSE = 1e-6

#: Where the shipped tasks live (package resource folder of fosplan.planning).
_TASK_FOLDER = "tasks"


# ---------------------------------------------------------------------------- tasks


def _as_rotations(field_name: str, R: np.ndarray, atol: float = 1e-6) -> np.ndarray:
    """Validate a stack of rotation matrices (K, 3, 3); return the nearest exact ones."""
    out = np.empty_like(R)
    for k, Rk in enumerate(R):
        err = float(np.abs(Rk.T @ Rk - np.eye(3)).max())
        if err > atol:
            raise ValidationError(
                f"{field_name}[{k}] is not a rotation matrix: max |R^T R - I| = {err:.3g} "
                f"exceeds {atol:g}"
            )
        det = float(np.linalg.det(Rk))
        if det < 0:
            raise ValidationError(
                f"{field_name}[{k}] is a reflection: det = {det:.6g}, expected +1"
            )
        u, _, vt = np.linalg.svd(Rk)
        out[k] = u @ vt
    return out


@dataclass(frozen=True, eq=False)
class TransportTask:
    """TCP waypoints of one transport, in the robot base frame.

    Parameters
    ----------
    name : str
        Task name (letters, digits, ``_``, ``-``, ``.``), e.g. ``"tau1"``.
    positions : ndarray, shape (K, 3)
        TCP origins, m, K >= 2: start, via points, goal (read-only).
    rotations : ndarray, shape (K, 3, 3)
        TCP orientations; columns are the TCP axes in the base frame (read-only,
        projected onto exact rotations).
    description : str, optional
        Free text (what the task is for).

    Raises
    ------
    ShapeError, ValidationError
        Wrong shapes, non-finite values, positions beyond ``POSITION_BOUND_M``, not a
        rotation, fewer than two waypoints or two consecutive waypoints that coincide.
    """

    name: str
    positions: np.ndarray
    rotations: np.ndarray
    description: str = ""

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not _NAME_RE.match(self.name):
            raise ValidationError(
                f"name = {self.name!r} must be a non-empty string of letters, digits, "
                "'_', '-' or '.'"
            )
        if not isinstance(self.description, str):
            raise ValidationError(f"description = {self.description!r} must be a string")
        p = as_array("positions", self.positions, (None, 3), unit="m")
        k = p.shape[0]
        if k < 2:
            raise ShapeError(
                f"positions has {k} waypoint(s); a task needs at least 2 (start and goal)"
            )
        big = np.abs(p) > POSITION_BOUND_M
        if big.any():
            i, j = (int(x) for x in np.argwhere(big)[0])
            raise ValidationError.out_of_range(
                f"positions[{i}][{j}]", float(p[i, j]), lower=-POSITION_BOUND_M,
                upper=POSITION_BOUND_M, unit="m",
            )
        R = _as_rotations("rotations", np.array(as_array("rotations", self.rotations, (k, 3, 3))))
        for i in range(k - 1):
            dp = float(np.linalg.norm(p[i + 1] - p[i]))
            dth = float(Rotation.from_matrix(R[i].T @ R[i + 1]).magnitude())
            if dp < _SAME_POSE and dth < _SAME_POSE:
                raise ValidationError(
                    f"waypoints {i} and {i + 1} coincide (|dp| = {dp:.3g} m, rotation "
                    f"{dth:.3g} rad); consecutive waypoints must differ"
                )
        object.__setattr__(self, "positions", p)
        object.__setattr__(self, "rotations", readonly(R))

    # ------------------------------------------------------------------ properties

    @property
    def n_waypoints(self) -> int:
        """Number of waypoints K (start, via points, goal)."""
        return int(self.positions.shape[0])

    @property
    def rpy_deg(self) -> np.ndarray:
        """Orientations as extrinsic x-y-z angles, shape (K, 3), deg."""
        return Rotation.from_matrix(self.rotations).as_euler("xyz", degrees=True)

    @property
    def straight_distance_m(self) -> float:
        """Distance from the start to the goal TCP position, m."""
        return float(np.linalg.norm(self.positions[-1] - self.positions[0]))

    @property
    def rotation_angle_deg(self) -> float:
        """Angle of the rotation from the start to the goal orientation, deg."""
        rel = Rotation.from_matrix(self.rotations[0].T @ self.rotations[-1])
        return math.degrees(float(rel.magnitude()))

    def __repr__(self) -> str:
        return (
            f"TransportTask({self.name!r}, {self.n_waypoints} waypoints, "
            f"{self.straight_distance_m:.3f} m, {self.rotation_angle_deg:.1f} deg)"
        )

    # ------------------------------------------------------------------ JSON form

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> TransportTask:
        """Build a task from its JSON form.

        Parameters
        ----------
        d : mapping
            ``{"name": str, ["description": str,] "waypoints": [{"position_m": [x, y, z],
            "rpy_deg": [r, p, y]}, ...]}`` with positions in m and extrinsic x-y-z angles
            in deg.

        Raises
        ------
        ValidationError
            The message names the offending key (``waypoints[2].rpy_deg[1]``), the
            value and the unit.
        """
        if not isinstance(d, Mapping):
            raise ValidationError(
                f"a task must be a JSON object with keys {sorted(_TASK_KEYS)}, got "
                f"{type(d).__name__}"
            )
        unknown = sorted(set(d) - _TASK_KEYS)
        if unknown:
            raise ValidationError(f"unknown task key(s) {unknown}; valid: {sorted(_TASK_KEYS)}")
        for key in ("name", "waypoints"):
            if key not in d:
                raise ValidationError(f"missing key {key!r}")
        name = d["name"]
        if not isinstance(name, str):
            raise ValidationError(f"name = {name!r} must be a string")
        description = d.get("description", "")
        if not isinstance(description, str):
            raise ValidationError(f"description = {description!r} must be a string")
        waypoints = d["waypoints"]
        if not isinstance(waypoints, list):
            raise ValidationError(
                f"waypoints must be a list of objects, got {type(waypoints).__name__}"
            )
        if len(waypoints) < 2:
            raise ValidationError(
                f"waypoints has {len(waypoints)} entr{'y' if len(waypoints) == 1 else 'ies'}; "
                "a task needs at least 2 (start and goal)"
            )
        positions, rpys = [], []
        for i, wp in enumerate(waypoints):
            where = f"waypoints[{i}]"
            if not isinstance(wp, Mapping):
                raise ValidationError(
                    f"{where} must be an object with keys {sorted(_WAYPOINT_KEYS)}, got "
                    f"{type(wp).__name__}"
                )
            extra = sorted(set(wp) - set(_WAYPOINT_KEYS))
            if extra:
                raise ValidationError(
                    f"{where}: unknown key(s) {extra}; a waypoint has exactly "
                    + ", ".join(f"{k!r} ({what})" for k, what in _WAYPOINT_KEYS.items())
                    + "; the unit is part of the key"
                )
            for key, what in _WAYPOINT_KEYS.items():
                if key not in wp:
                    raise ValidationError(f"{where}: missing key {key!r} ({what})")
            positions.append(_numbers(f"{where}.position_m", wp["position_m"], "m",
                                      POSITION_BOUND_M, "positions are in metres"))
            rpys.append(_numbers(f"{where}.rpy_deg", wp["rpy_deg"], "deg", _ANGLE_BOUND_DEG,
                                 "angles are in degrees"))
        rotations = Rotation.from_euler("xyz", np.array(rpys), degrees=True).as_matrix()
        return cls(name, np.array(positions), rotations, description)

    def to_dict(self) -> dict[str, Any]:
        """The JSON form read by :meth:`from_dict` (floats round-trip exactly)."""
        d: dict[str, Any] = {"name": self.name}
        if self.description:
            d["description"] = self.description
        d["waypoints"] = [
            {"position_m": p.tolist(), "rpy_deg": r.tolist()}
            for p, r in zip(self.positions, self.rpy_deg, strict=True)
        ]
        return d

    @classmethod
    def read(cls, path: str | os.PathLike[str]) -> TransportTask:
        """Read a task JSON file.

        Raises
        ------
        FileFormatError
            Unreadable file, invalid JSON or any schema problem; the message names the
            file and the offending key, value and unit.
        """
        path = Path(path)
        try:
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise FileFormatError(path, f"cannot read the task file: {exc}") from None
        return cls._from_text(text, path)

    @classmethod
    def _from_text(cls, text: str, source: str | os.PathLike[str]) -> TransportTask:
        try:
            d = json.loads(text)
        except json.JSONDecodeError as exc:
            raise FileFormatError(source, f"not valid JSON: {exc}") from None
        try:
            return cls.from_dict(d)
        except ValidationError as exc:
            raise FileFormatError(source, str(exc)) from None

    def write(self, path: str | os.PathLike[str]) -> None:
        """Write :meth:`to_dict` as indented JSON, atomically."""
        text = json.dumps(self.to_dict(), indent=2, allow_nan=False)
        with atomic_write(path, "w", encoding="utf-8") as fh:
            fh.write(text + "\n")


def _numbers(field_name: str, value: object, unit: str, bound: float, hint: str) -> list[float]:
    """Validate a JSON list of three finite numbers within ``[-bound, bound]`` ``unit``."""
    if not isinstance(value, list) or len(value) != 3:
        got = f"{len(value)} values" if isinstance(value, list) else type(value).__name__
        raise ValidationError(f"{field_name} = {value!r} must be a list of 3 numbers "
                              f"({unit}), got {got}")
    out = []
    for j, x in enumerate(value):
        if isinstance(x, bool) or not isinstance(x, int | float):
            raise ValidationError(f"{field_name}[{j}] = {x!r} is not a number ({unit})")
        x = float(x)
        if not math.isfinite(x):
            raise ValidationError(f"{field_name}[{j}] = {x} {unit} is not finite")
        if abs(x) > bound:
            raise ValidationError(
                f"{field_name}[{j}] = {x:g} {unit} is outside the valid range "
                f"[{-bound:g}, {bound:g}] {unit} ({hint})"
            )
        out.append(x)
    return out


def list_tasks() -> tuple[str, ...]:
    """Names of the tasks shipped with fosplan (``fosplan/planning/tasks/*.json``), sorted."""
    folder = resources.files("fosplan.planning").joinpath(_TASK_FOLDER)
    names = [p.name[: -len(".json")] for p in folder.iterdir() if p.name.endswith(".json")]
    return tuple(sorted(names, key=lambda n: (len(n), n)))


def load_task(name: str) -> TransportTask:
    """A shipped task by name (``"tau1"`` ... ``"tau6"``; see :func:`list_tasks`).

    Raises
    ------
    ValidationError
        Unknown name (the message lists the shipped ones).
    FileFormatError
        The shipped file is broken (an installation problem).
    """
    names = list_tasks()
    if name not in names:
        raise ValidationError(f"task = {name!r} is not a shipped task; valid: {', '.join(names)}")
    source = resources.files("fosplan.planning").joinpath(_TASK_FOLDER, f"{name}.json")
    task = TransportTask._from_text(source.read_text(encoding="utf-8"), str(source))
    if task.name != name:
        raise FileFormatError(str(source), f"holds task {task.name!r}, expected {name!r}")
    return task


def resolve_task(task: TransportTask | str | os.PathLike[str]) -> TransportTask:
    """A task given as a :class:`TransportTask`, a shipped name or a path to a JSON file.

    A string that names a shipped task wins over a file of that name in the working
    directory; anything else is read as a path.

    Raises
    ------
    ValidationError
        Neither a shipped name nor an existing file.
    FileFormatError
        The file is not a valid task.
    """
    if isinstance(task, TransportTask):
        return task
    if isinstance(task, str) and task in list_tasks():
        return load_task(task)
    if not isinstance(task, str | os.PathLike):
        raise ValidationError(
            f"task = {task!r} must be a TransportTask, a shipped task name or a path"
        )
    path = Path(task)
    if not path.is_file():
        raise ValidationError(
            f"task = {str(task)!r} is neither a shipped task ({', '.join(list_tasks())}) nor "
            "an existing JSON file"
        )
    return TransportTask.read(path)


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
        ds = np.diff(s)
        if (ds <= 0).any():
            k = int(np.argmax(ds <= 0))
            raise ValidationError(
                f"knots must increase strictly: s[{k + 1}] = {s[k + 1]:.9g} <= s[{k}] = "
                f"{s[k]:.9g}"
            )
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


class PathStatus(enum.Enum):
    """Outcome of :func:`joint_path`."""

    #: Every pose of the Cartesian path was reached on one continuous IK branch.
    SUCCESS = "success"
    #: Inverse kinematics failed at some pose (out of reach or beyond joint limits).
    IK_FAILED = "ik_failed"
    #: The IK solution jumped (a branch change) between neighbouring poses, even after
    #: subdividing the step.
    JOINT_JUMP = "joint_jump"
    #: The joint spline leaves the position limits between knots.
    JOINT_LIMIT = "joint_limit"


@dataclass(frozen=True, eq=False)
class JointPathResult:
    """Result of :func:`joint_path`: the path or a typed reason why there is none.

    Parameters
    ----------
    status : PathStatus
        SUCCESS or the kind of failure.
    reason : str
        Human-readable explanation.
    path : JointPath or None
        The joint path (SUCCESS only).
    s_reached : float
        Largest path parameter up to which the IK walk succeeded (1 on success).
    max_knot_step_rad : float
        Largest joint change between neighbouring knots, rad (NaN without knots).
    limit_margin_rad : float
        Smallest distance of the joint spline to a position limit on a dense sample
        of ``s``, rad (negative: outside). NaN when no spline was fitted.
    tcp_error_m, tcp_error_rad : float
        Largest TCP position (m) and orientation (rad) error of the spline against the
        Cartesian path, at the midpoints between knots. NaN when no spline was fitted.
    """

    status: PathStatus
    reason: str
    path: JointPath | None
    s_reached: float
    max_knot_step_rad: float = math.nan
    limit_margin_rad: float = math.nan
    tcp_error_m: float = math.nan
    tcp_error_rad: float = math.nan

    def __post_init__(self) -> None:
        if not isinstance(self.status, PathStatus):
            raise ValidationError(
                f"status = {self.status!r} must be one of {[s.name for s in PathStatus]}"
            )
        if (self.status is PathStatus.SUCCESS) != (self.path is not None):
            raise ValidationError("a JointPathResult has a path exactly when it succeeded")

    @property
    def success(self) -> bool:
        """True when the path was built."""
        return self.status is PathStatus.SUCCESS


@dataclass(frozen=True)
class _WalkFailure:
    status: PathStatus
    reason: str
    s: float


def joint_path(
    robot: Robot,
    task: TransportTask | str | os.PathLike[str],
    *,
    q_seed: ArrayLike | None = None,
    max_step_m: float = 0.01,
    max_step_deg: float = 2.0,
    max_joint_step_deg: float = 5.0,
    max_subdivisions: int = 4,
    min_intervals: int = 20,
    rotation_length_m: float = DEFAULT_ROTATION_LENGTH_M,
    rng: np.random.Generator | int | None = None,
) -> JointPathResult:
    """Follow a task's Cartesian path with inverse kinematics and fit a C2 joint spline.

    1. The start pose is solved from ``q_seed`` (with the random restarts of
       :meth:`Robot.ik`, drawn from ``rng``).
    2. The path parameter is sampled uniformly, densely enough that the TCP moves at
       most ``max_step_m`` and turns at most ``max_step_deg`` between samples; each
       pose is solved from the previous solution without restarts, so the arm stays
       on one IK branch.
    3. A solve that fails, or whose joints move more than ``max_joint_step_deg`` from
       the previous sample, is retried on a halved step, up to ``max_subdivisions``
       times; if it still fails, the result is IK_FAILED or JOINT_JUMP.
    4. A cubic spline ``q(s)`` through the solutions gives the :class:`JointPath`; it is
       checked against the position limits on a dense sample (JOINT_LIMIT) and its TCP
       error against the Cartesian path is measured at the midpoints between knots.

    Parameters
    ----------
    robot : Robot
        Kinematics and joint limits.
    task : TransportTask, str or path-like
        A task, a shipped task name or a task JSON file (see :func:`resolve_task`).
    q_seed : array_like, shape (7,), optional
        Initial guess for the start pose, rad. Default: the IK default (the pick
        posture, TCP pointing down in front of the robot).
    max_step_m : float, default 0.01
        Largest TCP displacement between neighbouring IK samples, m.
    max_step_deg : float, default 2
        Largest TCP rotation between neighbouring IK samples, deg.
    max_joint_step_deg : float, default 5
        Largest change of any joint between neighbouring samples before the step is
        subdivided (and, at the finest subdivision, declared a jump), deg.
    max_subdivisions : int, default 4
        How many times a failing step may be halved.
    min_intervals : int, default 20
        Fewest intervals between IK samples.
    rotation_length_m : float, default ``DEFAULT_ROTATION_LENGTH_M``
        Knot spreading of the :class:`CartesianPath`, m/rad.
    rng : numpy.random.Generator or int, optional
        Random restarts of the start pose (see :meth:`Robot.ik`); None uses seed 0.

    Returns
    -------
    JointPathResult
        ``status`` SUCCESS with ``path``, or a typed failure with the path parameter
        reached and the reason. An unreachable task is a result, not an exception.

    Raises
    ------
    ValidationError, FileFormatError
        Invalid settings, an unknown task name, a broken task file.
    """
    task = resolve_task(task)
    max_step_m = check_positive("max_step_m", max_step_m, unit="m")
    max_step_rad = math.radians(check_positive("max_step_deg", max_step_deg, unit="deg"))
    max_joint_step = math.radians(
        check_positive("max_joint_step_deg", max_joint_step_deg, unit="deg"))
    for name, value, low in (("max_subdivisions", max_subdivisions, 0),
                             ("min_intervals", min_intervals, 1)):
        if isinstance(value, bool) or not isinstance(value, int) or value < low:
            raise ValidationError(f"{name} = {value!r} must be an integer >= {low}")
    cart = CartesianPath(task, rotation_length_m)

    # Sample count from the largest pose rate along s (dense finite sample of the rates).
    dense = np.linspace(0.0, 1.0, 2001)
    v, w = cart.rates(dense)
    rate = np.maximum(np.linalg.norm(v, axis=1) / max_step_m,
                      np.linalg.norm(w, axis=1) / max_step_rad)
    n_int = max(min_intervals, math.ceil(float(rate.max()) * 1.05))
    s_grid = np.linspace(0.0, 1.0, n_int + 1)

    p0, R0 = cart.pose(0.0)
    start = robot.ik(p0, R0, q0=None if q_seed is None else np.asarray(q_seed, float), rng=rng)
    if not start.success:
        return JointPathResult(PathStatus.IK_FAILED,
                               f"task {task.name!r}: start pose unreachable: {start.reason}",
                               None, 0.0)

    def solve(s_b: float, q_a: np.ndarray) -> np.ndarray | _WalkFailure:
        p, R = cart.pose(s_b)
        sol = robot.ik(p, R, q0=q_a, restarts=0)
        if not sol.success:
            return _WalkFailure(PathStatus.IK_FAILED, f"IK failed at s = {s_b:.6g}: "
                                f"{sol.reason}", s_b)
        dq = np.abs(sol.q - q_a)
        if dq.max() > max_joint_step:
            j = int(np.argmax(dq))
            return _WalkFailure(
                PathStatus.JOINT_JUMP,
                f"joint {j + 1} jumps by {math.degrees(dq[j]):.3g} deg at s = {s_b:.6g} "
                f"(more than max_joint_step_deg = {max_joint_step_deg:g} deg)", s_b)
        return np.array(sol.q)

    def walk(s_a: float, q_a: np.ndarray, s_b: float, depth: int
             ) -> tuple[list[tuple[float, np.ndarray]], _WalkFailure | None]:
        # Solve s_b from (s_a, q_a); on failure halve the step, up to max_subdivisions.
        q_b = solve(s_b, q_a)
        if not isinstance(q_b, _WalkFailure):
            return [(s_b, q_b)], None
        if depth >= max_subdivisions:
            return [], q_b
        s_m = 0.5 * (s_a + s_b)
        left, fail = walk(s_a, q_a, s_m, depth + 1)
        if fail is not None:
            return left, fail
        right, fail = walk(s_m, left[-1][1], s_b, depth + 1)
        return left + right, fail

    knots: list[tuple[float, np.ndarray]] = [(0.0, np.array(start.q))]
    for s_b in s_grid[1:]:
        pieces, fail = walk(knots[-1][0], knots[-1][1], float(s_b), 0)
        knots.extend(pieces)
        if fail is not None:
            logger.info("joint path of %s failed: %s", task.name, fail.reason)
            return JointPathResult(fail.status, f"task {task.name!r}: {fail.reason}", None,
                                   knots[-1][0])
    s_k = np.array([k[0] for k in knots])
    q_k = np.array([k[1] for k in knots])
    path = JointPath(s_k, q_k, task.name, cart)
    max_knot_step = float(np.abs(np.diff(q_k, axis=0)).max())

    # Position limits on a dense sample (8 per knot interval) and TCP error at midpoints.
    lim = robot.limits
    s_dense = np.linspace(0.0, 1.0, 8 * (len(s_k) - 1) + 1)
    q_dense = path(s_dense)
    margin = float(np.minimum(q_dense - lim.lower, lim.upper - q_dense).min())
    mid = 0.5 * (s_k[1:] + s_k[:-1])
    p_fk, R_fk = robot.tcp_pose(path(mid))
    p_ref, R_ref = cart.pose(mid)
    err_m = float(np.linalg.norm(p_fk - p_ref, axis=1).max())
    err_rad = float(Rotation.from_matrix(np.einsum("kji,kjl->kil", R_ref, R_fk))
                    .magnitude().max())
    if margin < 0:
        k, j = np.unravel_index(int(np.argmin(np.minimum(q_dense - lim.lower,
                                                         lim.upper - q_dense))), q_dense.shape)
        return JointPathResult(
            PathStatus.JOINT_LIMIT,
            f"task {task.name!r}: the joint spline leaves the limits of joint {j + 1} "
            f"({lim.names[j]}) at s = {s_dense[k]:.6g}: {math.degrees(q_dense[k, j]):.4g} deg "
            f"outside [{math.degrees(lim.lower[j]):.4g}, {math.degrees(lim.upper[j]):.4g}] deg",
            None, 1.0, max_knot_step, margin, err_m, err_rad)
    reason = (f"task {task.name!r}: {len(s_k)} knots, largest joint step "
              f"{math.degrees(max_knot_step):.3g} deg, limit margin {math.degrees(margin):.3g} "
              f"deg, TCP error {err_m:.2e} m / {math.degrees(err_rad):.2e} deg")
    logger.debug("joint path: %s", reason)
    return JointPathResult(PathStatus.SUCCESS, reason, path, 1.0, max_knot_step, margin,
                           err_m, err_rad)
