"""The predictor with the margin model: what it predicts, how it is saved and chosen."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fosplan.core.moves import joint_quintic, quintic_duration
from fosplan.errors import ValidationError
from fosplan.models.margin import MarginModel
from fosplan.models.predictor import FOSPredictor, PackageState, margin_inputs
from fosplan.models.swing_response import swing_overshoot
from fosplan.robot import Robot
from fosplan.testbed import VirtualCell, table_one


@pytest.fixture(scope="module")
def setup():
    robot = Robot()
    shipped = FOSPredictor.default()
    # the shipped Models 1-3 without the shipped margin model
    base = FOSPredictor(shipped.static, shipped.amplitude, shipped.fos,
                        threshold=shipped.threshold)
    cell = VirtualCell(robot)
    q0 = np.deg2rad([0, 30, 0, -90, 0, 60, 0])
    q1 = np.deg2rad([40, 60, 0, -50, 0, 100, 90])
    traj = joint_quintic(q0, q1, quintic_duration(q0, q1, robot.limits))
    states, feats = [], []
    for i, name in enumerate(("P3", "P9", "P12", "P19")):
        obs = cell.pickup(table_one()[name], i).observation
        st = PackageState.from_observation(obs)
        tcp = robot.tcp_motion(traj.q, traj.qd, traj.qdd)
        f, _ = base.features(st, traj.t, tcp)
        feats.append(margin_inputs(f, st.theta0, swing_overshoot(traj.t, tcp,
                                                                 st.edge_directions)))
        states.append(st)
    # a margin model fitted to made-up intervals (the mechanics, not the physics)
    rng = np.random.default_rng(0)
    x = [feats[i % 4] * rng.uniform(0.8, 1.2) for i in range(12)]
    m = np.array([states[i % 4].mass_kg for i in range(12)])
    lo = rng.uniform(0.0, 0.4, 12)
    model = MarginModel(anneal=0, max_iter=100).fit(x, m, lo, lo + 0.05)
    return robot, base, traj, states, feats, model


def test_margin_mode_predicts_the_offset_corrected_margin_model(setup) -> None:
    _, base, traj, states, feats, model = setup
    with pytest.raises(ValidationError, match="no margin model"):
        base.with_options(fos_model="margin")
    pred = base.with_options()
    pred.margin, pred.margin_offset = model, 0.2
    view = pred.with_options(fos_model="margin")
    assert view.fos_model == "margin" and view.active_threshold == 1.0
    assert pred.active_threshold == base.threshold          # the paper's stays as it was
    for st, x in zip(states, feats, strict=True):
        got = view.predict(st, traj).fos
        want = model.predict(x, st.mass_kg) * math.exp(-0.2)
        np.testing.assert_allclose(got, want, rtol=1e-12)
    # --threshold sets the deciding model's threshold only
    v2 = view.with_options(threshold=1.06)
    assert v2.margin_threshold == 1.06 and v2.threshold == base.threshold
    assert view.for_planning(states[0]).threshold == 1.0


def test_margin_mode_round_trips_through_the_artifact(setup, tmp_path) -> None:
    _, base, traj, states, _, model = setup
    pred = base.with_options()
    pred.margin, pred.margin_offset = model, 0.35
    view = pred.with_options(fos_model="margin", threshold=1.02)
    view.save(tmp_path / "m")
    back = FOSPredictor.load(tmp_path / "m")
    assert back.fos_model == "margin" and back.margin_offset == 0.35
    assert back.active_threshold == 1.02
    np.testing.assert_array_equal(back.predict(states[1], traj).fos,
                                  view.predict(states[1], traj).fos)
    # the paper's Model 3 is still there, and chosen per call
    np.testing.assert_array_equal(back.with_options(fos_model="paper").predict(
        states[1], traj).fos, base.predict(states[1], traj).fos)


def test_bad_options_are_refused(setup) -> None:
    _, base, _, _, _, model = setup
    with pytest.raises(ValidationError, match="valid: paper, margin"):
        base.with_options(fos_model="gpr")
    pred = base.with_options()
    pred.margin = model
    with pytest.raises(ValidationError, match="margin_offset"):
        FOSPredictor(base.static, base.amplitude, base.fos, margin=model, margin_offset=-0.1)
