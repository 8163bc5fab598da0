"""Transport tasks (file format, shipped tau1..tau6) and joint paths that follow them."""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation, Slerp

from fosplan.errors import FileFormatError, ShapeError, ValidationError
from fosplan.planning import (
    CartesianPath,
    JointPath,
    JointPathResult,
    PathStatus,
    TransportTask,
    joint_path,
    list_tasks,
    load_task,
    resolve_task,
)
from fosplan.robot import Robot

TASKS = ("tau1", "tau2", "tau3", "tau4", "tau5", "tau6")

VALID = {
    "name": "demo",
    "description": "a test task",
    "waypoints": [
        {"position_m": [0.55, -0.2, 0.25], "rpy_deg": [180, 0, 180]},
        {"position_m": [0.6, 0.0, 0.3], "rpy_deg": [180, 0, 180]},
        {"position_m": [0.55, 0.2, 0.25], "rpy_deg": [180, -10, 170]},
    ],
}


@pytest.fixture(scope="module")
def robot() -> Robot:
    return Robot.iiwa7()


@pytest.fixture(scope="module")
def shipped_paths(robot: Robot) -> dict[str, JointPathResult]:
    return {name: joint_path(robot, name) for name in TASKS}


def _write(tmp_path: Path, d: object, name: str = "task.json") -> Path:
    path = tmp_path / name
    path.write_text(json.dumps(d))  # json writes NaN for float("nan"), as a file may hold
    return path


# ------------------------------------------------------------------ file format


def _mutate(fn):
    d = copy.deepcopy(VALID)
    fn(d)
    return d


SCHEMA_ERRORS = [
    ("missing waypoints", _mutate(lambda d: d.pop("waypoints")), r"missing key 'waypoints'"),
    ("missing name", _mutate(lambda d: d.pop("name")), r"missing key 'name'"),
    ("missing rpy", _mutate(lambda d: d["waypoints"][1].pop("rpy_deg")),
     r"waypoints\[1\]: missing key 'rpy_deg' \(TCP orientation, extrinsic x-y-z angles, deg\)"),
    ("short position", _mutate(lambda d: d["waypoints"][0].update(position_m=[0.5, 0.1])),
     r"waypoints\[0\]\.position_m = \[0\.5, 0\.1\] must be a list of 3 numbers \(m\), got 2"),
    ("long rpy", _mutate(lambda d: d["waypoints"][2].update(rpy_deg=[180, 0, 0, 1])),
     r"waypoints\[2\]\.rpy_deg .* must be a list of 3 numbers \(deg\), got 4 values"),
    ("nan position", _mutate(lambda d: d["waypoints"][1]["position_m"].__setitem__(2, math.nan)),
     r"waypoints\[1\]\.position_m\[2\] = nan m is not finite"),
    ("infinite angle", _mutate(lambda d: d["waypoints"][0]["rpy_deg"].__setitem__(1, math.inf)),
     r"waypoints\[0\]\.rpy_deg\[1\] = inf deg is not finite"),
    ("millimetres", _mutate(lambda d: d["waypoints"][0].update(position_m=[550, -200, 250])),
     r"waypoints\[0\]\.position_m\[0\] = 550 m is outside the valid range \[-2, 2\] m "
     r"\(positions are in metres\)"),
    ("angle beyond a turn", _mutate(lambda d: d["waypoints"][1].update(rpy_deg=[720, 0, 0])),
     r"waypoints\[1\]\.rpy_deg\[0\] = 720 deg is outside the valid range \[-360, 360\] deg"),
    ("radians key", _mutate(lambda d: d["waypoints"][2].update(rpy_rad=[3.14, 0, 0])),
     r"waypoints\[2\]: unknown key\(s\) \['rpy_rad'\]; a waypoint has exactly 'position_m' "
     r"\(.*, m\), 'rpy_deg' \(.*, deg\); the unit is part of the key"),
    ("string number", _mutate(lambda d: d["waypoints"][0]["position_m"].__setitem__(0, "0.5")),
     r"waypoints\[0\]\.position_m\[0\] = '0\.5' is not a number \(m\)"),
    ("bool number", _mutate(lambda d: d["waypoints"][0]["rpy_deg"].__setitem__(0, True)),
     r"waypoints\[0\]\.rpy_deg\[0\] = True is not a number \(deg\)"),
    ("one waypoint", _mutate(lambda d: d.update(waypoints=d["waypoints"][:1])),
     r"waypoints has 1 entry; a task needs at least 2"),
    ("waypoint not an object", _mutate(lambda d: d["waypoints"].__setitem__(1, [0, 0, 0])),
     r"waypoints\[1\] must be an object"),
    ("unknown top-level key", _mutate(lambda d: d.update(speed=1.0)),
     r"unknown task key\(s\) \['speed'\]"),
    ("bad name", _mutate(lambda d: d.update(name="a/b")), r"name = 'a/b' must be"),
    ("coinciding waypoints", _mutate(lambda d: d["waypoints"].insert(1, d["waypoints"][0])),
     r"waypoints 0 and 1 coincide"),
]


