"""Retime refinement (TOPP-RA with FOS cuts) against ground truth derived by hand and by toppra."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fosplan.errors import ValidationError
from fosplan.planning import (
    AccelerationFOS,
    JointPath,
    LateralLoadFOS,
    PathProfile,
    RefineStatus,
    TimingResult,
    joint_path,
    load_task,
    retime,
    sample_profile,
    time_optimal,
)
from fosplan.planning.cuts import ray_root as _ray_root
from fosplan.planning.limit_check import SMOOTHING_PERIODS
from fosplan.robot import Robot

THRESHOLD = 1.06


@pytest.fixture(scope="module")
def robot() -> Robot:
    return Robot.iiwa7()


@pytest.fixture(scope="module")
def paths(robot: Robot) -> dict[str, JointPath]:
    return {name: joint_path(robot, name).path for name in ("tau1", "tau5", "tau6")}


@pytest.fixture(scope="module")
def fast(robot: Robot, paths: dict[str, JointPath]) -> dict[str, TimingResult]:
    return {name: time_optimal(p, robot.limits) for name, p in paths.items()}


def _tcp_acc(robot: Robot, path: JointPath, profile: PathProfile, rate_hz: float) -> np.ndarray:
    """|a_TCP| (m/s^2) of ``path`` timed by ``profile`` on a dense sample."""
    t = np.linspace(0.0, profile.duration, int(profile.duration * rate_hz) + 1)
    smp = sample_profile(path, profile, t)
    motion = robot.tcp_motion(smp.q, smp.qd, smp.qdd)
    return np.linalg.norm(motion.linear_acceleration, axis=1)


def _path_acceleration_optimum(path: JointPath, robot: Robot, u_max: float) -> float:
    """Exact time-optimal duration (s) under the joint limits and |sdd| <= u_max (toppra).

    For a straight TCP line at constant orientation (tau1), p(s) = p0 + s (p1 - p0), so
    a_TCP = (p1 - p0) sdd exactly and |a_TCP| <= a_safe is the linear constraint
    |sdd| <= a_safe / L: an independent TOPP-RA problem with that extra constraint
    gives the true optimum of the FOS-constrained re-timing.
    """
    import toppra.algorithm
    import toppra.constraint
    from toppra.constraint import DiscretizationType, LinearConstraint

    class PathAcceleration(LinearConstraint):
        def __init__(self) -> None:
            super().__init__()
            self.identical = True
            self.set_discretization_type(DiscretizationType.Collocation)

        def compute_constraint_params(self, path, gridpoints, *args, **kwargs):
            m = len(gridpoints)
            return (np.ones((m, 1)), np.zeros((m, 1)), np.zeros((m, 1)),
                    np.array([[1.0], [-1.0]]), np.array([u_max, u_max]), None, None)

    lim = robot.limits
    grid = np.linspace(0.0, 1.0, 1001)
    cons = [toppra.constraint.JointVelocityConstraint(np.column_stack([-lim.velocity,
                                                                        lim.velocity])),
            toppra.constraint.JointAccelerationConstraint(
                np.column_stack([-lim.acceleration, lim.acceleration]),
                discretization_scheme=DiscretizationType.Interpolation),
            PathAcceleration()]
    inst = toppra.algorithm.TOPPRA(cons, path, gridpoints=grid, solver_wrapper="seidel",
                                   parametrizer="ParametrizeConstAccel")
    _, sd, _ = inst.compute_parameterization(0.0, 0.0)
    sd = np.maximum(np.asarray(sd), 0.0)
    sd[0] = sd[-1] = 0.0
    return PathProfile(grid, sd).duration


# ------------------------------------------------------------------ ground truth


def test_straight_line_reaches_the_pure_acceleration_bound(robot: Robot,
                                                           paths: dict[str, JointPath],
                                                           fast: dict[str, TimingResult]
                                                           ) -> None:
    # tau1 is a straight 0.8 m line at constant orientation: a_TCP = L sdd. With the
    # isotropic model FOS >= 1.06 <=> |a_TCP| <= a_safe, so any safe rest-to-rest
    # motion takes at least T_min = 2 sqrt(L / a_safe) (bang-bang: accelerate half-way,
    # brake). At a_safe = 1 m/s^2 its peak speed sqrt(L a_safe) = 0.89 m/s stays below
    # the joint-limited TCP speed on tau1 (about 1.03 m/s at mid-path, where joint 1 is
    # fastest), and 1 m/s^2 is far below the joint acceleration limits, so T_min is
    # reachable. Expected within 1 %: the rounding of the duration to 4 ms (0.22 %),
    # the 8 ms smoothing window of the samples (0.45 %), the cut margin of 0.002 FOS and
    # the 501-point TOPP-RA grid.
    a_safe = 1.0
    L = load_task("tau1").straight_distance_m
    fos = AccelerationFOS.with_safe_limit(robot, a_safe, threshold=THRESHOLD)
    res = retime(paths["tau1"], robot.limits, fos, initial=fast["tau1"])
    assert res.success, res.reason
    t_min = 2.0 * math.sqrt(L / a_safe)
    assert t_min * (1 - 1e-3) <= res.duration_s <= 1.01 * t_min
    # Ground truth on the continuous motion (2 kHz, eight times the output rate); the
    # output samples themselves satisfy it exactly through the FOS check.
    acc = _tcp_acc(robot, paths["tau1"], res.profile, 2000.0)
    assert acc.max() <= a_safe * (1 + 1e-3)
    assert res.trajectory.fos.min() >= THRESHOLD


@pytest.mark.parametrize("a_safe", [2.5, 4.0])
def test_straight_line_matches_the_exact_constrained_optimum(robot: Robot,
                                                             paths: dict[str, JointPath],
                                                             fast: dict[str, TimingResult],
                                                             a_safe: float) -> None:
    # At 2.5 and 4 m/s^2 the joint limits bind too, so T_min = 2 sqrt(L / a_safe) is
    # only a lower bound (1.13 s and 0.89 s): the exact optimum T* comes from toppra
    # with |sdd| <= a_safe / L added (1.164 s and 1.051 s). retime only sees the FOS
    # at its 4 ms samples; expected within 1 % of T* (rounding to 4 ms: 0.4 %) plus the
    # smoothing window of the samples (8 ms).
    L = load_task("tau1").straight_distance_m
    fos = AccelerationFOS.with_safe_limit(robot, a_safe, threshold=THRESHOLD)
    res = retime(paths["tau1"], robot.limits, fos, initial=fast["tau1"])
    assert res.success, res.reason
    t_star = _path_acceleration_optimum(paths["tau1"], robot, a_safe / L)
    assert 2.0 * math.sqrt(L / a_safe) < t_star
    window = SMOOTHING_PERIODS * fast["tau1"].dt
    assert t_star * (1 - 2e-3) <= res.duration_s <= t_star * 1.01 + window
    assert _tcp_acc(robot, paths["tau1"], res.profile, 2000.0).max() <= a_safe * (1 + 1e-3)


@pytest.mark.parametrize("name", ["tau1", "tau5", "tau6"])
def test_result_is_valid_fos_and_dense_limits(robot: Robot, paths: dict[str, JointPath],
                                              fast: dict[str, TimingResult], name: str) -> None:
    fos = AccelerationFOS.with_safe_limit(robot, 2.5, threshold=THRESHOLD)
    res = retime(paths[name], robot.limits, fos, initial=fast[name])
    assert res.status is RefineStatus.SUCCESS, res.reason
    traj = res.trajectory
    # FOS predicted again by the test on the returned samples, not taken from retime.
    again = fos(traj.t, traj.q, traj.qd, traj.qdd)
    np.testing.assert_allclose(again, traj.fos, rtol=0, atol=1e-12)
    assert again.min() >= THRESHOLD
    assert res.min_fos == pytest.approx(again.min())
    # Joint limits on an independent 10 kHz sample of the continuous time law (the
    # check inside uses 1 kHz; 1e-5 leaves room for what 1 kHz can miss).
    lim = robot.limits
    t = np.linspace(0.0, res.profile.duration, int(res.profile.duration * 10_000) + 1)
    smp = sample_profile(paths[name], res.profile, t)
    assert (np.abs(smp.qd) / lim.velocity).max() <= 1 + 1e-5
    assert (np.abs(smp.qdd) / lim.acceleration).max() <= 1 + 1e-5
    assert traj.limits is lim
    # At rest at both ends, slower than the time-optimal one.
    np.testing.assert_array_equal(traj.qd[[0, -1]], 0.0)
    assert res.duration_s > fast[name].duration_s


def test_model_with_history_keeps_the_same_safe_set(robot: Robot, paths: dict[str, JointPath],
                                                    fast: dict[str, TimingResult]) -> None:
    # The running maximum of |a_TCP| over 0.08 s makes the FOS at a sample depend on
    # the past (like Model 2) but leaves the safe set |a_TCP| <= a_safe unchanged, so
    # the same exact optimum applies. The look-back makes the first cuts conservative
    # (measured 1.48 s before relaxation); the relaxation brings it back to within 3 %.
    a_safe = 2.5
    L = load_task("tau1").straight_distance_m
    fos = AccelerationFOS.with_safe_limit(robot, a_safe, threshold=THRESHOLD, history_s=0.08)
    res = retime(paths["tau1"], robot.limits, fos, initial=fast["tau1"])
    assert res.success, res.reason
    assert any(h.phase == "relax" for h in res.history)
    t_star = _path_acceleration_optimum(paths["tau1"], robot, a_safe / L)
    assert t_star * (1 - 2e-3) <= res.duration_s <= 1.03 * t_star
    assert _tcp_acc(robot, paths["tau1"], res.profile, 2000.0).max() <= a_safe * (1 + 1e-3)


def test_relaxation_corrections_with_history_do_not_stall(
        robot: Robot, paths: dict[str, JointPath], fast: dict[str, TimingResult]) -> None:
    # Same safe set with and without the look-back (the class docstring), so the law
    # found with a 0.1-s window should come close to the one found without it. On
    # tau6 the relaxation's corrections used to cut only at the unsafe samples' own
    # stages: the round stalled below the threshold and the result stayed at the
    # conservative first feasible law, 47 % longer (1.676 s against 1.140 s).
    a_safe = 2.5
    plain = AccelerationFOS.with_safe_limit(robot, a_safe, threshold=THRESHOLD)
    looking_back = AccelerationFOS.with_safe_limit(robot, a_safe, threshold=THRESHOLD,
                                                   history_s=0.1)
    ref = retime(paths["tau6"], robot.limits, plain, initial=fast["tau6"])
    res = retime(paths["tau6"], robot.limits, looking_back, initial=fast["tau6"])
    assert ref.success and res.success, (ref.reason, res.reason)
    assert ref.duration_s <= res.duration_s <= 1.2 * ref.duration_s
    relax = [h for h in res.history if h.phase == "relax"]
    assert relax and relax[-1].min_fos >= THRESHOLD
    # the motion the robot executes through the samples (their interpolant), densely
    traj = res.trajectory
    t = np.linspace(0.0, traj.duration, int(traj.duration * 2000.0) + 1)
    acc = robot.tcp_motion(*traj.sample(t)).linear_acceleration
    assert np.linalg.norm(acc, axis=1).max() <= a_safe * (1 + 1e-3)


# ------------------------------------------------------------------ outcomes


def test_feasible_initial_is_returned_unchanged(robot: Robot, paths: dict[str, JointPath],
                                                fast: dict[str, TimingResult]) -> None:
    fos = AccelerationFOS.with_safe_limit(robot, 50.0, threshold=THRESHOLD)
    res = retime(paths["tau1"], robot.limits, fos, initial=fast["tau1"])
    assert res.success and res.iterations == 0
    assert res.profile is fast["tau1"].profile
    np.testing.assert_array_equal(res.trajectory.q, fast["tau1"].trajectory.q)
    assert res.duration_s == fast["tau1"].duration_s


def test_package_that_cannot_be_held_at_rest_on_the_path_is_infeasible(
        robot: Robot, paths: dict[str, JointPath], fast: dict[str, TimingResult]) -> None:
    # tau5 tilts the package by 45 deg: at rest the lateral specific load toward the
    # lowered edge reaches 9.81 sin(45 deg) = 6.9 m/s^2, beyond l_safe = 4.0 m/s^2.
    fos = LateralLoadFOS(robot, 3.0)
    assert fos.safe_load(THRESHOLD) < 9.81 * math.sin(math.radians(45))
    res = retime(paths["tau5"], robot.limits, fos, initial=fast["tau5"])
    assert res.status is RefineStatus.INFEASIBLE
    assert "cannot be held even at rest" in res.reason and "< 1.06" in res.reason
    assert res.trajectory is None and res.iterations == 0


def test_iteration_budget_gives_not_converged_with_the_best_iterate(
        robot: Robot, paths: dict[str, JointPath], fast: dict[str, TimingResult]) -> None:
    # tau6 (the arc) needs 4 cut iterations at a_safe = 2.5 m/s^2 (measured).
    fos = AccelerationFOS.with_safe_limit(robot, 2.5, threshold=THRESHOLD)
    res = retime(paths["tau6"], robot.limits, fos, initial=fast["tau6"], max_iterations=1)
    assert res.status is RefineStatus.NOT_CONVERGED
    assert "within 1 TOPP-RA iteration(s)" in res.reason and "best min FOS" in res.reason
    assert res.min_fos < THRESHOLD
    assert res.trajectory is not None  # the best iterate, for inspection


def test_invalid_settings_raise(robot: Robot, paths: dict[str, JointPath],
                                fast: dict[str, TimingResult]) -> None:
    fos = AccelerationFOS.with_safe_limit(robot, 2.5)
    lim = robot.limits
    with pytest.raises(ValidationError, match="margin"):
        retime(paths["tau1"], lim, fos, initial=fast["tau1"], margin=-0.1)
    with pytest.raises(ValidationError, match="max_iterations"):
        retime(paths["tau1"], lim, fos, initial=fast["tau1"], max_iterations=0)
    with pytest.raises(ValidationError, match="not callable"):
        retime(paths["tau1"], lim, 3.0, initial=fast["tau1"])  # type: ignore[arg-type]
    with pytest.raises(ValidationError, match="grid_points"):
        retime(paths["tau1"], lim, fos, initial=fast["tau1"], grid_points=2)
    with pytest.raises(ValidationError, match="initial_fos has shape"):
        retime(paths["tau1"], lim, fos, initial=fast["tau1"], initial_fos=np.ones((3, 4)))

    def broken(t, q, qd, qdd):
        return np.ones((t.shape[0], 3))

    with pytest.raises(ValidationError, match=r"\(samples, edges\)"):
        retime(paths["tau1"], lim, broken, initial=fast["tau1"])


# ------------------------------------------------------------------ the ray model


@pytest.mark.parametrize("p", [1.0, 2.0])
def test_ray_root_is_exact_for_power_law_models(p: float) -> None:
    # F(lambda) = f0 / (1 + k lambda^p): 1/F - 1/f0 = (k / f0) lambda^p, the ray model
    # itself, so the root of F = target is found exactly from F(0), F(1), F'(1).
    f0, k, target = 1.5, 2.0, 1.06
    f1 = f0 / (1 + k)
    slope = -f0 * k * p / (1 + k) ** 2
    lam = _ray_root(np.array([f1]), np.array([f0]), np.array([slope]), target)[0]
    assert lam == pytest.approx(((f0 / target - 1) / k) ** (1 / p), rel=1e-12)


def test_ray_root_edge_cases() -> None:
    # Held at rest below the target: stop almost (the lower end of the range); FOS
    # not falling with speed: a plain shrink when unsafe, no cut when safe.
    lam = _ray_root(np.array([0.9, 0.9, 1.2]), np.array([1.0, 1.5, 1.5]),
                    np.array([-1.0, 0.0, 0.0]), 1.06)
    assert lam[0] == pytest.approx(0.02)
    assert lam[1] == pytest.approx(0.7)
    assert np.isnan(lam[2])


def test_a_law_longer_than_the_bound_is_not_sampled(robot: Robot,
                                                   paths: dict[str, JointPath]) -> None:
    # a FOS that needs a slow-down: the refined law is longer than the time-optimal one,
    # so a bound just above the time-optimal duration stops the refinement with a reason
    path = paths["tau1"]
    fos = AccelerationFOS.with_safe_limit(robot, 2.5, threshold=1.06)
    fast = time_optimal(path, robot.limits)
    free = retime(path, robot.limits, fos, threshold=1.06, initial=fast)
    assert free.status is RefineStatus.SUCCESS
    assert free.trajectory.duration > 1.05 * fast.trajectory.duration
    bound = 1.01 * fast.trajectory.duration
    res = retime(path, robot.limits, fos, threshold=1.06, initial=fast, max_duration_s=bound)
    assert res.status is RefineStatus.NOT_CONVERGED
    assert f"more than max_duration_s = {bound:g} s" in res.reason
    assert "path position s =" in res.reason
    with pytest.raises(ValidationError, match="max_duration_s"):
        retime(path, robot.limits, fos, initial=fast, max_duration_s=0.0)


def test_a_rival_plan_stops_the_cut_iterations(robot: Robot,
                                               paths: dict[str, JointPath]) -> None:
    # give_up_s below the refined duration: the cut iterations stop at the first law
    # longer than it, with a reason; above it, the result is the unbounded one exactly
    path = paths["tau6"]
    fos = AccelerationFOS.with_safe_limit(robot, 2.5, threshold=THRESHOLD)
    fast = time_optimal(path, robot.limits)
    free = retime(path, robot.limits, fos, threshold=THRESHOLD, initial=fast)
    assert free.status is RefineStatus.SUCCESS and free.iterations >= 2
    bound = 0.5 * (fast.trajectory.duration + free.trajectory.duration)
    res = retime(path, robot.limits, fos, threshold=THRESHOLD, initial=fast, give_up_s=bound)
    assert res.status is RefineStatus.NOT_CONVERGED
    assert f"more than give_up_s = {bound:.4g} s" in res.reason
    assert res.iterations < free.iterations
    loose = retime(path, robot.limits, fos, threshold=THRESHOLD, initial=fast,
                   give_up_s=10 * free.trajectory.duration)
    assert loose.status is RefineStatus.SUCCESS
    np.testing.assert_array_equal(loose.trajectory.q, free.trajectory.q)
    for bad in (0.0, -1.0, "3", True):
        with pytest.raises(ValidationError, match="give_up_s"):
            retime(path, robot.limits, fos, initial=fast, give_up_s=bad)  # type: ignore[arg-type]
