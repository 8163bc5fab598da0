"""Kinematics of the KUKA LBR iiwa 7 R800 with a suction-gripper TCP (pinocchio underneath).

Every array method is vectorised over time: a joint array of shape ``(7,)`` gives one
sample without a time axis, shape ``(T, 7)`` gives ``T`` samples with a leading ``T``
axis. All quantities are in the robot base frame, SI units (m, rad, s).
"""

from __future__ import annotations

import itertools
import logging
import math
import operator
import os
from importlib import resources
from typing import Any, Final

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from fosplan.core.checks import as_array, check_finite, check_positive, kernel_input
from fosplan.core.compiled import NUMBA_AVAILABLE
from fosplan.core.io import read_bounded_bytes
from fosplan.core.limits import JointLimits
from fosplan.core.motion import TcpMotion
from fosplan.errors import FileFormatError, ShapeError, ValidationError
from fosplan.robot.ik import IKResult, solve_ik

__all__ = [
    "ACCELERATION_RAMP_TIME_S",
    "DEFAULT_TCP_OFFSET_M",
    "IIWA7_ACCELERATION_LIMITS_DEG_S2",
    "IIWA7_FLANGE_FRAME",
    "IIWA7_JERK_LIMITS_DEG_S3",
    "JERK_RAMP_TIME_S",
    "KINEMATICS",
    "MAX_URDF_BYTES",
    "Robot",
]

logger = logging.getLogger(__name__)

#: Package resource holding the shipped URDF.
URDF_RESOURCE = "iiwa7.urdf"

#: Largest URDF read, bytes: 10 MB (the shipped one is 9 kB; a description with inline
#: meshes is not a kinematic model).
MAX_URDF_BYTES: Final = 10_000_000

#: Distance from the flange face to the suction-cup face along flange z, m.
DEFAULT_TCP_OFFSET_M = 0.10

#: Time in which each joint reaches its datasheet velocity limit from rest, s. KUKA
#: publishes no joint acceleration limits; this is fosplan's choice (docs/robot.md).
ACCELERATION_RAMP_TIME_S = 0.25

#: Joint acceleration limits, deg/s^2: datasheet velocity limit
#: (98, 98, 100, 130, 140, 180, 180 deg/s) divided by ACCELERATION_RAMP_TIME_S.
IIWA7_ACCELERATION_LIMITS_DEG_S2 = (392.0, 392.0, 400.0, 520.0, 560.0, 720.0, 720.0)

#: Time in which each joint's acceleration goes from 0 to its limit, s. KUKA publishes no
#: jerk limits either; 0.1 s is fosplan's choice (docs/robot.md), used only when a
#: jerk-limited output is asked for (``fosplan plan --jerk-limit``).
JERK_RAMP_TIME_S = 0.1

#: Joint jerk limits, deg/s^3: IIWA7_ACCELERATION_LIMITS_DEG_S2 / JERK_RAMP_TIME_S.
IIWA7_JERK_LIMITS_DEG_S3 = tuple(a / JERK_RAMP_TIME_S for a in IIWA7_ACCELERATION_LIMITS_DEG_S2)

#: Back ends of :meth:`Robot.tcp_motion` (the constructor's ``kinematics``).
KINEMATICS: Final = ("auto", "pinocchio", "kernel")

#: Flange frame of the shipped URDF.
IIWA7_FLANGE_FRAME = "iiwa_flange"

_TCP_FRAME = "tcp"
_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def _load_model(urdf: str | os.PathLike[str] | None) -> tuple[pin.Model, str]:
    """Parse the shipped URDF, or the file ``urdf``, into a pinocchio model.

    Returns the model and where it came from (for messages and ``describe``).
    """
    if urdf is None:
        source = resources.files("fosplan.robot").joinpath(URDF_RESOURCE)
        where = f"fosplan.robot/{URDF_RESOURCE}"
        try:
            xml = source.read_text(encoding="utf-8")
        except OSError as exc:  # a broken installation
            raise FileFormatError(where, f"cannot read the robot description: {exc}") from None
    else:
        where = str(urdf)
        raw = read_bounded_bytes(urdf, MAX_URDF_BYTES, "robot description (URDF)")
        try:
            xml = raw.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise FileFormatError(where, f"is not UTF-8 text: {exc}") from None
    try:
        return pin.buildModelFromXML(xml), where
    except (RuntimeError, ValueError) as exc:
        raise FileFormatError(where, f"not a valid URDF: {exc}") from None