@pytest.mark.parametrize(("what", "doc", "message"), SCHEMA_ERRORS,
                         ids=[e[0] for e in SCHEMA_ERRORS])
def test_schema_errors_name_the_file_and_the_key(tmp_path: Path, what: str, doc: dict,
                                                 message: str) -> None:
    path = _write(tmp_path, doc)
    with pytest.raises(FileFormatError, match=message) as info:
        TransportTask.read(path)
    assert info.value.path == path
    assert str(info.value).startswith(f"{path}: ")


def test_files_that_are_not_tasks(tmp_path: Path) -> None:
    bad = tmp_path / "broken.json"
    bad.write_text('{"name": "x", "waypoints": [')
    with pytest.raises(FileFormatError, match=r"broken\.json: not valid JSON"):
        TransportTask.read(bad)
    with pytest.raises(FileFormatError, match=r"a task must be a JSON object"):
        TransportTask.read(_write(tmp_path, [1, 2, 3]))
    with pytest.raises(FileFormatError, match=r"missing\.json: cannot read the task file"):
        TransportTask.read(tmp_path / "missing.json")


def test_rpy_convention_level_package_held_from_above() -> None:
    # rpy [180, 0, 0] deg is Rx(180): the TCP z axis (out of the suction face) points
    # straight down, the TCP x axis along base x.
    task = TransportTask.from_dict({"name": "t", "waypoints": [
        {"position_m": [0.5, 0, 0.3], "rpy_deg": [180, 0, 0]},
        {"position_m": [0.5, 0.1, 0.3], "rpy_deg": [0, 90, 0]}]})
    np.testing.assert_allclose(task.rotations[0], np.diag([1.0, -1.0, -1.0]), atol=1e-15)
    # extrinsic x-y-z: Ry(90) maps TCP z onto base x
    np.testing.assert_allclose(task.rotations[1][:, 2], [1.0, 0.0, 0.0], atol=1e-15)
    assert task.straight_distance_m == pytest.approx(0.1)
    assert task.rotation_angle_deg == pytest.approx(180.0)  # Rx(180) -> Ry(90): 180 deg


def test_write_read_round_trip(tmp_path: Path) -> None:
    task = TransportTask.from_dict(VALID)
    out = tmp_path / "round.json"
    task.write(out)
    back = TransportTask.read(out)
    assert (back.name, back.description) == (task.name, task.description)
    np.testing.assert_array_equal(back.positions, task.positions)  # floats written exactly
    np.testing.assert_allclose(back.rotations, task.rotations, atol=1e-14)  # via rpy
    assert back.to_dict() == json.loads(out.read_text())
    assert [p.name for p in tmp_path.iterdir()] == ["round.json"]  # no temporary left over
    # the arrays of a task are read-only
    with pytest.raises(ValueError, match="read-only"):
        back.positions[0, 0] = 1.0


def test_direct_construction_is_validated() -> None:
    R = np.repeat(np.eye(3)[None], 2, axis=0)
    with pytest.raises(ShapeError, match=r"positions has shape \(2, 2\), expected \(N, 3\)"):
        TransportTask("t", np.zeros((2, 2)), R)
    with pytest.raises(ShapeError, match="at least 2"):
        TransportTask("t", np.zeros((1, 3)), R[:1])
    with pytest.raises(ValidationError, match="reflection"):
        TransportTask("t", [[0.5, 0, 0.3], [0.5, 0.1, 0.3]], [np.eye(3), -np.eye(3)])
    with pytest.raises(ValidationError, match=r"positions\[1\]\[2\] = 300 m is outside"):
        TransportTask("t", [[0.5, 0, 0.3], [0.5, 0.1, 300]], R)


