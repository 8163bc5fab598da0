"""The overshoot of a generic hanging pendulum driven by the TCP motion: a margin feature.

The paper's packages "behave similarly to a driven pendulum" (Sec. IV-B). Whatever the
package, its content settles, when the tool holds a constant specific force, at the
angle that force prescribes (the quasi-static tilt, which Model 1 and the loads of
Eq. 9 already carry); a trajectory that changes the force quickly makes it overshoot
that angle. :func:`swing_overshoot` integrates a *unit* damped pendulum (natural
frequency ``frequency_hz``, damping ratio ``damping_ratio``: a response-spectrum
oscillator, not a model of any one package) driven by the direction of the specific
force in the tool frame, and returns, per edge, how far it swings toward that edge
beyond the quasi-static angle. The margin model learns how much that overshoot costs.

Frames: the TCP z axis points into the package; the content hangs along −f, f = a_TCP −
g the specific force. The quasi-static swing angles toward tool x and y are
ψ_eq = (atan2(h_x, h_z), atan2(h_y, h_z)), h = −R^T f / |f|, and each obeys
ψ̈ = −ω² (ψ − ψ_eq) − 2 ζ ω ψ̇ from rest at ψ_eq(t_0).
"""

from __future__ import annotations

import logging
import math
from typing import Final

import numpy as np

from fosplan.core import TcpMotion
from fosplan.core._checks import as_array, check_positive
from fosplan.errors import ShapeError
from fosplan.models.loads import STANDARD_GRAVITY

__all__ = ["DEFAULT_SWING_DAMPING", "DEFAULT_SWING_HZ", "swing_overshoot"]

logger = logging.getLogger(__name__)

#: Natural frequency of the response oscillator, Hz (the real recordings swing at about
#: 3 Hz; heavier packages on longer envelopes lower: 2 Hz is in between).
DEFAULT_SWING_HZ: Final = 2.0
#: Damping ratio of the response oscillator (lightly damped: it measures excitation).
DEFAULT_SWING_DAMPING: Final = 0.1
# Largest integration step, s (ω dt <= 0.025 at 2 Hz).
_MAX_STEP_S: Final = 0.002


def swing_overshoot(t: np.ndarray, tcp: TcpMotion, edge_directions: np.ndarray, *,
                    frequency_hz: float = DEFAULT_SWING_HZ,
                    damping_ratio: float = DEFAULT_SWING_DAMPING) -> np.ndarray:
    """Swing beyond the quasi-static angle toward every edge, along a TCP motion.

    Parameters
    ----------
    t : ndarray, shape (T,)
        Sample times, s, non-decreasing.
    tcp : TcpMotion
        TCP motion at those samples (base frame, z up).
    edge_directions : ndarray, shape (4, 3)
        Edge directions v_j in the TCP frame.
    frequency_hz, damping_ratio : float
        The response oscillator (module docstring).

    Returns
    -------
    ndarray, shape (T, 4)
        (ψ − ψ_eq) · v_j, rad: > 0 when the content swings further toward edge j than
        the quasi-static angle.
    """
    t = as_array("t", t, (None,), unit="s")
    n = t.shape[0]
    if tcp.rotation.shape[0] != n:
        raise ShapeError(f"t has {n} samples but the TCP motion {tcp.rotation.shape[0]}")
    v = as_array("edge_directions", edge_directions, (4, 3))
    w = 2.0 * math.pi * check_positive("frequency_hz", frequency_hz, unit="Hz")
    z = check_positive("damping_ratio", damping_ratio, unit="")
    f = tcp.linear_acceleration - np.asarray(STANDARD_GRAVITY)            # (T, 3) base
    h = -np.einsum("tji,tj->ti", tcp.rotation, f)                          # R^T (−f)
    eq = np.stack([np.arctan2(h[:, 0], h[:, 2]), np.arctan2(h[:, 1], h[:, 2])], axis=1)
    psi = np.empty((n, 2))
    psi[0] = eq[0]
    x, xd = eq[0].copy(), np.zeros(2)
    for k in range(1, n):
        dt = float(t[k] - t[k - 1])
        if dt <= 0:
            psi[k] = x
            continue
        m = max(1, math.ceil(dt / _MAX_STEP_S))
        h_dt = dt / m
        for s in range(m):
            target = eq[k - 1] + (eq[k] - eq[k - 1]) * ((s + 0.5) / m)
            xd = xd + h_dt * (-w * w * (x - target) - 2.0 * z * w * xd)   # semi-implicit
            x = x + h_dt * xd
        psi[k] = x
    over = psi - eq
    return over @ v[:, :2].T
