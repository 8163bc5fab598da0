"""Swing of the package content: integration of the base-driven two-axis pendulum.

The content swings as the damped pendulum of :mod:`fosplan.testbed.pendulum` (Eq.
S1-S5 of ``docs/testbed.md``, "Swing"), driven by the tool's motion
(:class:`ToolDrive`). :func:`simulate_swing` integrates a batch of B experiments,
:func:`static_equilibrium` gives the swing at rest; the loads that a swing applies to
the gripper are :func:`fosplan.testbed.loads.content_loads`.

Integration: the explicit midpoint rule (RK2) at ``dt = 1/1200 s`` (five steps per
240 Hz MoCap frame), vectorised over a batch of B experiments: one numpy step advances
all of them; classical RK4 is available for checks. Semi-implicit Euler was rejected:
this Lagrangian is not separable (M depends on b) and at 1.2 kHz it drifts by 0.4 % of
the swing energy in 10 s, the midpoint rule by about 1e-5 and RK4 by 1e-10.

The model's inputs and equations (:class:`SwingParameters`, :class:`ToolDrive`,
:func:`swing_energy`) are re-exported here.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Final

import numpy as np

from fosplan.core.checks import as_array, readonly
from fosplan.core.compiled import NUMBA_AVAILABLE
from fosplan.errors import ShapeError, ValidationError
from fosplan.testbed.pendulum import (
    SwingConstants,
    SwingParameters,
    ToolDrive,
    swing_accelerations,
    swing_dynamics,
    swing_energy,
)

__all__ = [
    "DEFAULT_SUBSTEPS",
    "KERNELS",
    "METHODS",
    "SwingParameters",
    "SwingTrajectory",
    "ToolDrive",
    "kernel_available",
    "simulate_swing",
    "static_equilibrium",
    "swing_energy",
]

logger = logging.getLogger(__name__)

#: Integrator steps per drive sample: 5 x 240 Hz = 1200 Hz.
DEFAULT_SUBSTEPS: Final = 5


@dataclass(frozen=True, eq=False)
class SwingTrajectory:
    """Swing of a batch at the integrator's steps (arrays read-only).

    Parameters
    ----------
    dt_s : float
        Step, s.
    angle : ndarray, shape (B, N, 2)
        Swing angles (a, b), rad.
    rate : ndarray, shape (B, N, 2)
        rad/s.
    acceleration : ndarray, shape (B, N, 2)
        rad/s^2.
    """

    dt_s: float
    angle: np.ndarray
    rate: np.ndarray
    acceleration: np.ndarray

    @property
    def n_steps(self) -> int:
        """Number of stored states N (steps + 1)."""
        return int(self.angle.shape[1])

    @property
    def t(self) -> np.ndarray:
        """Step times from the start, s, shape (N,)."""
        return readonly(np.arange(self.n_steps) * self.dt_s)


def static_equilibrium(params: SwingParameters, gravity: np.ndarray,
                       linear_acceleration: np.ndarray | None = None, *,
                       iterations: int = 60, tol: float = 1e-12) -> np.ndarray:
    """Swing angles at rest under an effective gravity ``g - a`` in tool axes.

    Solves ``Q(q) = K q`` (Eq. S5 with the tool at rest) by the fixed-point iteration
    ``q <- q + M q̈ / (k + m |g - a| L)``, which contracts for every stable equilibrium.

    Parameters
    ----------
    params : SwingParameters
        Batch of B pendulums.
    gravity : ndarray, shape (B, 3)
        Gravity in tool axes, m/s^2.
    linear_acceleration : ndarray, shape (B, 3), optional
        Constant tool acceleration in tool axes, m/s^2 (default 0).

    Returns
    -------
    ndarray, shape (B, 2)
        (a, b), rad; 0 for locked experiments.
    """
    P = SwingConstants(params)
    n = params.batch_size
    g = as_array("gravity", gravity, (n, 3), unit="m/s^2")
    acc = np.zeros((n, 3)) if linear_acceleration is None else as_array(
        "linear_acceleration", linear_acceleration, (n, 3), unit="m/s^2")
    z = np.zeros(n)
    d = (*g.T, *acc.T, z, z, z, z, z, z)
    geff = np.linalg.norm(g - acc, axis=1)
    a, b = np.zeros(n), np.zeros(n)
    ma_scale = (P.mLL + P.Iy) / (P.kx + P.m * geff * P.L)
    mb_scale = (P.mLL + P.Ix) / (P.ky + P.m * geff * P.L)
    for _ in range(iterations):
        add, bdd = swing_dynamics(a, b, z, z, d, P)
        a = a + add * ma_scale
        b = b + bdd * mb_scale
        if max(np.abs(add * ma_scale).max(), np.abs(bdd * mb_scale).max()) < tol:
            break
    return np.column_stack([a, b]) * P.free[:, None]


def _hot_samples(drive: ToolDrive, p0: np.ndarray) -> np.ndarray:
    """The 9 channels of :func:`swing_accelerations` at the drive samples, time-major (K, 9, B).

    ``c0 = a - g + α × p0 + ω × (ω × p0)`` is formed at the samples and, like ω and α,
    interpolated linearly between them.
    """
    g = drive.gravity.transpose(1, 2, 0)                 # (K, 3, B)
    acc = drive.linear_acceleration.transpose(1, 2, 0)
    w = drive.angular_velocity.transpose(1, 2, 0)
    e = drive.angular_acceleration.transpose(1, 2, 0)
    p = p0[None]                                         # (1, 3, B)
    c0 = acc - g + np.cross(e, p, axis=1) + np.cross(w, np.cross(w, p, axis=1), axis=1)
    return np.ascontiguousarray(np.concatenate([c0, w, e], axis=1))


#: Integrator back ends of :func:`simulate_swing`.
KERNELS: Final = ("auto", "numba", "numpy")


def kernel_available() -> bool:
    """True when numba is installed (the compiled kernel of :mod:`.swing_kernel` can run)."""
    return NUMBA_AVAILABLE


#: Integration schemes of :func:`simulate_swing`.
METHODS: Final = ("rk2", "rk4")


def simulate_swing(params: SwingParameters, drive: ToolDrive, *,
                   substeps: int = DEFAULT_SUBSTEPS, n_steps: int | None = None,
                   initial: np.ndarray | None = None, method: str = "rk2",
                   store_every: int = 1, kernel: str = "auto") -> SwingTrajectory:
    """Integrate the swing of a batch, one vectorised step for all experiments.

    Parameters
    ----------
    params : SwingParameters
        B pendulums.
    drive : ToolDrive
        Tool motion of the same B experiments, sampled at ``drive.rate_hz``.
    substeps : int, default 5
        Steps per drive sample; dt = 1 / (rate * substeps). The cell uses 5 at
        240 Hz (1.2 kHz). Values giving dt > 1 ms are rejected.
    n_steps : int, optional
        Number of steps (default: to the last drive sample, ``(K - 1) * substeps``).
    initial : ndarray, shape (B, 4), optional
        (a, b, ȧ, ḃ) at the start; default: static equilibrium under the first drive
        sample's gravity, at rest (the package hung still before the motion began).
    method : {"rk2", "rk4"}, default "rk2"
        Explicit midpoint (2 evaluations per step) or classical Runge-Kutta 4 (4).
        At 1.2 kHz and swing frequencies up to 5 Hz the midpoint rule changes the
        energy of a free swing by less than 1e-3 in 10 s (1e-5 at 2 Hz), far below
        the model's own uncertainty, at half the cost of RK4 (docs/testbed.md).
    store_every : int, default 1
        Keep every k-th state (the cell keeps one per MoCap frame).
    kernel : {"auto", "numba", "numpy"}, default "auto"
        Back end of the midpoint rule: the compiled kernel of
        :mod:`fosplan.testbed.swing_kernel` (same arithmetic, parallel over experiments)
        or the numpy reference; "auto" takes the kernel when numba is installed. RK4
        always runs in numpy.

    Returns
    -------
    SwingTrajectory
        States at steps 0, k, 2k, ..., ``n_steps`` (which must be a multiple of k).
    """
    if params.batch_size != drive.batch_size:
        raise ShapeError(f"params hold {params.batch_size} experiments but the drive "
                         f"{drive.batch_size}")
    for name, v in (("substeps", substeps), ("store_every", store_every)):
        if isinstance(v, bool) or int(v) != v or v < 1:
            raise ValidationError(f"{name} = {v!r} must be a positive integer")
    if method not in METHODS:
        raise ValidationError(f"method = {method!r}; valid: {', '.join(METHODS)}")
    if kernel not in KERNELS:
        raise ValidationError(f"kernel = {kernel!r}; valid: {', '.join(KERNELS)}")
    if kernel == "numba" and not kernel_available():
        raise ValidationError("kernel = 'numba' needs numba installed (pip install numba)")
    substeps, every = int(substeps), int(store_every)
    dt = 1.0 / (drive.rate_hz * substeps)
    if dt > 1e-3 + 1e-12:
        raise ValidationError(
            f"dt = {dt * 1e3:.4g} ms (rate {drive.rate_hz:g} Hz x {substeps} substeps) exceeds "
            "1 ms; raise substeps")
    total = (drive.n_samples - 1) * substeps if n_steps is None else int(n_steps)
    if total < 1 or total % every:
        raise ValidationError(f"n_steps = {total} must be >= 1 and a multiple of "
                              f"store_every = {every}")
    B = params.batch_size
    P = SwingConstants(params)
    if initial is None:
        q0 = static_equilibrium(params, drive.gravity[:, 0, :])
        a, b, ad, bd = q0[:, 0].copy(), q0[:, 1].copy(), np.zeros(B), np.zeros(B)
    else:
        s0 = np.array(as_array("initial", initial, (B, 4)))
        s0[params.locked] = 0.0
        a, b, ad, bd = (np.ascontiguousarray(s0[:, i]) for i in range(4))
    per_sample = 2 * substeps          # fine grid: half steps for the midpoints
    store = np.empty((total // every + 1, 6, B))
    h, h2 = dt, dt / 2.0
    rk4 = method == "rk4"
    if method == "rk2" and kernel != "numpy" and kernel_available():
        from fosplan.testbed.swing_kernel import hot_samples, integrate_rk2

        hot = hot_samples(drive.gravity, drive.linear_acceleration, drive.angular_velocity,
                          drive.angular_acceleration, P.p0)
        store = integrate_rk2(hot, P, np.stack([a, b, ad, bd]), total, every, per_sample, h)
        return _finish(store, dt * every)
    hot = _hot_samples(drive, P.p0)
    last_k = hot.shape[0] - 1
    frac = np.arange(per_sample + 1) / per_sample

    def at(i: int) -> np.ndarray:
        """Drive at fine index i (linear between samples, held after the last)."""
        k, r = divmod(i, per_sample)
        if k >= last_k:
            return hot[last_k]
        if r == 0:
            return hot[k]
        y0 = hot[k]
        return y0 + frac[r] * (hot[k + 1] - y0)

    for n in range(total):
        d0, dm = at(2 * n), at(2 * n + 1)
        k1a, k1b = swing_accelerations(a, b, ad, bd, d0, P)
        if n % every == 0:
            row = store[n // every]
            row[0], row[1], row[2], row[3], row[4], row[5] = a, b, ad, bd, k1a, k1b
        a2, b2 = a + h2 * ad, b + h2 * bd
        ad2, bd2 = ad + h2 * k1a, bd + h2 * k1b
        k2a, k2b = swing_accelerations(a2, b2, ad2, bd2, dm, P)
        if not rk4:
            a, b = a + h * ad2, b + h * bd2
            ad, bd = ad + h * k2a, bd + h * k2b
            continue
        a3, b3 = a + h2 * ad2, b + h2 * bd2
        ad3, bd3 = ad + h2 * k2a, bd + h2 * k2b
        k3a, k3b = swing_accelerations(a3, b3, ad3, bd3, dm, P)
        a4, b4 = a + h * ad3, b + h * bd3
        ad4, bd4 = ad + h * k3a, bd + h * k3b
        k4a, k4b = swing_accelerations(a4, b4, ad4, bd4, at(2 * n + 2), P)
        h6 = h / 6.0
        a = a + h6 * (ad + 2.0 * (ad2 + ad3) + ad4)
        b = b + h6 * (bd + 2.0 * (bd2 + bd3) + bd4)
        ad = ad + h6 * (k1a + 2.0 * (k2a + k3a) + k4a)
        bd = bd + h6 * (k1b + 2.0 * (k2b + k3b) + k4b)
    store[-1, :4] = a, b, ad, bd
    store[-1, 4:] = np.stack(swing_accelerations(a, b, ad, bd, at(2 * total), P))
    return _finish(store, dt * every)


def _finish(store: np.ndarray, dt_stored: float) -> SwingTrajectory:
    """Check the stored states (N, 6, B) and wrap them (one experiment per row)."""
    if not np.isfinite(store).all():
        bad = np.unique(np.argwhere(~np.isfinite(store))[:, 2])
        raise ValidationError(f"the swing of experiment(s) {bad[:5].tolist()} diverged; check "
                              "their parameters (stiffness, inertia) and the drive")
    view = store.transpose(2, 0, 1)  # (B, N, 6)
    return SwingTrajectory(dt_stored, readonly(view[:, :, 0:2]), readonly(view[:, :, 2:4]),
                           readonly(view[:, :, 4:6]))