def test_the_number_of_waypoints_is_capped(tmp_path: Path) -> None:
    # a 1000-waypoint task took 110 s and 3.5 GB to plan: MAX_WAYPOINTS is the bound,
    # named in the message with the count, in the file reader and in the constructor
    from fosplan.planning.task import MAX_TASK_FILE_BYTES, MAX_WAYPOINTS

    n = MAX_WAYPOINTS + 1
    wps = [{"position_m": [0.5, -0.2 + 0.4 * k / n, 0.3], "rpy_deg": [180.0, 0.0, 0.0]}
           for k in range(n)]
    (tmp_path / "many.json").write_text(json.dumps({"name": "many", "waypoints": wps}))
    with pytest.raises(FileFormatError, match=rf"many.json: waypoints has {n} entries; a "
                                              rf"task has at most {MAX_WAYPOINTS}"):
        TransportTask.read(tmp_path / "many.json")
    fine = TransportTask.from_dict({"name": "fine", "waypoints": wps[:MAX_WAYPOINTS]})
    assert fine.n_waypoints == MAX_WAYPOINTS
    with pytest.raises(ValidationError, match=f"{n} waypoints; a task has at most"):
        TransportTask("t", np.array([w["position_m"] for w in wps]),
                      np.repeat(np.diag([1.0, -1.0, -1.0])[None], n, axis=0))
    (tmp_path / "huge.json").write_text(" " * (MAX_TASK_FILE_BYTES + 1))
    with pytest.raises(FileFormatError, match="bytes, more than the"):
        TransportTask.read(tmp_path / "huge.json")


# ------------------------------------------------------------------ shipped tasks


def test_shipped_tasks_are_listed_loaded_and_resolved(tmp_path: Path) -> None:
    assert list_tasks() == TASKS
    task = load_task("tau3")
    assert task.name == "tau3"
    assert resolve_task("tau3").to_dict() == task.to_dict()
    assert resolve_task(task) is task
    own = tmp_path / "mine.json"
    task.write(own)
    assert resolve_task(own).to_dict() == task.to_dict()
    assert resolve_task(str(own)).to_dict() == task.to_dict()
    with pytest.raises(ValidationError, match=r"task = 'tau7' is not a shipped task; "
                                              r"valid: tau1, tau2, tau3, tau4, tau5, tau6"):
        load_task("tau7")
    with pytest.raises(ValidationError, match=r"neither a shipped task .* nor an existing"):
        resolve_task("tau7")


def test_shipped_task_geometry_is_as_documented() -> None:
    tasks = {name: load_task(name) for name in TASKS}
    measures = {name: CartesianPath(t).measures() for name, t in tasks.items()}
    length = {name: m[0] for name, m in measures.items()}
    angle = {name: math.degrees(m[1]) for name, m in measures.items()}
    assert 0.7 <= length["tau1"] <= 0.9
    assert 0.25 <= length["tau2"] <= 0.35
    for name in ("tau1", "tau2", "tau6"):  # no rotation at all
        np.testing.assert_allclose(tasks[name].rotations, tasks[name].rotations[:1].repeat(
            tasks[name].n_waypoints, axis=0), atol=1e-15)
        assert angle[name] == pytest.approx(0.0, abs=1e-9)
    # rotation of increasing size, about 20, 45 and 90 deg; one rotation start to goal,
    # so the turned angle equals the geodesic angle
    for name, target in (("tau3", 20.0), ("tau4", 45.0), ("tau5", 90.0)):
        assert tasks[name].rotation_angle_deg == pytest.approx(target, abs=1.0)
        assert angle[name] == pytest.approx(tasks[name].rotation_angle_deg, rel=1e-6)
    for task in tasks.values():
        # table height in front of the robot; level start (TCP z straight down)
        assert (task.positions[:, 2] >= 0.2).all() and (task.positions[:, 2] <= 0.4).all()
        assert (task.positions[:, 0] >= 0.5).all()
        np.testing.assert_allclose(task.rotations[0][:, 2], [0, 0, -1], atol=1e-15)


def test_tau6_via_points_lie_on_a_circular_arc() -> None:
    # The four waypoints lie in the plane x = 0.6 m on one circle: every waypoint is at the
    # same distance from the circumcentre of the first three (to the 0.1 mm the file
    # rounds to), and the curve is longer than the chord.
    task = load_task("tau6")
    p = task.positions
    np.testing.assert_allclose(p[:, 0], 0.6)
    (y1, z1), (y2, z2), (y3, z3) = p[0, 1:], p[1, 1:], p[2, 1:]
    a = np.array([[y2 - y1, z2 - z1], [y3 - y2, z3 - z2]])
    b = 0.5 * np.array([y2**2 - y1**2 + z2**2 - z1**2, y3**2 - y2**2 + z3**2 - z2**2])
    centre = np.linalg.solve(a, b)
    radii = np.linalg.norm(p[:, 1:] - centre, axis=1)
    np.testing.assert_allclose(radii, 0.375, atol=1e-4)
    length, _ = CartesianPath(task).measures()
    # arc length R * (2 asin(c / 2R)) for the chord c = 0.6 m
    assert length == pytest.approx(0.375 * 2 * math.asin(0.3 / 0.375), rel=0.01)


