"""The drop test of executed runs against loads whose verdict is known in closed form."""

from __future__ import annotations

import numpy as np
import pytest

from fosplan.core import GripperSpec, PackageSpec
from fosplan.testbed import ContentLoads, HiddenParameters, PackageInstance, SuctionModel, rigid_box
from fosplan.testbed.drop_test import derate, drop_test

DT = 1 / 240
N = 40


def pull(spec: PackageSpec, ratio: np.ndarray, model: SuctionModel, weakest: float
         ) -> tuple[PackageInstance, ContentLoads]:
    """A rigid box pulled straight off the cups, with demand ``ratio`` per frame.

    A pure pull through the cup centroid loads the six cups alike (Eq. W2) and a rigid
    box has no curvature and no wall loads, so every cup's lip-opening ratio is
    ``F / (6 V_nom f_i)``: with factor ``weakest`` on one cup, its ratio is ``ratio``.
    """
    box = rigid_box(spec)
    inst = PackageInstance(box, HiddenParameters(0.04, 0.5, 0.15, 1.0, rigid=True))
    force = np.zeros((1, N, 3))
    force[0, :, 2] = ratio * 6 * model.nominal_cup_force_n * weakest
    centroid = np.array([*GripperSpec.paper_cell().cup_positions_m[:, :2].mean(axis=0), 0.0])
    com = np.broadcast_to([*inst.content_center_xy_m, inst.com_depth_m], (1, N, 3))
    rod = np.broadcast_to([0.0, 0.0, 1.0], (1, N, 3))
    return inst, ContentLoads(com, rod, force, np.cross(centroid, force))


def test_a_pull_above_capacity_for_the_dwell_drops_at_the_weakest_cup(
        specs: dict[str, PackageSpec]) -> None:
    model = SuctionModel(dwell_s=0.02)                 # 0.02 s / (1/240 s) = 4.8 -> 5 steps
    ratio = np.full(N, 0.5)
    ratio[10:20] = 1.2
    factors = np.array([[1.0, 1.0, 0.9, 1.0, 1.0, 1.0]] * 2)
    insts, loads = zip(*(pull(specs["P1"], ratio, model, 0.9) for _ in range(2)), strict=True)
    both = ContentLoads(*(np.concatenate([getattr(x, f) for x in loads])
                          for f in ("com_m", "rod", "force_n", "moment_nm")))
    # run 1 ends at frame 12: its two frames above 1 do not last the dwell
    test = drop_test(model, list(insts), both, factors, np.array([N, 12]), DT)
    assert test.dwell_steps == 5
    np.testing.assert_allclose(test.demand[0], ratio)
    np.testing.assert_allclose(test.demand[1, 12:], 0.0)
    # at nominal vacuum (factors 1) the weakest cup's ratio is 0.9 x the demand
    np.testing.assert_allclose(test.nominal_demand[0], 0.9 * ratio)
    assert test.first_drop.tolist() == [15, -1]        # the sixth frame above 1
    assert test.drop_cause(0) == "cup 3"
    assert test.drop_cause(1) is None
    np.testing.assert_allclose(test.held_demand, [0.9 * 1.2, 0.9 * 0.5])
    np.testing.assert_allclose(test.curvature, 0.0)
    # derating: run 0 drops at full vacuum; run 1 holds while 0.5 / v <= 1, i.e. v >= 0.5
    tol = 0.01
    d0, d1 = derate(model, test, factors, 0.3, 1.0, tol)
    assert d0.status == "drops_at_full"
    assert d1.status == "bracketed"
    assert d1.critical_fraction == pytest.approx(0.5, abs=tol / 2)
