"""Model 2's inertial feature set, ensemble optimizer and peak envelope, against physics."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation as R

from fosplan.core import TcpMotion
from fosplan.core.constants import GRAVITY_M_S2
from fosplan.errors import ValidationError
from fosplan.models import AmplitudeModel, amplitude_envelope, control_features, package_features
from fosplan.models.amplitude_inputs import (
    INERTIAL_CHANNELS,
    INERTIAL_HISTORY,
    control_feature_names,
    default_history,
    input_names,
)

FS = 240.0


def _tcp(pos, rot, vel, acc=None, w=None, dw=None) -> TcpMotion:
    z = np.zeros_like(pos)
    return TcpMotion(position=pos, rotation=rot, linear_velocity=vel,
                     angular_velocity=z if w is None else w,
                     linear_acceleration=z if acc is None else acc,
                     angular_acceleration=z if dw is None else dw)


def _cols(n: int) -> dict[str, int]:
    return {name: i for i, name in enumerate(control_feature_names(n, "inertial"))}


def test_tilted_tool_at_rest_feels_gravity_in_its_own_frame() -> None:
    """Tool rolled by φ about base x, still: f = R^T (0 - g) = g (0, sin φ, cos φ)."""
    t = np.arange(0, 0.5, 1 / FS)
    phi = np.deg2rad(35.0)
    rot = np.repeat(R.from_euler("x", phi).as_matrix()[None], t.size, axis=0)
    z3 = np.zeros((t.size, 3))
    u = control_features(t, _tcp(z3, rot, z3), n=3, step_s=0.05, features="inertial")
    assert u.shape == (t.size, 3 * len(INERTIAL_CHANNELS))
    c = _cols(3)
    for k in range(3):
        assert u[60, c[f"fx[{k}]"]] == pytest.approx(0.0, abs=1e-12)
        assert u[60, c[f"fy[{k}]"]] == pytest.approx(GRAVITY_M_S2 * np.sin(phi))
        assert u[60, c[f"fz[{k}]"]] == pytest.approx(GRAVITY_M_S2 * np.cos(phi))
        for name in ("a_norm", "w_norm", "dw_norm"):
            assert u[60, c[f"{name}[{k}]"]] == 0.0


def test_spinning_tool_reads_its_rate_and_centripetal_load_in_tool_axes() -> None:
    """Tool on a circle of radius r about base z, facing the centre: constant tool-frame loads."""
    t = np.arange(0, 1.0, 1 / FS)
    r, w = 0.4, 2.0
    ang = w * t
    pos = np.column_stack([r * np.cos(ang), r * np.sin(ang), np.zeros_like(t)])
    vel = np.column_stack([-r * w * np.sin(ang), r * w * np.cos(ang), np.zeros_like(t)])
    acc = -w**2 * pos
    rot = R.from_euler("z", ang[:, None]).as_matrix()
    wv = np.tile([0.0, 0.0, w], (t.size, 1))
    u = control_features(t, _tcp(pos, rot, vel, acc, wv), n=2, step_s=0.05,
                         features="inertial")
    c = _cols(2)
    # tool x points radially outwards: centripetal acceleration -r w^2 along tool x
    np.testing.assert_allclose(u[:, c["fx[0]"]], -r * w**2, atol=1e-9)
    np.testing.assert_allclose(u[:, c["fy[0]"]], 0.0, atol=1e-9)
    np.testing.assert_allclose(u[:, c["fz[0]"]], GRAVITY_M_S2, atol=1e-9)
    np.testing.assert_allclose(u[:, c["a_norm[0]"]], r * w**2, atol=1e-9)
    np.testing.assert_allclose(u[:, c["wz[0]"]], w, atol=1e-12)
    np.testing.assert_allclose(u[:, c["w_norm[1]"]], w, atol=1e-12)
    np.testing.assert_allclose(u[:, c["dw_norm[0]"]], 0.0, atol=1e-12)


def test_history_is_interpolated_and_clamped_at_the_start() -> None:
    t = np.arange(0, 0.5, 1 / FS)
    acc = np.column_stack([2.0 * t, np.zeros_like(t), np.zeros_like(t)])  # ramp, m/s^2
    rot = np.repeat(np.eye(3)[None], t.size, axis=0)
    z3 = np.zeros((t.size, 3))
    n, step = 4, 0.05
    u = control_features(t, _tcp(z3, rot, z3, acc), n=n, step_s=step, features="inertial",
                         gravity=(0.0, 0.0, 0.0))
    c = _cols(n)
    i = 100
    for k in range(n):
        assert u[i, c[f"fx[{k}]"]] == pytest.approx(2.0 * (t[i] - k * step), abs=1e-12)
    # 0.06 s: waypoint 1 at 0.01 s, 2 and 3 clamped to the first sample (0 m/s^2)
    i = round(0.06 * FS)
    assert u[i, c["fx[1]"]] == pytest.approx(2.0 * (t[i] - step), abs=1e-12)
    assert u[i, c["fx[2]"]] == 0.0 and u[i, c["fx[3]"]] == 0.0


def test_feature_sets_name_their_columns_and_histories() -> None:
    assert default_history("paper") == (5, 0.02)
    assert default_history("inertial") == INERTIAL_HISTORY
    n, step = INERTIAL_HISTORY
    assert (n - 1) * step >= 1 / 3.0         # spans a 3 Hz swing period
    assert input_names("u", 24, "inertial")[:2] == ["fx[0]", "fy[0]"]
    assert input_names("u", 38)[0] == "x[0]"
    with pytest.raises(ValidationError, match="features"):
        control_features(np.arange(3.0), _tcp(np.zeros((3, 3)), np.repeat(np.eye(3)[None], 3, 0),
                                              np.zeros((3, 3))), features="pose")
    with pytest.raises(ValidationError, match="features"):
        AmplitudeModel(features="pose").fit(np.ones((10, 3)), np.ones((10, 12)), np.ones(10))


def _inertial_rows(n: int = 1500, seed: int = 0):
    rng = np.random.default_rng(seed)
    x = package_features(rng.uniform(0.3, 1.5, n), rng.uniform(0.0, 0.3, n), 0.1)
    u = rng.normal(size=(n, 24))
    u[:, 3] = np.abs(u[:, 3])                 # a_norm[0] >= 0
    a = 0.02 * u[:, 3] + 0.01 * x[:, 0] * u[:, 7] + rng.normal(0, 1e-3, n)
    return x, u, a


def test_inertial_model_fits_and_round_trips() -> None:
    x, u, a = _inertial_rows()
    model = AmplitudeModel(threshold=2e-3, features="inertial", fourier_frequencies=0,
                           random_state=0).fit(x, u, a)
    assert "a_norm[0]" in model.active_terms_
    assert any("w_norm[0]" in term and "m" in term for term in model.active_terms_)
    params, arrays = model.to_artifact()
    back = AmplitudeModel.from_artifact(json.loads(json.dumps(params)), arrays)
    assert back.features == "inertial"
    np.testing.assert_array_equal(back.predict(x, u), model.predict(x, u))
    # the tensored library's current-waypoint products are the inertial channels
    assert {"a_norm[0]^2", "fx[0] a_norm[0]", "dw_norm[0]^2"} <= set(model.feature_names_)
    assert "a_norm[1]^2" not in model.feature_names_          # no products across waypoints


def test_old_artifacts_without_the_new_parameters_load_as_paper_features() -> None:
    rng = np.random.default_rng(3)
    x = package_features(rng.uniform(0.5, 2, 200), rng.uniform(0, 0.3, 200), 0.09)
    u = rng.normal(size=(200, 19))
    a = 0.03 * u[:, 6] + rng.normal(0, 1e-3, 200)
    model = AmplitudeModel(threshold=0.005).fit(x, u, a)
    params, arrays = model.to_artifact()
    for key in ("features", "optimizer", "n_models", "unbias"):
        params["init"].pop(key)
    back = AmplitudeModel.from_artifact(params, arrays)
    assert back.features == "paper" and back.optimizer == "stlsq"
    np.testing.assert_array_equal(back.predict(x, u), model.predict(x, u))


def test_ensemble_is_seeded_and_leaves_the_global_generator_alone() -> None:
    x, u, a = _inertial_rows(800)
    np.random.seed(123)  # noqa: NPY002
    before = np.random.random()  # noqa: NPY002
    np.random.seed(123)  # noqa: NPY002
    kw = {"threshold": 2e-3, "features": "inertial", "optimizer": "ensemble", "n_models": 5,
          "fourier_frequencies": 0, "random_state": 4}
    m1 = AmplitudeModel(**kw).fit(x, u, a)
    assert np.random.random() == before  # noqa: NPY002
    m2 = AmplitudeModel(**kw).fit(x, u, a)
    np.testing.assert_array_equal(m1.coef_, m2.coef_)
    # the median of bagged fits keeps the true terms
    assert "a_norm[0]" in m1.active_terms_
    with pytest.raises(ValidationError, match="optimizer"):
        AmplitudeModel(optimizer="sr4").fit(x, u, a)
    with pytest.raises(ValidationError, match="n_models"):
        AmplitudeModel(optimizer="ensemble", n_models=1).fit(x, u, a)


def test_unbias_false_keeps_the_ridge_shrinkage() -> None:
    x, u, a = _inertial_rows(400)
    kw = {"threshold": 1e-4, "features": "inertial", "fourier_frequencies": 0, "alpha": 1.0}
    shrunk = AmplitudeModel(unbias=False, **kw).fit(x, u, a)
    free = AmplitudeModel(unbias=True, **kw).fit(x, u, a)
    assert np.linalg.norm(shrunk.coef_) < np.linalg.norm(free.coef_)
    with pytest.raises(ValidationError, match="unbias"):
        AmplitudeModel(unbias="no").fit(x, u, a)


def test_peak_envelope_follows_a_decaying_swing() -> None:
    t = np.arange(0, 5, 1 / FS)
    amp = 0.05 * np.exp(-t / 1.5)
    theta = 0.2 + amp * np.sin(2 * np.pi * 3.0 * t + 0.4)
    env = amplitude_envelope(theta, 0.2, method="peaks")
    mid = (t > 0.5) & (t < 4.5)
    # between two maxima 1/6 s apart the straight line sits below the exponential by
    # at most A (1 - exp(-1/12 / 1.5)) ≈ 5 %, and the offset removal shifts it slightly
    np.testing.assert_allclose(env[mid], amp[mid], rtol=0.08, atol=1e-3)
    with pytest.raises(ValidationError, match="method"):
        amplitude_envelope(theta, 0.2, method="spline")


def test_peak_envelope_of_noise_rides_above_the_hilbert_envelope() -> None:
    """Broadband noise raises the maxima more than the analytic-signal magnitude."""
    rng = np.random.default_rng(0)
    t = np.arange(0, 6, 1 / FS)
    theta = 0.02 * np.sin(2 * np.pi * 3.0 * t) + rng.normal(0, 0.01, t.size)
    hil = amplitude_envelope(theta, 0.0)
    pk = amplitude_envelope(theta, 0.0, method="peaks")
    ok = np.isfinite(hil) & np.isfinite(pk)
    assert np.mean(pk[ok]) > np.mean(hil[ok])


def test_threshold_by_group_k_fold_rejects_the_empty_model() -> None:
    x, u, a = _inertial_rows(1200)
    groups = np.repeat(np.arange(6), 200)
    grid = (1e-3, 2e-3, 0.5)          # 0.5 rad removes every term: the folds must reject it
    model = AmplitudeModel(threshold=None, thresholds=grid, cv=3, features="inertial",
                           fourier_frequencies=0, random_state=0).fit(x, u, a, groups=groups)
    assert model.threshold_ < 0.5 and model.active_terms_
    assert set(model.validation_mse_) == set(grid)
    assert model.validation_mse_[0.5] > 10 * model.validation_mse_[model.threshold_]
    again = AmplitudeModel(threshold=None, thresholds=grid, cv=3, features="inertial",
                           fourier_frequencies=0, random_state=0).fit(x, u, a, groups=groups)
    np.testing.assert_array_equal(model.coef_, again.coef_)
    with pytest.raises(ValidationError, match="cv"):
        AmplitudeModel(threshold=None, cv=1).fit(x, u, a, groups=groups)


def test_penalty_chosen_with_the_threshold_on_the_folds() -> None:
    x, u, a = _inertial_rows(1200)
    groups = np.repeat(np.arange(6), 200)
    kw = {"threshold": None, "thresholds": (1e-3, 2e-3), "cv": 3, "features": "inertial",
          "fourier_frequencies": 0, "random_state": 0}
    # the signal is exact up to 1e-3 rad of noise: a penalty of 100 per row shrinks it
    # away, so the folds must choose the weak one
    model = AmplitudeModel(alphas=(1e-6, 100.0), **kw).fit(x, u, a, groups=groups)
    assert model.alpha_ == 1e-6
    params, arrays = model.to_artifact()
    back = AmplitudeModel.from_artifact(json.loads(json.dumps(params)), arrays)
    assert back.alpha_ == 1e-6 and back.alphas == [1e-6, 100.0]
    fixed = AmplitudeModel(threshold=2e-3, alpha=0.3, alphas=(1.0,), features="inertial",
                           fourier_frequencies=0).fit(x, u, a)
    assert fixed.alpha_ == 0.3                   # a fixed λ keeps the fixed penalty
    with pytest.raises(ValidationError, match="alphas"):
        AmplitudeModel(alphas=()).fit(x, u, a)
