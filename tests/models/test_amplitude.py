"""Model 2: envelope, Eq. 4 features and the sparse amplitude regression (Eq. 5-6)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy import signal
from scipy.spatial.transform import Rotation as R

from fosplan.core import TcpMotion
from fosplan.errors import NotFittedError, ShapeError, ValidationError
from fosplan.models import (
    AmplitudeModel,
    amplitude_envelope,
    control_feature_names,
    control_features,
    package_features,
)

FS = 240.0


def _decaying(t: np.ndarray, a0: float = 0.05, tau: float = 1.5, f: float = 3.0,
              phase: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    amp = a0 * np.exp(-t / tau)
    return amp, amp * np.sin(2 * np.pi * f * t + phase)


def test_envelope_of_decaying_sinusoid_on_offset() -> None:
    t = np.arange(0, 4, 1 / FS)
    amp, osc = _decaying(t)
    # θ^s = 0.15 rad but the signal sits on 0.20 rad: the residual mean is removed too.
    env = amplitude_envelope(0.20 + osc, 0.15)
    mid = (t > 0.5) & (t < 3.5)
    # Hilbert envelope of a decaying 3 Hz sine (τ f = 4.5): the ripple from the
    # non-zero mean of the decaying signal and the reflected ends stays below 5 % of A0
    # 0.5 s away from the ends (measured: 3.4 %).
    np.testing.assert_allclose(env[mid], amp[mid], atol=0.05 * 0.05)
    # first / last discard_s = 0.1 s (24 samples) marked NaN, the rest finite
    assert np.isnan(env[:24]).all() and np.isnan(env[-24:]).all()
    assert np.isfinite(env[24:-24]).all()


def test_envelope_without_offset_removal_would_fail() -> None:
    # guard that the test above can fail: a constant offset of 0.05 rad left in
    t = np.arange(0, 4, 1 / FS)
    amp, osc = _decaying(t)
    env = np.abs(signal.hilbert(0.05 + osc))
    mid = (t > 0.5) & (t < 3.5)
    assert np.max(np.abs(env[mid] - amp[mid])) > 0.05 * 0.05


def test_envelope_gaps_and_columns() -> None:
    t = np.arange(0, 3, 1 / FS)
    amp, osc = _decaying(t, tau=5.0)
    th = np.column_stack([osc, 2 * osc, osc, osc])
    th[200:205, 0] = np.nan       # 5-sample occlusion: interpolated
    th[300:400, 2] = np.nan       # 0.42 s gap: two spans
    th[500:, 3] = np.nan          # drop at sample 500: NaN afterwards
    env = amplitude_envelope(th, np.zeros(4))
    assert env.shape == th.shape
    assert np.isfinite(env[30:-30, 0]).all()
    np.testing.assert_allclose(env[100:600, 1], 2 * amp[100:600], rtol=0.05)
    assert np.isnan(env[300 - 24:400 + 24, 2]).all()
    assert np.isfinite(env[100:300 - 24, 2]).all() and np.isfinite(env[424:600, 2]).all()
    assert np.isnan(env[500 - 24:, 3]).all()
    one = amplitude_envelope(th[:, 1], 0.0)
    np.testing.assert_allclose(one, env[:, 1])


def test_envelope_bad_input() -> None:
    with pytest.raises(ShapeError, match="theta_static"):
        amplitude_envelope(np.zeros((10, 4)), np.zeros(3))
    with pytest.raises(ValidationError, match="pad_s"):
        amplitude_envelope(np.zeros(10), 0.0, pad_s=-1)


def _tcp(pos: np.ndarray, rot: np.ndarray, vel: np.ndarray) -> TcpMotion:
    z = np.zeros_like(pos)
    return TcpMotion(position=pos, rotation=rot, linear_velocity=vel, angular_velocity=z,
                     linear_acceleration=z, angular_acceleration=z)


def test_control_features_constant_velocity_along_x() -> None:
    t = np.arange(0, 0.2, 1 / FS)
    v = 0.5
    pos = np.column_stack([v * t, np.zeros_like(t), np.full_like(t, 0.3)])
    rot = np.repeat(np.eye(3)[None], t.size, axis=0)
    u = control_features(t, _tcp(pos, rot, np.tile([v, 0, 0], (t.size, 1))), n=5, step_s=0.02)
    assert u.shape == (t.size, 95)
    names = control_feature_names(5)
    col = {n: i for i, n in enumerate(names)}
    i = 40  # t = 1/6 s: all five waypoints inside the data
    for k in range(5):
        # 0.02 s = 4.8 samples: linear interpolation in time gives x exactly on a line
        assert u[i, col[f"x[{k}]"]] == pytest.approx(v * (t[i] - 0.02 * k), abs=1e-12)
        assert u[i, col[f"dx[{k}]"]] == pytest.approx(v)
        assert u[i, col[f"gap[{k}]"]] == pytest.approx(0.02)
        assert u[i, col[f"z[{k}]"]] == pytest.approx(0.3)
    # sample 6 (t = 0.025 s): waypoint 1 at 0.005 s, waypoint 2 at -0.015 s -> t0
    i = 6
    assert u[i, col["x[1]"]] == pytest.approx(v * 0.005)
    assert u[i, col["gap[1]"]] == pytest.approx(0.005)
    for k in (2, 3, 4):
        assert u[i, col[f"x[{k}]"]] == pytest.approx(0.0)
        assert u[i, col[f"gap[{k}]"]] == 0.0
    # first sample: every waypoint is the starting condition
    np.testing.assert_allclose(u[0].reshape(5, 19), np.tile(u[0, :19], (5, 1)))


def test_control_features_pure_rotation_unwrapped() -> None:
    t = np.arange(0, 1, 1 / FS)
    w = 4.0  # rad/s about world z: γ passes ±π at t ≈ 0.785 s and must be unwrapped
    rot = R.from_euler("z", (w * t)[:, None]).as_matrix()
    z3 = np.zeros((t.size, 3))
    u = control_features(t, _tcp(z3, rot, z3), n=2, step_s=0.02)
    col = {n: i for i, n in enumerate(control_feature_names(2))}
    np.testing.assert_allclose(u[:, col["gamma[0]"]], w * t, atol=1e-9)
    np.testing.assert_allclose(u[10:, col["gamma[1]"]], w * (t[10:] - 0.02), atol=1e-9)
    np.testing.assert_allclose(u[:, col["dgamma[0]"]], w, atol=1e-6)
    np.testing.assert_allclose(u[:, col["ddgamma[0]"]], 0, atol=1e-3)
    np.testing.assert_allclose(u[:, col["alpha[0]"]], 0, atol=1e-12)


def test_package_features() -> None:
    x = package_features(0.8, [0.1, 0.2, 0.3, 0.4], [0.05, 0.06, 0.05, 0.06])
    np.testing.assert_allclose(x, [[0.8, 0.1, 0.05], [0.8, 0.2, 0.06],
                                   [0.8, 0.3, 0.05], [0.8, 0.4, 0.06]])
    with pytest.raises(ValidationError, match="mass_kg"):
        package_features(-1.0, [0.1], [0.05])


def _known_system(n: int = 3000, seed: int = 0):
    rng = np.random.default_rng(seed)
    x = rng.uniform(0.2, 2.0, size=(n, 1))          # mass, kg
    u = rng.uniform(-1.5, 1.5, size=(n, 2))
    a = 0.3 * x[:, 0] + 0.5 * np.sin(u[:, 0]) + 0.2 * x[:, 0] * u[:, 1]
    return x, u, a + rng.normal(0, 0.005, size=n), rng


# The two libraries name the product term x0·u1 in their own order.
@pytest.mark.parametrize(("library", "product"), [("eq5", "x0 u1"), ("tensored", "u1 x0")])
def test_model_recovers_known_terms(library: str, product: str) -> None:
    x, u, a, _ = _known_system()
    # No ridge penalty: the default (for the nearly collinear waypoint columns of
    # Eq. 4) would share each true term with its near-collinear twin (x0 and sin x0
    # correlate at 0.98 on [0.2, 2]) and keep both above the threshold.
    model = AmplitudeModel(threshold=0.02, alpha=1e-8, library=library,
                           random_state=0).fit(x, u, a)
    assert sorted(model.active_terms_) == sorted(["x0", "sin(1 u0)", product])
    coef = dict(zip(model.get_feature_names(), model.coef_, strict=True))
    # noise 0.005 rad on 3000 rows: standard errors ~1e-4, 3 % is generous
    assert coef["x0"] == pytest.approx(0.3, rel=0.03)
    assert coef["sin(1 u0)"] == pytest.approx(0.5, rel=0.03)
    assert coef[product] == pytest.approx(0.2, rel=0.03)
    xt, ut, at, _ = _known_system(500, seed=1)
    assert model.score(xt, ut, at) < 0.01
    # predict evaluates only the active terms; it must equal the full library's Θ Ξ
    z = np.hstack([xt, ut])
    np.testing.assert_allclose(model.predict(xt, ut), model._theta(z) @ model.coef_,
                               rtol=1e-12, atol=1e-12)


# The grid's largest λ (0.5 rad) removes every term on purpose: the validation must
# reject it.
def test_model_threshold_by_validation_and_subsampling() -> None:
    x, u, a, _ = _known_system()
    a[:50] = np.nan  # envelope ends: dropped
    model = AmplitudeModel(threshold=None, thresholds=(1e-5, 0.05, 0.5), max_samples=2000,
                           library="eq5", alpha=1e-8, random_state=0).fit(
        x, u, a, groups=np.arange(a.size) // 100)
    assert model.n_samples_ == 2000
    assert model.threshold_ == 0.05   # 1e-5 keeps noise terms, 0.5 kills true ones
    assert set(model.validation_mse_) == {1e-5, 0.05, 0.5}
    # x0, sin(x0) and x0^2 are nearly collinear for x0 in [0.2, 2] kg, so a subsample
    # may split the x0 term among them; the u terms are identified exactly.
    assert {"sin(1 u0)", "x0 u1"} <= set(model.active_terms_)
    xt, ut, at, _ = _known_system(500, seed=1)
    assert model.score(xt, ut, at) < 0.01


def test_model_errors() -> None:
    x, u, a, _ = _known_system(200)
    model = AmplitudeModel(threshold=0.02)
    with pytest.raises(NotFittedError, match="fit"):
        model.predict(x, u)
    model.fit(x, u, a)
    with pytest.raises(ShapeError, match=r"U has shape \(200, 3\), expected \(N, 2\)"):
        model.predict(x, np.zeros((200, 3)))
    with pytest.raises(ShapeError, match=r"X has shape \(200, 2\), expected \(N, 1\)"):
        model.predict(np.zeros((200, 2)), u)
    bad = u.copy()
    bad[7, 1] = np.nan
    with pytest.raises(ValidationError, match=r"U\[7, 1\] = nan"):
        model.predict(x, bad)
    with pytest.raises(ValidationError, match="degree"):
        AmplitudeModel(degree=3).fit(x, u, a)
    with pytest.raises(ValidationError, match="max_library_mb"):
        AmplitudeModel(max_library_mb=0.001).fit(x, u, a)


def test_model_on_eq4_features_names() -> None:
    rng = np.random.default_rng(3)
    xr = package_features(1.0, rng.uniform(0, 0.1, 60), 0.05)
    ur = rng.normal(size=(60, 19))
    model = AmplitudeModel(threshold=0.0, degree=1, fourier_frequencies=1).fit(
        xr, ur, rng.normal(size=60))
    names = model.get_feature_names()
    assert names[:4] == ["1", "m", "theta0", "l"] and "sin(1 ddgamma[0])" in names


def test_tensored_library_size_and_eq5_memory_guard() -> None:
    rng = np.random.default_rng(5)
    n = 400
    x = package_features(rng.uniform(0.5, 2, n), rng.uniform(0, 0.3, n), 0.09)
    u = rng.normal(size=(n, 95))
    a = 0.1 * x[:, 0] * u[:, 6] + rng.normal(0, 0.001, n)    # m · dx[0] (channel 6)
    model = AmplitudeModel(threshold=0.01, alpha=1e-8).fit(x, u, a)
    # 10 (1, X, X⊗X) + 95 U + 95 sin U + 3 sin X + 78 products of the 12 current rates
    # and accelerations (their 12 linear terms are already in U) + 2·285 X⊗U, X⊗sin U
    assert len(model.feature_names_) == 10 + 95 + 95 + 3 + 78 + 570
    assert "dx[0] m" in model.active_terms_
    # Eq. 5 taken literally has (1 + 196 + 196·197/2) terms for 98 inputs: 10,000 rows
    # would need 1.5 GB, above the 1 GB guard, and fit refuses before building it
    big = AmplitudeModel(library="eq5", max_samples=None)
    with pytest.raises(ValidationError, match=r"19503 terms needs 1488 MB"):
        big.fit(np.tile(x, (25, 1)), np.tile(u, (25, 1)), np.tile(a, 25))


def test_threshold_chosen_on_held_out_validation_rows() -> None:
    x, u, a, _ = _known_system()
    xv, uv, av, _ = _known_system(600, seed=7)
    grid = (1e-5, 0.05, 0.5)
    model = AmplitudeModel(threshold=None, thresholds=grid, alpha=1e-8, library="eq5",
                           random_state=0).fit(x, u, a, validation=(xv, uv, av))
    # the validation MSE is computed on the held-out rows: refit by hand and compare
    for lam in grid:
        ref = AmplitudeModel(threshold=lam, alpha=1e-8, library="eq5").fit(x, u, a)
        assert model.validation_mse_[lam] == pytest.approx(
            np.mean((ref.predict(xv, uv) - av) ** 2), rel=1e-9)
    assert model.threshold_ == 0.05
    with pytest.raises(ShapeError, match="U has shape"):
        AmplitudeModel(threshold=None).fit(x, u, a, validation=(xv, uv[:, :1], av))


def test_artifact_round_trip_gives_identical_predictions() -> None:
    from fosplan.errors import ArtifactError

    rng = np.random.default_rng(9)
    x = package_features(rng.uniform(0.5, 2, 300), rng.uniform(0, 0.3, 300), 0.09)
    u = rng.normal(size=(300, 38))
    a = 0.05 * x[:, 0] * np.sin(u[:, 6]) + 0.02 * u[:, 14] ** 2 + rng.normal(0, 1e-3, 300)
    model = AmplitudeModel(threshold=0.005).fit(x, u, a)
    params, arrays = model.to_artifact()
    json.dumps(params)
    back = AmplitudeModel.from_artifact(json.loads(json.dumps(params)), arrays)
    np.testing.assert_array_equal(back.predict(x, u), model.predict(x, u))
    assert back.active_terms_ == model.active_terms_
    # the loaded model predicts with its compiled terms, checked against the library's
    # values stored with it: the library is rebuilt only when a reference path needs it
    assert back._lib_ is None
    z = np.hstack([x, u])[:40]
    np.testing.assert_array_equal(back._library_theta(z), model._library_theta(z))
    names = params["feature_names"]
    coef = arrays["coef"]
    active = next(i for i, c in enumerate(coef) if c != 0)
    inactive = next(i for i, c in enumerate(coef) if c == 0)
    # an active term renamed: refused at load (its values are not the library's)
    bad = dict(params, feature_names=[*names[:active], "bogus", *names[active + 1:]])
    with pytest.raises(ArtifactError, match="differs"):
        AmplitudeModel.from_artifact(bad, arrays)
    # an inactive one: it cannot change a prediction; the library refuses it when built
    odd = AmplitudeModel.from_artifact(
        dict(params, feature_names=[*names[:inactive], "bogus", *names[inactive + 1:]]),
        arrays)
    np.testing.assert_array_equal(odd.predict(x, u), model.predict(x, u))
    with pytest.raises(ArtifactError, match="differs"):
        odd._library_theta(z)
    # an artifact without the stored values (written before them) rebuilds the library
    # at load and checks every name there
    old = {k: v for k, v in arrays.items() if k != "active_probe_theta"}
    np.testing.assert_array_equal(
        AmplitudeModel.from_artifact(params, old).predict(x, u), model.predict(x, u))
    with pytest.raises(ArtifactError, match="differs"):
        AmplitudeModel.from_artifact(
            dict(params, feature_names=[*names[:inactive], "bogus", *names[inactive + 1:]]),
            old)
    # stored values that the compiled terms do not reproduce: the library decides
    wrong = dict(arrays, active_probe_theta=arrays["active_probe_theta"] + 1e-6)
    again = AmplitudeModel.from_artifact(params, wrong)
    assert again._lib_ is not None
    np.testing.assert_array_equal(again.predict(x, u), model.predict(x, u))


def test_loading_the_embedded_model_needs_no_pysindy() -> None:
    # Loading the shipped predictor must not import PySINDy (about 0.5 s): it plans
    # with Model 2's compiled terms, checked against the library values it stores.
    import subprocess
    import sys

    code = ("import sys; from fosplan.models.predictor import FOSPredictor; "
            "FOSPredictor.default(); print('pysindy' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True,
                         text=True).stdout.strip()
    assert out == "False"


def test_clipped_prediction_stays_in_the_training_domain() -> None:
    x, u, a, _ = _known_system()
    model = AmplitudeModel(threshold=0.02, alpha=1e-8).fit(x, u, a)
    assert model.amplitude_max_ == pytest.approx(np.max(a))
    z = np.hstack([x, u])
    np.testing.assert_array_equal(model.input_min_, z.min(axis=0))
    np.testing.assert_array_equal(model.input_max_, z.max(axis=0))
    # inside the training box: only the output is clipped
    np.testing.assert_array_equal(model.predict_clipped(x, u),
                                  np.clip(model.predict(x, u), 0, model.amplitude_max_))
    far_x, far_u = x[:50] * 10, u[:50] * 10   # far outside the training inputs
    raw = model.predict(far_x, far_u)
    assert raw.max() > model.amplitude_max_ or raw.min() < 0   # the polynomial extrapolates
    clipped = model.predict_clipped(far_x, far_u)
    n = x.shape[1]
    zc = np.clip(np.hstack([far_x, far_u]), z.min(axis=0), z.max(axis=0))
    np.testing.assert_array_equal(
        clipped, np.clip(model.predict(zc[:, :n], zc[:, n:]), 0, model.amplitude_max_))
    assert 0 <= clipped.min() and clipped.max() <= model.amplitude_max_


def test_artifact_keeps_the_input_box() -> None:
    from fosplan.errors import ArtifactError

    x, u, a, _ = _known_system()
    model = AmplitudeModel(threshold=0.02, alpha=1e-8).fit(x, u, a)
    params, arrays = model.to_artifact()
    back = AmplitudeModel.from_artifact(json.loads(json.dumps(params)), arrays)
    np.testing.assert_array_equal(back.predict_clipped(x * 10, u * 10),
                                  model.predict_clipped(x * 10, u * 10))
    with pytest.raises(ArtifactError, match="malformed"):
        AmplitudeModel.from_artifact(params, {k: v for k, v in arrays.items()
                                              if k != "input_min"})
    swapped = dict(arrays, input_min=arrays["input_max"], input_max=arrays["input_min"])
    with pytest.raises(ArtifactError, match="ordered"):
        AmplitudeModel.from_artifact(params, swapped)


class _PySindyModel(AmplitudeModel):
    """Model 2 with every STLSQ fit run by PySINDy's own optimizer (the reference)."""

    def _stlsq(self, rows, lam, final=False):
        return self._pysindy_stlsq(rows.theta, rows.a, lam, final)


