"""The swing model: the package content as a damped, base-driven two-axis pendulum.

The content (mass m, principal inertia I about its centre of mass) hangs from a pivot
fixed in the tool frame at ``p0`` (TCP frame, z out of the suction face, towards the
package) at distance ``L``. Two swing angles ``q = (a, b)`` turn it relative to the tool,
``R_rel = Ry(a) Rx(-b)``, so that its rod direction is

    u = R_rel e_z = (sin a cos b, sin b, cos a cos b)      (Eq. S1)

(``a`` swings the content towards TCP +x, ``b`` towards +y) and its centre of mass is
``r = p0 + L u``. A torsional spring ``K = diag(k_x, k_y)`` and a damper
``C = diag(c_x, c_y)`` act on ``q``. The tool frame moves with linear acceleration
``a_T``, angular velocity ``ω_T`` and angular acceleration ``α_T`` and sees gravity
``g_T``, all expressed in tool axes (:class:`ToolDrive`). Kane's equations give

    M(q) q̈ = -m J_r^T (a_T + α_T×r + ω_T×(ω_T×r) + 2 ω_T×ṙ + J̇_r q̇ - g_T)
             - J_b^T (I Ω̇_0 + Ω×IΩ) - K q - C q̇                   (Eq. S2-S5)

with every nonlinear term kept (docs/testbed.md, "Swing"). The mass matrix is diagonal,
``M = diag((m L^2 + I_y) cos^2 b + I_z sin^2 b, m L^2 + I_x)``.

This module holds the model's inputs (:class:`SwingParameters`, :class:`ToolDrive`)
and its equations (:func:`swing_dynamics`, :func:`swing_accelerations`,
:func:`swing_energy`); :mod:`fosplan.testbed.swing` integrates them and
:mod:`fosplan.testbed.loads` turns a swing into the loads on the gripper.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from fosplan.core.checks import as_array
from fosplan.errors import ShapeError, ValidationError

if TYPE_CHECKING:
    from fosplan.testbed.package import PackageInstance

__all__ = [
    "SwingConstants",
    "SwingParameters",
    "ToolDrive",
    "swing_accelerations",
    "swing_dynamics",
    "swing_energy",
]

logger = logging.getLogger(__name__)


# --------------------------------------------------------------------------- inputs


@dataclass(frozen=True, eq=False)
class SwingParameters:
    """Pendulum parameters of a batch of B experiments (all arrays read-only).

    Parameters
    ----------
    mass_kg : ndarray, shape (B,)
        Swinging mass m, kg (> 0).
    pivot_m : ndarray, shape (B, 3)
        Pivot p0 in the TCP frame, m.
    length_m : ndarray, shape (B,)
        Pivot to centre of mass, L, m (> 0).
    inertia_kgm2 : ndarray, shape (B, 3)
        Principal inertia about the centre of mass in body axes (x, y, z), kg·m^2 (>= 0).
    stiffness_nm_rad : ndarray, shape (B, 2)
        Torsional stiffness k_x, k_y of the swing angles a, b, N·m/rad (>= 0; ignored
        where ``locked``).
    damping_nms_rad : ndarray, shape (B, 2)
        Damping c_x, c_y, N·m·s/rad (>= 0).
    locked : ndarray of bool, shape (B,)
        True for rigid contents: the swing stays at q = 0.
    """

    mass_kg: np.ndarray
    pivot_m: np.ndarray
    length_m: np.ndarray
    inertia_kgm2: np.ndarray
    stiffness_nm_rad: np.ndarray
    damping_nms_rad: np.ndarray
    locked: np.ndarray

    def __post_init__(self) -> None:
        m = as_array("mass_kg", self.mass_kg, (None,), unit="kg")
        n = m.shape[0]
        if n < 1:
            raise ShapeError("mass_kg is empty; a batch needs at least one experiment")
        locked = np.asarray(self.locked, dtype=bool).reshape(-1)
        if locked.shape != (n,):
            raise ShapeError.expected("locked", np.shape(self.locked), f"({n},)")
        locked = locked.copy()
        locked.setflags(write=False)
        object.__setattr__(self, "locked", locked)
        object.__setattr__(self, "mass_kg", m)
        object.__setattr__(self, "pivot_m", as_array("pivot_m", self.pivot_m, (n, 3), unit="m"))
        object.__setattr__(self, "length_m", as_array("length_m", self.length_m, (n,), unit="m"))
        object.__setattr__(self, "inertia_kgm2",
                           as_array("inertia_kgm2", self.inertia_kgm2, (n, 3), unit="kg·m^2"))
        k = np.where(locked[:, None], 0.0, np.asarray(self.stiffness_nm_rad, dtype=np.float64))
        object.__setattr__(self, "stiffness_nm_rad",
                           as_array("stiffness_nm_rad", k, (n, 2), unit="N·m/rad"))
        object.__setattr__(self, "damping_nms_rad",
                           as_array("damping_nms_rad", self.damping_nms_rad, (n, 2),
                                    unit="N·m·s/rad"))
        for name in ("mass_kg", "length_m"):
            a = getattr(self, name)
            if (a <= 0).any():
                i = int(np.argmax(a <= 0))
                raise ValidationError(f"{name}[{i}] = {a[i]:g} must be > 0")
        for name in ("inertia_kgm2", "stiffness_nm_rad", "damping_nms_rad"):
            a = getattr(self, name)
            if (a < 0).any():
                idx = tuple(int(i) for i in np.argwhere(a < 0)[0])
                raise ValidationError(f"{name}{list(idx)} = {a[idx]:g} must be >= 0")

    @property
    def batch_size(self) -> int:
        """Number of experiments B."""
        return int(self.mass_kg.shape[0])

    @classmethod
    def from_instances(cls, instances: Sequence[PackageInstance]) -> SwingParameters:
        """Stack the pendulums of physical package instances (rigid ones are locked)."""
        if len(instances) == 0:
            raise ShapeError("no package instance given; a batch needs at least one")
        pivot = []
        for p in instances:
            cx, cy = p.content_center_xy_m
            pivot.append((cx, cy, p.pivot_depth_m))
        locked = np.array([p.rigid for p in instances])
        k = np.array([np.zeros(2) if p.rigid else p.swing_stiffness_nm_rad for p in instances])
        return cls(
            mass_kg=np.array([p.mass_kg for p in instances]),
            pivot_m=np.array(pivot),
            length_m=np.array([p.pivot_length_m for p in instances]),
            inertia_kgm2=np.array([p.inertia_kgm2 for p in instances]),
            stiffness_nm_rad=k,
            damping_nms_rad=np.array([p.swing_damping_nms_rad for p in instances]),
            locked=locked,
        )


@dataclass(frozen=True, eq=False)
class ToolDrive:
    """Motion of the tool frame, in its own axes, sampled at a uniform rate.

    Between samples the integrator interpolates linearly (no overshoot at acceleration
    steps of time-optimal trajectories); after the last sample the last values hold.

    Parameters
    ----------
    rate_hz : float
        Sample rate, Hz (240 Hz in the cell: the MoCap frame rate).
    gravity : ndarray, shape (B, K, 3)
        Gravity in tool axes, ``R^T g_base``, m/s^2.
    linear_acceleration : ndarray, shape (B, K, 3)
        Classical acceleration of the TCP origin in tool axes, ``R^T a``, m/s^2.
    angular_velocity : ndarray, shape (B, K, 3)
        ``R^T ω``, rad/s.
    angular_acceleration : ndarray, shape (B, K, 3)
        ``R^T α``, rad/s^2.
    """

    rate_hz: float
    gravity: np.ndarray
    linear_acceleration: np.ndarray
    angular_velocity: np.ndarray
    angular_acceleration: np.ndarray

    def __post_init__(self) -> None:
        rate = float(self.rate_hz)
        if not np.isfinite(rate) or rate <= 0:
            raise ValidationError(f"rate_hz = {rate:g} Hz must be > 0 Hz")
        object.__setattr__(self, "rate_hz", rate)
        g = as_array("gravity", self.gravity, (None, None, 3), unit="m/s^2")
        b, k = g.shape[:2]
        if k < 1:
            raise ShapeError("gravity has no sample")
        object.__setattr__(self, "gravity", g)
        for name, unit in (("linear_acceleration", "m/s^2"), ("angular_velocity", "rad/s"),
                           ("angular_acceleration", "rad/s^2")):
            object.__setattr__(self, name, as_array(name, getattr(self, name), (b, k, 3),
                                                    unit=unit))

    @property
    def batch_size(self) -> int:
        """Number of experiments B."""
        return int(self.gravity.shape[0])

    @property
    def n_samples(self) -> int:
        """Number of samples K."""
        return int(self.gravity.shape[1])

    @property
    def duration_s(self) -> float:
        """(K - 1) / rate, s."""
        return (self.n_samples - 1) / self.rate_hz

    @classmethod
    def from_rotations(cls, rate_hz: float, rotation: np.ndarray, linear_acceleration: np.ndarray,
                       angular_velocity: np.ndarray, angular_acceleration: np.ndarray,
                       gravity_base: np.ndarray) -> ToolDrive:
        """Build from base-frame quantities, rotating them into tool axes.

        Parameters
        ----------
        rate_hz : float
            Sample rate, Hz.
        rotation : ndarray, shape (B, K, 3, 3)
            Tool orientation, columns = tool axes in the base frame.
        linear_acceleration, angular_velocity, angular_acceleration : ndarray, shape (B, K, 3)
            Base-frame classical linear acceleration (m/s^2), angular velocity (rad/s) and
            angular acceleration (rad/s^2).
        gravity_base : ndarray, shape (3,)
            Gravity in the base frame, m/s^2 (``(0, 0, -9.80665)`` for a z-up base).
        """
        rot = np.asarray(rotation, dtype=np.float64)
        if rot.ndim != 4 or rot.shape[-2:] != (3, 3):
            raise ShapeError.expected("rotation", rot.shape, "(B, K, 3, 3)")
        g = np.asarray(gravity_base, dtype=np.float64)
        if g.shape != (3,):
            raise ShapeError.expected("gravity_base", g.shape, "(3,)")
        to_tool = lambda v: np.einsum("bkji,bkj->bki", rot, np.asarray(v, dtype=np.float64))  # noqa: E731
        return cls(rate_hz, np.einsum("bkji,j->bki", rot, g), to_tool(linear_acceleration),
                   to_tool(angular_velocity), to_tool(angular_acceleration))


# --------------------------------------------------------------------------- dynamics


class SwingConstants:
    """Constants of a batch of pendulums as (B,) arrays, unpacked once for the hot loop.

    Parameters
    ----------
    p : SwingParameters
        The B pendulums.

    Attributes
    ----------
    m, L : ndarray, shape (B,)
        Mass (kg) and pivot length (m).
    px, py, pz : ndarray, shape (B,)
        Pivot p0 in the TCP frame, m.
    Ix, Iy, Iz : ndarray, shape (B,)
        Principal inertia about the centre of mass, kg·m^2.
    kx, ky : ndarray, shape (B,)
        Torsional stiffness of the swing angles, N·m/rad.
    cx, cy : ndarray, shape (B,)
        Damping of the swing angles, N·m·s/rad.
    free : ndarray, shape (B,)
        1.0 for a free pendulum, 0.0 for a locked one.
    mL, mLL, mLLy : ndarray, shape (B,)
        m L (kg·m), m L^2 and m L^2 + I_y (kg·m^2).
    inv_mb : ndarray, shape (B,)
        ``free / (m L^2 + I_x)``, 1/(kg·m^2).
    p0 : ndarray, shape (3, B)
        Pivots, component-major, m.
    """

    def __init__(self, p: SwingParameters) -> None:
        self.m = p.mass_kg
        self.L = p.length_m
        self.px, self.py, self.pz = (np.ascontiguousarray(p.pivot_m[:, i]) for i in range(3))
        self.Ix, self.Iy, self.Iz = (np.ascontiguousarray(p.inertia_kgm2[:, i]) for i in range(3))
        self.kx, self.ky = (np.ascontiguousarray(p.stiffness_nm_rad[:, i]) for i in range(2))
        self.cx, self.cy = (np.ascontiguousarray(p.damping_nms_rad[:, i]) for i in range(2))
        self.free = (~p.locked).astype(np.float64)
        self.mL = self.m * self.L
        self.mLL = self.mL * self.L
        self.mLLy = self.mLL + self.Iy
        self.inv_mb = self.free / (self.mLL + self.Ix)
        self.p0 = np.ascontiguousarray(p.pivot_m.T)   # (3, B)


def swing_dynamics(a: np.ndarray, b: np.ndarray, ad: np.ndarray, bd: np.ndarray,
                   d: Sequence[np.ndarray], P: SwingConstants,
                   qdd: tuple[np.ndarray, np.ndarray] | None = None) -> tuple:  # hot path
    """Swing accelerations (qdd None) or the content kinematics and loads (qdd given).

    Every nonlinear term of Eq. S2-S5 is written out; :func:`swing_accelerations` is
    the integrator's shorter form of the same accelerations.

    Parameters
    ----------
    a, b : ndarray, shape (B,) or (T, B)
        Swing angles, rad.
    ad, bd : ndarray, shape (B,) or (T, B)
        Swing rates, rad/s.
    d : sequence of 12 ndarray, each broadcasting against ``a``
        Gravity (m/s^2), linear acceleration (m/s^2), angular velocity (rad/s) and
        angular acceleration (rad/s^2) of the tool in tool axes, x, y, z each.
    P : SwingConstants
        The B pendulums.
    qdd : (ndarray, ndarray), optional
        Swing accelerations (ä, b̈), rad/s^2: given, the content's kinematics and
        loads are returned instead of the accelerations.

    Returns
    -------
    tuple
        Without ``qdd``: ``(ä, b̈)``, rad/s^2 (0 where locked). With ``qdd``: the
        component triples ``(r, u, F, M)``: centre of mass (m) and unit rod direction
        in tool axes, force (N) and moment about the TCP origin (N·m) of the package
        on the gripper (Eq. W1).
    """
    gx, gy, gz, lx, ly, lz, wx, wy, wz, ex, ey, ez = d
    L = P.L
    sa, ca, sb, cb = np.sin(a), np.cos(a), np.sin(b), np.cos(b)
    # Eq. S1 and its derivatives
    ux, uy, uz = sa * cb, sb, ca * cb
    uax, uaz = ca * cb, -sa * cb                 # du/da (y component 0)
    ubx, uby, ubz = -sa * sb, cb, -ca * sb       # du/db
    rx, ry, rz = P.px + L * ux, P.py + L * uy, P.pz + L * uz
    vx, vy, vz = L * (uax * ad + ubx * bd), L * (uby * bd), L * (uaz * ad + ubz * bd)
    ad2, bd2, abd = ad * ad, bd * bd, ad * bd
    jx = L * (-ux * (ad2 + bd2) - 2.0 * ca * sb * abd)       # J̇_r q̇
    jy = -L * sb * bd2
    jz = L * (-uz * (ad2 + bd2) + 2.0 * sa * sb * abd)
    # tool-frame acceleration of the centre of mass without J_r q̈ (Eq. S3)
    cwx, cwy, cwz = wy * rz - wz * ry, wz * rx - wx * rz, wx * ry - wy * rx   # ω × r
    Ax = lx + (ey * rz - ez * ry) + (wy * cwz - wz * cwy) + 2.0 * (wy * vz - wz * vy) + jx
    Ay = ly + (ez * rx - ex * rz) + (wz * cwx - wx * cwz) + 2.0 * (wz * vx - wx * vz) + jy
    Az = lz + (ex * ry - ey * rx) + (wx * cwy - wy * cwx) + 2.0 * (wx * vy - wy * vx) + jz

    def to_body(x, y, z):  # R_rel^T v = Rx(b) Ry(-a) v
        x1, z1 = x * ca - z * sa, x * sa + z * ca
        return x1, y * cb - z1 * sb, y * sb + z1 * cb

    Wx, Wy, Wz = to_body(wx, wy, wz)
    Ex, Ey, Ez = to_body(ex, ey, ez)
    orx, ory, orz = -bd, ad * cb, ad * sb        # relative angular velocity, body axes
    Ox, Oy, Oz = Wx + orx, Wy + ory, Wz + orz    # total angular velocity Ω, body axes
    # Ω̇ without J_b q̈ (Eq. S4)
    bx = Ex - (ory * Wz - orz * Wy)
    by = Ey - (orz * Wx - orx * Wz) - abd * sb
    bz = Ez - (orx * Wy - ory * Wx) + abd * cb
    IOx, IOy, IOz = P.Ix * Ox, P.Iy * Oy, P.Iz * Oz
    gyx, gyy, gyz = Oy * IOz - Oz * IOy, Oz * IOx - Ox * IOz, Ox * IOy - Oy * IOx  # Ω × IΩ
    if qdd is None:
        # Eq. S5: generalized forces; J_b columns: a -> (0, cos b, sin b), b -> (-1, 0, 0)
        fx, fy, fz = Ax - gx, Ay - gy, Az - gz
        qa = (-P.mL * (uax * fx + uaz * fz) - cb * (P.Iy * by + gyy) - sb * (P.Iz * bz + gyz)
              - P.kx * a - P.cx * ad)
        qb = (-P.mL * (ubx * fx + uby * fy + ubz * fz) + (P.Ix * bx + gyx)
              - P.ky * b - P.cy * bd)
        ma = (P.mLL + P.Iy) * cb * cb + P.Iz * sb * sb
        mb = P.mLL + P.Ix
        return qa / ma * P.free, qb / mb * P.free
    add, bdd = qdd
    Ax = Ax + L * (uax * add + ubx * bdd)
    Ay = Ay + L * (uby * bdd)
    Az = Az + L * (uaz * add + ubz * bdd)
    bx = bx - bdd
    by = by + cb * add
    bz = bz + sb * add
    tx, ty, tz = P.Ix * bx + gyx, P.Iy * by + gyy, P.Iz * bz + gyz   # body torque on content
    # back to tool axes: R_rel v = Ry(a) Rx(-b) v
    y1, z1 = ty * cb + tz * sb, -ty * sb + tz * cb
    Tx, Ty, Tz = tx * ca + z1 * sa, y1, -tx * sa + z1 * ca
    m = P.m
    Fx, Fy, Fz = m * (gx - Ax), m * (gy - Ay), m * (gz - Az)          # load on the gripper
    Mx = ry * Fz - rz * Fy - Tx
    My = rz * Fx - rx * Fz - Ty
    Mz = rx * Fy - ry * Fx - Tz
    return (rx, ry, rz), (ux, uy, uz), (Fx, Fy, Fz), (Mx, My, Mz)


def swing_accelerations(a: np.ndarray, b: np.ndarray, ad: np.ndarray, bd: np.ndarray,
                        d: np.ndarray, P: SwingConstants
                        ) -> tuple[np.ndarray, np.ndarray]:  # the integrator's hot path
    """Swing accelerations, as :func:`swing_dynamics` with ``qdd=None`` in fewer operations.

    Parameters
    ----------
    a, b : ndarray, shape (B,)
        Swing angles, rad.
    ad, bd : ndarray, shape (B,)
        Swing rates, rad/s.
    d : ndarray, shape (9, B)
        ``c0 = a_T - g_T + α_T × p0 + ω_T × (ω_T × p0)`` (m/s^2), ``ω_T`` (rad/s) and
        ``α_T`` (rad/s^2), x, y, z each, so that the centre of mass accelerates with
        ``c0 + L (α × u + ω × (ω × u) + 2 ω × w + J̇ q̇ / L) + J_r q̈`` (``w = ṙ / L``).
    P : SwingConstants
        The B pendulums.

    Returns
    -------
    (ndarray, ndarray), shape (B,) each
        (ä, b̈), rad/s^2 (0 where locked).
    """
    c0x, c0y, c0z, wx, wy, wz, ex, ey, ez = d
    sa, ca, sb, cb = np.sin(a), np.cos(a), np.sin(b), np.cos(b)
    ux, uz = sa * cb, ca * cb
    ssb, csb = sa * sb, ca * sb                  # u_a = (uz, 0, -ux), u_b = (-ssb, cb, -csb)
    vx = uz * ad - ssb * bd
    vy = cb * bd
    vz = -ux * ad - csb * bd
    q2 = ad * ad + bd * bd
    abd = ad * bd
    abd2 = abd + abd
    wu = wx * ux + wy * sb + wz * uz
    w2 = wx * wx + wy * wy + wz * wz
    tx = (ey * uz - ez * sb) + wx * wu - ux * w2 + 2.0 * (wy * vz - wz * vy) - ux * q2 - csb * abd2
    ty = (ez * ux - ex * uz) + wy * wu - sb * w2 + 2.0 * (wz * vx - wx * vz) - sb * bd * bd
    tz = (ex * sb - ey * ux) + wz * wu - uz * w2 + 2.0 * (wx * vy - wy * vx) - uz * q2 + ssb * abd2
    L = P.L
    fx, fy, fz = c0x + L * tx, c0y + L * ty, c0z + L * tz
    # body-axis angular velocity and the velocity-dependent part of Ω̇ (Eq. S4)
    x1, z1 = wx * ca - wz * sa, wx * sa + wz * ca
    Wx, Wy, Wz = x1, wy * cb - z1 * sb, wy * sb + z1 * cb
    x1, z1 = ex * ca - ez * sa, ex * sa + ez * ca
    Ex, Ey, Ez = x1, ey * cb - z1 * sb, ey * sb + z1 * cb
    ory, orz = ad * cb, ad * sb
    Ox, Oy, Oz = Wx - bd, Wy + ory, Wz + orz
    bx = Ex - (ory * Wz - orz * Wy)
    by = Ey - (orz * Wx + bd * Wz) - abd * sb
    bz = Ez + (bd * Wy + ory * Wx) + abd * cb
    Ix, Iy, Iz = P.Ix, P.Iy, P.Iz
    IOx, IOy, IOz = Ix * Ox, Iy * Oy, Iz * Oz
    qa = (-P.mL * (uz * fx - ux * fz) - cb * (Iy * by + (Oz * IOx - Ox * IOz))
          - sb * (Iz * bz + (Ox * IOy - Oy * IOx)) - P.kx * a - P.cx * ad)
    qb = (P.mL * (ssb * fx - cb * fy + csb * fz) + (Ix * bx + (Oy * IOz - Oz * IOy))
          - P.ky * b - P.cy * bd)
    ma = P.mLLy * (cb * cb) + Iz * (sb * sb)
    return qa / ma * P.free, qb * P.inv_mb


def swing_energy(params: SwingParameters, angle: np.ndarray, rate: np.ndarray,
                 gravity: np.ndarray) -> np.ndarray:
    """Mechanical energy of the swing relative to the tool at rest, J (the energy check).

    ``E = ½ q̇ᵀ M(q) q̇ + ½ qᵀ K q - m g_T · r(q)``: conserved when the tool is at rest,
    ``g_T`` is constant and the damping is zero.

    Parameters
    ----------
    params : SwingParameters
    angle, rate : ndarray, shape (B, N, 2)
        Swing angles (rad) and rates (rad/s).
    gravity : ndarray, shape (B, 3)
        Constant gravity in tool axes, m/s^2.

    Returns
    -------
    ndarray, shape (B, N)
    """
    P = SwingConstants(params)
    a, b = angle[..., 0].T, angle[..., 1].T
    ad, bd = rate[..., 0].T, rate[..., 1].T
    ma = (P.mLL + P.Iy) * np.cos(b) ** 2 + P.Iz * np.sin(b) ** 2
    mb = P.mLL + P.Ix
    kin = 0.5 * (ma * ad**2 + mb * bd**2)
    spring = 0.5 * (P.kx * a**2 + P.ky * b**2)
    rx = P.px + P.L * np.sin(a) * np.cos(b)
    ry = P.py + P.L * np.sin(b)
    rz = P.pz + P.L * np.cos(a) * np.cos(b)
    g = np.asarray(gravity, dtype=np.float64)
    pot = -P.m * (g[:, 0] * rx + g[:, 1] * ry + g[:, 2] * rz)
    return (kin + spring + pot).T
