"""The package-cup interface: dynamic curvature, wrench on the cups, suction capacity, drop.

Given the content's swing and loads (:mod:`fosplan.testbed.swing`,
:mod:`fosplan.testbed.loads`), this module computes

* the dynamic curvature of every edge, ``θ_j = Θ(β_j λ_z ω_j) + arcsin(u · v_j)``
  (Eq. C1-C3 of ``docs/testbed.md``): the large-deflection sag of the overhang under the
  current axial load and the lever-rule share of edge j's wall, plus the swing of the
  content projected on the edge (the overhang turns with the content);
* the load of every cup: the part of the package wrench that goes through the gripped
  patch, distributed as on a rigid plate on identical cups (Eq. W2); the hanging part,
  which the walls bring to the outer lips of the cups nearest each edge (Eq. W3-W4); and
  the share of each overhang's bending moment that those lips take (Eq. W5);
* each cup's capacity, ``V_i = ΔP A s (1 + ε) η_i`` with the seal erosion
  ``η_i = Π_j cos θ_j`` over the edges whose outermost cup row holds cup i (Eq. V1-V2);
* the demand/capacity ratios: lip opening of each cup from the ring contact model,
  ``(f_n + 2 |m| / r) / V`` (Eq. V3), and friction of the group,
  ``|F_t| / (μ N) + |M_z| / (μ Σ N_i ρ_i)`` (Eq. V4), in the spirit of the suction
  contact wrench limits of Dex-Net 3.0 (Mahler et al., ICRA 2018) and the pull-off /
  friction limits of Pham & Pham (ICRA 2019);
* the drop: the first time a ratio has stayed above 1 for the dwell (20 ms), the time
  the manifold needs to vent through an opened lip (Eq. D1).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Final, NamedTuple

import numpy as np

from fosplan.core import GripperSpec
from fosplan.core.checks import check_positive, readonly
from fosplan.errors import ShapeError, ValidationError
from fosplan.testbed.loads import ContentLoads
from fosplan.testbed.package import PackageInstance
from fosplan.testbed.sag import GRAVITY_M_S2, sag_angle

__all__ = [
    "DEFAULT_CUP_SD",
    "DEFAULT_CUP_TILT_STIFFNESS",
    "DEFAULT_DWELL_S",
    "DEFAULT_FRICTION",
    "DEFAULT_RUN_SD",
    "SHEET_SPANS",
    "CupLayout",
    "CupLoads",
    "EdgeModel",
    "EdgeState",
    "InterfaceState",
    "SuctionModel",
    "edge_curvature",
]

logger = logging.getLogger(__name__)

#: Friction coefficient of a rubber lip on paperboard or film (0.4-0.6 in handbooks;
#: the value Dex-Net 3.0 uses in its contact model).
DEFAULT_FRICTION: Final = 0.5
#: Time a ratio must stay above 1 before the package leaves, s: the venting time of the
#: cups and manifold through an opened lip (gripper makers quote 10-50 ms).
DEFAULT_DWELL_S: Final = 0.020
#: Run-to-run variation of the vacuum level (supply pressure, surface state), all cups
#: alike: relative standard deviation.
DEFAULT_RUN_SD: Final = 0.03
#: Cup-to-cup variation of each run (lip seating): relative standard deviation.
DEFAULT_CUP_SD: Final = 0.02
#: Tilt stiffness of one bellows cup, N·m/rad. No datasheet gives it; a bellows cup is
#: built to follow tilted surfaces (20-30 deg of angle compensation under 0.01-0.02 N·m,
#: i.e. 0.019-0.057 N·m/rad). Within that range two of the paper's observations bracket
#: it (docs/testbed.md, "Cell priors"): the tilted paths need a slowdown from full speed
#: (Table V, tau4 and tau5: >= ~0.04) and every package is held still in every pose of
#: the paths (Sec. VI-D: <= ~0.055).
DEFAULT_CUP_TILT_STIFFNESS: Final = 0.045
#: Models of the sheet span from an edge's cup row to the next row (Eq. W5):
#: "restrained" (default): the next row's cups hold the span's far end against
#: deflection and, through their own tilt stiffness, against rotation, so the span's
#: near-end rotational stiffness is (D b / s) (4 - 4 / (4 + n' k_t s / (D b))) by the
#: slope-deflection equations (between 3 D b / s, pinned, and 4 D b / s, clamped);
#: "free": D b / s, a span free at its far end (the testbed's earlier, softer model; the
#: stress prior).
SHEET_SPANS: Final = ("restrained", "free")


# --------------------------------------------------------------------------- curvature


@dataclass(frozen=True, eq=False)
class EdgeModel:
    """Per-edge constants of a batch for the curvature and load-path model (read-only).

    Parameters
    ----------
    load_number : ndarray, shape (B, 4)
        β_j of the level package at rest (Eq. P3).
    hanging_share : ndarray, shape (B, 4)
        (1 - τ_j) w_j: share of the axial load carried by the wall of edge j (Eq. W3).
    hinge_stiffness_nm_rad : ndarray, shape (B, 4)
        K_j of the overhang hinges, N·m/rad (0 for rigid boxes).
    sheet_rigidity_nm2 : ndarray, shape (B, 4)
        D b_j: bending rigidity of the sheet across edge j's side, N·m^2 (0 for rigid).
    directions : ndarray, shape (B, 4, 3)
        Edge directions v_j in the TCP frame.
    wall_spacing_m : ndarray, shape (B, 4)
        Envelope size along v_j, m.
    content_center_m : ndarray, shape (B, 3)
        Rest position of the content's centre of mass (x, y: content centre; z: depth), m.
    mass_kg : ndarray, shape (B,)
    rigid : ndarray of bool, shape (B,)
    """

    load_number: np.ndarray
    hanging_share: np.ndarray
    hinge_stiffness_nm_rad: np.ndarray
    sheet_rigidity_nm2: np.ndarray
    directions: np.ndarray
    wall_spacing_m: np.ndarray
    content_center_m: np.ndarray
    mass_kg: np.ndarray
    rigid: np.ndarray

    @classmethod
    def from_instances(cls, instances: Sequence[PackageInstance]) -> EdgeModel:
        """Stack the edge constants of package instances."""
        if len(instances) == 0:
            raise ShapeError("no package instance given")
        centre = [(*p.content_center_xy_m, p.com_depth_m) for p in instances]
        return cls(
            load_number=readonly(np.array([p.load_number for p in instances])),
            hanging_share=readonly(np.array([p.hanging_share for p in instances])),
            hinge_stiffness_nm_rad=readonly(np.array(
                [np.zeros(4) if p.rigid else p.hinge_stiffness_nm_rad for p in instances])),
            sheet_rigidity_nm2=readonly(np.array(
                [np.zeros(4) if p.rigid else p.hidden.bending_rigidity_nm * p.side_m
                 for p in instances])),
            directions=readonly(np.array([p.spec.edge_directions for p in instances])),
            wall_spacing_m=readonly(np.array([p.wall_spacing_m for p in instances])),
            content_center_m=readonly(np.array(centre)),
            mass_kg=readonly(np.array([p.mass_kg for p in instances])),
            rigid=np.array([p.rigid for p in instances]),
        )


@dataclass(frozen=True, eq=False)
class EdgeState:
    """Curvature and wall loads of every edge along a batch of runs (read-only).

    Parameters
    ----------
    curvature : ndarray, shape (B, N, 4)
        θ_j, rad (> 0: the envelope drops going outward); 0 for rigid boxes (Eq. C3).
    wall_load_n : ndarray, shape (B, N, 4)
        W_j: axial load reaching the gripper through the wall and overhang of edge j, N
        (Eq. W3); 0 for rigid boxes.
    hinge_moment_nm : ndarray, shape (B, N, 4)
        K_j max(θ_j, 0): bending moment of overhang j at the lip line, N·m (Eq. W5).
    sheet_rigidity_nm2 : ndarray, shape (B, 4)
        D b_j, N·m^2.
    """

    curvature: np.ndarray
    wall_load_n: np.ndarray
    hinge_moment_nm: np.ndarray | None = None
    sheet_rigidity_nm2: np.ndarray | None = None


def edge_curvature(edges: EdgeModel, loads: ContentLoads) -> EdgeState:
    """Dynamic curvature and wall load of every edge at every step (Eq. C1-C3, W3).

    Parameters
    ----------
    edges : EdgeModel
        Per-edge constants of the B experiments.
    loads : ContentLoads
        Content position, rod direction and load, shape (B, N, 3).

    Returns
    -------
    EdgeState
    """
    fz = np.maximum(loads.force_n[..., 2], 0.0)
    lam = fz / (edges.mass_kg * GRAVITY_M_S2)[:, None]                           # Eq. C1
    offset = loads.com_m - edges.content_center_m[:, None, :]
    share = 1.0 + 2.0 * np.einsum("bnk,bjk->bnj", offset, edges.directions) / (
        edges.wall_spacing_m[:, None, :])                                         # Eq. C2
    share = np.clip(share, 0.0, 2.0)
    sag = sag_angle(edges.load_number[:, None, :] * lam[..., None] * share)
    swing = np.arcsin(np.clip(np.einsum("bnk,bjk->bnj", loads.rod, edges.directions), -1, 1))
    theta = sag + swing                                                           # Eq. C3
    theta[edges.rigid] = 0.0
    wall = edges.hanging_share[:, None, :] * share * fz[..., None]                # Eq. W3
    wall[edges.rigid] = 0.0
    hinge = edges.hinge_stiffness_nm_rad[:, None, :] * np.maximum(theta, 0.0)    # Eq. W5
    return EdgeState(readonly(theta), readonly(wall), readonly(hinge),
                     edges.sheet_rigidity_nm2)


# --------------------------------------------------------------------------- suction


@dataclass(frozen=True, eq=False)
class InterfaceState:
    """Demand/capacity of the cups along a batch of runs (arrays read-only).

    Parameters
    ----------
    cup_ratio : ndarray, shape (B, N, n_cups)
        Lip-opening ratio ``(f_n + 2 |m| / r) / V`` of every cup (>= 0).
    friction_ratio : ndarray, shape (B, N)
        Group friction ratio (Eq. V4).
    capacity_n : ndarray, shape (B, N, n_cups)
        Cup capacities V_i, N.
    cup_force_n : ndarray, shape (B, N, n_cups)
        Axial pull on every cup, N (> 0 pulls the cup off).
    """

    cup_ratio: np.ndarray
    friction_ratio: np.ndarray
    capacity_n: np.ndarray
    cup_force_n: np.ndarray

    @property
    def demand(self) -> np.ndarray:
        """Overall ratio ``max(max_i cup_ratio, friction_ratio)``, shape (B, N)."""
        return np.maximum(self.cup_ratio.max(axis=-1), self.friction_ratio)


@dataclass(frozen=True, eq=False)
class CupLoads:
    """The vacuum-independent loads of the cups along a batch of runs (read-only).

    Parameters
    ----------
    cup_force_n : ndarray, shape (B, N, n_cups)
        Axial pull f_n on every cup, N (> 0 pulls the cup off; Eq. W2-W4).
    lip_opening_n : ndarray, shape (B, N, n_cups)
        ``max(f_n + 2 |m| / r, 0)``: the numerator of the lip-opening ratio (Eq. V3), N.
    erosion : ndarray, shape (B, N, n_cups)
        η_i, the seal erosion by the curved edges (Eq. V2).
    tangential_force_n : ndarray, shape (B, N)
        |F_t| of the package on the gripper, N (Eq. V4).
    torsion_nm : ndarray, shape (B, N)
        |M_z| about the cup centroid, N·m (Eq. V4).
    """

    cup_force_n: np.ndarray
    lip_opening_n: np.ndarray
    erosion: np.ndarray
    tangential_force_n: np.ndarray
    torsion_nm: np.ndarray


class CupLayout(NamedTuple):
    """The cup layout as the interface equations use it (:meth:`SuctionModel.cup_layout`).

    Attributes
    ----------
    cups_m : ndarray, shape (n_cups, 2)
        Cup centres relative to the cup centroid, TCP x-y, m.
    centroid_m : ndarray, shape (3,)
        The cup centroid in the TCP frame, m.
    force_map : ndarray, shape (n_cups, 3)
        G: axial cup forces of the rigid plate from (F_z, M_x, M_y) (Eq. W2), 1/m for the
        moment columns.
    tilt_map : ndarray, shape (2, 3)
        Tilt moments (m_x, m_y) of every cup from (F_z, M_x, M_y) (Eq. W2), m.
    friction_arm_m : ndarray, shape (n_cups,)
        sqrt(x^2 + y^2 + r^2) of every cup about the centroid (Eq. V4), m.
    """

    cups_m: np.ndarray
    centroid_m: np.ndarray
    force_map: np.ndarray
    tilt_map: np.ndarray
    friction_arm_m: np.ndarray


@dataclass(frozen=True, eq=False)
class SuctionModel:
    """Suction capacity and drop rule of a multi-cup gripper on one vacuum manifold.

    Parameters
    ----------
    gripper : GripperSpec, default ``GripperSpec.paper_cell()``
        Cup layout, lip radius and vacuum.
    friction_coefficient : float, default 0.5
        μ of the cup lips on the envelope.
    dwell_s : float, default 0.020
        Time a ratio must stay above 1 before the package drops, s.
    run_sd : float, default 0.03
        Relative standard deviation of the common capacity factor of a run.
    cup_sd : float, default 0.02
        Relative standard deviation of each cup's factor in a run.
    cup_tilt_stiffness_nm_rad : float, default 0.045
        Tilt stiffness of one bellows cup, N·m/rad: a bellows cup is built to follow a
        tilted surface (20-30 deg of angle compensation under 0.01-0.02 N·m: 0.019-0.057
        N·m/rad). Sets how much of an overhang's bending moment the lips of its row take
        (Eq. W5); see :data:`DEFAULT_CUP_TILT_STIFFNESS` for the value.
    sheet_span : {"restrained", "free"}, default "restrained"
        Model of the sheet span between an edge's cup row and the next (Eq. W5, see
        :data:`SHEET_SPANS`): its far end held by the next row's cups
        (``"restrained"``), or free (``"free"``, the stress prior's softer span).
    """

    gripper: GripperSpec = field(default_factory=GripperSpec.paper_cell)
    friction_coefficient: float = DEFAULT_FRICTION
    dwell_s: float = DEFAULT_DWELL_S
    run_sd: float = DEFAULT_RUN_SD
    cup_sd: float = DEFAULT_CUP_SD
    cup_tilt_stiffness_nm_rad: float = DEFAULT_CUP_TILT_STIFFNESS
    sheet_span: str = "restrained"

    def __post_init__(self) -> None:
        if not isinstance(self.gripper, GripperSpec):
            raise ValidationError(
                f"gripper must be a GripperSpec, got {type(self.gripper).__name__}")
        check_positive("friction_coefficient", self.friction_coefficient, unit="")
        check_positive("dwell_s", self.dwell_s, unit="s", strict=False)
        for name in ("run_sd", "cup_sd"):
            v = check_positive(name, getattr(self, name), unit="", strict=False)
            if v > 0.2:
                raise ValidationError.out_of_range(name, v, lower=0.0, upper=0.2)
        cups = self.gripper.cup_positions_m[:, :2]
        centroid = cups.mean(axis=0)
        rel = cups - centroid
        n = cups.shape[0]
        r = self.gripper.cup_radius_m
        kr = r**2 / 2.0  # tilt stiffness of a ring over its axial stiffness (Eq. W2)
        x, y = rel[:, 0], rel[:, 1]
        S = np.array([[n, y.sum(), -x.sum()],
                      [y.sum(), (y * y).sum() + n * kr, -(x * y).sum()],
                      [-x.sum(), -(x * y).sum(), (x * x).sum() + n * kr]])
        try:
            S_inv = np.linalg.inv(S)
        except np.linalg.LinAlgError:  # pragma: no cover - GripperSpec forbids overlaps
            raise ValidationError("the cup layout cannot carry a moment") from None
        G = np.column_stack([np.ones(n), y, -x]) @ S_inv          # f = G @ (Fz, Mx, My)
        object.__setattr__(self, "_centroid", np.array([*centroid, 0.0]))
        object.__setattr__(self, "_force_map", readonly(G))
        object.__setattr__(self, "_tilt_map", readonly(kr * S_inv[1:, :]))  # m = kr (φx, φy)
        object.__setattr__(self, "_friction_arm", readonly(np.sqrt(x**2 + y**2 + r**2)))
        check_positive("cup_tilt_stiffness_nm_rad", self.cup_tilt_stiffness_nm_rad,
                       unit="N·m/rad")
        if self.sheet_span not in SHEET_SPANS:
            raise ValidationError(f"sheet_span = {self.sheet_span!r}; valid: "
                                  f"{', '.join(SHEET_SPANS)}")

    @property
    def nominal_cup_force_n(self) -> float:
        """ΔP A of one sealed cup on a flat surface, N (Eq. V1): 20.4 N in the paper cell."""
        return self.gripper.vacuum_kpa * 1e3 * self.gripper.cup_area_m2

    def outer_rows(self, edge_directions: np.ndarray) -> np.ndarray:
        """Which cups form the row nearest to each edge, shape (4, n_cups) bool.

        The row of edge j holds the cups whose projection on v_j lies within 1 mm of
        the largest: the cups whose lips meet the curved envelope first.
        """
        d = np.asarray(edge_directions, dtype=np.float64)
        proj = d @ self.gripper.cup_positions_m.T          # (4, n_cups)
        return proj >= proj.max(axis=1, keepdims=True) - 1e-3

    def lip_share(self, edge_directions: np.ndarray, sheet_rigidity_nm2: np.ndarray) -> np.ndarray:
        """χ_j: share of overhang j's bending moment taken by the lips of its row (Eq. W5).

        ``χ = n k_t / (n k_t + K_s)``: the row's n cups (tilt stiffness k_t each) and
        the sheet over the pitch s to the next row share the moment as parallel
        springs. The sheet's end rotational stiffness K_s is, with a = D b / s and n'
        cups in the next row, ``a (4 - 4 a / (4 a + n' k_t))`` for a span whose far
        end the next row holds (``sheet_span="restrained"``: slope-deflection
        equations of a beam with a rotational spring n' k_t at its far end) or ``a``
        (``"free"``). χ = 1 when the row has no inner neighbour.

        Parameters
        ----------
        edge_directions : ndarray, shape (B, 4, 3)
        sheet_rigidity_nm2 : ndarray, shape (B, 4)
            D b_j, N·m^2.

        Returns
        -------
        ndarray, shape (B, 4)
        """
        k_lip = self.cup_tilt_stiffness_nm_rad
        out = np.ones(np.shape(sheet_rigidity_nm2))
        for b, dirs in enumerate(np.asarray(edge_directions, dtype=np.float64)):
            proj = dirs @ self.gripper.cup_positions_m.T            # (4, n)
            for j in range(proj.shape[0]):
                levels = np.unique(np.round(proj[j], 6))
                n_row = int((proj[j] >= levels[-1] - 1e-3).sum())
                if levels.size < 2:
                    continue
                pitch = levels[-1] - levels[-2]
                lips = n_row * k_lip
                a = sheet_rigidity_nm2[b, j] / pitch
                if self.sheet_span == "restrained" and a > 0:
                    n_next = int((np.abs(proj[j] - levels[-2]) <= 1e-3).sum())
                    sheet = a * (4.0 - 4.0 * a / (4.0 * a + n_next * k_lip))
                else:
                    sheet = a
                out[b, j] = lips / (lips + sheet)
        return out

    def cup_layout(self) -> CupLayout:
        """The cup layout arrays of :meth:`cup_loads` and :meth:`ratios` (read-only).

        Returns
        -------
        CupLayout
        """
        return CupLayout(
            cups_m=readonly(self.gripper.cup_positions_m[:, :2] - self._centroid[:2]),
            centroid_m=readonly(self._centroid), force_map=self._force_map,
            tilt_map=self._tilt_map, friction_arm_m=self._friction_arm)

    def draw_factors(self, rng: np.random.Generator) -> np.ndarray:
        """Capacity factors ``(1 + ε_run)(1 + ε_i)`` of one run, shape (n_cups,)."""
        n = self.gripper.n_cups
        f = (1.0 + self.run_sd * rng.standard_normal()) * (
            1.0 + self.cup_sd * rng.standard_normal(n))
        return np.clip(f, 0.5, 1.5)

    def evaluate(self, loads: ContentLoads, edges: EdgeState, edge_directions: np.ndarray,
                 seal_quality: np.ndarray, factors: np.ndarray) -> InterfaceState:
        """Cup loads, capacities and ratios along a batch of runs.

        ``evaluate(...) == ratios(cup_loads(loads, edges, edge_directions), seal_quality,
        factors)``: the loads do not depend on the vacuum, so a caller that evaluates
        one batch at several vacuum levels (vacuum derating) computes them once.

        Parameters
        ----------
        loads : ContentLoads
            Wrench of the package on the gripper about the TCP origin, shape (B, N, 3).
        edges : EdgeState
            Curvature θ_j, wall loads W_j and hinge moments, shape (B, N, 4).
        edge_directions : ndarray, shape (B, 4, 3)
            v_j of each experiment's package, TCP frame.
        seal_quality : ndarray, shape (B,)
            s of each package (1 for rigid boxes).
        factors : ndarray, shape (B, n_cups)
            Run capacity factors (:meth:`draw_factors`); scaling them by v is running
            at v times the supply vacuum.
        """
        return self.ratios(self.cup_loads(loads, edges, edge_directions), seal_quality,
                           factors)

    def cup_loads(self, loads: ContentLoads, edges: EdgeState,
                  edge_directions: np.ndarray) -> CupLoads:
        """The vacuum-independent part of :meth:`evaluate` (Eq. W1-W5, V2).

        Parameters
        ----------
        loads : ContentLoads
            Shape (B, N, 3).
        edges : EdgeState
            Shape (B, N, 4).
        edge_directions : ndarray, shape (B, 4, 3)

        Returns
        -------
        CupLoads
        """
        F = loads.force_n
        M = loads.moment_nm - np.cross(self._centroid, F)   # about the cup centroid
        B, N = F.shape[:2]
        theta, wall = edges.curvature, edges.wall_load_n
        if theta.shape != (B, N, 4) or wall.shape != (B, N, 4):
            raise ShapeError.expected("edges.curvature", theta.shape, f"({B}, {N}, 4)")
        r = self.gripper.cup_radius_m
        cups = self.gripper.cup_positions_m[:, :2] - self._centroid[:2]
        dirs = np.asarray(edge_directions, dtype=np.float64)[..., :2]          # (B, 4, 2)
        rows = np.stack([self.outer_rows(d) for d in edge_directions]).astype(np.float64)
        per_cup = rows / rows.sum(axis=-1, keepdims=True)                      # (B, 4, n)
        # Eq. W4: W_j enters at the outer lip points c_i + r v_j of edge j's row
        arm = np.einsum("bjc,ck->bjk", per_cup, cups) + r * dirs                # (B, 4, 2)
        wall_mx = np.einsum("bnj,bj->bn", wall, arm[..., 1])
        wall_my = -np.einsum("bnj,bj->bn", wall, arm[..., 0])
        rhs = np.stack([F[..., 2] - wall.sum(-1), M[..., 0] - wall_mx, M[..., 1] - wall_my],
                       axis=-1)                                                 # Eq. W2
        f_n = rhs @ self._force_map.T + np.einsum("bnj,bjc->bnc", wall, per_cup)
        tilt = rhs @ self._tilt_map.T                                           # (B, N, 2)
        lip = r * np.stack([dirs[..., 1], -dirs[..., 0]], axis=-1)              # (B, 4, 2)
        peel = wall * r
        if edges.hinge_moment_nm is not None:
            share = self.lip_share(edge_directions, edges.sheet_rigidity_nm2)    # (B, 4)
            peel = peel + share[:, None, :] * edges.hinge_moment_nm
        unit = lip / r
        mx = tilt[..., 0:1] + np.einsum("bnj,bjc,bj->bnc", peel, per_cup, unit[..., 0])
        my = tilt[..., 1:2] + np.einsum("bnj,bjc,bj->bnc", peel, per_cup, unit[..., 1])
        m_lip = np.hypot(mx, my)                                                # (B, N, n)
        # Eq. V2: erosion of each cup by the edges whose outer row it belongs to
        log_cos = np.log(np.maximum(np.cos(np.clip(theta, 0.0, math.pi / 2)), 1e-12))
        eta = np.exp(np.einsum("bnj,bjc->bnc", log_cos, rows))
        opening = np.maximum(f_n + 2.0 * m_lip / r, 0.0)                         # Eq. V3
        return CupLoads(readonly(f_n), readonly(opening), readonly(eta),
                        readonly(np.hypot(F[..., 0], F[..., 1])), readonly(np.abs(M[..., 2])))

    def ratios(self, cup: CupLoads, seal_quality: np.ndarray,
               factors: np.ndarray) -> InterfaceState:
        """Capacities and ratios from the cup loads at one vacuum level (Eq. V1, V3, V4).

        Parameters
        ----------
        cup : CupLoads
            From :meth:`cup_loads`, shape (B, N, n_cups).
        seal_quality : ndarray, shape (B,)
        factors : ndarray, shape (B, n_cups)
            Run capacity factors times the fraction of the supply vacuum.

        Returns
        -------
        InterfaceState
        """
        f_n = cup.cup_force_n
        V = self.nominal_cup_force_n * (np.asarray(seal_quality)[:, None]
                                        * factors)[:, None, :] * cup.erosion
        ratio = cup.lip_opening_n / np.maximum(V, 1e-9)                         # Eq. V3
        normal = np.maximum(V - f_n, 0.0)                                        # Eq. V4
        mu = self.friction_coefficient
        fric = cup.tangential_force_n / np.maximum(mu * normal.sum(-1), 1e-9) + (
            cup.torsion_nm / np.maximum(mu * (normal * self._friction_arm).sum(-1), 1e-12))
        return InterfaceState(readonly(ratio), readonly(fric), readonly(V), f_n)

    def dwell_steps(self, dt_s: float) -> int:
        """The dwell of the drop rule in steps of a demand series, ``round(dwell / dt)``.

        Parameters
        ----------
        dt_s : float
            Step of the demand series, s.

        Returns
        -------
        int
            n >= 0: a drop needs ``demand > 1`` at n + 1 consecutive steps (Eq. D1).
        """
        return max(round(self.dwell_s / dt_s), 0)

    def held_demand(self, demand: np.ndarray, dt_s: float) -> np.ndarray:
        """Largest demand level held for a whole dwell window, per run (Eq. D1's view).

        Parameters
        ----------
        demand : ndarray, shape (B, N)
            Demand/capacity ratio per step (dimensionless), typically the nominal one
            (capacity factors 1) of :class:`~fosplan.testbed.RunTruth`.
        dt_s : float
            Step of ``demand``, s; the window spans :meth:`dwell_steps` + 1 steps.

        Returns
        -------
        ndarray, shape (B,)
            ``max_k min(demand[k - n .. k])`` with n = round(dwell / dt) steps: a run
            whose value exceeds 1 drops under :meth:`first_drop` (and conversely), so
            ``1 / value`` is the run's margin against the drop rule.
        """
        d = np.asarray(demand, dtype=np.float64)
        n_dwell = self.dwell_steps(dt_s)
        if n_dwell == 0:
            return d.max(axis=1)
        if d.shape[1] <= n_dwell:
            return np.zeros(d.shape[0])
        windows = np.lib.stride_tricks.sliding_window_view(d, n_dwell + 1, axis=1)
        return windows.min(axis=-1).max(axis=1)

    def first_drop(self, demand: np.ndarray, dt_s: float) -> np.ndarray:
        """Step index at which each run drops, or -1 (Eq. D1).

        Parameters
        ----------
        demand : ndarray, shape (B, N)
            Overall demand/capacity ratio per step (dimensionless), as
            :attr:`InterfaceState.demand` gives it.
        dt_s : float
            Step of ``demand``, s.

        Returns
        -------
        ndarray of int64, shape (B,)
            First step k at which ``demand > 1`` has held for the dwell (``k - k0 >=
            round(dwell / dt)`` with k0 the first step of the run of exceedances), -1
            where the package holds.
        """
        n_dwell = self.dwell_steps(dt_s)
        exceed = demand > 1.0
        idx = np.arange(exceed.shape[1])
        last_ok = np.maximum.accumulate(np.where(exceed, -1, idx[None, :]), axis=1)
        run = idx[None, :] - last_ok           # consecutive exceedances ending at k
        hit = run > n_dwell if n_dwell > 0 else exceed
        first = np.where(hit.any(axis=1), hit.argmax(axis=1), -1)
        return first.astype(np.int64)
