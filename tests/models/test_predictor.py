"""The FOS predictor chain and its artifact, on models whose behaviour is known."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fosplan.core import PackageSpec
from fosplan.data.recording import PackageObservation
from fosplan.errors import ArtifactError, ValidationError
from fosplan.models import (
    AmplitudeModel,
    FOSModel,
    StaticCurvatureModel,
    edge_tilt,
    package_loads,
)
from fosplan.models.predictor import FOSPredictor, PackageState
from fosplan.planning import min_jerk_move
from fosplan.robot import Robot

ROBOT = Robot()
SPEC = PackageSpec("P8", 1.5, [0.30, 0.25], [0.16, 0.14, 0.05], [0.09, 0.065, 0.09, 0.065])
Q0 = np.deg2rad([0, 30, 0, -90, 0, 60, 0])
KAPPA = 0.6
# rad: the Model 2 used here predicts the envelope A0 + A_SLOPE θ0 (it follows the packing)
A0, A_SLOPE = 0.03, 0.1


@pytest.fixture(scope="module")
def predictor() -> FOSPredictor:
    rng = np.random.default_rng(0)
    static = StaticCurvatureModel().fit(np.zeros(3), np.array([0.1, 0.2, 0.3]),
                                        KAPPA * np.array([0.1, 0.2, 0.3]))
    # Model 2 fitted on an envelope linear in θ0: the constant and θ0 terms survive
    n = 400
    x = np.column_stack([rng.uniform(1, 2, n), rng.uniform(0, 0.3, n), rng.uniform(0.05, 0.1, n)])
    u = rng.normal(size=(n, 95))
    amp = AmplitudeModel(threshold=1e-3, alpha=1e-8, degree=1, fourier_frequencies=0).fit(
        x, u, A0 + A_SLOPE * x[:, 1])
    # Model 3 fitted on FOS = 2 - (L_l / 20 N)^2 (a lateral-load limit), 4 inputs
    z = np.column_stack([rng.uniform(0, 0.5, 300), rng.uniform(0, 0.2, 300),
                         rng.uniform(-20, 20, 300), rng.uniform(5, 25, 300)])
    fos = FOSModel(random_state=0).fit(z, 2 - (z[:, 2] / 20) ** 2)
    return FOSPredictor(static, amp, fos)


def _trajectory():
    return min_jerk_move(Q0, Q0 + np.deg2rad([30, 10, 0, 15, 0, 35, 20]), ROBOT.limits,
                         scale=0.8).resample(0.01)


def test_features_follow_models_one_and_two_and_eq9(predictor: FOSPredictor) -> None:
    traj = _trajectory()
    state = PackageState.from_spec(SPEC, [0.3, 0.1, 0.25, 0.12], mass_kg=1.4)
    tcp = traj.tcp_motion(ROBOT)
    feats, ths = predictor.features(state, traj.t, tcp)
    alpha = edge_tilt(tcp.rotation, SPEC.edge_directions)
    np.testing.assert_allclose(ths, state.theta0 + KAPPA * (alpha - alpha[0]), atol=1e-12)
    np.testing.assert_allclose(feats[..., 1], np.broadcast_to(A0 + A_SLOPE * state.theta0,
                                                              ths.shape), atol=1e-4)  # A(θ0)
    # (1e-4 rad: the sparse fit keeps tiny terms on the 95 random control columns)
    np.testing.assert_allclose(feats[..., 0], ths + feats[..., 1], atol=1e-12)  # θ̂ = θ^s + A
    loads = package_loads(tcp, 1.4, SPEC.edge_directions)
    np.testing.assert_allclose(feats[..., 2], loads.lateral)
    np.testing.assert_allclose(feats[..., 3], np.repeat(loads.axial[:, None], 4, axis=1))


def test_prediction_shape_minimum_and_conservative_mode(predictor: FOSPredictor) -> None:
    traj = _trajectory()
    state = PackageState.from_spec(SPEC, [0.3, 0.1, 0.25, 0.12])
    p = predictor.predict(state, traj)
    assert p.fos.shape == (len(traj), 4)
    i, j = p.argmin
    assert p.fos[i, j] == p.min_fos and p.min_time_s == traj.t[i] and p.min_edge == j + 1
    # the Model 3 used here is FOS = 2 - (L_l / 20 N)^2: its minimum sits at the largest
    # lateral load (GPR error on its training range is well below 0.05)
    lat = np.abs(p.features[..., 2])
    assert lat[i, j] == pytest.approx(lat.max(), rel=0.15)
    assert p.min_fos == pytest.approx(2 - (lat.max() / 20) ** 2, abs=0.05)
    cons = predictor.with_options(conservative_z=1.645).predict(state, traj)
    assert np.all(cons.fos <= cons.mean) and np.isfinite(cons.std).all()
    np.testing.assert_allclose(cons.fos, cons.mean - 1.645 * cons.std)


def test_at_rest_level_package_has_no_lateral_load(predictor: FOSPredictor) -> None:
    state = PackageState.from_spec(SPEC, [0.3, 0.1, 0.25, 0.12])
    pf = predictor.for_planning(state)
    _, rot = ROBOT.tcp_pose(Q0)
    assert abs(rot[2, 2]) > 0.999  # the suction face is horizontal at Q0
    at_rest = pf.at_rest(Q0)
    assert at_rest.shape == (4,)
    # no lateral load: Model 3 (FOS = 2 - (L_l / 20 N)^2) gives 2 on every edge
    assert at_rest == pytest.approx(2.0, abs=0.05)


def test_state_from_observation_needs_a_cloud() -> None:
    with pytest.raises(ValidationError, match="no point cloud"):
        PackageState.from_observation(PackageObservation(SPEC, 1.5))
    st = PackageState.from_observation(PackageObservation(SPEC, 1.5), theta0=np.zeros(4))
    assert st.mass_kg == 1.5


def test_artifact_round_trip_and_tampering(predictor: FOSPredictor, tmp_path: Path) -> None:
    traj = _trajectory()
    state = PackageState.from_spec(SPEC, [0.3, 0.1, 0.25, 0.12])
    predictor.save(tmp_path / "m")
    back = FOSPredictor.load(tmp_path / "m")
    np.testing.assert_array_equal(back.predict(state, traj).fos, predictor.predict(state, traj).fos)
    assert back.threshold == predictor.threshold
    npz = next((tmp_path / "m").glob("*.npz"))
    raw = bytearray(npz.read_bytes())
    raw[len(raw) // 2] ^= 0xFF
    npz.write_bytes(bytes(raw))
    with pytest.raises(ArtifactError):
        FOSPredictor.load(tmp_path / "m")
    with pytest.raises(ArtifactError):
        FOSPredictor.load(tmp_path / "nothing")


def test_static_curvature_is_relative_to_the_pickup_tilt(predictor: FOSPredictor) -> None:
    # Eq. 3 from a start that is already tilted: θ^s = θ^s(0) + κ (α - α(0)), so the
    # first sample keeps the observed θ^s(0) whatever the start orientation
    q0 = Q0 + np.deg2rad([0, 0, 0, 0, 0, 25, 0])
    traj = min_jerk_move(q0, q0 + np.deg2rad([20, 0, 0, 10, 0, -30, 0]), ROBOT.limits,
                         scale=0.8).resample(0.01)
    state = PackageState.from_spec(SPEC, [0.3, 0.1, 0.25, 0.12], mass_kg=1.4)
    tcp = traj.tcp_motion(ROBOT)
    _, ths = predictor.features(state, traj.t, tcp)
    alpha = edge_tilt(tcp.rotation, SPEC.edge_directions)
    assert np.abs(alpha[0]).max() > 0.2   # the start is tilted toward some edge
    np.testing.assert_allclose(ths, state.theta0 + KAPPA * (alpha - alpha[0]), atol=1e-12)
    np.testing.assert_allclose(ths[0], state.theta0, atol=1e-12)
