"""A physical package on the gripper: spec + hidden parameters + derived physics.

:class:`PackageInstance` turns an observable :class:`~fosplan.core.PackageSpec`, its
hidden parameters and the gripper into the quantities the dynamics need (static sag per
edge, hinge and swing stiffness, pivot, inertia). Every equation is derived in
``docs/testbed.md`` ("Package"); the numbers in comments refer to its equations.

The package's other concepts live in their own modules and are re-exported here:

- :mod:`~fosplan.testbed.hidden`: :class:`HiddenParameters`, :class:`PackagePrior`,
  the calibrated package kinds;
- :mod:`~fosplan.testbed.sag`: gravity and the pseudo-rigid-body sag of an overhang
  (Eq. P2-P3);
- :mod:`~fosplan.testbed.catalogue`: the paper's Table I packages and rigid boxes.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from fosplan.core import GripperSpec, PackageSpec
from fosplan.core.checks import readonly
from fosplan.errors import ValidationError
from fosplan.testbed.catalogue import (
    CONTENT_DENSITY_KG_M3,
    ENVELOPE_MARGIN_M,
    TABLE_ONE_EDGE_DISTANCES_M,
    TABLE_ONE_MASSES_KG,
    rigid_box,
    table_one,
    table_spec,
)
from fosplan.testbed.hidden import (
    CALIBRATED_KINDS,
    HiddenParameters,
    PackagePrior,
    calibrated_defaults,
    package_kind,
)
from fosplan.testbed.sag import (
    GRAVITY_M_S2,
    PRB_GAMMA,
    PRB_K_THETA,
    hinge_stiffness,
    load_number,
    sag_angle,
)

__all__ = [
    "CALIBRATED_KINDS",
    "CONTENT_DENSITY_KG_M3",
    "ENVELOPE_MARGIN_M",
    "GRAVITY_M_S2",
    "PRB_GAMMA",
    "PRB_K_THETA",
    "TABLE_ONE_EDGE_DISTANCES_M",
    "TABLE_ONE_MASSES_KG",
    "HiddenParameters",
    "PackageInstance",
    "PackagePrior",
    "calibrated_defaults",
    "package_kind",
    "rigid_box",
    "sag_angle",
    "table_one",
    "table_spec",
]

logger = logging.getLogger(__name__)

@dataclass(frozen=True, eq=False)
class PackageInstance:
    """One physical package on the gripper: spec + hidden parameters + derived physics.

    Construction computes, from the observable geometry and the hidden parameters, the
    quantities of ``docs/testbed.md`` ("Package"). All derived arrays are read-only;
    edge arrays follow ``spec.edge_directions`` (edges 1..4).

    Parameters
    ----------
    spec : PackageSpec
        Observable description.
    hidden : HiddenParameters
        Hidden physical parameters.
    gripper : GripperSpec
        The gripper that holds the package (cup reach d_c per edge).

    Attributes
    ----------
    cup_reach_m : ndarray, shape (4,)
        d_c: grasp centre to the farthest cup lip along v_j, m.
    overhang_m : ndarray, shape (4,)
        l_o = d_f - d_c: free envelope beyond the lip, m (Eq. P1).
    hinge_stiffness_nm_rad : ndarray, shape (4,)
        K_j = γ K_Θ D b_j / l_o,j, N·m/rad (Eq. P2).
    load_number : ndarray, shape (4,)
        β_j of the level package at rest (Eq. P3).
    sag0_rad : ndarray, shape (4,)
        θ_j^s(0): static sag per edge with the tool level and at rest, rad (Eq. P3).
    content_m : ndarray, shape (3,)
        Size of the swinging content (the rigid box: the whole box), m.
    content_center_xy_m : ndarray, shape (2,)
        Content centre in the TCP x-y plane, m (``-grasp_point_m``).
    pivot_depth_m : float
        z_p: depth of the swing pivot below the suction face along TCP z, m; negative =
        above the face (Eq. P5).
    com_depth_m : float
        Depth of the content's centre of mass at rest, m (Eq. P4).
    pivot_length_m : float
        L = com_depth - pivot_depth, m.
    inertia_kgm2 : ndarray, shape (3,)
        Principal inertia of the content about its centre of mass, body axes, kg·m^2.
    swing_stiffness_nm_rad : ndarray, shape (2,)
        k_x, k_y: torsional stiffness against swing towards TCP x and y, N·m/rad (Eq. P6).
    swing_damping_nms_rad : ndarray, shape (2,)
        c = 2 ζ sqrt((k + m g L)(m L^2 + I)), N·m·s/rad (Eq. S6).
    natural_frequency_hz : ndarray, shape (2,)
        Small-swing natural frequencies with the tool level, Hz.
    static_gain : ndarray, shape (2,)
        ρ = m g L / (k + m g L): swing per tilt at small tilt, rad/rad (Eq. P7).
    wall_spacing_m : ndarray, shape (4,)
        Envelope size along v_j (distance between the walls of edges j and j + 2), m.
    side_m : ndarray, shape (4,)
        b_j: length of the envelope side of edge j (across v_j), m.
    wall_share : ndarray, shape (4,)
        w_j = b_j / Σ b: share of the hanging load carried by the wall of edge j (Eq. P3);
        0 for a rigid box.
    hanging_share : ndarray, shape (4,)
        (1 - τ_j) w_j: share of the axial load that reaches the gripper through the wall
        and overhang of edge j (Eq. W3); 0 for a rigid box.
    """

    spec: PackageSpec
    hidden: HiddenParameters
    gripper: GripperSpec = field(default_factory=GripperSpec.paper_cell)

    def __post_init__(self) -> None:
        if not isinstance(self.spec, PackageSpec):
            raise ValidationError(f"spec must be a PackageSpec, got {type(self.spec).__name__}")
        if not isinstance(self.hidden, HiddenParameters):
            raise ValidationError(
                f"hidden must be HiddenParameters, got {type(self.hidden).__name__}")
        if not isinstance(self.gripper, GripperSpec):
            raise ValidationError(
                f"gripper must be a GripperSpec, got {type(self.gripper).__name__}")
        spec, hid = self.spec, self.hidden
        dirs = spec.edge_directions
        d_c = np.array([self.gripper.reach_m(v) for v in dirs])
        d_f = spec.edge_extent_m
        l_o = d_f - d_c
        if (l_o <= 1e-3).any():
            j = int(np.argmax(l_o <= 1e-3))
            raise ValidationError(
                f"edge {j + 1} of {spec.name}: the envelope edge is {d_f[j]:.4g} m from the grasp "
                f"centre but the cups reach {d_c[j]:.4g} m; the cups must lie inside the "
                "envelope by more than 1 mm")
        env = spec.envelope_m
        # Side length of the envelope wall of edge j (across v_j) and wall spacing along v_j.
        side = np.abs(dirs[:, 1]) * env[0] + np.abs(dirs[:, 0]) * env[1]
        spacing = np.abs(dirs[:, 0]) * env[0] + np.abs(dirs[:, 1]) * env[1]
        perimeter = float(side.sum())
        m = spec.mass_kg
        self._set("cup_reach_m", d_c)
        share = side / perimeter
        self._set("wall_share", np.zeros(4) if hid.rigid else share)
        self._set("hanging_share", np.zeros(4) if hid.rigid else (1.0 - hid.tightness) * share)
        self._set("overhang_m", l_o)
        self._set("wall_spacing_m", spacing)
        self._set("side_m", side)
        centre = -spec.grasp_point_m
        self._set("content_center_xy_m", centre)
        if hid.rigid:
            box = np.array([env[0], env[1], spec.content_m[2]])
            self._set("content_m", box)
            self._set("hinge_stiffness_nm_rad", np.full(4, np.inf))
            self._set("load_number", np.zeros(4))
            self._set("sag0_rad", np.zeros(4))
            object.__setattr__(self, "pivot_depth_m", 0.0)
            object.__setattr__(self, "com_depth_m", float(box[2] / 2))
            self._set("swing_stiffness_nm_rad", np.full(2, np.inf))
        else:
            content = spec.content_m
            self._set("content_m", content)
            D = hid.bending_rigidity_nm
            K = hinge_stiffness(D, side, l_o)  # Eq. P2
            beta = load_number(1.0 - hid.tightness, m, l_o, D, perimeter)  # Eq. P3
            theta0 = sag_angle(beta)
            self._set("hinge_stiffness_nm_rad", K)
            self._set("load_number", beta)
            self._set("sag0_rad", theta0)
            # Eq. P4: the content top hangs at the level of the overhang tips.
            drop = float(np.mean(l_o * np.sin(theta0)))
            object.__setattr__(self, "com_depth_m", drop + float(content[2]) / 2)
            # Eq. P5: instant centre of the four overhang links (above the face).
            object.__setattr__(self, "pivot_depth_m", -float(np.mean(d_c * np.tan(theta0))))
            # Eq. P6: swing towards v resists with sum_j K_j (v_j . v)^2.
            kx = float(np.sum(K * dirs[:, 0] ** 2))
            ky = float(np.sum(K * dirs[:, 1] ** 2))
            self._set("swing_stiffness_nm_rad", np.array([kx, ky]))
        L = self.com_depth_m - self.pivot_depth_m
        object.__setattr__(self, "pivot_length_m", float(L))
        c = self.content_m
        block = m / 12.0 * np.array([c[1] ** 2 + c[2] ** 2, c[0] ** 2 + c[2] ** 2,
                                     c[0] ** 2 + c[1] ** 2])
        inertia = block * (1.0 if hid.rigid else hid.inertia_factor)
        self._set("inertia_kgm2", inertia)
        if hid.rigid:
            self._set("swing_damping_nms_rad", np.zeros(2))
            self._set("natural_frequency_hz", np.full(2, np.inf))
            self._set("static_gain", np.zeros(2))
        else:
            k = self.swing_stiffness_nm_rad
            mgl = m * GRAVITY_M_S2 * L
            # swing towards x turns about body y (I_y), towards y about body x (I_x)
            i_eff = m * L**2 + np.array([inertia[1], inertia[0]])
            self._set("swing_damping_nms_rad", 2.0 * hid.damping_ratio * np.sqrt((k + mgl) * i_eff))
            self._set("natural_frequency_hz", np.sqrt((k + mgl) / i_eff) / (2 * np.pi))
            self._set("static_gain", mgl / (k + mgl))

    def _set(self, name: str, value: np.ndarray) -> None:
        object.__setattr__(self, name, readonly(value))

    @property
    def rigid(self) -> bool:
        """True for a rigid box."""
        return self.hidden.rigid

    @property
    def mass_kg(self) -> float:
        """Total mass, kg (all of it swings with the content; the envelope is light)."""
        return self.spec.mass_kg

    def rigid_twin(self) -> PackageInstance:
        """The rigid box of the same mass and size (:func:`rigid_box`), on the same gripper."""
        return PackageInstance(rigid_box(self.spec), replace(self.hidden, rigid=True),
                               self.gripper)

    def describe(self) -> dict[str, Any]:
        """JSON-ready summary of the derived physics (for logs and reports)."""
        def arr(a: np.ndarray) -> list[float | None]:
            return [None if not np.isfinite(x) else float(x) for x in np.asarray(a).ravel()]
        return {
            "name": self.spec.name,
            "rigid": self.rigid,
            "mass_kg": self.mass_kg,
            "sag0_rad": arr(self.sag0_rad),
            "overhang_m": arr(self.overhang_m),
            "hinge_stiffness_nm_rad": arr(self.hinge_stiffness_nm_rad),
            "pivot_depth_m": self.pivot_depth_m,
            "pivot_length_m": self.pivot_length_m,
            "swing_stiffness_nm_rad": arr(self.swing_stiffness_nm_rad),
            "natural_frequency_hz": arr(self.natural_frequency_hz),
            "static_gain": arr(self.static_gain),
            "hidden": self.hidden.to_dict(),
        }

