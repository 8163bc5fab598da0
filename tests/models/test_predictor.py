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
from fosplan.models.fos import LOWER_BOUND_Z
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
    state = PackageState.from_spec(SPEC, [0.28, 0.1, 0.25, 0.12])  # θ0 inside Model 2's data
    pf = predictor.for_planning(state)
    assert pf.predictor is predictor                                # the GPR mean decides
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


def test_beyond_training_names_every_package_input_above_its_training_maximum(
        predictor: FOSPredictor) -> None:
    top = predictor.amplitude.input_max_[:3]      # m, θ0, l of Model 2's training rows
    low = predictor.amplitude.input_min_[:3]
    inside = PackageState.from_spec(SPEC, [0.1, 0.05, 0.2, 0.12], mass_kg=1.4)
    assert predictor.beyond_training(inside) == ()
    heavy = PackageState.from_spec(SPEC, [0.1, 0.05, 0.2, 0.12], mass_kg=top[0] + 0.1)
    assert predictor.beyond_training(heavy) == (
        f"the mass estimate {top[0] + 0.1:.4g} kg exceeds the training data's "
        f"{top[0]:.4g} kg",)
    loose = PackageState.from_spec(SPEC, [0.1, 0.05, top[1] + 0.05, 0.12], mass_kg=1.4)
    (text,) = predictor.beyond_training(loose)
    assert text.startswith("the initial curvature θ^s(0) of edge 3 ") and "rad" in text
    long_spec = PackageSpec("long", 1.5, [0.40, 0.25], [0.16, 0.14, 0.05],
                            [top[2] + 0.02, 0.065, 0.09, 0.065])
    both = PackageState.from_spec(long_spec, [0.1, 0.05, top[1] + 0.05, 0.12],
                                  mass_kg=top[0] + 0.1)
    texts = predictor.beyond_training(both)
    assert len(texts) == 3 and "edge distance l of edge 1" in texts[2] and " m " in texts[2]
    # below the training range a package is lighter, tighter or shorter: not flagged
    light = PackageState.from_spec(SPEC, [low[1] - 0.05, 0.05, 0.2, 0.12],
                                   mass_kg=low[0] - 0.2)
    assert predictor.beyond_training(light) == ()


def test_the_paper_mean_decides_on_the_lower_bound_beyond_the_training_range(
        predictor: FOSPredictor) -> None:
    traj = _trajectory()
    heavy = PackageState.from_spec(SPEC, [0.1, 0.05, 0.2, 0.12],
                                   mass_kg=predictor.amplitude.input_max_[0] + 0.1)
    assert predictor.fos_model == "paper" and predictor.conservative_z is None
    pf = predictor.for_planning(heavy)
    assert pf.predictor.conservative_z == LOWER_BOUND_Z
    assert pf.threshold == predictor.threshold          # the same threshold
    assert pf.note.startswith(f"decided on Model 3's lower bound (mean - {LOWER_BOUND_Z:g} "
                              "std), not its mean: the mass estimate ")
    got = pf(traj.t, traj.q, traj.qd, traj.qdd)
    p = predictor.predict(heavy, traj, return_std=True)
    np.testing.assert_allclose(got, p.mean - LOWER_BOUND_Z * p.std, rtol=0, atol=1e-12)
    assert np.all(got < p.mean)
    # inside the range, and with the lower bound asked for, the predictor is used as is
    inside = PackageState.from_spec(SPEC, [0.1, 0.05, 0.2, 0.12], mass_kg=1.4)
    plain = predictor.for_planning(inside)
    assert plain.predictor is predictor and plain.note == ""
    asked = predictor.with_options(conservative_z=1.0)
    assert asked.for_planning(heavy).predictor is asked and asked.for_planning(heavy).note == ""


def test_the_margin_model_is_not_switched_beyond_the_training_range() -> None:
    default = FOSPredictor.default()
    margin = default.with_options(fos_model="margin")
    heavy = PackageState.from_spec(SPEC, [0.1, 0.05, 0.2, 0.12],
                                   mass_kg=default.amplitude.input_max_[0] + 0.3)
    assert margin.beyond_training(heavy)
    assert margin.for_planning(heavy).predictor is margin
    assert margin.for_planning(heavy).note == ""
    assert default.with_options(fos_model="paper").for_planning(heavy).note != ""


def test_the_embedded_model_carries_its_training_packages_range() -> None:
    # make default-model trains on the training campaign, Table I's P1-P10
    from fosplan.models.package_range import PackageRange
    from fosplan.testbed import table_one

    expected = PackageRange.from_specs(table_one()[f"P{k}"] for k in range(1, 11))
    assert FOSPredictor.default().package_range == expected


def test_a_package_outside_the_training_packages_is_refused_unless_allowed(
        tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    from fosplan.models.package_range import PackageRange

    default = FOSPredictor.default()
    top = default.package_range.content_height_m[1]
    tall_spec = PackageSpec("tall", 1.5, [0.30, 0.25], [0.16, 0.14, top + 0.2],
                            [0.09, 0.09, 0.09, 0.09])
    tall = PackageState.from_spec(tall_spec, [0.1, 0.05, 0.2, 0.12])
    assert tall.content_height_m == pytest.approx(top + 0.2)
    for model in ("margin", "paper"):
        view = default.with_options(fos_model=model)
        bound = view.for_planning(tall)
        assert bound.refusal.startswith(f"refused: the content height {top + 0.2:.4g} m "
                                        f"exceeds the training packages' {top:.4g} m by "
                                        "more than 5 mm")
        assert "--allow-outside-training" in bound.refusal
        allowed = view.with_options(allow_outside_training=True).for_planning(tall)
        assert allowed.refusal == ""
        assert allowed.note.startswith("planned outside the training packages: the content "
                                       "height ")
        # the prediction itself is the model's, refused or not
        traj = _trajectory()
        np.testing.assert_array_equal(allowed(traj.t, traj.q, traj.qd, traj.qdd),
                                      bound(traj.t, traj.q, traj.qd, traj.qdd))
    inside = PackageState.from_spec(SPEC, [0.1, 0.05, 0.2, 0.12], mass_kg=1.4)
    assert default.for_planning(inside).refusal == ""
    # the range is saved with the model; an artifact without one checks nothing
    default.save(tmp_path / "m")
    assert FOSPredictor.load(tmp_path / "m").package_range == default.package_range
    bare = default.with_options()
    bare.package_range = None
    bare.save(tmp_path / "bare")
    caplog.clear()
    with caplog.at_level("WARNING", logger="fosplan.models.predictor"):
        loaded = FOSPredictor.load(tmp_path / "bare")
    assert loaded.package_range is None and loaded.for_planning(tall).refusal == ""
    assert any("carries no range of its training packages" in r.getMessage()
               for r in caplog.records)
    caplog.clear()
    with caplog.at_level("WARNING", logger="fosplan.models.predictor"):
        FOSPredictor.load(tmp_path / "m")
    assert not any("carries no range" in r.getMessage() for r in caplog.records)
    assert isinstance(default.package_range, PackageRange)
