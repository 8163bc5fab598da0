"""The planner of Fig. 7 and the FOS function interface it is written against."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from fosplan.core import TcpMotion, Trajectory
from fosplan.core.constants import GRAVITY_M_S2
from fosplan.errors import ShapeError, ValidationError
from fosplan.planning import (
    STRATEGIES,
    AccelerationFOS,
    FOSFunction,
    JointPath,
    LateralLoadFOS,
    PlanResult,
    PlanStatus,
    RestFOSFunction,
    TimingResult,
    TransportTask,
    evaluate_fos,
    joint_path,
    plan,
    rest_fos,
    sample_profile,
    time_optimal,
    uniform,
)
from fosplan.robot import Robot

THRESHOLD = 1.06


@pytest.fixture(scope="module")
def robot() -> Robot:
    return Robot.iiwa7()


@pytest.fixture(scope="module")
def paths(robot: Robot) -> dict[str, JointPath]:
    return {name: joint_path(robot, name).path for name in ("tau1", "tau5")}


@pytest.fixture(scope="module")
def fast(robot: Robot, paths: dict[str, JointPath]) -> dict[str, TimingResult]:
    return {name: time_optimal(p, robot.limits) for name, p in paths.items()}


# ------------------------------------------------------------------ the FOS interface


class _StubRobot:
    """TCP motion with a given acceleration and orientation at every sample."""

    def __init__(self, acc: np.ndarray, rot: np.ndarray | None = None) -> None:
        self.acc, self.rot = acc, rot

    def tcp_motion(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> TcpMotion:
        T = np.atleast_2d(q).shape[0]
        rot = np.broadcast_to(np.eye(3) if self.rot is None else self.rot, (T, 3, 3))
        z = np.zeros((T, 3))
        return TcpMotion(z, rot, z, z, np.broadcast_to(self.acc, (T, 3)), z)


def test_acceleration_model_crosses_the_threshold_exactly_at_a_safe() -> None:
    a_safe = 2.5
    for scale, above in ((0.999, True), (1.0, None), (1.001, False)):
        direction = np.array([0.6, -0.8, 0.0])  # unit vector: the model is isotropic
        fos = AccelerationFOS.with_safe_limit(_StubRobot(scale * a_safe * direction), a_safe,
                                              threshold=THRESHOLD)
        F = fos(np.array([0.0, 0.1]), np.zeros((2, 7)), np.zeros((2, 7)), np.zeros((2, 7)))
        assert F.shape == (2, 4)
        if above is None:
            np.testing.assert_allclose(F, THRESHOLD, rtol=1e-12)
        else:
            assert (F > THRESHOLD).all() == above
    assert fos.safe_acceleration(THRESHOLD) == pytest.approx(a_safe)
    assert fos.safe_acceleration(2.0) == 0.0  # above fos_rest: nothing is safe
    with pytest.raises(ValidationError, match="below fos_rest"):
        AccelerationFOS.with_safe_limit(_StubRobot(np.zeros(3)), 1.0, threshold=1.6)


def test_lateral_model_at_rest_follows_the_tilt() -> None:
    # Tilt the TCP by theta about its y axis: gravity in TCP axes gets the x component
    # -g sin(theta) (toward edge 3, direction -x), so l_3 = g sin(theta) and
    # FOS_3 = fos_rest / (1 + (l_3 / l_scale)^2); the other edges carry no load
    # toward them (l <= 0) and keep fos_rest.
    theta = math.radians(30)
    c, s = math.cos(theta), math.sin(theta)
    R = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]) @ np.diag([1.0, -1.0, -1.0])  # face down
    fos = LateralLoadFOS(_StubRobot(np.zeros(3), R), 3.0, fos_rest=1.5)
    F = fos.at_rest(np.zeros(7))
    lat = GRAVITY_M_S2 * s
    expected = 1.5 / (1 + (lat / 3.0) ** 2)
    k = int(np.argmin(F))
    assert F[k] == pytest.approx(expected, rel=1e-12)
    np.testing.assert_allclose(np.delete(F, k), 1.5)
    assert fos.safe_load(THRESHOLD) == pytest.approx(3.0 * math.sqrt(1.5 / THRESHOLD - 1))


def test_history_model_takes_the_running_maximum_over_its_window() -> None:
    # The FOS at a sample uses the largest |a_TCP| of the samples in the last
    # history_s seconds (both ends included), on uniform and on irregular times.
    from fosplan.planning.fos import causal_window_max

    rng = np.random.default_rng(3)
    for t in (np.arange(60) * 0.004, np.cumsum(rng.uniform(0.001, 0.01, 60))):
        x = rng.normal(size=(t.shape[0], 2))
        ref = np.array([x[(t >= ti - 0.03 - 1e-12) & (t <= ti)].max(axis=0) for ti in t])
        np.testing.assert_array_equal(causal_window_max(t, x, 0.03), ref)
        np.testing.assert_array_equal(causal_window_max(t, x, 0.0), x)


@pytest.fixture(params=["acceleration", "acceleration-history", "lateral"], scope="module")
def model(request: pytest.FixtureRequest, robot: Robot) -> FOSFunction:
    return {"acceleration": lambda: AccelerationFOS.with_safe_limit(robot, 2.5),
            "acceleration-history": lambda: AccelerationFOS.with_safe_limit(
                robot, 2.5, history_s=0.08),
            "lateral": lambda: LateralLoadFOS(robot, 5.0)}[request.param]()


def test_fos_models_satisfy_the_protocol(model: FOSFunction, fast: dict) -> None:
    # Contract of every FOS function: (T, 4) finite values on a real trajectory; the
    # optional at_rest agrees with the model on a stationary trajectory in that pose.
    assert isinstance(model, FOSFunction) and isinstance(model, RestFOSFunction)
    traj = fast["tau5"].trajectory
    F = model(traj.t, traj.q, traj.qd, traj.qdd)
    assert F.shape == (len(traj), 4) and np.isfinite(F).all()
    poses = traj.q[[0, len(traj) // 2, -1]]
    zero = np.zeros_like(poses)
    still = model(np.array([0.0, 1.0, 2.0]), poses, zero, zero)
    np.testing.assert_allclose(rest_fos(model, poses), still, rtol=1e-12)
    np.testing.assert_allclose(rest_fos(model, poses, batch=True), still, rtol=1e-12)
    np.testing.assert_allclose([model.at_rest(q) for q in poses], still, rtol=1e-12)
    assert float(getattr(model, "history_s", 0.0)) >= 0.0


def test_rest_fos_without_at_rest_uses_a_stationary_trajectory(robot: Robot, fast: dict) -> None:
    full = LateralLoadFOS(robot, 5.0)

    def bare(t, q, qd, qdd):
        return full(t, q, qd, qdd)

    poses = fast["tau5"].trajectory.q[[0, -1]]
    np.testing.assert_allclose(rest_fos(bare, poses, poses[0]), rest_fos(full, poses),
                               rtol=1e-12)


# ------------------------------------------------------------------ plan: outcomes


def test_time_optimal_is_returned_unchanged_when_it_is_safe(robot: Robot,
                                                            paths: dict[str, JointPath],
                                                            fast: dict) -> None:
    # The time-optimal tau1 peaks at 5.2 m/s^2; with a_safe = 20 m/s^2 it is safe.
    fos = AccelerationFOS.with_safe_limit(robot, 20.0, threshold=THRESHOLD)
    for strategy in ("optimized", "retime", "sqp"):
        res = plan(robot, paths["tau1"], fos, strategy=strategy, threshold=THRESHOLD)
        assert res.ok and res.iterations == 0 and res.refined_with == ""
        assert res.duration_s == fast["tau1"].duration_s
        np.testing.assert_array_equal(res.trajectory.q, fast["tau1"].trajectory.q)
        np.testing.assert_array_equal(res.trajectory.qdd, fast["tau1"].trajectory.qdd)
        assert res.meets_threshold and "no refinement" in res.reason


@pytest.mark.parametrize("name", ["tau1", "tau5"])
def test_optimized_plan_is_safe_within_limits_and_near_the_lower_bound(
        robot: Robot, paths: dict[str, JointPath], name: str) -> None:
    a_safe = 2.5
    fos = AccelerationFOS.with_safe_limit(robot, a_safe, threshold=THRESHOLD)
    res = plan(robot, paths[name], fos)
    assert res.status is PlanStatus.OK, res.reason
    assert res.refined_with == "retime" and res.iterations >= 1 and res.meets_threshold
    traj = res.trajectory
    # FOS predicted again by the test, on the returned samples, every sample and edge.
    F = fos(traj.t, traj.q, traj.qd, traj.qdd)
    np.testing.assert_allclose(F, traj.fos, rtol=0, atol=1e-12)
    assert F.min() >= THRESHOLD and res.min_fos == pytest.approx(F.min())
    k = int(np.argmin(F.min(axis=1)))
    assert res.min_fos_at[0] == pytest.approx(traj.t[k])
    assert 0 <= res.min_fos_at[1] < 4
    # Ground truth of the model on the continuous motion (2 kHz): |a_TCP| <= a_safe.
    prof = res.refinement.profile
    t = np.linspace(0.0, prof.duration, int(prof.duration * 2000) + 1)
    smp = sample_profile(paths[name], prof, t)
    acc = np.linalg.norm(robot.tcp_motion(smp.q, smp.qd, smp.qdd).linear_acceleration, axis=1)
    assert acc.max() <= a_safe * (1 + 1e-3)
    # Joint limits on an independent 10 kHz sample.
    t = np.linspace(0.0, prof.duration, int(prof.duration * 10_000) + 1)
    smp = sample_profile(paths[name], prof, t)
    assert (np.abs(smp.qd) / robot.limits.velocity).max() <= 1 + 1e-5
    assert (np.abs(smp.qdd) / robot.limits.acceleration).max() <= 1 + 1e-5
    # A rest-to-rest motion with |a| <= a_safe covering the start-goal distance D takes
    # at least T_min = 2 sqrt(D / a_safe). Both paths are straight TCP lines (tau5 with
    # a 45 deg tilt and an 80 deg turn on the way); the plan is slower only where the
    # joint velocity limits bind as well: measured 1.032 T_min (tau1) and 1.028 T_min
    # (tau5); 1.04 leaves room for the rounding to 4 ms (0.4 %).
    p0, p1 = robot.tcp_pose(traj.q[[0, -1]])[0]
    t_min = 2.0 * math.sqrt(float(np.linalg.norm(p1 - p0)) / a_safe)
    assert t_min <= res.duration_s <= 1.04 * t_min


def test_sqp_strategy_is_safe_and_within_limits(robot: Robot, paths: dict[str, JointPath],
                                                fast: dict) -> None:
    fos = AccelerationFOS.with_safe_limit(robot, 2.5, threshold=THRESHOLD)
    res = plan(robot, paths["tau5"], fos, strategy="sqp",
               sqp_options={"knot_steps": 8, "max_iterations": 6})
    assert res.ok and res.refined_with == "sqp", res.reason
    traj = res.trajectory
    assert fos(traj.t, traj.q, traj.qd, traj.qdd).min() >= THRESHOLD
    robot.limits.check(traj.q, traj.qd, traj.qdd)
    assert traj.limits is robot.limits
    assert res.duration_s > fast["tau5"].duration_s


def test_fast_and_uniform_report_the_fos_without_enforcing_it(robot: Robot,
                                                             paths: dict[str, JointPath],
                                                             fast: dict) -> None:
    fos = AccelerationFOS.with_safe_limit(robot, 2.5, threshold=THRESHOLD)
    res = plan(robot, paths["tau1"], fos, strategy="fast")
    assert res.ok and not res.meets_threshold and res.min_fos < THRESHOLD
    assert res.duration_s == fast["tau1"].duration_s and "violates" in res.reason
    # Limits x 0.5 divide the peak TCP acceleration by about 2 (5.2 -> 2.6 m/s^2 ... the
    # velocity-bound parts by less): measured min FOS 1.072, safe here.
    res = plan(robot, paths["tau1"], fos, strategy="uniform", scale=0.5)
    assert res.ok and res.meets_threshold
    assert res.duration_s == uniform(paths["tau1"], robot.limits, 0.5).duration_s


def test_goal_orientation_that_cannot_be_held_at_rest_is_infeasible(robot: Robot) -> None:
    # tau5 ends tilted by 45 deg: the lowered edge carries 9.81 sin 45 = 6.9 m/s^2 of
    # lateral specific load at rest, beyond l_safe = 3.0 sqrt(1.5 / 1.06 - 1) = 1.9 m/s^2;
    # the start is level (no lateral load), so the reason names the goal.
    fos = LateralLoadFOS(robot, 3.0)
    res = plan(robot, "tau5", fos)
    assert res.status is PlanStatus.INFEASIBLE and res.trajectory is None
    q_goal = joint_path(robot, "tau5").path(1.0)
    rest = fos.at_rest(q_goal)
    j = int(np.argmin(rest))
    assert res.reason.endswith(f"the package cannot be held even at rest in the goal "
                               f"orientation: FOS {rest[j]:.4g} < 1.06 on edge {j + 1}")
    assert math.isnan(res.min_fos) and math.isnan(res.duration_s)


def test_package_too_weak_everywhere_is_infeasible(robot: Robot, paths: dict) -> None:
    weak = AccelerationFOS(robot, 2.0, fos_rest=0.97)
    res = plan(robot, paths["tau1"], weak)
    assert not res.ok
    assert "cannot be held even at rest in the goal orientation: FOS 0.97 < 1.06" in res.reason


def test_unreachable_task_is_infeasible_not_an_error(robot: Robot) -> None:
    task = TransportTask("far", np.array([[1.5, 0.0, 0.3], [1.5, 0.4, 0.3]]),
                         np.stack([np.diag([1.0, -1.0, -1.0])] * 2))
    res = plan(robot, task, AccelerationFOS.with_safe_limit(robot, 2.5))
    assert res.status is PlanStatus.INFEASIBLE and res.reason.startswith("no joint path")


def test_refinement_that_does_not_converge_is_infeasible(robot: Robot) -> None:
    # tau6 (the arc) needs 4 cut iterations at a_safe = 2.5 m/s^2 (measured): with one
    # allowed, retime stops below the threshold and the plan says so.
    fos = AccelerationFOS.with_safe_limit(robot, 2.5, threshold=THRESHOLD)
    res = plan(robot, "tau6", fos, strategy="retime", retime_options={"max_iterations": 1})
    assert res.status is PlanStatus.INFEASIBLE and res.trajectory is None
    assert "refinement did not reach FOS >= 1.06 within 1 TOPP-RA iteration(s) (best min FOS" \
        in res.reason
    assert res.iterations == 1 and res.refined_with == "retime"


def test_result_serialises_to_strict_json(robot: Robot, paths: dict) -> None:
    fos = AccelerationFOS.with_safe_limit(robot, 2.5)
    ok = plan(robot, paths["tau1"], fos)
    bad = plan(robot, paths["tau1"], AccelerationFOS(robot, 2.0, fos_rest=0.9))
    for res, status in ((ok, "ok"), (bad, "infeasible")):
        d = json.loads(json.dumps(res.to_dict(), allow_nan=False))
        assert d["status"] == status
        assert {"status", "reason", "duration_s", "min_fos", "planning_time_s"} <= set(d)
        assert d["planning_time_s"] > 0
    assert json.loads(json.dumps(ok.to_dict()))["min_fos"] == pytest.approx(ok.min_fos)
    assert json.loads(json.dumps(bad.to_dict()))["duration_s"] is None


def test_the_json_names_edges_1_to_4_as_every_message_does(robot: Robot,
                                                           paths: dict) -> None:
    # min_fos_at keeps the 0-based column of trajectory.fos; the JSON and the messages
    # name the edge 1-4
    res = plan(robot, paths["tau1"], AccelerationFOS.with_safe_limit(robot, 2.5),
               strategy="fast")
    _, column = res.min_fos_at
    F = np.asarray(res.trajectory.fos)
    assert F[:, column].min() == res.min_fos
    d = res.to_dict()
    assert d["min_fos_edge"] == column + 1 and 1 <= d["min_fos_edge"] <= 4
    assert f"on edge {column + 1}" in res.reason
    infeasible = plan(robot, paths["tau1"], AccelerationFOS(robot, 2.0, fos_rest=0.9))
    assert infeasible.to_dict()["min_fos_edge"] is None


# ------------------------------------------------------------------ plan: invalid input


def test_invalid_input_raises(robot: Robot, paths: dict) -> None:
    fos = AccelerationFOS.with_safe_limit(robot, 2.5)
    p = paths["tau1"]
    with pytest.raises(ValidationError, match="strategy = 'bogus' is not one of"):
        plan(robot, p, fos, strategy="bogus")
    with pytest.raises(ValidationError, match="threshold"):
        plan(robot, p, fos, threshold=-1.0)
    with pytest.raises(ValidationError, match="needs scale"):
        plan(robot, p, fos, strategy="uniform")
    with pytest.raises(ValidationError, match=r"scale = 1.5 is outside the valid range \[0, 1\]"):
        plan(robot, p, fos, strategy="uniform", scale=1.5)
    with pytest.raises(ValidationError, match="applies to strategy 'uniform' only"):
        plan(robot, p, fos, strategy="fast", scale=0.5)
    with pytest.raises(ValidationError, match="not callable"):
        plan(robot, p, "fos")  # type: ignore[arg-type]
    with pytest.raises(ValidationError, match="retime_options"):
        plan(robot, p, fos, retime_options={"threshold": 2.0})
    with pytest.raises(ValidationError, match="'tau99' is neither a shipped task"):
        plan(robot, "tau99", fos)

    def wrong_shape(t, q, qd, qdd):
        return np.ones((t.shape[0], 3))

    def not_finite(t, q, qd, qdd):
        out = np.ones((t.shape[0], 4))
        out[3, 2] = np.nan
        return out

    with pytest.raises(ShapeError, match=r"expected \(\d+, 4\)"):
        plan(robot, p, wrong_shape)
    with pytest.raises(ValidationError, match="sample 3 .* edge 3; FOS values must be finite"):
        plan(robot, p, not_finite)
    assert set(STRATEGIES) == {"optimized", "retime", "sqp", "fast", "uniform"}


def test_plan_result_rejects_inconsistent_states() -> None:
    with pytest.raises(ValidationError, match="exactly when it is OK"):
        PlanResult(PlanStatus.OK, "x", None, "fast", THRESHOLD)
    with pytest.raises(ValidationError, match="must be one of"):
        PlanResult("ok", "x", None, "fast", THRESHOLD)  # type: ignore[arg-type]


def test_optimized_falls_back_to_the_largest_safe_scaling(robot: Robot) -> None:
    fos = AccelerationFOS.with_safe_limit(robot, 2.5)
    paths = {"tau6": joint_path(robot, "tau6").path}
    # retime limited to one iteration cannot converge on tau6 (it needs four): the
    # planner must still return a safe plan, from the uniform-scaling search
    res = plan(robot, paths["tau6"], fos, retime_options={"max_iterations": 1})
    assert res.status is PlanStatus.OK and res.refined_with == "scaling"
    traj = res.trajectory
    # the FOS recomputed on the returned samples, not only the one attached to them
    F = evaluate_fos(fos, traj.t, traj.q, traj.qd, traj.qdd)
    assert F.min() >= 1.06 and res.meets_threshold
    np.testing.assert_allclose(np.asarray(traj.fos), F, rtol=1e-12)
    robot.limits.check(traj.q, traj.qd, traj.qdd, rtol=1e-6)
    # a uniform scaling is never faster than the FOS-optimal retiming of the same path
    best = plan(robot, paths["tau6"], fos, strategy="retime")
    assert best.status is PlanStatus.OK and res.duration_s >= best.duration_s - 0.004
    b = best.trajectory
    assert evaluate_fos(fos, b.t, b.q, b.qd, b.qdd).min() >= 1.06
    # and the next faster scaling checked by the search violates the threshold
    assert "largest uniform scaling" in res.reason


def test_time_optimal_timing_is_reused_per_path_and_limits(robot: Robot,
                                                           paths: dict[str, JointPath]) -> None:
    import dataclasses

    from fosplan.planning import planner

    path = paths["tau1"]
    fos = AccelerationFOS.with_safe_limit(robot, 2.5, threshold=THRESHOLD)
    first = plan(robot, path, fos, threshold=THRESHOLD)
    again = plan(robot, path, fos, threshold=THRESHOLD)
    # a copy of the path (same geometry, another object) is timed afresh
    fresh = plan(robot, JointPath(path.s.copy(), path.q.copy(), name=path.name), fos,
                 threshold=THRESHOLD)
    for other in (again, fresh):
        np.testing.assert_array_equal(other.trajectory.q, first.trajectory.q)
        np.testing.assert_array_equal(other.trajectory.fos, first.trajectory.fos)
    assert planner._time_optimal_cached(path, robot.limits, 0.004) is \
        planner._time_optimal_cached(path, robot.limits, 0.004)
    # other limits are another entry, and the cached result is what time_optimal gives
    slow = dataclasses.replace(robot.limits, velocity=0.5 * robot.limits.velocity)
    cached = planner._time_optimal_cached(path, slow, 0.004)
    assert cached.trajectory.duration == time_optimal(path, slow, dt=0.004).trajectory.duration
    full = planner._time_optimal_cached(path, robot.limits, 0.004)
    assert cached is not full and cached.trajectory.duration > full.trajectory.duration
    # the scaling search's uniform timings are entries too, equal to uniform()'s
    half = planner._time_optimal_cached(path, robot.limits, 0.004, 0.5)
    assert half is planner._time_optimal_cached(path, robot.limits, 0.004, 0.5)
    direct = uniform(path, robot.limits, 0.5, dt=0.004)
    np.testing.assert_array_equal(half.trajectory.qd, direct.trajectory.qd)
    assert half.limit_scale == 0.5


def test_optimized_returns_the_faster_of_retime_and_scaling(robot: Robot,
                                                            paths: dict[str, JointPath]) -> None:
    from fosplan.planning import planner

    fos = AccelerationFOS.with_safe_limit(robot, 2.5, threshold=THRESHOLD)
    for name in ("tau1", "tau5"):
        res = plan(robot, paths[name], fos, threshold=THRESHOLD)
        alone = plan(robot, paths[name], fos, strategy="retime", threshold=THRESHOLD,
                     retime_options={"max_iterations": planner.OPTIMIZED_RETIME_ITERATIONS})
        scaled, _, _ = planner._scaling_search(paths[name], robot.limits, fos, THRESHOLD,
                                               0.004)
        assert res.ok and alone.ok and scaled is not None
        assert res.duration_s == min(alone.duration_s, scaled.duration)
        # with a smooth FOS the cutting planes beat a uniform slow-down
        assert res.refined_with == "retime" and alone.duration_s < scaled.duration
        assert f"scaling {scaled.duration:.4f} s" in res.reason


def test_the_final_check_refuses_what_a_refinement_got_wrong(robot: Robot,
                                                            paths: dict[str, JointPath]) -> None:
    # the planner's last line of defence, on a real retime result with one thing broken
    import dataclasses

    from fosplan.planning import planner, retime

    path, lim = paths["tau1"], robot.limits
    fos = AccelerationFOS.with_safe_limit(robot, 2.5, threshold=THRESHOLD)
    res = retime(path, lim, fos, threshold=THRESHOLD)
    assert res.success
    traj = res.trajectory
    ok = planner._final_check(path, res, lim, fos, THRESHOLD)
    assert isinstance(ok, Trajectory)
    np.testing.assert_array_equal(ok.q, traj.q)

    class Dip:  # the same FOS, 0.01 below the threshold at one sample of edge 3
        def __call__(self, t, q, qd, qdd):
            out = np.array(fos(t, q, qd, qdd))
            out[7, 2] = THRESHOLD - 0.01
            return out

    why = planner._final_check(path, res, lim, Dip(), THRESHOLD)
    assert why == (f"re-evaluated FOS {THRESHOLD - 0.01:.4g} < {THRESHOLD:g} at t = "
                   f"{traj.t[7]:.3f} s on edge 3")
    def safe(t, q, qd, qdd):  # FOS 2 everywhere: only the limits can fail below
        return np.full((np.shape(t)[0], 4), 2.0)

    # samples faster than the joint limits allow (velocity 1.5 times, same positions)
    fast_samples = dataclasses.replace(res, trajectory=Trajectory(
        traj.t, traj.q, 1.5 * traj.qd, traj.qdd))
    assert planner._final_check(path, fast_samples, lim, safe, THRESHOLD).startswith(
        "output samples exceed the joint limits")
    fast_accel = dataclasses.replace(res, trajectory=Trajectory(
        traj.t, traj.q, traj.qd, 1.5 * traj.qdd))
    assert planner._final_check(path, fast_accel, lim, safe, THRESHOLD).startswith(
        "output samples exceed the joint limits")
    # a time law faster than its samples: the samples pass, the dense check does not
    rushed = dataclasses.replace(res, profile=res.profile.time_scaled(0.8))
    assert planner._final_check(path, rushed, lim, safe, THRESHOLD).startswith(
        "the dense 1 kHz limit check exceeds a limit by a ratio")
    # samples of the unsmoothed time-optimal law: within the limits, but the motion the
    # robot runs through them overshoots where the path acceleration jumps between two
    # samples (3 % on tau1)
    from fosplan.planning import sample_profile, time_optimal

    law = time_optimal(path, lim).profile
    raw = sample_profile(path, law, np.append(np.arange(0.0, law.duration, 0.004),
                                              law.duration))
    jumpy = dataclasses.replace(res, profile=law, trajectory=Trajectory(raw.t, raw.q, raw.qd,
                                                                        raw.qdd))
    why = planner._final_check(path, jumpy, lim, safe, THRESHOLD)
    assert why.startswith("the executed motion fails the execution check: ")
    assert "acceleration reaches" in why


# ------------------------------------------------------------------ whose threshold


class _WithThreshold:
    """An FOS function that carries its own threshold (as a trained predictor does)."""

    def __init__(self, inner: AccelerationFOS, threshold: object) -> None:
        self.inner, self.threshold = inner, threshold

    def __call__(self, t, q, qd, qdd):
        return self.inner(t, q, qd, qdd)


def test_the_planner_keeps_the_threshold_the_fos_function_carries(
        robot: Robot, paths: dict[str, JointPath]) -> None:
    # FOS = 1.5 / (1 + (|a| / a_scale)^2): safe at 1.06 up to a_safe, at 1.3 only slower
    fos = AccelerationFOS.with_safe_limit(robot, 3.0)
    carried = plan(robot, paths["tau5"], _WithThreshold(fos, 1.3), strategy="retime")
    assert carried.ok and carried.threshold == 1.3
    assert carried.min_fos >= 1.3 - 1e-9
    paper = plan(robot, paths["tau5"], fos, strategy="retime")        # carries none
    assert paper.threshold == THRESHOLD and paper.min_fos < 1.3
    assert carried.duration_s > paper.duration_s
    # an explicit threshold wins over the carried one
    explicit = plan(robot, paths["tau5"], _WithThreshold(fos, 1.3), strategy="retime",
                    threshold=THRESHOLD)
    assert explicit.threshold == THRESHOLD
    assert explicit.duration_s == pytest.approx(paper.duration_s, rel=1e-12)
    for bad in (0.0, -1.0, float("nan"), "1.3"):
        with pytest.raises(ValidationError, match="threshold"):
            plan(robot, paths["tau5"], _WithThreshold(fos, bad), strategy="retime")


class _WithNote:
    """An FOS function whose ``note`` the plan's reason must carry (otherwise ``inner``)."""

    def __init__(self, inner: object, note: object) -> None:
        self.inner, self.note = inner, note

    def __call__(self, t, q, qd, qdd):
        return self.inner(t, q, qd, qdd)

    def __getattr__(self, name: str):
        return getattr(self.inner, name)