# ------------------------------------------------------------------ Cartesian path


def test_two_waypoints_give_a_straight_line_with_slerp() -> None:
    task = load_task("tau5")
    cart = CartesianPath(task)
    s = np.linspace(0, 1, 11)
    p, R = cart.pose(s)
    np.testing.assert_allclose(p, (1 - s)[:, None] * task.positions[0]
                               + s[:, None] * task.positions[1], atol=1e-14)
    slerp = Slerp([0, 1], Rotation.from_matrix(task.rotations))
    np.testing.assert_allclose(R, slerp(s).as_matrix(), atol=1e-12)
    v, w = cart.rates(s)  # constant rates: length and angle per unit s
    np.testing.assert_allclose(np.linalg.norm(v, axis=1), task.straight_distance_m)
    np.testing.assert_allclose(np.linalg.norm(w, axis=1), math.radians(task.rotation_angle_deg))


def test_cartesian_path_passes_through_every_waypoint() -> None:
    task = TransportTask.from_dict(VALID)
    cart = CartesianPath(task)
    p, R = cart.pose(cart.knots)
    np.testing.assert_allclose(p, task.positions, atol=1e-14)
    np.testing.assert_allclose(R, task.rotations, atol=1e-12)
    with pytest.raises(ValidationError, match=r"s must lie in \[0, 1\]"):
        cart.pose(1.5)


# ------------------------------------------------------------------ joint paths


@pytest.mark.parametrize("name", TASKS)
def test_shipped_task_is_reachable_on_one_branch_with_margin(
        robot: Robot, shipped_paths: dict[str, JointPathResult], name: str) -> None:
    res = shipped_paths[name]
    assert res.success, res.reason
    path = res.path
    # Every knot is an IK solution: its TCP pose is the Cartesian path's pose.
    p, R = robot.tcp_pose(path.q)
    p_ref, R_ref = path.cartesian.pose(path.s)
    np.testing.assert_allclose(p, p_ref, atol=1e-8)
    np.testing.assert_allclose(R, R_ref, atol=1e-8)
    # Continuity: the TCP moves <= 1 cm / 2 deg between knots; on one IK branch the
    # joints then move a few degrees, a branch change would move some joint by tens.
    steps = np.abs(np.diff(path.q, axis=0)).max()
    assert math.degrees(steps) < 3.0
    assert res.max_knot_step_rad == pytest.approx(steps)
    # Margin from the position limits everywhere along s (15 deg or more).
    lim = robot.limits
    q = path(np.linspace(0, 1, 4001))
    margin = np.minimum(q - lim.lower, lim.upper - q).min()
    assert math.degrees(margin) >= 15.0
    assert res.limit_margin_rad == pytest.approx(margin, abs=math.radians(0.5))


@pytest.mark.parametrize("name", TASKS)
def test_tcp_follows_the_cartesian_path_between_knots(
        robot: Robot, shipped_paths: dict[str, JointPathResult], name: str) -> None:
    # Tolerance 0.1 mm and 0.01 deg, far below what matters for a transport (the MoCap
    # resolves about 1 mm); the cubic spline's interpolation error between knots 1 cm
    # apart is O(h^4) and measured below 1e-6 m. A coarse path (next test) exceeds it.
    path = shipped_paths[name].path
    s = np.linspace(0, 1, 2001)
    p, R = robot.tcp_pose(path(s))
    p_ref, R_ref = path.cartesian.pose(s)
    err_m = np.linalg.norm(p - p_ref, axis=1).max()
    err_rad = Rotation.from_matrix(np.einsum("kji,kjl->kil", R_ref, R)).magnitude().max()
    assert err_m < 1e-4
    assert math.degrees(err_rad) < 0.01
    assert shipped_paths[name].tcp_error_m <= err_m * 1.5 + 1e-12


def test_a_coarse_joint_path_misses_the_tolerance(robot: Robot) -> None:
    # The same check on a path with 2 knots only (the spline is a joint-space line): the
    # TCP leaves the straight line by centimetres, so the tolerance above can fail.
    res = joint_path(robot, "tau1", max_step_m=10.0, max_step_deg=1e3, min_intervals=1,
                     max_joint_step_deg=180)
    assert res.success and res.path.s.shape == (2,)
    assert res.tcp_error_m > 1e-2