def _limit_array(name: str, value: ArrayLike | None, n: int, unit: str,
                 default: np.ndarray | None, where: str) -> np.ndarray:
    """A per-joint rate limit: ``value`` if given, else ``default``; positive and finite."""
    if value is None:
        if default is None or not (np.isfinite(default).all() and (default > 0).all()):
            raise ValidationError(
                f"{where} gives no positive {name} limit for every joint ({default}); "
                f"pass {name}_limits ({unit}, shape ({n},))")
        return np.asarray(default, dtype=np.float64)
    a = as_array(f"{name}_limits", value, (n,), unit=unit)
    if (a <= 0).any():
        i = int(np.argmax(a <= 0))
        raise ValidationError(f"{name}_limits[{i}] = {a[i]:g} {unit} must be > 0 {unit}")
    return a


class Robot:
    """A 7-joint arm with a suction gripper, kinematics by pinocchio (default: KUKA iiwa 7).

    The TCP frame sits ``tcp_offset_m`` along flange z (the suction-cup face) and has
    the flange's orientation: its z axis points out of the suction face. A level package
    held from above therefore has TCP rotation ``Rx(180 deg)`` (rpy ``[180, 0, 0]`` deg,
    extrinsic xyz) in the base frame. For the shipped iiwa 7 R800, at the zero
    configuration the arm stands straight up along base z and the TCP is at
    ``z = 1.266 m + tcp_offset_m``.

    Parameters
    ----------
    tcp_offset_m : float, default 0.10
        Distance from the flange face to the suction-cup face along flange z, m (>= 0).
    acceleration_limits : array_like, shape (n,), optional
        Joint acceleration limits, rad/s^2. Default for the shipped URDF:
        ``IIWA7_ACCELERATION_LIMITS_DEG_S2`` converted to rad/s^2 (datasheet velocity
        limit reached in 0.25 s); for another URDF: its velocity limits divided by
        ``ACCELERATION_RAMP_TIME_S``.
    urdf : path-like, optional
        Robot description to load instead of the shipped iiwa 7 (read bounded,
        :data:`MAX_URDF_BYTES`; only its kinematics and limits are used).
    flange_frame : str, default "iiwa_flange"
        The URDF frame the TCP is offset from.
    velocity_limits : array_like, shape (n,), optional
        Joint velocity limits, rad/s; default the URDF's.
    jerk_limits : array_like, shape (n,), optional
        Joint jerk limits, rad/s^3; default the acceleration limits divided by
        ``JERK_RAMP_TIME_S`` (for the shipped URDF, ``IIWA7_JERK_LIMITS_DEG_S3``).
    name : str, optional
        Name in messages and ``describe()``; default "KUKA LBR iiwa 7 R800" for the
        shipped URDF, else the URDF's robot name.
    kinematics : {"auto", "pinocchio", "kernel"}, default "auto"
        Back end of :meth:`tcp_motion`: the compiled chain recursion of
        :mod:`fosplan.robot.chain_kernel` (a serial chain of revolute joints, numba
        installed; "auto" takes it when it applies) or pinocchio, the reference.

    Notes
    -----
    A ``Robot`` owns one ``pinocchio.Data`` scratch buffer that every call reuses, so one
    instance must not be used from several threads at once.
    """

    def __init__(
        self,
        *,
        tcp_offset_m: float = DEFAULT_TCP_OFFSET_M,
        acceleration_limits: ArrayLike | None = None,
        urdf: str | os.PathLike[str] | None = None,
        flange_frame: str = IIWA7_FLANGE_FRAME,
        velocity_limits: ArrayLike | None = None,
        jerk_limits: ArrayLike | None = None,
        name: str | None = None,
        kinematics: str = "auto",
    ) -> None:
        if kinematics not in KINEMATICS:
            raise ValidationError(f"kinematics = {kinematics!r}; valid: {', '.join(KINEMATICS)}")
        self._tcp_offset_m = check_positive("tcp_offset_m", tcp_offset_m, unit="m", strict=False)
        model, where = _load_model(urdf)
        self._urdf_source = where
        self._flange_frame = str(flange_frame)
        flange_id = model.getFrameId(self._flange_frame)
        if flange_id >= len(model.frames):
            frames = [str(f.name) for f in model.frames][:40]
            raise FileFormatError(where, f"has no frame named {self._flange_frame!r} "
                                         f"(flange_frame); its frames: {frames}")
        flange = model.frames[flange_id]
        # TCP = flange translated by tcp_offset_m along flange z, same orientation.
        placement = flange.placement * pin.SE3(np.eye(3), np.array([0.0, 0.0, self._tcp_offset_m]))
        self._tcp_id = model.addFrame(
            pin.Frame(_TCP_FRAME, flange.parentJoint, flange_id, placement, pin.FrameType.OP_FRAME)
        )
        self._tcp_parent = int(flange.parentJoint)
        self._model = model
        self._data = model.createData()
        self._n = int(model.nq)
        if self._n < 1 or self._n != int(model.nv):
            raise FileFormatError(where, f"has nq = {self._n}, nv = {int(model.nv)}: fosplan "
                                         "needs revolute or prismatic joints only (nq = nv >= 1)")
        self._joint_names = tuple(str(n) for n in list(model.names)[1:])
        self._name = (str(name) if name is not None
                      else "KUKA LBR iiwa 7 R800" if urdf is None else str(model.name))

        vel = _limit_array("velocity", velocity_limits, self._n, "rad/s",
                           np.array(model.velocityLimit, dtype=np.float64), where)
        if acceleration_limits is None and urdf is None and velocity_limits is None:
            acc = np.deg2rad(np.asarray(IIWA7_ACCELERATION_LIMITS_DEG_S2, dtype=np.float64))
        else:
            acc = _limit_array("acceleration", acceleration_limits, self._n, "rad/s^2",
                               vel / ACCELERATION_RAMP_TIME_S, where)
        jerk = _limit_array("jerk", jerk_limits, self._n, "rad/s^3", acc / JERK_RAMP_TIME_S,
                            where)
        lower = np.array(model.lowerPositionLimit, dtype=np.float64)
        upper = np.array(model.upperPositionLimit, dtype=np.float64)
        if not (np.isfinite(lower).all() and np.isfinite(upper).all()):
            raise FileFormatError(where, "gives a joint without finite position limits "
                                         "(continuous joints are not supported)")
        self._limits = JointLimits(lower=lower, upper=upper, velocity=vel, acceleration=acc,
                                   names=self._joint_names, jerk=jerk)
        self._reach_centre_m, self._reach_m = self._reach_sphere()
        self._chain = self._serial_chain() if kinematics != "pinocchio" else None
        if kinematics == "kernel" and self._chain is None:
            raise ValidationError("kinematics = 'kernel' needs numba and a serial chain of "
                                  f"revolute joints; {where} is not one (or numba is missing)")
        logger.debug(
            "loaded %s: %d joints, tcp offset %.4f m", model.name, self._n, self._tcp_offset_m
        )

    @classmethod
    def iiwa7(
        cls,
        *,
        tcp_offset_m: float = DEFAULT_TCP_OFFSET_M,
        acceleration_limits: ArrayLike | None = None,
    ) -> Robot:
        """Load the shipped KUKA LBR iiwa 7 R800 (same as ``Robot(...)``)."""
        return cls(tcp_offset_m=tcp_offset_m, acceleration_limits=acceleration_limits)

    # ------------------------------------------------------------------ properties

    @property
    def n_joints(self) -> int:
        """Number of joints (7 for the iiwa)."""
        return self._n

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Joint names in the URDF, base to flange."""
        return self._joint_names

    @property
    def limits(self) -> JointLimits:
        """Position (rad), velocity (rad/s), acceleration (rad/s^2) and jerk (rad/s^3) limits."""
        return self._limits

    @property
    def tcp_offset_m(self) -> float:
        """Distance from the flange face to the TCP along flange z, m."""
        return self._tcp_offset_m

    @property
    def urdf_source(self) -> str:
        """Where the robot description comes from (package resource or file path)."""
        return self._urdf_source

    @property
    def name(self) -> str:
        """The robot's name (messages, ``describe()``)."""
        return self._name

    @property
    def reach_m(self) -> float:
        """Upper bound on the distance from the shoulder (joint 2 axis) to the TCP, m."""
        return self._reach_m

    @property
    def pinocchio_model(self) -> pin.Model:
        """The underlying pinocchio model (with the TCP frame added). Do not mutate."""
        return self._model

    def __repr__(self) -> str:
        return f"Robot({self._name!r}, tcp_offset_m={self._tcp_offset_m:g})"

    # ------------------------------------------------------------------ validation

    def _joint_array(self, field: str, value: object, unit: str) -> tuple[np.ndarray, bool]:
        """Return ``value`` as a C-contiguous ``(T, n)`` float64 array and whether it was 1-D."""
        try:
            a = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ValidationError(f"{field} is not numeric: {exc}") from None
        if a.ndim not in (1, 2) or a.shape[-1] != self._n:
            raise ShapeError.expected(field, a.shape, f"({self._n},) or (T, {self._n})")
        check_finite(field, a, unit=unit)
        single = a.ndim == 1
        return np.ascontiguousarray(a.reshape(-1, self._n)), single

    def _joint_arrays(self, *items: tuple[str, object, str]) -> tuple[list[np.ndarray], bool]:
        """Validate several joint arrays that must share one shape."""
        arrays: list[np.ndarray] = []
        shapes: list[tuple[int, ...]] = []
        single = False
        for k, (field, value, unit) in enumerate(items):
            a, one = self._joint_array(field, value, unit)
            if k == 0:
                single = one
            shapes.append(np.shape(value))
            if k > 0 and (one != single or a.shape != arrays[0].shape):
                raise ShapeError(
                    f"{field} has shape {tuple(shapes[-1])}, expected the shape of "
                    f"{items[0][0]} {tuple(shapes[0])}"
                )
            arrays.append(a)
        return arrays, single

    # ------------------------------------------------------------------ kinematics

    def tcp_pose(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """TCP position and orientation in the base frame.

        Parameters
        ----------
        q : ndarray, shape (7,) or (T, 7)
            Joint positions, rad.

        Returns
        -------
        position : ndarray, shape (3,) or (T, 3)
            TCP origin, m.
        rotation : ndarray, shape (3, 3) or (T, 3, 3)
            TCP orientation; columns are the TCP axes in the base frame.
        """
        Q, single = self._joint_array("q", q, "rad")
        model, data, fid = self._model, self._data, self._tcp_id
        fk, place = pin.forwardKinematics, pin.updateFramePlacement
        T = Q.shape[0]
        pos = np.empty((T, 3))
        rot = np.empty((T, 3, 3))
        for k in range(T):
            fk(model, data, Q[k])
            M = place(model, data, fid)
            pos[k] = M.translation
            rot[k] = M.rotation
        return (pos[0], rot[0]) if single else (pos, rot)

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """Frame Jacobian of the TCP, LOCAL_WORLD_ALIGNED convention.

        Maps joint velocities to the TCP twist expressed in base-frame axes at the TCP
        origin: ``[v; omega] = J(q) qd``.

        Parameters
        ----------
        q : ndarray, shape (7,) or (T, 7)
            Joint positions, rad.

        Returns
        -------
        J : ndarray, shape (6, 7) or (T, 6, 7)
            Rows 0-2: linear velocity of the TCP origin per joint rate, m/rad (m/s per
            rad/s); rows 3-5: angular velocity per joint rate, rad/rad.
        """
        Q, single = self._joint_array("q", q, "rad")
        model, data, fid = self._model, self._data, self._tcp_id
        jac = pin.computeFrameJacobian
        T = Q.shape[0]
        out = np.empty((T, 6, self._n))
        for k in range(T):
            out[k] = jac(model, data, Q[k], fid, _LWA)
        return out[0] if single else out

    def jacobian_dot_qdot(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Drift term ``Jdot(q, qd) qd`` of the TCP acceleration.

        This is the TCP acceleration at ``qdd = 0``: the linear part is the classical
        acceleration of the TCP origin (it includes the ``omega x v`` term), the angular
        part the angular acceleration, both in base-frame axes.

        Parameters
        ----------
        q : ndarray, shape (7,) or (T, 7)
            Joint positions, rad.
        qd : ndarray, same shape as ``q``
            Joint velocities, rad/s.

        Returns
        -------
        drift : ndarray, shape (6,) or (T, 6)
            ``[linear m/s^2, angular rad/s^2]``.
        """
        (Q, V), single = self._joint_arrays(("q", q, "rad"), ("qd", qd, "rad/s"))
        zero = np.zeros(self._n)
        out = self._accelerations(Q, V, None, zero)
        return out[0] if single else out

    def tcp_velocity(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """TCP twist ``J(q) qd`` in base-frame axes.

        Parameters
        ----------
        q : ndarray, shape (7,) or (T, 7)
            Joint positions, rad.
        qd : ndarray, same shape as ``q``
            Joint velocities, rad/s.

        Returns
        -------
        twist : ndarray, shape (6,) or (T, 6)
            ``[linear m/s, angular rad/s]``; the linear part is the velocity of the TCP
            origin.
        """
        (Q, V), single = self._joint_arrays(("q", q, "rad"), ("qd", qd, "rad/s"))
        model, data, fid = self._model, self._data, self._tcp_id
        fk, vel = pin.forwardKinematics, pin.getFrameVelocity
        T = Q.shape[0]
        out = np.empty((T, 6))
        for k in range(T):
            fk(model, data, Q[k], V[k])
            out[k] = vel(model, data, fid, _LWA).vector
        return out[0] if single else out

    def tcp_acceleration(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """TCP acceleration ``J(q) qdd + Jdot(q, qd) qd`` in base-frame axes.

        Parameters
        ----------
        q : ndarray, shape (7,) or (T, 7)
            Joint positions, rad.
        qd : ndarray, same shape as ``q``
            Joint velocities, rad/s.
        qdd : ndarray, same shape as ``q``
            Joint accelerations, rad/s^2.

        Returns
        -------
        acceleration : ndarray, shape (6,) or (T, 6)
            Rows ``[0:3]``: classical linear acceleration of the TCP origin (second time
            derivative of its position), m/s^2; ``[3:6]``: angular acceleration, rad/s^2.
        """
        (Q, V, A), single = self._joint_arrays(
            ("q", q, "rad"), ("qd", qd, "rad/s"), ("qdd", qdd, "rad/s^2")
        )
        out = self._accelerations(Q, V, A, None)
        return out[0] if single else out

    def _accelerations(
        self, Q: np.ndarray, V: np.ndarray, A: np.ndarray | None, a_const: np.ndarray | None
    ) -> np.ndarray:
        """Classical TCP accelerations for validated ``(T, n)`` arrays (A or a constant)."""
        model, data, fid = self._model, self._data, self._tcp_id
        fk, acc = pin.forwardKinematics, pin.getFrameClassicalAcceleration
        T = Q.shape[0]
        out = np.empty((T, 6))
        for k in range(T):
            fk(model, data, Q[k], V[k], a_const if A is None else A[k])
            out[k] = acc(model, data, fid, _LWA).vector
        return out

    def tcp_motion(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> TcpMotion:
        """TCP pose, twist and classical acceleration along a joint trajectory.

        Parameters
        ----------
        q : ndarray, shape (T, 7) or (7,)
            Joint positions, rad. A single sample is returned as ``T = 1``.
        qd : ndarray, same shape as ``q``
            Joint velocities, rad/s.
        qdd : ndarray, same shape as ``q``
            Joint accelerations, rad/s^2.

        Returns
        -------
        TcpMotion
            Position (T, 3) m, rotation (T, 3, 3), linear velocity (T, 3) m/s, angular
            velocity (T, 3) rad/s, classical linear acceleration (T, 3) m/s^2, angular
            acceleration (T, 3) rad/s^2, all in the base frame.
        """
        pos, rot, twist, accel = self.tcp_kinematics(q, qd, qdd)
        return TcpMotion(position=pos, rotation=rot, linear_velocity=twist[:, :3],
                         angular_velocity=twist[:, 3:], linear_acceleration=accel[:, :3],
                         angular_acceleration=accel[:, 3:])

    def tcp_kinematics(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`tcp_motion` as plain arrays, for callers that read them in a kernel.

        Parameters
        ----------
        q, qd, qdd : ndarray, shape (T, 7) or (7,)
            Joint positions (rad), velocities (rad/s) and accelerations (rad/s^2),
            finite (checked).

        Returns
        -------
        position : ndarray, shape (T, 3)
            TCP origin, m.
        rotation : ndarray, shape (T, 3, 3)
            TCP orientation (columns: the TCP axes in the base frame).
        twist : ndarray, shape (T, 6)
            Linear (m/s) then angular (rad/s) velocity, base axes.
        acceleration : ndarray, shape (T, 6)
            Classical linear (m/s^2) then angular (rad/s^2) acceleration, base axes.

        All four are new C-contiguous float64 arrays.
        """
        (Q, V, A), _ = self._joint_arrays(
            ("q", q, "rad"), ("qd", qd, "rad/s"), ("qdd", qdd, "rad/s^2")
        )
        if self._chain is not None:
            from fosplan.robot.chain_kernel import chain_motion

            pos, rot, twist, accel = chain_motion(*self._chain, kernel_input(Q),
                                                  kernel_input(V), kernel_input(A))
            return pos, rot, twist, accel
        model, data, fid = self._model, self._data, self._tcp_id
        fk, place = pin.forwardKinematics, pin.updateFramePlacement
        vel, acc = pin.getFrameVelocity, pin.getFrameClassicalAcceleration
        T = Q.shape[0]
        pos = np.empty((T, 3))
        rot = np.empty((T, 3, 3))
        twist = np.empty((T, 6))
        accel = np.empty((T, 6))
        for k in range(T):
            fk(model, data, Q[k], V[k], A[k])
            M = place(model, data, fid)
            pos[k] = M.translation
            rot[k] = M.rotation
            twist[k] = vel(model, data, fid, _LWA).vector
            accel[k] = acc(model, data, fid, _LWA).vector
        return pos, rot, twist, accel

    def _pose_jacobian(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Position (3,), rotation (3, 3) and Jacobian (6, n) at one validated ``q``."""
        model, data, fid = self._model, self._data, self._tcp_id
        J = pin.computeFrameJacobian(model, data, q, fid, _LWA)
        M = pin.updateFramePlacement(model, data, fid)
        return M.translation.copy(), M.rotation.copy(), J

    def _serial_chain(self) -> tuple[np.ndarray, ...] | None:
        """The chain arrays of :func:`~fosplan.robot.chain_kernel.chain_motion`, or None.

        None unless numba is installed, every joint is a revolute one (one position,
        one velocity) and the child of the previous one, and the TCP hangs on the last.
        """
        if not NUMBA_AVAILABLE:
            return None
        model = self._model
        n = self._n
        if model.njoints != n + 1 or self._tcp_parent != n:
            return None
        data = model.createData()
        q0 = pin.neutral(model)
        rot_x, pos_x, axes = np.empty((n, 3, 3)), np.empty((n, 3)), np.empty((n, 3))
        for i in range(1, n + 1):
            joint = model.joints[i]
            if model.parents[i] != i - 1 or joint.nq != 1 or joint.nv != 1:
                return None
            S = pin.computeJointJacobian(model, data, q0, i)[:, joint.idx_v]
            if np.abs(S[:3]).max() > 1e-12 or abs(np.linalg.norm(S[3:]) - 1.0) > 1e-12:
                return None  # not a revolute joint about a unit axis
            placement = model.jointPlacements[i]
            rot_x[i - 1], pos_x[i - 1] = placement.rotation, placement.translation
            axes[i - 1] = S[3:]
        tcp = model.frames[self._tcp_id].placement
        return (np.ascontiguousarray(rot_x), np.ascontiguousarray(pos_x),
                np.ascontiguousarray(axes), np.ascontiguousarray(tcp.rotation),
                np.ascontiguousarray(tcp.translation))

    def _reach_sphere(self) -> tuple[np.ndarray, float]:
        """Shoulder centre (joint 2 origin, on the joint 1 axis) and reach to the TCP, m.

        The chain from joint 2 to the TCP is a sequence of rigid offsets between joint
        origins, so by the triangle inequality the TCP stays within the sum of their
        lengths from the joint 2 origin, which joint 1 leaves fixed.
        """
        model, data = self._model, self._data
        pin.forwardKinematics(model, data, pin.neutral(model))
        pin.updateFramePlacements(model, data)
        origins = [data.oMi[j].translation.copy() for j in range(2, model.njoints)]
        origins.append(data.oMf[self._tcp_id].translation.copy())
        reach = float(sum(np.linalg.norm(b - a) for a, b in itertools.pairwise(origins)))
        return origins[0], reach

    # ------------------------------------------------------------------ inverse kinematics

    def ik(
        self,
        position: np.ndarray,
        rotation: np.ndarray,
        *,
        q0: np.ndarray | None = None,
        rng: np.random.Generator | int | None = None,
        max_iter: int = 100,
        tol_pos: float = 1e-9,
        tol_rot: float = 1e-9,
        restarts: int = 20,
    ) -> IKResult:
        """Joint positions that put the TCP at a pose, within the joint limits.

        Damped least squares (Levenberg-Marquardt with adaptive damping) on the pose
        error; every step is projected onto the position limits, and joints that sit at a
        limit with the step pointing outward are frozen for that step. The first attempt
        starts from ``q0``; up to ``restarts`` more start from configurations drawn
        uniformly inside the limits with ``rng``.

        Parameters
        ----------
        position : array_like, shape (3,)
            Target TCP origin in the base frame, m.
        rotation : array_like, shape (3, 3)
            Target TCP orientation (a rotation matrix; deviations from orthonormality up
            to 1e-6 are projected away).
        q0 : array_like, shape (7,), optional
            Initial guess, rad, inside the position limits. Default: the pick posture
            ``(0, 45, 0, -90, 0, 45, 0)`` deg (TCP pointing down in front of the robot).
        rng : numpy.random.Generator or int, optional
            Source of the restart configurations; an int seeds ``default_rng``. ``None``
            uses seed 0, so results are reproducible. The global random state is never
            used.
        max_iter : int, default 100
            Iteration budget of each attempt (each trial step counts).
        tol_pos : float, default 1e-9
            Position tolerance, m.
        tol_rot : float, default 1e-9
            Orientation tolerance (angle of ``R_target R(q)^T``), rad.
        restarts : int, default 20
            Number of random restarts after the first attempt.

        Returns
        -------
        IKResult
            ``status`` SUCCESS, or a typed failure (UNREACHABLE, MAX_ITERATIONS, STALLED)
            with the best configuration found and its errors. An unreachable pose is a
            result, not an exception.

        Raises
        ------
        ShapeError, ValidationError
            Wrong shape, non-finite value, not a rotation matrix, bad solver settings.
        JointLimitError
            ``q0`` outside the position limits.
        """
        p_target = as_array("position", position, (3,), unit="m")
        r_target = _as_rotation("rotation", rotation)
        if q0 is None:
            q_start = np.deg2rad(np.array([0.0, 45.0, 0.0, -90.0, 0.0, 45.0, 0.0]))
        else:
            q_start = np.array(as_array("q0", q0, (self._n,), unit="rad"))
            self._limits.check(q_start)
        max_iter = _as_count("max_iter", max_iter, minimum=1)
        restarts = _as_count("restarts", restarts, minimum=0)
        tol_pos = check_positive("tol_pos", tol_pos, unit="m")
        tol_rot = check_positive("tol_rot", tol_rot, unit="rad")
        if rng is None:
            rng = np.random.default_rng(0)
        elif not isinstance(rng, np.random.Generator):
            try:
                rng = np.random.default_rng(operator.index(rng))
            except (TypeError, ValueError):
                raise ValidationError(
                    f"rng = {rng!r} must be a numpy.random.Generator, an int seed or None"
                ) from None
        distance = float(np.linalg.norm(p_target - self._reach_centre_m))
        return solve_ik(
            self._pose_jacobian,
            p_target,
            r_target,
            lower=self._limits.lower,
            upper=self._limits.upper,
            q_start=np.clip(q_start, self._limits.lower, self._limits.upper),
            rng=rng,
            max_iter=max_iter,
            tol_pos=tol_pos,
            tol_rot=tol_rot,
            restarts=restarts,
            distance_m=distance,
            reach_m=self._reach_m,
        )

    # ------------------------------------------------------------------ description

    def describe(self) -> dict[str, Any]:
        """JSON-serialisable summary: joints, limits in degree and SI units, TCP offset.

        Returns
        -------
        dict
            Keys ``model``, ``urdf``, ``n_joints``, ``tcp_frame``, ``tcp_offset_m``,
            ``reach_m``, ``acceleration_limits_note``, ``jerk_limits_note`` and ``joints``
            (one dict per joint with ``name``, ``lower_deg``, ``upper_deg``,
            ``velocity_deg_s``, ``acceleration_deg_s2``, ``jerk_deg_s3``, ``lower_rad``,
            ``upper_rad``, ``velocity_rad_s``, ``acceleration_rad_s2``, ``jerk_rad_s3``).
        """
        lim = self._limits
        joints = []
        for j, name in enumerate(self._joint_names):
            joints.append(
                {
                    "name": name,
                    "lower_deg": math.degrees(lim.lower[j]),
                    "upper_deg": math.degrees(lim.upper[j]),
                    "velocity_deg_s": math.degrees(lim.velocity[j]),
                    "acceleration_deg_s2": math.degrees(lim.acceleration[j]),
                    "jerk_deg_s3": math.degrees(lim.jerk[j]) if lim.jerk is not None else None,
                    "lower_rad": float(lim.lower[j]),
                    "upper_rad": float(lim.upper[j]),
                    "velocity_rad_s": float(lim.velocity[j]),
                    "acceleration_rad_s2": float(lim.acceleration[j]),
                    "jerk_rad_s3": float(lim.jerk[j]) if lim.jerk is not None else None,
                }
            )
        return {
            "model": self._name,
            "urdf": self.urdf_source,
            "n_joints": self._n,
            "tcp_frame": f"{_TCP_FRAME}: {self._tcp_offset_m:g} m along {self._flange_frame} z",
            "tcp_offset_m": self._tcp_offset_m,
            "reach_m": self._reach_m,
            "acceleration_limits_note": (
                "not published by KUKA; datasheet velocity limit reached in "
                f"{ACCELERATION_RAMP_TIME_S:g} s (docs/robot.md)"
            ),
            "jerk_limits_note": (
                "not published by KUKA; acceleration limit reached in "
                f"{JERK_RAMP_TIME_S:g} s (docs/robot.md)"
            ),
            "joints": joints,
        }


def _as_rotation(field: str, value: object, *, atol: float = 1e-6) -> np.ndarray:
    """Validate a rotation matrix and return its nearest exact rotation, shape (3, 3)."""
    R = as_array(field, value, (3, 3))
    err = float(np.abs(R.T @ R - np.eye(3)).max())
    if err > atol:
        raise ValidationError(
            f"{field} is not a rotation matrix: max |R^T R - I| = {err:.3g} exceeds {atol:g}"
        )
    det = float(np.linalg.det(R))
    if det < 0:
        raise ValidationError(
            f"{field} is a reflection: det = {det:.6g}, expected +1 (a proper rotation)"
        )
    u, _, vt = np.linalg.svd(R)
    return u @ vt


def _as_count(field: str, value: object, *, minimum: int) -> int:
    """Return ``value`` as an int >= ``minimum`` (bools and floats are rejected)."""
    if isinstance(value, bool):
        raise ValidationError(f"{field} = {value!r} must be an integer >= {minimum}")
    try:
        n = operator.index(value)  # type: ignore[arg-type]
    except TypeError:
        raise ValidationError(f"{field} = {value!r} must be an integer >= {minimum}") from None
    if n < minimum:
        raise ValidationError(f"{field} = {n} is outside the valid range [{minimum}, inf)")
    return int(n)