def test_the_reason_carries_the_note_of_the_fos_function_once(
        robot: Robot, paths: dict[str, JointPath]) -> None:
    note = "decided by another rule for this package"
    fos = AccelerationFOS.with_safe_limit(robot, 3.0)
    plain = plan(robot, paths["tau5"], fos, strategy="retime")
    noted = plan(robot, paths["tau5"], _WithNote(fos, note), strategy="retime")
    assert noted.ok and noted.reason == f"{plain.reason}; {note}"
    assert noted.duration_s == plain.duration_s        # the note changes nothing else
    jerk = plan(robot, paths["tau1"], _WithNote(fos, note), jerk_limited=True)
    assert jerk.reason.endswith(f"; {note}") and jerk.reason.count(note) == 1
    # infeasible: the reason why, then the note
    weak = AccelerationFOS(robot, 2.0, fos_rest=0.97)
    refused = plan(robot, paths["tau1"], _WithNote(weak, note))
    assert not refused.ok and refused.reason.endswith(f"FOS 0.97 < 1.06 on edge 1; {note}")
    assert plan(robot, paths["tau1"], _WithNote(fos, "")).reason == plan(
        robot, paths["tau1"], fos).reason
    with pytest.raises(ValidationError, match="note"):
        plan(robot, paths["tau1"], _WithNote(fos, 3))