def _history_rows(n: int = 1500, seed: int = 2):
    """Rows whose U holds a waypoint history: neighbouring columns correlate at ~0.99,
    as Eq. 4's waypoints 0.02 s apart do, which is what makes STLSQ's ridge steps
    ill-conditioned."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(0.2, 2.0, size=(n, 1))
    base = rng.normal(size=(n, 2))
    u = np.hstack([base + 0.1 * k * rng.normal(size=(n, 2)) for k in range(4)])
    a = 0.3 * x[:, 0] + 0.2 * np.sin(u[:, 0]) + 0.1 * x[:, 0] * u[:, 3] + 0.05 * u[:, 5] ** 2
    return x, u, a + rng.normal(0, 0.005, size=n), np.repeat(np.arange(n // 100), 100)


# STLSQ from the Gram matrix repeats PySINDy's steps on ΘᵀΘ instead of Θ: the same
# thresholding decisions, coefficients equal to round-off of the ridge solves. Both
# solve the normal equations of the ridge step, whose Gram matrices differ in the last
# bits (summed in another order); with a penalty of 1e-6 per row on near-collinear
# columns the condition number reaches ~1e8, so the small coefficients agree to 1e-9
# of the largest one, not to 1e-9 of themselves.
@pytest.mark.parametrize("unbias", [True, False])
@pytest.mark.parametrize("alpha", [1e-6, 0.01, 1.0])
def test_gram_stlsq_equals_pysindy(unbias: bool, alpha: float) -> None:
    from fosplan.models.amplitude import _GramRows

    x, u, a, _ = _history_rows()
    model = AmplitudeModel(threshold=0.0, alpha=alpha, unbias=unbias).fit(x, u, a)
    theta = model._theta(np.hstack([x, u]))
    rows = _GramRows(theta, a)
    for lam in (0.0, 1e-3, 5e-3, 2e-2, 0.1, 10.0):
        fast = model._stlsq(rows, lam)
        ref = model._pysindy_stlsq(theta, a, lam)
        np.testing.assert_array_equal(fast != 0, ref != 0)
        np.testing.assert_allclose(fast, ref, rtol=1e-9, atol=1e-9 * np.abs(ref).max())
    assert not model._stlsq(rows, 10.0).any()   # λ above every coefficient: the zero model


# Every way of choosing λ (a split of the groups, held-out rows, a group k-fold with a
# penalty grid) picks the same λ and coefficients as PySINDy's STLSQ, and reports the
# same validation errors.
@pytest.mark.parametrize("mode", ["split", "validation", "cv"])
def test_threshold_choice_equals_pysindy(mode: str) -> None:
    x, u, a, groups = _history_rows()
    kw = {"threshold": None, "thresholds": (1e-3, 5e-3, 2e-2, 0.1), "random_state": 0,
          "unbias": mode != "cv", "max_samples": 1200}
    fit = {"groups": groups}
    if mode == "validation":
        xv, uv, av, _ = _history_rows(400, seed=9)
        fit = {"validation": (xv, uv, av)}
    if mode == "cv":
        kw.update(cv=3, alphas=(0.01, 0.1))
    fast = AmplitudeModel(**kw).fit(x, u, a, **fit)
    ref = _PySindyModel(**kw).fit(x, u, a, **fit)
    assert (fast.threshold_, fast.alpha_) == (ref.threshold_, ref.alpha_)
    assert fast.active_terms_ == ref.active_terms_ and fast.active_terms_
    np.testing.assert_allclose(fast.coef_, ref.coef_, rtol=1e-9,
                               atol=1e-9 * np.abs(ref.coef_).max())
    assert fast.validation_mse_.keys() == ref.validation_mse_.keys()
    np.testing.assert_allclose(list(fast.validation_mse_.values()),
                               list(ref.validation_mse_.values()), rtol=1e-9)
    assert fast.rmse_ == pytest.approx(ref.rmse_, rel=1e-9)


# Θ evaluated from the term names repeats the libraries' own operations (products of at
# most two factors), so it must equal PySINDy's transform bit for bit, in the same
# column-major layout (the Gram matrix and the validation errors read it). Eq. 5 taken
# literally names squared sines ("sin(1 m)^2"), which the term parser does not read:
# that library keeps PySINDy's transform.
@pytest.mark.parametrize(("kw", "compiled"), [
    ({}, True), ({"include_cos": True, "fourier_frequencies": 2}, True),
    ({"features": "inertial", "fourier_frequencies": 0}, True),
    ({"library": "eq5", "degree": 2}, False)])
def test_compiled_library_equals_pysindy_bit_for_bit(kw: dict, compiled: bool) -> None:
    rng = np.random.default_rng(11)
    n_u = 12 if kw.get("library") == "eq5" else 38
    x = package_features(rng.uniform(0.5, 2, 300), rng.uniform(0, 0.3, 300), 0.09)
    u = rng.normal(size=(300, n_u))
    model = AmplitudeModel(threshold=0.01, **kw).fit(x, u, rng.normal(0, 0.01, 300))
    assert (model._terms_ is not None) == compiled
    z = np.hstack([x, u]) * 1.5            # rows other than the fitted ones
    fast, ref = model._theta(z), model._library_theta(z)
    np.testing.assert_array_equal(fast, ref)
    assert fast.strides == ref.strides
    if model._active_ is not None:
        np.testing.assert_array_equal(model._active_.matrix(z), ref[:, model._active_.index])
