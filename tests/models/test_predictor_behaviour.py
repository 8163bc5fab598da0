"""How the predictor responds to the package and the motion: the directions physics fixes.

* A Model 2 whose envelope depends on θ0 (fitted to A = A0 + c θ0): the predictor's
  amplitude input follows every edge's θ0, so θ0 reaches Model 2 at prediction time.
* The shipped predictor (the margin model decides): on every shipped path, along the
  time-optimal trajectory and held still at poses along the path, its minimum FOS
  falls as the packing loosens (θ0 up), and more mass never raises it; nor does a
  faster uniform scaling on any path. A longer overhang should not raise it either: it
  does, slightly, through Model 2 (pinned as a strict xfail).
* The paper's Model 3 sees θ0 too (its FOS changes with it).
"""

from __future__ import annotations

import numpy as np
import pytest

from fosplan.models import AmplitudeModel, FOSModel, StaticCurvatureModel
from fosplan.models.predictor import FOSPredictor, PackageState
from fosplan.planning import joint_path, list_tasks, rest_fos, time_optimal, uniform
from fosplan.robot import Robot
from fosplan.testbed import VirtualCell, table_one

ROBOT = Robot()
# Tolerance of "never raises": round-off of the chain, FOS.
EPS = 1e-9


@pytest.fixture(scope="module")
def predictor() -> FOSPredictor:
    return FOSPredictor.default()


@pytest.fixture(scope="module")
def state() -> PackageState:
    pick = VirtualCell().pickup(table_one()["P15"], np.random.default_rng(2))
    return PackageState.from_observation(pick.observation)


@pytest.fixture(scope="module")
def motions() -> dict:
    out = {}
    for task in list_tasks():
        path = joint_path(ROBOT, task).path
        fast = time_optimal(path, ROBOT.limits).trajectory
        half = uniform(path, ROBOT.limits, 0.5).trajectory
        poses = path(np.linspace(0.0, 1.0, 15), 0)
        out[task] = (fast, half, poses)
    return out


def _with(state: PackageState, **kw) -> PackageState:
    return PackageState(kw.get("theta0", state.theta0), kw.get("mass_kg", state.mass_kg),
                        kw.get("edge_distances_m", state.edge_distances_m),
                        state.edge_directions, state.name)


def _min_along(predictor: FOSPredictor, state: PackageState, traj) -> float:
    return float(predictor.predict(state, traj).min_fos)


def _min_at_rest(predictor: FOSPredictor, state: PackageState, poses: np.ndarray) -> float:
    return float(rest_fos(predictor.for_planning(state), poses, poses[0], batch=True).min())


def test_model_two_receives_the_packing(state: PackageState) -> None:
    rng = np.random.default_rng(0)
    static = StaticCurvatureModel().fit(np.zeros(3), np.array([0.1, 0.2, 0.3]),
                                        0.6 * np.array([0.1, 0.2, 0.3]))
    n = 600
    x = np.column_stack([rng.uniform(1, 2, n), rng.uniform(0, 0.5, n), rng.uniform(0.05, 0.1, n)])
    u = rng.normal(size=(n, 95))
    a0, c = 0.02, 0.2
    amp = AmplitudeModel(threshold=1e-3, alpha=1e-8, degree=1, fourier_frequencies=0).fit(
        x, u, a0 + c * x[:, 1])
    z = np.column_stack([rng.uniform(0, 0.8, 300), rng.uniform(0, 0.2, 300),
                         rng.uniform(-20, 20, 300), rng.uniform(5, 25, 300)])
    fos = FOSModel(random_state=0).fit(z, 2 - z[:, 0])
    pred = FOSPredictor(static, amp, fos)
    traj = time_optimal(joint_path(ROBOT, "tau3").path, ROBOT.limits).trajectory
    theta0 = np.array([0.05, 0.15, 0.3, 0.45])
    st = _with(state, theta0=theta0, mass_kg=1.5)
    feats, _ = pred.features(st, traj.t, traj.tcp_motion(ROBOT))
    # the amplitude input of every edge and sample is A0 + c θ0 of that edge
    np.testing.assert_allclose(feats[..., 1], np.broadcast_to(a0 + c * theta0, (len(traj), 4)),
                               atol=2e-3)


def test_the_shipped_model_falls_as_the_packing_loosens(predictor: FOSPredictor,
                                                        state: PackageState,
                                                        motions: dict) -> None:
    for task, (fast, _, poses) in motions.items():
        along, rest = [], []
        for d in (0.0, 0.05, 0.10):
            st = _with(state, theta0=state.theta0 + d)
            along.append(_min_along(predictor, st, fast))
            rest.append(_min_at_rest(predictor, st, poses))
        assert np.all(np.diff(along) < 0), f"{task}: along the trajectory {along}"
        assert np.all(np.diff(rest) < 0), f"{task}: at rest {rest}"


@pytest.mark.parametrize("change", [
    "mass",
    pytest.param("overhang", marks=pytest.mark.xfail(
        strict=True, reason="known defect: Model 2 (SINDy) predicts a smaller envelope for "
        "a longer overhang, so the margin model's FOS rises by 3.6e-4 on tau1 when every "
        "overhang grows by 20 %")),
])
def test_more_mass_or_overhang_never_raises_the_fos(predictor: FOSPredictor,
                                                    state: PackageState, motions: dict,
                                                    change: str) -> None:
    for task, (fast, _, poses) in motions.items():
        along, rest = [], []
        for f in (1.0, 1.2, 1.5):
            st = (_with(state, mass_kg=state.mass_kg * f) if change == "mass"
                  else _with(state, edge_distances_m=state.edge_distances_m * f))
            along.append(_min_along(predictor, st, fast))
            rest.append(_min_at_rest(predictor, st, poses))
        assert np.all(np.diff(along) <= EPS), f"{task}: {change} along {along}"
        assert np.all(np.diff(rest) <= EPS), f"{task}: {change} at rest {rest}"


def test_more_speed_never_raises_the_fos(predictor: FOSPredictor, state: PackageState,
                                         motions: dict) -> None:
    for task, (fast, half, _) in motions.items():
        assert _min_along(predictor, state, fast) <= _min_along(predictor, state, half) + EPS, \
            task


def test_the_paper_model_sees_the_packing(predictor: FOSPredictor, state: PackageState,
                                          motions: dict) -> None:
    paper = predictor.with_options(fos_model="paper")
    fast, _, poses = motions["tau3"]
    loose = _with(state, theta0=state.theta0 + 0.1)
    assert abs(_min_along(paper, loose, fast) - _min_along(paper, state, fast)) > 1e-3
    assert abs(_min_at_rest(paper, loose, poses) - _min_at_rest(paper, state, poses)) > 1e-3
