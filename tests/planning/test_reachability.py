"""The compiled reachability kernel against toppra's own TOPP-RA (Seidel), and by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fosplan.errors import ValidationError
from fosplan.planning import JointPath, joint_path, plan, retime, time_optimal
from fosplan.planning.reachability import OK, UNCONTROLLABLE, reachability, stage_rows
from fosplan.planning.topp import (
    cut_constraint,
    fixed_constraint,
    joint_limit_constraints,
    return_codes,
    solve_rest_to_rest,
)
from fosplan.robot import Robot


@pytest.fixture(scope="module")
def robot() -> Robot:
    return Robot.iiwa7()


@pytest.fixture(scope="module")
def paths(robot: Robot) -> dict[str, JointPath]:
    return {name: joint_path(robot, name).path for name in ("tau1", "tau3", "tau6")}


def _both(constraints, path, grid):
    ref, code_ref = solve_rest_to_rest(constraints, path, grid, solver_wrapper="seidel")
    got, code = solve_rest_to_rest(constraints, path, grid, solver_wrapper="compiled")
    return ref, code_ref, got, code


@pytest.mark.parametrize("factor", [1.0, 0.37, 0.1])
@pytest.mark.parametrize("n_grid", [501, 57])
def test_joint_limits_alone_match_toppra(robot: Robot, paths: dict[str, JointPath],
                                         factor: float, n_grid: int) -> None:
    for path in paths.values():
        grid = np.linspace(*path.path_interval, n_grid)
        cons = joint_limit_constraints(robot.limits.scaled(factor))
        ref, code_ref, got, code = _both(cons, path, grid)
        assert code is code_ref is return_codes().Ok
        np.testing.assert_allclose(got, ref, rtol=1e-9, atol=1e-12)
        assert got[0] == got[-1] == 0.0


def test_joint_limit_constraints_are_toppras_own(robot: Robot,
                                                 paths: dict[str, JointPath]) -> None:
    # The constraints are built without toppra's constructors (whose messages cost
    # about 1 ms a pair): they must be toppra's classes with the same attributes and the
    # same discretised parameters, bit for bit, on scaled and random limits.
    import toppra.constraint as tc

    rng = np.random.default_rng(11)
    path = paths["tau3"]
    grid = np.linspace(*path.path_interval, 57)
    for limits in (robot.limits, robot.limits.scaled(0.37),
                   type(robot.limits)(robot.limits.lower, robot.limits.upper,
                                      rng.uniform(0.5, 3.0, 7), rng.uniform(1.0, 20.0, 7))):
        vel, acc = joint_limit_constraints(limits)
        v, a = limits.velocity, limits.acceleration
        ref_vel = tc.JointVelocityConstraint(np.column_stack([-v, v]))
        ref_acc = tc.JointAccelerationConstraint(
            np.column_stack([-a, a]), discretization_scheme=tc.DiscretizationType.Interpolation)
        for got, ref in ((vel, ref_vel), (acc, ref_acc)):
            assert isinstance(got, type(ref))
            for attr in ("constraint_type", "discretization_type", "n_extra_vars",
                         "identical", "dof"):
                assert getattr(got, attr) == getattr(ref, attr), attr
            for x, y in zip(got.compute_constraint_params(path, grid),
                            ref.compute_constraint_params(path, grid), strict=True):
                if y is None:
                    assert x is None
                else:
                    np.testing.assert_array_equal(x, y)
            assert f"J7: [{-float(ref_vel.vlim[6, 1])!r}" in repr(vel)
    bad = type(robot.limits).__new__(type(robot.limits))
    object.__setattr__(bad, "velocity", -robot.limits.velocity)
    object.__setattr__(bad, "acceleration", robot.limits.acceleration)
    with pytest.raises(ValidationError, match="must be positive"):
        joint_limit_constraints(bad)


def test_random_fos_like_cuts_match_toppra(robot: Robot, paths: dict[str, JointPath]) -> None:
    # Cuts a u + b x <= beta with beta > 0 (rest stays feasible, as for FOS cuts), a
    # few per stage on random stages, of both signs in u: braking and accelerating.
    rng = np.random.default_rng(7)
    for path in paths.values():
        grid = np.linspace(*path.path_interval, 301)
        base = [fixed_constraint(c, path, grid) for c in joint_limit_constraints(robot.limits)]
        free, _ = solve_rest_to_rest(base, path, grid)
        x_top = float(np.max(free**2))
        for _ in range(4):
            k = 3
            a = rng.normal(size=(grid.size, k))
            b = np.abs(rng.normal(size=(grid.size, k))) + 0.1
            beta = rng.uniform(0.05, 0.6, size=(grid.size, k)) * x_top * b
            off = rng.random((grid.size, k)) < 0.6  # most stages without cuts
            a[off], b[off], beta[off] = 0.0, 0.0, 1.0
            cons = [*base, cut_constraint(a, b, beta)]
            ref, code_ref, got, code = _both(cons, path, grid)
            assert code is code_ref is return_codes().Ok
            np.testing.assert_allclose(got, ref, rtol=1e-8, atol=1e-10)
            # the cuts bind: the law is slower than without them
            assert np.sum(1.0 / np.maximum(got[1:-1], 1e-9)) > np.sum(
                1.0 / np.maximum(free[1:-1], 1e-9))


def test_a_single_stage_by_hand() -> None:
    # One joint q(s) = s on [0, 1], 2 stages: |sdd| <= 1 (collocation), x <= 4 and rest to
    # rest. Controllable: x_1 <= 2 * 0.5 * 1 (braking over the last half); forward from 0:
    # x_1 = 2 * 0.5 * 1 = 1, backed off by 1e-8 as toppra does; the end is 0.
    grid = np.array([0.0, 0.5, 1.0])
    A = np.array([[1.0, -1.0]] * 3)
    B = np.zeros((3, 2))
    C = np.array([[-1.0, -1.0]] * 3)
    low = np.array([[-1e8, 0.0]] * 3)
    high = np.array([[1e8, 4.0]] * 3)
    sd, state = reachability(A, B, C, low, high, grid)
    assert state == OK
    np.testing.assert_allclose(sd**2, [0.0, 1.0 - 1e-8, 0.0], atol=1e-15)
    # a velocity bound below the braking bound is what limits x_1
    high[1, 1] = 0.25
    sd, state = reachability(A, B, C, low, high, grid)
    assert state == OK and sd[1] ** 2 == pytest.approx(0.25 - 1e-8, abs=1e-15)


def test_uncontrollable_is_reported_by_both(robot: Robot, paths: dict[str, JointPath]) -> None:
    # u >= 0.5 at every stage: the path speeds up all the way and cannot end at rest.
    path = paths["tau1"]
    grid = np.linspace(*path.path_interval, 101)
    a = np.full((grid.size, 1), -1.0)
    cuts = cut_constraint(a, np.zeros_like(a), np.full_like(a, -0.5))
    _ref, code_ref, got, code = _both([*joint_limit_constraints(robot.limits), cuts], path,
                                     grid)
    fail = return_codes().FailUncontrollable
    assert code is code_ref is fail and got is None
    rows = stage_rows([c.compute_constraint_params(path, grid) for c in [cuts]], [True],
                      grid.size)
    assert reachability(*rows, grid)[1] == UNCONTROLLABLE


def test_plans_and_refinements_equal_toppras(robot: Robot, paths: dict[str, JointPath]) -> None:
    # A FOS that falls with the TCP's acceleration: the refinement needs several solves
    # with cuts; both solvers give the same law.
    def fos(t, q, qd, qdd):
        acc = np.linalg.norm(qdd, axis=1)
        f = 1.6 - 0.06 * acc
        return np.repeat(f[:, None], 4, axis=1)

    path = paths["tau3"]
    fast = time_optimal(path, robot.limits, solver_wrapper="seidel")
    assert fast.success
    assert time_optimal(path, robot.limits).trajectory.duration == pytest.approx(
        fast.trajectory.duration, abs=1e-12)
    ref = retime(path, robot.limits, fos, initial=fast, solver="seidel")
    got = retime(path, robot.limits, fos, initial=fast)
    assert ref.status == got.status and ref.iterations == got.iterations
    assert ref.iterations >= 2
    assert ref.trajectory.q.shape == got.trajectory.q.shape
    np.testing.assert_allclose(got.trajectory.q, ref.trajectory.q, atol=1e-8)
    assert got.trajectory.duration == pytest.approx(ref.trajectory.duration, abs=1e-9)
    res = plan(robot, path, fos, strategy="retime", retime_options={"solver": "seidel"})
    assert res.trajectory.duration == pytest.approx(ref.trajectory.duration, abs=1e-9)


def test_unknown_solver_is_refused(robot: Robot, paths: dict[str, JointPath]) -> None:
    path = paths["tau1"]
    grid = np.linspace(*path.path_interval, 11)
    with pytest.raises(ValidationError, match="solver_wrapper = 'cvx' is not one of"):
        solve_rest_to_rest(joint_limit_constraints(robot.limits), path, grid,
                           solver_wrapper="cvx")
    with pytest.raises(ValidationError, match="solver = 'fast' is not one of"):
        retime(path, robot.limits, lambda t, q, qd, qdd: np.ones((t.size, 4)), solver="fast")
    assert math.isfinite(time_optimal(path, robot.limits).duration_s)