class _WithRefusal(_WithNote):
    """An FOS function that cannot speak for its package (``refusal``), else ``inner``."""

    def __init__(self, inner: object, refusal: object, note: object = "") -> None:
        super().__init__(inner, note)
        self.refusal = refusal


def test_a_refusal_of_the_fos_function_refuses_every_fos_strategy(
        robot: Robot, paths: dict[str, JointPath]) -> None:
    why = "refused: the content height 0.5 m exceeds the training packages' 0.084 m"
    fos = AccelerationFOS.with_safe_limit(robot, 3.0)
    calls = []

    def counted(t, q, qd, qdd):
        calls.append(len(t))
        return fos(t, q, qd, qdd)

    for strategy in ("optimized", "retime", "sqp"):
        res = plan(robot, paths["tau5"], _WithRefusal(counted, why, "a note"),
                   strategy=strategy)
        assert not res.ok and res.status is PlanStatus.INFEASIBLE
        assert res.reason == f"tau5: {why}; a note" and res.trajectory is None
    assert calls == []                       # refused before the model is asked
    # the baselines plan as they would (they do not decide on the FOS) and say it
    for strategy, scale in (("fast", None), ("uniform", 0.5)):
        plain = plan(robot, paths["tau5"], fos, strategy=strategy, scale=scale)
        told = plan(robot, paths["tau5"], _WithRefusal(fos, why), strategy=strategy,
                    scale=scale)
        assert told.ok and told.reason == f"{plain.reason}; {why}"
        assert told.duration_s == plain.duration_s
    assert plan(robot, paths["tau5"], _WithRefusal(fos, "")).ok
    with pytest.raises(ValidationError, match="refusal"):
        plan(robot, paths["tau5"], _WithRefusal(fos, 1))
