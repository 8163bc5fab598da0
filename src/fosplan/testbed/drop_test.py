"""The drop test of executed runs: interface demand, the drop rule, vacuum derating.

After the swing of a batch is integrated, every run's interface is evaluated at the
MoCap frames (:func:`drop_test`): the curvature of its edges, the loads of its cups and
their demand/capacity ratios at the run's capacity factors and at the nominal vacuum,
then the drop rule of :class:`~fosplan.testbed.interface.SuctionModel` (Eq. D1) decides
whether and when the package left. :func:`derate` measures every run's margin as a
real cell does, by repeating the transport at reduced supply vacuum and bisecting for
the critical fraction v* at which it still holds (:mod:`fosplan.data.derating`). The
swing does not depend on the vacuum, so the repeats are re-evaluations of the
interface with the run's capacity factors scaled by v (``V = nominal x seal x factors
x erosion``, so this is exactly running at v x the supply vacuum).
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from fosplan.core.checks import readonly
from fosplan.data.derating import VacuumDerating, bisect_steps
from fosplan.testbed.interface import (
    CupLoads,
    EdgeModel,
    EdgeState,
    InterfaceState,
    SuctionModel,
    edge_curvature,
)
from fosplan.testbed.loads import ContentLoads, use_kernel
from fosplan.testbed.package import PackageInstance
from fosplan.testbed.sag import GRAVITY_M_S2

__all__ = ["DropTest", "derate", "drop_test"]

logger = logging.getLogger(__name__)


def _sealed(a: np.ndarray) -> np.ndarray:
    """``a`` made read-only in place: for fresh arrays that nothing else holds (the
    kernels' outputs, the demands computed here); a copy, as ``readonly`` makes, would
    only cost time."""
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class DropTest:
    """The interface of C runs along their frames, and the drop rule's verdict (read-only).

    Parameters
    ----------
    dt_s : float
        Step of the series, s (one MoCap frame).
    curvature : ndarray, shape (C, N, 4)
        θ_j of every edge, rad (Eq. C3).
    state : InterfaceState
        Ratios and capacities at the runs' capacity factors, shape (C, N, n_cups).
    cup : CupLoads
        The vacuum-independent cup loads, shape (C, N, n_cups).
    seal_quality : ndarray, shape (C,)
        s of each package (1 for rigid boxes).
    beyond : ndarray of bool, shape (C, N)
        Steps past each run's last frame.
    demand : ndarray, shape (C, N)
        Overall demand/capacity ratio at the runs' capacity factors, 0 beyond the last
        frame.
    nominal_demand : ndarray, shape (C, N)
        The same with the capacity factors set to 1.
    first_drop : ndarray of int64, shape (C,)
        Step at which each run drops (:meth:`SuctionModel.first_drop`), -1 where it holds.
    held_demand : ndarray, shape (C,)
        Largest level of ``nominal_demand`` held for a whole dwell window
        (:meth:`SuctionModel.held_demand`).
    dwell_steps : int
        The dwell in steps (:meth:`SuctionModel.dwell_steps`).
    """

    dt_s: float
    curvature: np.ndarray
    state: InterfaceState
    cup: CupLoads
    seal_quality: np.ndarray
    beyond: np.ndarray
    demand: np.ndarray
    nominal_demand: np.ndarray
    first_drop: np.ndarray
    held_demand: np.ndarray
    dwell_steps: int

    def drop_cause(self, c: int) -> str | None:
        """Which limit of run ``c`` opened first in the dwell that ended in its drop.

        Parameters
        ----------
        c : int
            Run index, 0 <= c < C.

        Returns
        -------
        str or None
            ``"cup k"`` (1-based) or ``"friction"``, read at the first step of the
            dwell window; None when the package held.
        """
        if self.first_drop[c] < 0:
            return None
        k0 = max(int(self.first_drop[c]) - self.dwell_steps, 0)
        cup0, fr0 = self.state.cup_ratio[c, k0], self.state.friction_ratio[c, k0]
        return "friction" if fr0 >= cup0.max() else f"cup {int(np.argmax(cup0)) + 1}"


def drop_test(suction: SuctionModel, instances: Sequence[PackageInstance],
              loads: ContentLoads, factors: np.ndarray, n_frames: np.ndarray,
              dt_s: float, *, kernel: str = "auto") -> DropTest:
    """Evaluate the interface of C runs and apply the drop rule (Eq. C1-C3, W1-W5, V1-V4, D1).

    Parameters
    ----------
    suction : SuctionModel
        Capacity and drop rule of the cell.
    instances : sequence of PackageInstance, length C
        The packages on the gripper.
    loads : ContentLoads
        Their content loads at the frames, shape (C, N, 3).
    factors : ndarray, shape (C, n_cups)
        The runs' capacity factors at the full supply vacuum.
    n_frames : ndarray of int, shape (C,)
        Number of frames of each run (<= N); the steps after them do not count.
    dt_s : float
        Step of the loads, s.
    kernel : {"auto", "numba", "numpy"}, default "auto"
        The compiled loop of :mod:`fosplan.testbed.interface_kernel` (same equations,
        one frame at a time) or the numpy reference (:func:`edge_curvature`,
        :meth:`SuctionModel.cup_loads`, :meth:`SuctionModel.ratios`); "auto" takes the
        kernel when numba is installed.

    Returns
    -------
    DropTest
    """
    edges = EdgeModel.from_instances(instances)
    seal = np.array([1.0 if q.rigid else q.hidden.seal_quality for q in instances])
    dirs = np.array([q.spec.edge_directions for q in instances])
    if use_kernel(kernel):
        edge, cup, state, demand, nominal = _compiled_interface(suction, instances, edges,
                                                                loads, dirs, seal, factors)
    else:
        edge = edge_curvature(edges, loads)
        # evaluate(...) at the run's factors and at 1, sharing the vacuum-free cup loads
        cup = suction.cup_loads(loads, edge, dirs)
        state = suction.ratios(cup, seal, factors)
        demand = np.array(state.demand)
        nominal = np.array(suction.ratios(cup, seal, np.ones_like(factors)).demand)
    beyond = np.arange(demand.shape[1])[None, :] >= n_frames[:, None]
    demand[beyond] = 0.0
    nominal[beyond] = 0.0
    return DropTest(
        dt_s=dt_s, curvature=edge.curvature, state=state, cup=cup,
        seal_quality=readonly(seal), beyond=_sealed(beyond), demand=_sealed(demand),
        nominal_demand=_sealed(nominal), first_drop=_sealed(suction.first_drop(demand, dt_s)),
        held_demand=readonly(suction.held_demand(nominal, dt_s)),
        dwell_steps=suction.dwell_steps(dt_s))


@lru_cache(maxsize=1024)
def _edge_rows(suction: SuctionModel, directions: bytes, rigidity: bytes
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Outer rows, their normalised form and the lip shares of one package's edges.

    Parameters
    ----------
    suction : SuctionModel
        The cell's suction model (hashed by identity).
    directions : bytes
        ``edge_directions`` (float64, shape (4, 3)) as bytes.
    rigidity : bytes
        D b_j (float64, shape (4,)) as bytes, N·m^2.

    Returns
    -------
    rows, per_cup : ndarray, shape (4, n_cups)
        :meth:`SuctionModel.outer_rows` as 0/1 and divided by the row sizes.
    share : ndarray, shape (4,)
        :meth:`SuctionModel.lip_share`.
    """
    d = np.frombuffer(directions, dtype=np.float64).reshape(4, 3)
    rig = np.frombuffer(rigidity, dtype=np.float64)
    r = suction.outer_rows(d).astype(np.float64)
    return (readonly(r), readonly(r / r.sum(axis=-1, keepdims=True)),
            readonly(suction.lip_share(d[None], rig[None])[0]))


def _compiled_interface(suction: SuctionModel, instances: Sequence[PackageInstance],
                        edges: EdgeModel, loads: ContentLoads, dirs: np.ndarray,
                        seal: np.ndarray, factors: np.ndarray
                        ) -> tuple[EdgeState, CupLoads, InterfaceState, np.ndarray, np.ndarray]:
    """:func:`edge_curvature`, :meth:`SuctionModel.cup_loads` and two
    :meth:`SuctionModel.ratios` (at ``factors`` and at 1) in the compiled kernel.

    The per-package constants (outer rows, lip shares) are computed once per edge
    layout and sheet rigidity (:func:`_edge_rows`).

    Returns
    -------
    edge : EdgeState
    cup : CupLoads
    state : InterfaceState
        At ``factors``.
    demand, nominal : ndarray, shape (C, N)
        Overall ratios at ``factors`` and at factors 1 (writable copies).
    """
    from fosplan.testbed.interface_kernel import interface_kernel
    from fosplan.testbed.sag import sag_table

    layout = suction.cup_layout()
    rows, per_cup, share = [], [], []
    for d, rig in zip(dirs, edges.sheet_rigidity_nm2, strict=True):
        got = _edge_rows(suction, d.tobytes(), rig.tobytes())
        rows.append(got[0])
        per_cup.append(got[1])
        share.append(got[2])
    const = np.column_stack([edges.mass_kg * GRAVITY_M_S2, edges.content_center_m,
                             edges.rigid.astype(np.float64), edges.wall_spacing_m,
                             edges.load_number, edges.hanging_share,
                             edges.hinge_stiffness_nm_rad])
    beta_grid, theta_grid = sag_table()
    (theta, wall, hinge, f_n, opening, eta, tangential, torsion, ratio, friction, capacity,
     demand, nominal) = interface_kernel(
        loads.com_m, loads.rod, loads.force_n, loads.moment_nm, const, dirs,
        np.array(rows), np.array(per_cup), np.array(share), seal, factors, layout.cups_m,
        layout.centroid_m, layout.force_map, layout.tilt_map, layout.friction_arm_m,
        suction.gripper.cup_radius_m, suction.nominal_cup_force_n,
        suction.friction_coefficient, beta_grid, theta_grid)
    edge = EdgeState(_sealed(theta), _sealed(wall), _sealed(hinge), edges.sheet_rigidity_nm2)
    f_n = _sealed(f_n)
    cup = CupLoads(f_n, _sealed(opening), _sealed(eta), _sealed(tangential), _sealed(torsion))
    state = InterfaceState(_sealed(ratio), _sealed(friction), _sealed(capacity), f_n)
    return edge, cup, state, demand, nominal


def derate(suction: SuctionModel, test: DropTest, factors: np.ndarray, lower: float,
           upper: float, tol: float) -> list[VacuumDerating]:
    """Vacuum derating of C runs, bisected together (the protocol of ``bisect_vacuum``).

    Each trial at fractions v is ``SuctionModel.evaluate`` with the factors times v
    (computed as ``ratios(cup, seal, factors * v)``, the same numbers) followed by
    the drop rule ``first_drop``.

    Parameters
    ----------
    suction : SuctionModel
        Capacity and drop rule of the cell.
    test : DropTest
        The runs' drop test at the full supply vacuum (:func:`drop_test`).
    factors : ndarray, shape (C, n_cups)
        The runs' capacity factors at the full supply vacuum.
    lower, upper, tol : float
        Validated bisection settings, fractions of the supply vacuum
        (:func:`~fosplan.data.derating.check_derate_settings`).

    Returns
    -------
    list of VacuumDerating, length C
    """
    C = factors.shape[0]
    cup, seal, beyond, dt = test.cup, test.seal_quality, test.beyond, test.dt_s

    def holds(v: np.ndarray) -> np.ndarray:
        d = np.array(suction.ratios(cup, seal, factors * v[:, None]).demand)
        d[beyond] = 0.0
        return suction.first_drop(d, dt) < 0

    holds_hi = test.first_drop < 0 if upper == 1.0 else holds(np.full(C, upper))
    holds_lo = holds(np.full(C, lower))
    a, b = np.full(C, lower), np.full(C, upper)
    if (holds_hi & ~holds_lo).any():
        for _ in range(bisect_steps(lower, upper, tol)):
            m = 0.5 * (a + b)
            ok = holds(m)
            a, b = np.where(ok, a, m), np.where(ok, m, b)
    out = []
    for c in range(C):
        if not holds_hi[c]:
            out.append(VacuumDerating(upper, "drops_at_full", lower, upper, tol))
        elif holds_lo[c]:
            out.append(VacuumDerating(lower, "holds_at_min", lower, upper, tol))
        else:
            out.append(VacuumDerating(float(0.5 * (a[c] + b[c])), "bracketed", lower,
                                      upper, tol))
    return out