def test_joint_path_is_c2_and_offers_the_toppra_interface(
        shipped_paths: dict[str, JointPathResult]) -> None:
    path = shipped_paths["tau6"].path
    assert path.dof == 7
    np.testing.assert_array_equal(path.path_interval, [0.0, 1.0])
    assert path(0.5).shape == (7,) and path(np.array([0.1, 0.2]), 2).shape == (2, 7)
    s_k, q_k = path.waypoints
    np.testing.assert_allclose(path(s_k), q_k, atol=1e-14)
    # derivatives against central differences (h = 1e-6: error O(h^2 q''') < 1e-6)
    s = np.linspace(0.05, 0.95, 37)
    h = 1e-6
    np.testing.assert_allclose(path.evald(s), (path(s + h) - path(s - h)) / (2 * h), atol=1e-5)
    np.testing.assert_allclose(path.evaldd(s), (path(s + h, 1) - path(s - h, 1)) / (2 * h),
                               atol=1e-3)
    # C2: the second derivative is continuous across the interior knots (it changes by
    # O(eps q''') over +-eps)
    eps = 1e-9
    inner = s_k[1:-1]
    np.testing.assert_allclose(path(inner - eps, 2), path(inner + eps, 2), atol=1e-4)
    with pytest.raises(ValidationError, match="order = 4"):
        path(0.5, 4)
    with pytest.raises(ValidationError, match=r"s must lie in \[0, 1\]"):
        path(-0.1)


def test_joint_path_validation() -> None:
    with pytest.raises(ValidationError, match="knots must run from 0 to 1"):
        JointPath([0.0, 0.5], np.zeros((2, 7)))
    with pytest.raises(ValidationError, match=r"knots must be strictly increasing: s\[2\]"):
        JointPath([0.0, 0.5, 0.5, 1.0], np.zeros((4, 7)))
    with pytest.raises(ShapeError, match=r"q has shape \(3, 7\), expected \(2, N\)"):
        JointPath([0.0, 1.0], np.zeros((3, 7)))
    with pytest.raises(ValidationError, match="exactly when it succeeded"):
        JointPathResult(PathStatus.SUCCESS, "no path", None, 1.0)


def test_unreachable_tasks_are_typed_results(robot: Robot) -> None:
    level = [180, 0, 180]
    far_start = TransportTask.from_dict({"name": "far", "waypoints": [
        {"position_m": [1.4, 0.0, 0.25], "rpy_deg": level},
        {"position_m": [0.6, 0.0, 0.25], "rpy_deg": level}]})
    res = joint_path(robot, far_start)
    assert res.status is PathStatus.IK_FAILED and not res.success and res.path is None
    assert res.s_reached == 0.0
    assert "start pose unreachable" in res.reason
    far_goal = TransportTask.from_dict({"name": "far_goal", "waypoints": [
        {"position_m": [0.6, 0.0, 0.25], "rpy_deg": level},
        {"position_m": [1.4, 0.0, 0.25], "rpy_deg": level}]})
    res = joint_path(robot, far_goal)
    assert res.status is PathStatus.IK_FAILED
    # Ground truth from the iiwa 7 geometry: shoulder at z = 0.34 m, upper arm and forearm
    # 0.4 m each, wrist centre 0.126 + 0.1 m above the TCP of a level tool, so at z = 0.476
    # m. The arm is stretched when the wrist is 0.8 m from the shoulder:
    # x = sqrt(0.8^2 - 0.136^2) = 0.788 m, i.e. s = (0.788 - 0.6) / 0.8 = 0.235.
    x_max = math.sqrt(0.8**2 - (0.25 + 0.226 - 0.34) ** 2)
    assert res.s_reached == pytest.approx((x_max - 0.6) / 0.8, abs=0.01)
    assert "IK failed at s = " in res.reason


def test_joint_jump_is_reported(robot: Robot) -> None:
    res = joint_path(robot, "tau2", max_joint_step_deg=0.01, max_subdivisions=0)
    assert res.status is PathStatus.JOINT_JUMP and res.path is None
    assert "jumps by" in res.reason and "max_joint_step_deg = 0.01 deg" in res.reason


def test_joint_path_settings_are_validated(robot: Robot) -> None:
    with pytest.raises(ValidationError, match="max_step_m = 0 m must be > 0 m"):
        joint_path(robot, "tau1", max_step_m=0)
    with pytest.raises(ValidationError, match="min_intervals = 0 must be an integer >= 1"):
        joint_path(robot, "tau1", min_intervals=0)
    with pytest.raises(ValidationError, match="neither a shipped task"):
        joint_path(robot, "no-such-task")
