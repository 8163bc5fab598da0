"""POST /v1/plan and /v1/fos against the library called directly with the same inputs."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from fosplan.core import PackageSpec
from fosplan.data.cell_config import read_cell_config
from fosplan.data.recording import PackageObservation
from fosplan.data.ros2 import joint_trajectory_points
from fosplan.models.predictor import FOSPredictor, PackageState
from fosplan.planning import JointPath, joint_path, plan, resolve_task

# The service's JSON carries every float with the shortest repr that reads back bit for
# bit, and it plans with the same functions: the arrays agree to rounding of nothing.
# 1e-12 leaves room only for a different summation order, which would be a bug here.
ATOL = 1e-12


def _direct(doc: dict[str, Any], pts: np.ndarray, path: Any, **kw: Any):
    cfg = read_cell_config(None)
    robot = cfg.build_robot()
    obs = PackageObservation(PackageSpec.from_dict(doc["package"]), doc["mass_estimate_kg"],
                             point_cloud=pts)
    predictor = FOSPredictor.default()
    state = PackageState.from_observation(obs, gripper=cfg.gripper)
    task = joint_path(robot, resolve_task(path)).path if isinstance(path, str) else path
    return plan(robot, task, predictor.for_planning(state), **kw), predictor, state


def _same_trajectory(got: dict[str, Any], traj) -> None:
    for key in ("t", "q", "qd", "qdd", "fos"):
        np.testing.assert_allclose(np.asarray(got[key]), np.asarray(getattr(traj, key)),
                                   rtol=0, atol=ATOL, err_msg=key)


@pytest.mark.parametrize(("package", "path", "refined"), [("p11", "tau1", False),
                                                         ("p15", "tau2", True)])
def test_plan_equals_the_library(client, request, package, path, refined) -> None:
    doc, pts = request.getfixturevalue(package)
    r = client.post("/v1/plan", json={"observation": doc, "path": path})
    assert r.status_code == 200, r.text
    got = r.json()
    want, _, _ = _direct(doc, pts, path)
    assert got["status"] == want.status.value == "ok"
    assert bool(got["refined_with"]) is refined
    assert got["duration_s"] == want.duration_s
    assert got["min_fos"] == want.min_fos
    assert got["reason"] == want.reason
    _same_trajectory(got["trajectory"], want.trajectory)


def test_same_request_same_trajectory(client, p15) -> None:
    body = {"observation": p15[0], "path": "tau4"}
    a, b = (client.post("/v1/plan", json=body).json() for _ in range(2))
    assert a["trajectory"] == b["trajectory"]
    assert a["duration_s"] == b["duration_s"]


def test_ros_output_is_the_joint_trajectory_of_the_plan(client, p11) -> None:
    doc, pts = p11
    r = client.post("/v1/plan", json={"observation": doc, "path": "tau3", "output": "ros"})
    got = r.json()
    assert got["trajectory"] is None
    want, _, _ = _direct(doc, pts, "tau3")
    msg = got["joint_trajectory"]
    assert msg["joint_names"] == [f"iiwa_joint_{i}" for i in range(1, 8)]
    assert msg["points"] == joint_trajectory_points(want.trajectory)


def test_explicit_waypoints_plan_their_spline(client, p11) -> None:
    doc, pts = p11
    paths = client.get("/v1/paths").json()["paths"]
    q0, q1 = np.asarray(paths[0]["start_q"]), np.asarray(paths[0]["goal_q"])
    w = np.vstack([q0, 0.5 * (q0 + q1) + 0.05, q1])
    r = client.post("/v1/plan", json={"observation": doc, "waypoints": w.tolist(),
                                      "strategy": "fast"})
    assert r.status_code == 200, r.text
    steps = np.linalg.norm(np.diff(w, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(steps)]) / steps.sum()
    want, _, _ = _direct(doc, pts, JointPath(s, w, name="waypoints"), strategy="fast")
    assert r.json()["duration_s"] == want.duration_s
    _same_trajectory(r.json()["trajectory"], want.trajectory)


def test_infeasible_is_a_200_with_its_reason(client, p15) -> None:
    r = client.post("/v1/plan", json={"observation": p15[0], "path": "tau5", "threshold": 9.0})
    assert r.status_code == 200
    got = r.json()
    assert got["status"] == "infeasible"
    assert "FOS" in got["reason"] and got["trajectory"] is None and got["duration_s"] is None


def test_fos_equals_the_predictor_on_the_trajectory(client, p15) -> None:
    doc, pts = p15
    want, predictor, state = _direct(doc, pts, "tau6", strategy="fast")
    tr = want.trajectory
    body = {"observation": doc, "trajectory": {"t": tr.t.tolist(), "q": tr.q.tolist(),
                                               "qd": tr.qd.tolist(), "qdd": tr.qdd.tolist()}}
    r = client.post("/v1/fos", json=body)
    assert r.status_code == 200, r.text
    got = r.json()
    expected = predictor.for_planning(state)(tr.t, tr.q, tr.qd, tr.qdd)
    np.testing.assert_allclose(np.asarray(got["fos"]), expected, rtol=0, atol=ATOL)
    assert got["min_fos"] == float(expected.min())
    assert got["safe"] == bool(expected.min() >= got["threshold"])


def test_list_and_encoded_clouds_plan_the_same(client) -> None:
    from tests.service.conftest import observation_doc

    listed, _ = observation_doc("P12", encoded=False)
    encoded, _ = observation_doc("P12", encoded=True)
    a = client.post("/v1/plan", json={"observation": listed, "path": "tau2"}).json()
    b = client.post("/v1/plan", json={"observation": encoded, "path": "tau2"}).json()
    assert a["trajectory"] == b["trajectory"]


def test_paths_and_model(client) -> None:
    paths = client.get("/v1/paths").json()["paths"]
    assert [p["name"] for p in paths] == [f"tau{i}" for i in range(1, 7)]
    assert all(p["duration_s"] > 0 for p in paths)
    m = client.get("/v1/model").json()
    assert len(m["sha256"]) == 64 and m["kind"] == "fos-predictor" and m["source"] == "embedded"
    assert m["threshold"] == FOSPredictor.default().active_threshold
    assert "experiments" in m["report"]


def test_a_package_beyond_the_training_data_is_planned_on_the_lower_bound_and_says_so(
        client, cell_context) -> None:
    from tests.service.conftest import observation_doc

    doc, _ = observation_doc("P15")
    top = cell_context.predictor.amplitude.input_max_[0]     # kg, Model 2's heaviest row
    heavy = doc | {"mass_estimate_kg": float(top) + 0.3}
    paper = {"observation": heavy, "path": "tau1", "fos_model": "paper"}
    got = client.post("/v1/plan", json=paper).json()
    note = "decided on Model 3's lower bound (mean - 1.645 std), not its mean: the mass estimate"
    assert any(w.startswith(note) for w in got["warnings"])
    assert note in got["reason"]
    asked = client.post("/v1/plan", json=paper | {"decision": "lower-bound"}).json()
    # the same plan as the lower bound asked for: the same reason, with the note after it
    assert asked["status"] == got["status"] and asked["duration_s"] == got["duration_s"]
    assert got["reason"].startswith(asked["reason"] + "; " + note)
    assert not any(w.startswith(note) for w in asked["warnings"])
    plain = client.post("/v1/plan", json={"observation": doc, "path": "tau1",
                                          "fos_model": "paper"}).json()
    assert not any(w.startswith(note) for w in plain["warnings"])


def test_a_package_unlike_every_training_package_is_refused_unless_allowed(
        client, cell_context) -> None:
    from tests.service.conftest import observation_doc

    doc, _ = observation_doc("P15")
    top = cell_context.predictor.package_range.content_height_m[1]   # m
    tall = doc | {"package": doc["package"] | {
        "content_m": [*doc["package"]["content_m"][:2], top + 0.3]}}
    got = client.post("/v1/plan", json={"observation": tall, "path": "tau1"}).json()
    assert got["status"] == "infeasible" and got["trajectory"] is None
    assert got["reason"].startswith(f"tau1: refused: the content height {top + 0.3:.4g} m "
                                    f"exceeds the training packages' {top:.4g} m")
    allowed = client.post("/v1/plan", json={"observation": tall, "path": "tau1",
                                            "allow_outside_training": True}).json()
    note = "planned outside the training packages: the content height"
    assert allowed["status"] == "ok" and note in allowed["reason"]
    assert any(w.startswith(note) for w in allowed["warnings"])
    # a FOS profile is still predicted for it, with the warning
    plain = client.post("/v1/plan", json={"observation": doc, "path": "tau1"}).json()
    tr = plain["trajectory"]
    body = {"observation": tall, "trajectory": {k: tr[k] for k in ("t", "q", "qd", "qdd")}}
    fos = client.post("/v1/fos", json=body)
    assert fos.status_code == 200, fos.text
    assert any("outside the training packages: the content height" in w
               for w in fos.json()["warnings"])
    r = client.post("/v1/plan", json={"observation": tall, "path": "tau1",
                                      "allow_outside_training": "perhaps"})
    assert r.status_code == 422
