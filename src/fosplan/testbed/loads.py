"""Loads of the swinging content on the gripper: its position and wrench (Eq. W1).

Given the swing of a batch (:func:`fosplan.testbed.swing.simulate_swing`), the content's
centre of mass, rod direction and the force and moment it applies to the gripper follow
from the swing model (:func:`fosplan.testbed.pendulum.swing_dynamics` with the swing
accelerations given); :mod:`fosplan.testbed.interface` distributes them on the cups.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import TYPE_CHECKING, Final

import numpy as np

from fosplan.core.checks import readonly
from fosplan.core.compiled import NUMBA_AVAILABLE
from fosplan.errors import ValidationError
from fosplan.testbed.pendulum import SwingConstants, SwingParameters, ToolDrive, swing_dynamics

if TYPE_CHECKING:
    from fosplan.testbed.swing import SwingTrajectory

__all__ = ["KERNELS", "ContentLoads", "content_loads", "use_kernel"]

#: Back ends of the frame-by-frame evaluations (:func:`content_loads`,
#: :func:`fosplan.testbed.drop_test.drop_test`), as of :func:`~.swing.simulate_swing`.
KERNELS: Final = ("auto", "numba", "numpy")


def use_kernel(kernel: str) -> bool:
    """Whether ``kernel`` (one of :data:`KERNELS`) selects the compiled kernels.

    Raises
    ------
    ValidationError
        An unknown back end, or "numba" without numba installed.
    """
    if kernel not in KERNELS:
        raise ValidationError(f"kernel = {kernel!r}; valid: {', '.join(KERNELS)}")
    available = NUMBA_AVAILABLE
    if kernel == "numba" and not available:
        raise ValidationError("kernel = 'numba' needs numba installed (pip install numba)")
    return kernel != "numpy" and available

logger = logging.getLogger(__name__)


@dataclass(frozen=True, eq=False)
class ContentLoads:
    """Content position and the wrench it applies to the gripper, tool axes.

    Arrays have shape (B, N, 3) and are read-only.

    Parameters
    ----------
    com_m : ndarray
        Centre of mass of the content relative to the TCP, m.
    rod : ndarray
        Unit rod direction u (Eq. S1); ``u . v_j`` is the swing towards edge j.
    force_n : ndarray
        Force of the package on the gripper, ``m (g_T - A)``, N.
    moment_nm : ndarray
        Moment of the package on the gripper about the TCP origin, N·m (Eq. W1).
    """

    com_m: np.ndarray
    rod: np.ndarray
    force_n: np.ndarray
    moment_nm: np.ndarray


def _fine_drive(drive: ToolDrive, i: np.ndarray, per_sample: int) -> np.ndarray:
    """Drive linearly interpolated at fine indices ``i``, shape (len(i), 12, B).

    Fine index i lies at time i / (rate * per_sample), s; after the last sample the last
    values hold. The 12 channels are gravity, linear acceleration, angular velocity and
    angular acceleration in tool axes, x, y, z each.
    """
    k = i // per_sample
    frac = (i % per_sample) / per_sample
    last = drive.n_samples - 1
    k0 = np.minimum(k, last)
    k1 = np.minimum(k + 1, last)
    frac = np.where(k >= last, 0.0, frac)
    out = np.empty((i.size, 12, drive.batch_size))
    for c, arr in enumerate((drive.gravity, drive.linear_acceleration, drive.angular_velocity,
                             drive.angular_acceleration)):
        y0 = arr[:, k0, :]  # (B, n, 3)
        y1 = arr[:, k1, :]
        val = y0 + (y1 - y0) * frac[None, :, None]
        out[:, 3 * c : 3 * c + 3, :] = val.transpose(1, 2, 0)
    return out


def content_loads(params: SwingParameters, drive: ToolDrive,
                  swing: SwingTrajectory, *, kernel: str = "auto") -> ContentLoads:
    """Content position and the wrench on the gripper at every step (Eq. W1), vectorised.

    Parameters
    ----------
    params : SwingParameters
        The B pendulums.
    drive : ToolDrive
        The drive the swing was integrated with.
    swing : SwingTrajectory
        Output of :func:`~fosplan.testbed.swing.simulate_swing` with ``drive``; its step
        must divide the drive's sample interval.
    kernel : {"auto", "numba", "numpy"}, default "auto"
        The compiled loop of :mod:`fosplan.testbed.interface_kernel` (same arithmetic)
        or the numpy reference; "auto" takes the kernel when numba is installed.

    Returns
    -------
    ContentLoads
        Shape (B, N, 3) at the N stored states of ``swing``.
    """
    per_sample = 1.0 / (swing.dt_s * drive.rate_hz)
    if abs(per_sample - round(per_sample)) > 1e-6:
        raise ValidationError(f"swing.dt_s = {swing.dt_s:g} s is not a whole fraction of the "
                              f"drive's sample interval {1 / drive.rate_hz:g} s")
    if use_kernel(kernel):
        from fosplan.testbed.interface_kernel import content_loads_kernel

        const = np.stack([params.mass_kg, params.length_m, *params.pivot_m.T,
                          *params.inertia_kgm2.T])
        out = content_loads_kernel(swing.angle, swing.rate, swing.acceleration, drive.gravity,
                                   drive.linear_acceleration, drive.angular_velocity,
                                   drive.angular_acceleration, const,
                                   max(round(per_sample), 1))
        for a in out:   # fresh arrays of the kernel: made read-only, not copied
            a.setflags(write=False)
        return ContentLoads(*out)
    n = swing.n_steps
    # drive at the stored states, time-major (N, 12, B) -> 12 arrays of (N, B)
    fine = _fine_drive(drive, np.arange(n), max(round(per_sample), 1))
    d = tuple(fine[:, c, :] for c in range(12))
    P = SwingConstants(params)
    q = swing.angle.transpose(1, 2, 0)       # (N, 2, B)
    qd = swing.rate.transpose(1, 2, 0)
    qdd = swing.acceleration.transpose(1, 2, 0)
    r, u, f, mo = swing_dynamics(q[:, 0], q[:, 1], qd[:, 0], qd[:, 1], d, P,
                                 qdd=(qdd[:, 0], qdd[:, 1]))

    def stack(c: tuple[np.ndarray, np.ndarray, np.ndarray]) -> np.ndarray:
        return readonly(np.stack(np.broadcast_arrays(*c), axis=-1).transpose(1, 0, 2))

    return ContentLoads(stack(r), stack(u), stack(f), stack(mo))
