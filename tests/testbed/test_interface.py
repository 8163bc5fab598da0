"""Cup loads, suction capacity, erosion and the drop rule."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fosplan.core import DEFAULT_EDGE_DIRECTIONS, GripperSpec
from fosplan.errors import ValidationError
from fosplan.testbed import ContentLoads, EdgeState, SuctionModel

DIRS = np.asarray(DEFAULT_EDGE_DIRECTIONS)


def wrench(F: np.ndarray, M: np.ndarray) -> ContentLoads:
    F = np.asarray(F, dtype=float).reshape(1, -1, 3)
    M = np.asarray(M, dtype=float).reshape(1, -1, 3)
    z = np.zeros_like(F)
    return ContentLoads(z, z, F, M)


def evaluate(model: SuctionModel, F, M, theta=None, wall=None, seal=1.0):
    loads = wrench(F, M)
    n = loads.force_n.shape[1]
    th = np.zeros((1, n, 4)) if theta is None else np.asarray(theta, float).reshape(1, n, 4)
    w = np.zeros((1, n, 4)) if wall is None else np.asarray(wall, float).reshape(1, n, 4)
    return model.evaluate(loads, EdgeState(th, w), DIRS[None], np.array([seal]),
                          np.ones((1, model.gripper.n_cups)))


def test_nominal_cup_force_is_vacuum_times_area() -> None:
    m = SuctionModel()
    assert m.nominal_cup_force_n == pytest.approx(45e3 * math.pi * 0.012**2)   # 20.36 N
    assert 6 * m.nominal_cup_force_n == pytest.approx(122.1, abs=0.1)


def test_outer_rows_of_the_paper_cell() -> None:
    rows = SuctionModel().outer_rows(DIRS)
    cups = GripperSpec.paper_cell().cup_positions_m
    for j, v in enumerate(DIRS):
        assert set(np.flatnonzero(rows[j])) == set(np.flatnonzero(cups @ v > cups @ v - 1e9)
                                                    [cups @ v == (cups @ v).max()])
    assert rows.sum(axis=1).tolist() == [2, 3, 2, 3]


def test_pure_pull_is_shared_equally() -> None:
    st = evaluate(SuctionModel(), [[0, 0, 12.0]], [[0, 0, 0]])
    np.testing.assert_allclose(st.cup_force_n[0, 0], 2.0)
    np.testing.assert_allclose(st.cup_ratio[0, 0], 2.0 / SuctionModel().nominal_cup_force_n)


def test_a_moment_is_carried_as_a_rigid_plate() -> None:
    # A moment about y on the 3 x 2 grid loads the cups linearly in x, sums to zero force
    # and reproduces the moment (minus the small share the cups carry by tilting).
    model = SuctionModel()
    st = evaluate(model, [[0, 0, 0]], [[0, 0.3, 0]])
    f = st.cup_force_n[0, 0]
    cups = model.gripper.cup_positions_m
    assert f.sum() == pytest.approx(0.0, abs=1e-12)
    r = model.gripper.cup_radius_m
    share = 6 * r**2 / 2 / ((cups[:, 0] ** 2).sum() + 6 * r**2 / 2)
    assert -(cups[:, 0] * f).sum() == pytest.approx(0.3 * (1 - share))
    np.testing.assert_allclose(f[cups[:, 0] == 0], 0.0, atol=1e-12)
    assert f[cups[:, 0] < 0].min() > 0   # positive My pulls the -x cups


def test_curvature_erodes_the_outer_rows_by_cos_theta() -> None:
    model = SuctionModel()
    th = np.array([0.6, 0.0, 0.0, 0.3])
    st = evaluate(model, [[0, 0, 6.0]], [[0, 0, 0]], theta=th)
    V = st.capacity_n[0, 0] / model.nominal_cup_force_n
    cups = model.gripper.cup_positions_m
    want = np.where(cups[:, 0] > 0.03, math.cos(0.6), 1.0) * np.where(
        cups[:, 1] < 0, math.cos(0.3), 1.0)
    np.testing.assert_allclose(V, want)
    # an edge that curls up (θ < 0) presses the sheet on the face: no erosion
    st = evaluate(model, [[0, 0, 6.0]], [[0, 0, 0]], theta=[-0.5, 0, 0, 0])
    np.testing.assert_allclose(st.capacity_n[0, 0], model.nominal_cup_force_n)


def test_wall_load_peels_at_the_lip() -> None:
    # The same pull through the +x wall loads the +x cups at their outer lips: the ring
    # criterion counts it three times (f + 2 f r / r).
    model = SuctionModel()
    st = evaluate(model, [[0, 0, 2.0]], [[0.0, -2.0 * (0.04 + 0.012), 0.0]],
                  wall=[2.0, 0, 0, 0])
    outer = model.gripper.cup_positions_m[:, 0] > 0.03
    np.testing.assert_allclose(st.cup_force_n[0, 0, outer], 1.0, atol=1e-12)
    np.testing.assert_allclose(st.cup_force_n[0, 0, ~outer], 0.0, atol=1e-12)
    np.testing.assert_allclose(st.cup_ratio[0, 0, outer], 3.0 / model.nominal_cup_force_n)


def test_friction_of_the_group() -> None:
    model = SuctionModel()
    st = evaluate(model, [[5.0, 0, 0]], [[0, 0, 0]])
    assert st.friction_ratio[0, 0] == pytest.approx(5.0 / (0.5 * 6 * model.nominal_cup_force_n))


def test_drop_needs_the_dwell() -> None:
    model = SuctionModel(dwell_s=0.02)
    dt = 1 / 240
    d = np.zeros((3, 40))
    d[0, 10:15] = 1.2          # 5 frames = 16.7 ms above 1: holds
    d[1, 10:16] = 1.2          # 6 frames = 20.8 ms: drops at the sixth
    d[2, 30:] = 1.01
    first = model.first_drop(d, dt)
    assert first.tolist() == [-1, 15, 35]
    # the dwell is 0.02 s / (1/240 s) = 4.8 -> 5 steps; a run drops exactly when the
    # level it holds for a whole window of 5 + 1 steps exceeds 1
    assert model.dwell_steps(dt) == 5
    assert SuctionModel(dwell_s=0.0).dwell_steps(dt) == 0
    np.testing.assert_allclose(model.held_demand(d, dt), [0.0, 1.2, 1.01])
    np.testing.assert_array_equal(model.held_demand(d, dt) > 1, first >= 0)


def test_capacity_factors_vary_a_few_percent() -> None:
    model = SuctionModel()
    f = np.array([model.draw_factors(np.random.default_rng(i)) for i in range(2000)])
    assert f.mean() == pytest.approx(1.0, abs=0.005)
    assert 0.025 < f.mean(axis=1).std() < 0.035     # the common factor (3 %)
    with pytest.raises(ValidationError, match="run_sd"):
        SuctionModel(run_sd=0.5)


def test_hinge_moment_is_shared_between_the_lips_and_the_sheet() -> None:
    model = SuctionModel()
    k_t = model.cup_tilt_stiffness_nm_rad
    # D b_j for D = 0.04 N·m on the 0.26 x 0.22 m envelope of P8, pitch s = 0.04 m to the
    # next row, n = n' = 2 cups on the x edges and 3 on the y edges:
    # χ = n k_t / (n k_t + K_s), a = D b / s
    db = 0.04 * np.array([0.22, 0.26, 0.22, 0.26])
    a = db / 0.04
    n = np.array([2, 3, 2, 3])
    # restrained span (the default): K_s = a (4 - 4 a / (4 a + n' k_t)), here n' = n
    k_s = a * (4 - 4 * a / (4 * a + n * k_t))
    chi = model.lip_share(DIRS[None], db[None])[0]
    np.testing.assert_allclose(chi, n * k_t / (n * k_t + k_s), rtol=1e-12)
    # free span: K_s = a; softer, so the lips take more of the moment
    chi_free = SuctionModel(sheet_span="free").lip_share(DIRS[None], db[None])[0]
    np.testing.assert_allclose(chi_free, n * k_t / (n * k_t + a), rtol=1e-12)
    assert (chi_free > chi).all()
    # an overhang moment M on edge 1 loads the lips of the +x cups with χ M / 2 each
    loads = wrench([[0, 0, 0.0]], [[0, 0, 0]])
    hinge = np.zeros((1, 1, 4))
    hinge[0, 0, 0] = 0.05
    st = model.evaluate(loads, EdgeState(np.zeros((1, 1, 4)), np.zeros((1, 1, 4)), hinge,
                                         db[None]), DIRS[None], np.ones(1), np.ones((1, 6)))
    outer = model.gripper.cup_positions_m[:, 0] > 0.03
    r = model.gripper.cup_radius_m
    want = 2 * (chi[0] * 0.05 / 2) / r / model.nominal_cup_force_n
    np.testing.assert_allclose(st.cup_ratio[0, 0, outer], want)
    np.testing.assert_allclose(st.cup_ratio[0, 0, ~outer], 0.0, atol=1e-12)
