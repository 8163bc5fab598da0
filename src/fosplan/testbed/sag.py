"""Gravity and the large-deflection sag of an envelope overhang (pseudo-rigid-body model).

The free envelope beyond the outermost cup lip of edge j (the overhang, length
``l_o``) is modelled as a rigid link on a torsional hinge at the lip (L. L. Howell,
"Compliant Mechanisms", Wiley 2001, Sec. 5.1). Its stiffness follows from the sheet's
bending rigidity (Eq. P2) and its angle under the hanging load from the load number
``β`` (Eq. P3). :class:`~fosplan.testbed.package.PackageInstance` uses these equations
for the static sag at pickup, :func:`~fosplan.testbed.interface.edge_curvature` for the
dynamic sag along a run. Equations in ``docs/testbed.md`` ("Package").
"""

from __future__ import annotations

from typing import Final

import numpy as np

from fosplan.core.constants import GRAVITY_M_S2

__all__ = [
    "GRAVITY_M_S2",
    "PRB_GAMMA",
    "PRB_K_THETA",
    "hinge_stiffness",
    "load_number",
    "sag_angle",
    "sag_table",
]

#: Pseudo-rigid-body characteristic radius factor of a cantilever with an end force
#: (L. L. Howell, "Compliant Mechanisms", Wiley 2001, Sec. 5.1: gamma = 0.85).
PRB_GAMMA: Final = 0.85
#: Pseudo-rigid-body stiffness coefficient of the same cantilever (Howell 2001:
#: K_Theta = 2.65); the hinge stiffness is K = gamma K_Theta EI / l.
PRB_K_THETA: Final = 2.65

# Inverse of the large-deflection sag equation theta / cos(theta) = beta (Eq. P3),
# tabulated once; beta grows monotonically on [0, pi/2).
_THETA_GRID: Final = np.linspace(0.0, 1.5, 3001)
_BETA_GRID: Final = _THETA_GRID / np.cos(_THETA_GRID)
_THETA_GRID.setflags(write=False)
_BETA_GRID.setflags(write=False)


def sag_angle(beta: np.ndarray | float) -> np.ndarray:
    """Solve ``θ / cos θ = β`` for the large-deflection hinge angle θ (Eq. P3).

    Parameters
    ----------
    beta : float or ndarray
        Load number ``β = F l / K`` (dimensionless, >= 0; negative values give 0).

    Returns
    -------
    ndarray
        θ, rad, in [0, 1.5] (β beyond the table saturates at 1.5 rad).
    """
    b = np.clip(np.asarray(beta, dtype=np.float64), 0.0, _BETA_GRID[-1])
    return np.interp(b, _BETA_GRID, _THETA_GRID)


def sag_table() -> tuple[np.ndarray, np.ndarray]:
    """The table :func:`sag_angle` interpolates: (β, θ) at 3001 angles from 0 to 1.5 rad.

    Returns
    -------
    beta, theta : ndarray, shape (3001,)
        Load numbers ``θ / cos θ`` (increasing) and the angles, rad (read-only).
    """
    return _BETA_GRID, _THETA_GRID


def hinge_stiffness(rigidity_nm: float, side_m: np.ndarray, overhang_m: np.ndarray
                    ) -> np.ndarray:
    """Stiffness of the overhang hinges, ``K_j = γ K_Θ D b_j / l_o,j`` (Eq. P2).

    Parameters
    ----------
    rigidity_nm : float
        Flexural rigidity per unit width D of the envelope sheet, N·m.
    side_m : ndarray, shape (4,)
        b_j: length of the envelope side of edge j (across v_j), m.
    overhang_m : ndarray, shape (4,)
        l_o,j: free envelope beyond the cup lip of edge j, m (> 0).

    Returns
    -------
    ndarray, shape (4,)
        K_j, N·m/rad.
    """
    return PRB_GAMMA * PRB_K_THETA * rigidity_nm * side_m / overhang_m


def load_number(hanging_fraction: np.ndarray, mass_kg: float, overhang_m: np.ndarray,
                rigidity_nm: float, perimeter_m: float) -> np.ndarray:
    """Load number of the overhangs of a level package at rest (Eq. P3).

    ``β_j = (1 - τ_j) m g l_o,j^2 / (γ K_Θ D Σ b)``: the hanging share of the weight,
    spread over the walls in proportion to their length, against the hinge of edge j.

    Parameters
    ----------
    hanging_fraction : ndarray, shape (4,)
        1 - τ_j: the share of edge j's load that hangs from the envelope
        (dimensionless, in (0, 1]).
    mass_kg : float
        Package mass m, kg.
    overhang_m : ndarray, shape (4,)
        l_o,j, m.
    rigidity_nm : float
        Flexural rigidity per unit width D of the envelope sheet, N·m.
    perimeter_m : float
        Σ b_j: the envelope's perimeter, m.

    Returns
    -------
    ndarray, shape (4,)
        β_j (dimensionless); :func:`sag_angle` turns it into the static sag.
    """
    return hanging_fraction * mass_kg * GRAVITY_M_S2 * overhang_m**2 / (
        PRB_GAMMA * PRB_K_THETA * rigidity_nm * perimeter_m)
