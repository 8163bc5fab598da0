"""SQP refinement (GOMP-style transcription, linearised FOS, CVXPY) against ground truth."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fosplan.errors import ValidationError
from fosplan.planning import (
    AccelerationFOS,
    JointPath,
    RefineStatus,
    SQPResult,
    TimingResult,
    joint_path,
    load_task,
    retime,
    sqp,
    time_optimal,
)
from fosplan.planning.limit_check import PLANNER_TOLERANCE, SMOOTHING_PERIODS
from fosplan.robot import Robot
from fosplan.robot.executable import check_executable

THRESHOLD = 1.06
A_SAFE = 2.5  # m/s^2: the FOS constraint binds on every task (fast peaks 4.6-6.0 m/s^2)
# Knots every 8 samples (32 ms) and at most 6 QPs per horizon keep the default test run
# at about 6 s for both tasks; the defaults (20 ms, 10) run in the slow test below and
# in benchmarks/bench_planner.py.
FAST_SETTINGS = {"knot_steps": 8, "max_iterations": 6}


@pytest.fixture(scope="module")
def robot() -> Robot:
    return Robot.iiwa7()


@pytest.fixture(scope="module")
def fos(robot: Robot) -> AccelerationFOS:
    return AccelerationFOS.with_safe_limit(robot, A_SAFE, threshold=THRESHOLD)


@pytest.fixture(scope="module")
def paths(robot: Robot) -> dict[str, JointPath]:
    return {name: joint_path(robot, name).path for name in ("tau1", "tau5")}


@pytest.fixture(scope="module")
def fast(robot: Robot, paths: dict[str, JointPath]) -> dict[str, TimingResult]:
    return {name: time_optimal(p, robot.limits) for name, p in paths.items()}


@pytest.fixture(scope="module")
def solved(robot: Robot, fos: AccelerationFOS, paths: dict[str, JointPath],
           fast: dict[str, TimingResult]) -> dict[str, tuple[SQPResult, dict[str, object]]]:
    """One SQP run per task, counting CVXPY problem constructions and solve options."""
    import cvxpy as cp

    out = {}
    init, solve = cp.Problem.__init__, cp.Problem.solve
    for name in paths:
        seen: dict[str, list] = {"built": [0], "solves": []}

        def counting_init(self, *args, _seen=seen, **kwargs):
            _seen["built"][0] += 1
            init(self, *args, **kwargs)

        def recording_solve(self, *args, _seen=seen, **kwargs):
            # (problem, warm_start, problems constructed so far) at every solve
            _seen["solves"].append((id(self), kwargs.get("warm_start"), _seen["built"][0]))
            return solve(self, *args, **kwargs)

        cp.Problem.__init__, cp.Problem.solve = counting_init, recording_solve
        try:
            res = sqp(paths[name], robot.limits, fos, threshold=THRESHOLD, initial=fast[name],
                      **FAST_SETTINGS)
        finally:
            cp.Problem.__init__, cp.Problem.solve = init, solve
        out[name] = (res, seen)
    return out


@pytest.mark.parametrize("name", ["tau1", "tau5"])
def test_sqp_result_is_valid(robot: Robot, fos: AccelerationFOS, paths: dict[str, JointPath],
                             solved: dict, name: str) -> None:
    res, _ = solved[name]
    assert res.status is RefineStatus.SUCCESS, res.reason
    traj = res.trajectory
    # FOS predicted again by the test on the returned samples.
    again = fos(traj.t, traj.q, traj.qd, traj.qdd)
    np.testing.assert_allclose(again, traj.fos, rtol=0, atol=1e-12)
    assert again.min() >= THRESHOLD
    # Ground truth of the isotropic model on the samples: FOS >= 1.06 <=> |a| <= a_safe.
    acc = np.linalg.norm(robot.tcp_motion(traj.q, traj.qd, traj.qdd).linear_acceleration, axis=1)
    assert acc.max() <= A_SAFE * (1 + 1e-9)
    # Limits at every sample (Trajectory checks them) and rest at both ends, exactly at
    # the path's start and goal.
    lim = robot.limits
    assert traj.limits is lim
    lim.check(traj.q, traj.qd, traj.qdd)
    np.testing.assert_array_equal(traj.qd[[0, -1]], 0.0)
    np.testing.assert_allclose(traj.q[0], paths[name](0.0), atol=1e-12)
    np.testing.assert_allclose(traj.q[-1], paths[name](1.0), atol=1e-12)


@pytest.mark.parametrize("name", ["tau1", "tau5"])
def test_sqp_samples_are_the_knot_motion_smoothed(solved: dict, robot: Robot,
                                                  name: str) -> None:
    # The knots' accelerations are constant between knots (GOMP's transcription) and
    # jump at them; the output samples are that motion averaged over the smoothing
    # window w (sqp_problem.KnotGrid.smoothed_samples), so their accelerations are
    # means of the knots' and their velocities and positions those of the same motion:
    # the stored derivatives agree with the positions (execution check, consistency)
    # and the motion the robot runs between the samples (their quintic interpolant)
    # stays within the planner's 0.1 % of the limits.
    res, _ = solved[name]
    traj = res.trajectory
    report = check_executable(traj, robot.limits, tolerance=PLANNER_TOLERANCE)
    assert report.executable, report.problems
    assert report.velocity_gap_ratio.max() <= 1.0
    # ... and the TCP acceleration of that motion on a dense sample (1 kHz) stays within
    # 1 % of a_safe (the FOS is constrained at the 4 ms samples only).
    t = np.linspace(0.0, traj.duration, int(traj.duration * 1000) + 1)
    q, qd, qdd = traj.sample(t)
    acc = np.linalg.norm(robot.tcp_motion(q, qd, qdd).linear_acceleration, axis=1)
    assert acc.max() <= A_SAFE * 1.01


@pytest.mark.parametrize("name", ["tau1", "tau5"])
def test_sqp_stays_in_the_tube_around_the_path(solved: dict, paths: dict[str, JointPath],
                                               name: str) -> None:
    # Every joint within tube_rad = 0.01 rad of the geometric path at some path
    # parameter (distance to a 4001-point sample of the path; the sample spacing adds
    # at most 1e-3 rad).
    res, _ = solved[name]
    ref = paths[name](np.linspace(0.0, 1.0, 4001))
    d = np.abs(res.trajectory.q[:, None, :] - ref[None, :, :]).max(axis=2).min(axis=1)
    assert d.max() <= 0.01 + 1e-3


def test_sqp_duration_against_the_bounds(robot: Robot, fos: AccelerationFOS,
                                         paths: dict[str, JointPath], fast: dict,
                                         solved: dict) -> None:
    # tau1 is a straight line of L = 0.8 m: with |a_TCP| <= a_safe no rest-to-rest
    # motion is shorter than T_min = 2 sqrt(L / a_safe) = 1.131 s (the SQP may leave
    # the path by 0.01 rad, which does not shorten the line). The joint limits bind
    # too, so the optimum along the path is 1.164 s (test_retime); the SQP's horizon
    # is a multiple of h (32 ms here), expected within 3 % of retime's. The output
    # lasts the horizon plus the smoothing window (8 ms), a whole number of 4 ms
    # periods (more when the executed motion needed a slow-down).
    L = load_task("tau1").straight_distance_m
    t_min = 2.0 * math.sqrt(L / A_SAFE)
    for name in ("tau1", "tau5"):
        res, _ = solved[name]
        rt = retime(paths[name], robot.limits, fos, initial=fast[name])
        assert res.duration_s <= 1.03 * rt.duration_s
        assert res.duration_s > fast[name].duration_s
        # the horizon search shortened the stretched start
        assert res.duration_s < res.initial_stretch * fast[name].profile.duration
        h = res.knot_step_s
        assert h == pytest.approx(0.032)
        dt, window = fast[name].dt, SMOOTHING_PERIODS * fast[name].dt
        assert res.duration_s == pytest.approx(round(res.duration_s / dt) * dt)
        best = min(hz.duration_s for hz in res.horizons if hz.success)
        assert best + window <= res.duration_s + 1e-9
        assert [hz.success for hz in res.horizons].count(True) >= 2
    assert solved["tau1"][0].duration_s >= t_min


@pytest.mark.parametrize("name", ["tau1", "tau5"])
def test_cvxpy_problem_is_built_once_and_resolved_warm(solved: dict, name: str) -> None:
    # One cp.Problem, constructed before the first solve; every solve is on that object
    # with warm_start=True, and no problem is constructed after the first solve (CVXPY
    # builds its reduced problems once, when it first compiles the parametrised one).
    res, seen = solved[name]
    solves = seen["solves"]
    assert res.problem_builds == 1
    assert len(solves) == res.iterations >= 5
    assert len({pid for pid, _, _ in solves}) == 1
    assert all(warm is True for _, warm, _ in solves)
    assert solves[1][2] == solves[-1][2] == seen["built"][0]
    assert res.fos_evaluations > 21 * len(res.horizons)  # 21 FD calls per linearisation


def test_fos_jacobian_colouring_matches_plain_finite_differences(robot: Robot,
                                                                 paths: dict[str, JointPath],
                                                                 fast: dict) -> None:
    # With a model that looks back 0.05 s (3 knots of 20 ms), the coloured differences
    # (21 x 4 model calls) must equal perturbing one knot variable at a time.
    from fosplan.planning.sqp import _initial_knots
    from fosplan.planning.sqp_problem import KnotGrid as _Grid
    from fosplan.planning.sqp_problem import SQPProblem as _SQP

    fos = AccelerationFOS.with_safe_limit(robot, A_SAFE, history_s=0.05)
    grid = _Grid(12, 5, 0.004, 7)
    opt = _SQP(paths["tau1"], robot.limits, fos, grid, threshold=THRESHOLD, margin=0.0,
               tube_rad=0.01, penalty=100.0, solver="CLARABEL")
    assert opt.lags == 4
    X, _ = _initial_knots(paths["tau1"], fast["tau1"].profile, grid, 12, 7)
    F = opt.fos_at(X, 12)
    W = opt.linearise(X, 12, F)
    rows_interval = np.repeat(grid.interval, 4)
    rng = np.random.default_rng(1)
    for knot, c in zip(rng.integers(0, 12, 6), rng.integers(0, 21, 6), strict=True):
        Xp = np.array(X)
        Xp[knot, c] += opt.fd[c]
        plain = ((opt.fos_at(Xp, 12) - F) / opt.fd[c]).ravel()
        lag = rows_interval - knot
        coloured = np.where((lag >= 0) & (lag < opt.lags),
                            np.stack(W)[np.clip(lag, 0, opt.lags - 1),
                                        np.arange(rows_interval.size), c], 0.0)
        np.testing.assert_allclose(coloured, plain, rtol=1e-9, atol=1e-9)


def test_package_that_cannot_be_held_at_rest_is_infeasible(robot: Robot,
                                                           paths: dict[str, JointPath],
                                                           fast: dict) -> None:
    weak = AccelerationFOS(robot, 2.0, fos_rest=1.0)
    res = sqp(paths["tau1"], robot.limits, weak, initial=fast["tau1"])
    assert res.status is RefineStatus.INFEASIBLE and res.trajectory is None
    assert "cannot be held even at rest in the start orientation: FOS 1 < 1.06" in res.reason


def test_invalid_settings_raise(robot: Robot, fos: AccelerationFOS,
                                paths: dict[str, JointPath], fast: dict) -> None:
    lim = robot.limits
    with pytest.raises(ValidationError, match="knot_steps"):
        sqp(paths["tau1"], lim, fos, initial=fast["tau1"], knot_steps=0)
    with pytest.raises(ValidationError, match="solver"):
        sqp(paths["tau1"], lim, fos, initial=fast["tau1"], solver="ECOS")
    with pytest.raises(ValidationError, match="tube_rad"):
        sqp(paths["tau1"], lim, fos, initial=fast["tau1"], tube_rad=0.0)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["tau1", "tau2", "tau3", "tau4", "tau5", "tau6"])
def test_sqp_with_default_settings_on_every_task(robot: Robot, fos: AccelerationFOS,
                                                 name: str) -> None:
    path = joint_path(robot, name).path
    init = time_optimal(path, robot.limits)
    res = sqp(path, robot.limits, fos, initial=init)
    assert res.success, res.reason
    traj = res.trajectory
    assert fos(traj.t, traj.q, traj.qd, traj.qdd).min() >= THRESHOLD
    robot.limits.check(traj.q, traj.qd, traj.qdd)
    rt = retime(path, robot.limits, fos, initial=init)
    assert res.duration_s <= 1.05 * rt.duration_s


def test_a_feasible_starting_iterate_ends_its_horizon_at_once(
        robot: Robot, paths: dict[str, JointPath], fast: dict[str, TimingResult]) -> None:
    # a safe limit just under the time-optimal trajectory's peak TCP acceleration: the
    # stretched start of the first horizon already meets the FOS at knots and samples,
    # so that horizon needs no QP step (it used to wait for a step the merit accepts)
    tr = fast["tau1"].trajectory
    peak = np.linalg.norm(robot.tcp_motion(tr.q, tr.qd, tr.qdd).linear_acceleration,
                          axis=1).max()
    fos = AccelerationFOS.with_safe_limit(robot, 0.97 * peak, threshold=THRESHOLD)
    res = sqp(paths["tau1"], robot.limits, fos, threshold=THRESHOLD, initial=fast["tau1"],
              **FAST_SETTINGS)
    assert res.status is RefineStatus.SUCCESS
    first = res.horizons[0]
    assert first.success and first.iterations == 0 and first.min_fos >= THRESHOLD
    assert res.trajectory.duration <= first.duration_s + 1e-9
    assert np.min(fos(res.trajectory.t, res.trajectory.q, res.trajectory.qd,
                      res.trajectory.qdd)) >= THRESHOLD
