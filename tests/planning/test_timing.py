"""TOPP-RA timing: limits on a dense sample, time-optimality, uniform scaling, typed failures."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

from fosplan.core import JointLimits
from fosplan.errors import JointLimitError, ShapeError, ValidationError
from fosplan.planning import (
    JointPath,
    PathProfile,
    TimingResult,
    TimingStatus,
    joint_path,
    list_tasks,
    sample_profile,
    time_optimal,
    uniform,
)
from fosplan.planning.limit_check import DEFAULT_PHASE_STEPS, SMOOTHING_PERIODS
from fosplan.robot import Robot

TASKS = ("tau1", "tau2", "tau3", "tau4", "tau5", "tau6")
DT = 0.004


@pytest.fixture(scope="module")
def robot() -> Robot:
    return Robot.iiwa7()


@pytest.fixture(scope="module")
def paths(robot: Robot) -> dict[str, JointPath]:
    return {name: joint_path(robot, name).path for name in TASKS}


@pytest.fixture(scope="module")
def fast(robot: Robot, paths: dict[str, JointPath]) -> dict[str, TimingResult]:
    return {name: time_optimal(path, robot.limits, dt=DT) for name, path in paths.items()}


def _ratios(qd: np.ndarray, qdd: np.ndarray, limits: JointLimits) -> tuple[float, float]:
    return (float((np.abs(qd) / limits.velocity).max()),
            float((np.abs(qdd) / limits.acceleration).max()))


# ------------------------------------------------------------------ on the shipped tasks


@pytest.mark.parametrize("name", TASKS)
def test_fast_trajectory_respects_the_limits_on_an_independent_dense_sample(
        robot: Robot, paths: dict[str, JointPath], fast: dict[str, TimingResult],
        name: str) -> None:
    res = fast[name]
    assert res.success, res.reason
    lim = robot.limits
    # 10 kHz, ten times denser than the check inside time_optimal. Tolerance 1e-5: the
    # 1 kHz check can miss a peak between its samples by the change of q''(s) sd^2
    # over 1 ms (measured < 1e-6 relative); toppra's own excess between grid points,
    # which the check must catch, reaches 1e-3 on coarse grids (see below).
    t = np.linspace(0.0, res.profile.duration, int(res.profile.duration * 10_000) + 1)
    sample = sample_profile(paths[name], res.profile, t)
    v_ratio, a_ratio = _ratios(sample.qd, sample.qdd, lim)
    assert v_ratio <= 1 + 1e-5 and a_ratio <= 1 + 1e-5
    # and the returned samples are checked by Trajectory itself
    assert res.trajectory.limits is lim
    lim.check(res.trajectory.q, res.trajectory.qd, res.trajectory.qdd)


@pytest.mark.parametrize("name", TASKS)
def test_fast_trajectory_is_time_optimal_bang_bang(robot: Robot, fast: dict[str, TimingResult],
                                                   name: str) -> None:
    # A time-optimal rest-to-rest traversal keeps some joint at a velocity or
    # acceleration limit at (almost) every instant: otherwise it could go faster there.
    # The output is slowed by < dt / T (rounding to 4 ms, < 0.8 %) and velocities by
    # that, accelerations by its square: 0.95 leaves room for that and for the switching
    # instants.
    traj, lim = fast[name].trajectory, robot.limits
    worst = np.maximum(np.abs(traj.qd) / lim.velocity, np.abs(traj.qdd) / lim.acceleration)
    per_sample = worst.max(axis=1)
    assert per_sample.max() >= 0.97  # saturated somewhere
    assert (per_sample >= 0.95).mean() >= 0.9  # and nearly everywhere


def test_bang_bang_statistic_rejects_a_slow_trajectory(
        robot: Robot, paths: dict[str, JointPath]) -> None:
    # Negative control for the test above: the same path at 80 % of the limits.
    slow = uniform(paths["tau4"], robot.limits, 0.8, dt=DT).trajectory
    lim = robot.limits
    per_sample = np.maximum(np.abs(slow.qd) / lim.velocity,
                            np.abs(slow.qdd) / lim.acceleration).max(axis=1)
    assert per_sample.max() < 0.81
    assert (per_sample >= 0.95).mean() == 0.0


@pytest.mark.parametrize("name", TASKS)
def test_rest_to_rest_at_the_task_poses_and_fixed_rate(
        robot: Robot, paths: dict[str, JointPath], fast: dict[str, TimingResult],
        name: str) -> None:
    res = fast[name]
    traj, sample = res.trajectory, res.sample
    assert sample.sd[0] == 0.0 and sample.sd[-1] == 0.0  # toppra's sd_start = sd_end = 0
    np.testing.assert_array_equal(traj.qd[[0, -1]], 0.0)
    np.testing.assert_allclose(traj.q[[0, -1]], paths[name](np.array([0.0, 1.0])), atol=1e-12)
    p, _ = robot.tcp_pose(traj.q[[0, -1]])
    task = paths[name].cartesian.task
    np.testing.assert_allclose(p, task.positions[[0, -1]], atol=1e-8)
    np.testing.assert_allclose(np.diff(traj.t), DT, rtol=1e-9)
    assert traj.t[0] == 0.0
    assert traj.duration == pytest.approx(round(traj.duration / DT) * DT, abs=1e-12)
    # s runs monotonically from 0 to 1
    assert sample.s[0] == 0.0 and sample.s[-1] == 1.0 and (np.diff(sample.s) > 0).all()
    # duration: toppra's plus the smoothing window, slowed by at most the rounding to dt
    # and the search of the roundings for an executable one (no repair needed at 501
    # grid points, where toppra's excess between grid points is ~1e-6)
    window = SMOOTHING_PERIODS * DT
    assert res.toppra_duration_s + window <= traj.duration
    assert traj.duration < res.toppra_duration_s * 1.0001 + window + DEFAULT_PHASE_STEPS * DT


def test_time_law_is_toppras_const_accel_parametrizer(
        paths: dict[str, JointPath], fast: dict[str, TimingResult]) -> None:
    # PathProfile evaluates toppra's ParametrizeConstAccel vectorised; compare both.
    import toppra.parametrizer

    res, path = fast["tau5"], paths["tau5"]
    prof = res.profile
    ref = toppra.parametrizer.ParametrizeConstAccel(path, prof.gridpoints, prof.sd)
    assert ref.duration == pytest.approx(prof.duration, rel=1e-12)
    t = np.linspace(0, prof.duration, 997)[1:-1]  # off the grid times
    ours = sample_profile(path, prof, t)
    np.testing.assert_allclose(ours.q, ref(t, 0), atol=1e-12)
    np.testing.assert_allclose(ours.qd, ref(t, 1), atol=1e-9)
    np.testing.assert_allclose(ours.qdd, ref(t, 2), atol=1e-7)


def test_velocities_and_accelerations_are_the_time_derivatives(
        paths: dict[str, JointPath], fast: dict[str, TimingResult]) -> None:
    # Central differences with h = 1e-6 s; the error is O(h * jump of qdd) near the
    # grid times (qdd is piecewise smooth), < 1e-4 rad/s^2 for jumps of ~10 rad/s^2.
    res, path = fast["tau6"], paths["tau6"]
    h = 1e-6
    t = np.linspace(0.01, res.duration_s - 0.01, 301)
    mid, plus, minus = (sample_profile(path, res.profile, x) for x in (t, t + h, t - h))
    np.testing.assert_allclose((plus.q - minus.q) / (2 * h), mid.qd, atol=1e-6)
    np.testing.assert_allclose((plus.qd - minus.qd) / (2 * h), mid.qdd, atol=1e-3)


@pytest.mark.parametrize("name", ["tau1", "tau5"])
def test_uniform_duration_lies_between_the_scaling_bounds(
        robot: Robot, paths: dict[str, JointPath], fast: dict[str, TimingResult],
        name: str) -> None:
    # Slowing a trajectory by c divides velocities by c and accelerations by c^2. So the
    # fast trajectory slowed by 1/f is feasible for limits scaled by f (T_f <= T / f), and
    # any trajectory feasible for the scaled limits, sped up by sqrt(f), is feasible for
    # the full ones (T_f >= T / sqrt(f)). Slack: one dt of rounding on either side and
    # 0.1 % for toppra's discretization.
    t_fast = fast[name].duration_s
    previous = t_fast
    for f in (0.8, 0.5, 0.25):
        res = uniform(paths[name], robot.limits, f, dt=DT)
        assert res.success and res.limit_scale == f
        np.testing.assert_allclose(res.limits.velocity, robot.limits.velocity * f)
        t_f = res.duration_s
        assert t_fast / math.sqrt(f) * 0.999 - DT <= t_f <= t_fast / f * 1.001 + DT
        assert t_f > previous  # slower limits, longer duration
        previous = t_f
    res.limits.check(res.trajectory.q, res.trajectory.qd, res.trajectory.qdd)


# ------------------------------------------------------------------ exact ground truth


def _line(delta: np.ndarray) -> JointPath:
    return JointPath([0.0, 1.0], np.stack([np.zeros_like(delta), delta]))


def _trapezoid_time(delta: np.ndarray, lim: JointLimits) -> float:
    # On a straight joint line q = s delta every joint constraint is one on s:
    # sd <= V = min v_j / |delta_j|, |sdd| <= A = min a_j / |delta_j|. The time-optimal
    # rest-to-rest law over s in [0, 1] is the trapezoid 1/V + V/A if V^2/A <= 1, else
    # the triangle 2 / sqrt(A).
    V = float(np.min(lim.velocity / np.abs(delta)))
    A = float(np.min(lim.acceleration / np.abs(delta)))
    return 1 / V + V / A if V**2 / A <= 1 else 2 / math.sqrt(A)


LIM3 = JointLimits(-np.full(3, 3.0), np.full(3, 3.0), np.array([1.0, 2.0, 1.5]),
                   np.array([4.0, 4.0, 2.0]))


@pytest.mark.parametrize("delta", [np.array([2.0, -1.0, 0.5]),   # trapezoid, joint 1
                                   np.array([0.2, 0.1, -0.3])])  # triangle, joint 3
def test_straight_joint_line_matches_the_closed_form(delta: np.ndarray) -> None:
    exact = _trapezoid_time(delta, LIM3)
    res = time_optimal(_line(delta), LIM3, dt=1e-3)
    assert res.success
    # toppra on 501 points: the switching instants fall between grid points, O(1/N^2)
    # error in time (measured 4e-6 relative); 1e-4 relative is tight enough to catch a
    # wrong limit or a missing rest at either end. The samples follow the law smoothed
    # over SMOOTHING_PERIODS samples (2 ms here), which lasts that much longer, rounded
    # up to whole periods and searched over at most DEFAULT_PHASE_STEPS more.
    assert res.toppra_duration_s == pytest.approx(exact, rel=1e-4)
    window = SMOOTHING_PERIODS * 1e-3
    assert exact + window <= res.duration_s
    assert res.duration_s <= exact * (1 + 1e-4) + window + DEFAULT_PHASE_STEPS * 1e-3


def test_uniform_scaling_of_a_velocity_bound_line() -> None:
    # Trapezoid: T(f) = 1 / (f V) + V / A; the cruise part grows as 1/f, the ramp part
    # (V/A, the same for f v and f a) not. With acceleration limits 100x higher the ramp
    # is negligible and the duration grows as 1/f to within 1 %.
    delta = np.array([2.0, -1.0, 0.5])
    V = float(np.min(LIM3.velocity / np.abs(delta)))
    A = float(np.min(LIM3.acceleration / np.abs(delta)))
    for f in (0.9, 0.5, 0.2):
        res = uniform(_line(delta), LIM3, f, dt=1e-3)
        assert res.toppra_duration_s == pytest.approx(1 / (f * V) + V / A, rel=1e-4)
    stiff = JointLimits(LIM3.lower, LIM3.upper, LIM3.velocity, LIM3.acceleration * 100)
    t1 = time_optimal(_line(delta), stiff, dt=1e-3).toppra_duration_s
    for f in (0.5, 0.25):
        t_f = uniform(_line(delta), stiff, f, dt=1e-3).toppra_duration_s
        assert t_f * f / t1 == pytest.approx(1.0, rel=0.01)


# ------------------------------------------------------------------ the dense check repairs


def test_coarse_grid_exceeds_between_grid_points_and_is_repaired(
        robot: Robot, paths: dict[str, JointPath]) -> None:
    # On 11 grid points toppra's solution exceeds the limits between them by ~0.1-1 %.
    path, lim = paths["tau6"], robot.limits
    res = time_optimal(path, lim, grid_points=11, dt=1e-4)
    assert res.success
    assert res.toppra_check.worst_ratio > 1.001  # toppra alone violates the limits
    assert res.repair_scale > 1.0005
    assert res.final_check.worst_ratio <= 1 + 1e-6
    assert res.time_scale >= res.repair_scale
    t = np.linspace(0, res.profile.duration, int(res.profile.duration * 20_000))
    dense = sample_profile(path, res.profile, t)
    v_ratio, a_ratio = _ratios(dense.qd, dense.qdd, lim)
    assert max(v_ratio, a_ratio) <= 1 + 1e-5
    assert "slowed by" in res.reason
    # without repairs allowed the same instance is a typed failure, not a silent excess
    bad = time_optimal(path, lim, grid_points=11, dt=1e-4, max_repairs=0)
    assert bad.status is TimingStatus.LIMITS_EXCEEDED and bad.trajectory is None
    assert "after 0 slow-downs" in bad.reason


def test_scaled_and_retimed_laws_hold_the_limits_between_grid_points(
        robot: Robot, paths: dict[str, JointPath]) -> None:
    # the same coarse grid through the other two ways the planner times a path: a
    # uniform scaling and the FOS retiming; each law checked at 20 kHz independently
    from fosplan.planning import AccelerationFOS, retime

    path, lim = paths["tau6"], robot.limits
    scaled = uniform(path, lim, 0.6, grid_points=11, dt=1e-3)
    fast = time_optimal(path, lim, grid_points=11, dt=1e-3)
    fos = AccelerationFOS.with_safe_limit(robot, 2.5, threshold=1.06)
    refined = retime(path, lim, fos, threshold=1.06, initial=fast)
    assert scaled.success and refined.profile is not None
    for law, limits in ((scaled.profile, scaled.limits), (refined.profile, lim)):
        t = np.linspace(0, law.duration, int(law.duration * 20_000))
        dense = sample_profile(path, law, t)
        v_ratio, a_ratio = _ratios(dense.qd, dense.qdd, limits)
        assert max(v_ratio, a_ratio) <= 1 + 1e-5, (v_ratio, a_ratio)


# ------------------------------------------------------------------ typed failures, errors


@pytest.mark.parametrize(("code", "status"), [("FailUncontrollable", TimingStatus.INFEASIBLE),
                                              ("ErrForwardPassFail", TimingStatus.SOLVER_ERROR)])
def test_toppra_failure_is_a_typed_result(monkeypatch: pytest.MonkeyPatch, code: str,
                                          status: TimingStatus) -> None:
    # With velocity and acceleration limits alone every path is controllable (sd = 0 is
    # always feasible), so toppra's failure is simulated the way toppra reports it: the
    # return code set and (None, None, None) returned.
    import toppra.algorithm

    def fail(self, sd_start, sd_end, return_data=False):
        self._problem_data.return_code = getattr(
            toppra.algorithm.ParameterizationReturnCode, code)
        return None, None, None

    monkeypatch.setattr(toppra.algorithm.TOPPRA, "compute_parameterization", fail)
    res = time_optimal(_line(np.array([1.0, 0.5, 0.2])), LIM3, solver_wrapper="seidel")
    assert res.status is status and not res.success
    assert res.trajectory is None and res.sample is None and res.profile is None
    assert code in res.reason
    assert math.isnan(res.duration_s) and math.isnan(res.toppra_duration_s)
    assert res.summary()["status"] == status.value


def test_invalid_requests_raise() -> None:
    line = _line(np.array([1.0, 0.5, 0.2]))
    with pytest.raises(ShapeError, match="the path has 3 joints but limits describe 2"):
        time_optimal(line, JointLimits(-np.ones(2), np.ones(2), np.ones(2), np.ones(2)))
    with pytest.raises(ValidationError, match="grid_points = 2 must be an integer >= 3"):
        time_optimal(line, LIM3, grid_points=2)
    with pytest.raises(ValidationError, match="dt = 0 s must be > 0 s"):
        time_optimal(line, LIM3, dt=0)
    with pytest.raises(JointLimitError, match="joint 1"):
        time_optimal(_line(np.array([3.5, 0.0, 0.0])), LIM3)
    with pytest.raises(ValidationError, match="the path does not move"):
        time_optimal(JointPath([0.0, 1.0], np.zeros((2, 3))), LIM3)
    for factor in (0.0, 1.5):
        with pytest.raises(ValidationError, match=r"is outside \(0, 1\]"):
            uniform(line, LIM3, factor)
    with pytest.raises(ValidationError, match="must be a number"):
        uniform(line, LIM3, math.nan)
    with pytest.raises(ValidationError, match="both 0 1/s"):
        PathProfile([0.0, 0.5, 1.0], [0.0, 0.0, 1.0])


def test_planning_import_stays_light() -> None:
    # toppra imports matplotlib; it is loaded only when a path is timed.
    code = ("import sys, fosplan.planning; "
            "print('toppra' in sys.modules, 'matplotlib' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, timeout=120)
    assert out.stdout.split() == ["False", "False"]
    assert set(list_tasks()) == set(TASKS)
