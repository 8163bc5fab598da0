"""The monotone margin model: features, objective, fit and persistence, against ground
truth that can be derived (a known log-linear model with exact experiment minima)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from fosplan.errors import ArtifactError, NotFittedError, ShapeError, ValidationError
from fosplan.models.margin import (
    DEFAULT_REFERENCE_FORCE_N,
    MARGIN_FEATURE_NAMES,
    THETA_CLIP_RAD,
    MarginModel,
    interval_residual,
    margin_features,
    margin_loss,
    smooth_min,
)

C = DEFAULT_REFERENCE_FORCE_N
G = 9.80665  # standard gravity, as the models use
V_MIN = 0.3
CAP = math.log(1.0 / V_MIN)  # log FOS of a package that holds at the lowest vacuum tried
# The true model: intercept and weights in MARGIN_FEATURE_NAMES order (two are 0).
B_TRUE = 1.8
W_TRUE = np.array([0.6, 0.4, 2.0, 0.0, 1.5, 0.8, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
# (the packing features are 0 on inputs without theta0, so their weights must stay 0)
T = 50  # samples per experiment


def _experiments(rng: np.random.Generator, n: int) -> tuple[list[np.ndarray], np.ndarray]:
    """n experiments of T samples x 4 edges; each has its own severity (ranges)."""
    feats, masses = [], []
    for _ in range(n):
        th_max, a_max, load_max = rng.uniform(0.1, 1.2), rng.uniform(0.0, 0.2), rng.uniform(2, 60)
        theta = rng.uniform(0.0, th_max, (T, 4))                      # rad
        amp = rng.uniform(0.0, a_max, (T, 4))                         # rad
        lateral = rng.uniform(0.0, load_max, (T, 4)) * rng.choice([-1.0, 1.0], (T, 4))  # N
        axial = rng.uniform(0.0, load_max, T)                         # N
        feats.append(np.stack([theta, amp, lateral,
                               np.broadcast_to(axial[:, None], (T, 4))], axis=-1))
        masses.append(rng.uniform(0.2, 3.0))                          # kg
    return feats, np.array(masses)


def _true_log_margin(feats: list[np.ndarray], masses: np.ndarray, b: float = B_TRUE
                     ) -> np.ndarray:
    """Exact experiment log FOS: min over waypoints and edges of the true model."""
    return np.array([float((b - margin_features(f, m) @ W_TRUE).min())
                     for f, m in zip(feats, masses, strict=True)])


def _censor(y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Point labels, except drops at full vacuum (-inf, 0] and holds at v_min [CAP, inf)."""
    lower = np.where(y < 0, -np.inf, np.minimum(y, CAP))
    upper = np.where(y < 0, 0.0, np.where(y > CAP, np.inf, y))
    return lower, upper


def _derating(y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Interval labels of a derating protocol that tries v = 1.0, 0.9, ..., 0.3.

    A package holds at vacuum fraction v iff v >= v* = exp(-y); the label is the
    bracket [log 1/v_hold, log 1/v_drop] of neighbouring steps.
    """
    steps = np.round(np.arange(1.0, V_MIN - 1e-9, -0.1), 10)
    lower, upper = np.empty_like(y), np.empty_like(y)
    for i, v in enumerate(np.exp(-y)):
        if v > 1.0:
            lower[i], upper[i] = -np.inf, 0.0
        elif v <= V_MIN:
            lower[i], upper[i] = CAP, np.inf
        else:
            lower[i] = -math.log(steps[steps >= v].min())
            upper[i] = -math.log(steps[steps < v].max())
    return lower, upper


@pytest.fixture(scope="module")
def data() -> dict[str, object]:
    rng = np.random.default_rng(20240611)
    train, m_train = _experiments(rng, 150)
    test, m_test = _experiments(rng, 100)
    return {"train": train, "m_train": m_train, "y_train": _true_log_margin(train, m_train),
            "test": test, "m_test": m_test, "y_test": _true_log_margin(test, m_test)}


@pytest.fixture(scope="module")
def fitted(data: dict) -> MarginModel:
    lower, upper = _censor(data["y_train"])
    return MarginModel().fit(data["train"], data["m_train"], lower, upper)


# ---------------------------------------------------------------- features


def test_margin_features_match_their_definitions() -> None:
    x = np.array([[[0.5, 0.1, -20.0, 30.0],        # ordinary row
                   [-0.2, -0.05, 0.0, -10.0],      # negative θ, A and L_a: no harm
                   [2.0, 0.0, C, 0.0],             # θ beyond the clip; |L_l| = C
                   [np.nan, 0.1, 1.0, 1.0]]])      # missing curvature
    phi = margin_features(x, 1.5)
    assert phi.shape == (1, 4, len(MARGIN_FEATURE_NAMES))
    weight = math.log1p(1.5 * G / C)
    seal = -math.log(math.cos(0.5))
    axial = math.log1p(30.0 / C)
    np.testing.assert_allclose(phi[0, 0], [seal, 0.5, 0.1, axial, math.log1p(20.0 / C),
                                           seal * axial, weight, 0.5 * axial, 0.0, 0.0, 0.0, 0.0],
                               rtol=1e-14)
    np.testing.assert_allclose(phi[0, 1], [0, 0, 0, 0, 0, 0, weight, 0, 0, 0, 0, 0], atol=1e-15)
    np.testing.assert_allclose(phi[0, 2], [-math.log(math.cos(THETA_CLIP_RAD)), 2.0, 0.0, 0.0,
                                           math.log(2.0), 0.0, weight, 0.0, 0.0, 0.0, 0.0, 0.0],
                               rtol=1e-14)
    # with the packing input theta0 (rad) as a fifth column: packing and packing x axial
    x5 = np.concatenate([x, np.array([[[0.3], [0.3], [-0.1], [0.3]]])], axis=-1)
    phi5 = margin_features(x5, 1.5)
    np.testing.assert_allclose(phi5[0, 0, :8], phi[0, 0, :8], rtol=1e-14)
    np.testing.assert_allclose(phi5[0, 0, 8:10], [0.3, 0.3 * axial], rtol=1e-14)
    # ... and the swing overshoot toward the edge (rad) as a sixth: only > 0 harms
    x6 = np.concatenate([x5, np.array([[[0.2], [-0.2], [0.0], [0.1]]])], axis=-1)
    phi6 = margin_features(x6, 1.5)
    np.testing.assert_allclose(phi6[0, 0, 10:], [0.2, 0.2 * axial], rtol=1e-14)
    np.testing.assert_allclose(phi6[0, 1, 10:], [0.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(phi5[0, 2, 8:10], [0.0, 0.0], atol=1e-15)  # theta0 < 0: no harm
    assert np.isnan(phi[0, 3]).all()


def test_infinite_inputs_are_missing_not_harmless() -> None:
    x = np.zeros((2, 4, 4))
    x[0, 1, 0] = -np.inf   # clip(-inf, 0, ..) would give a harmless finite θ feature
    x[1, 2, 3] = -np.inf   # max(-inf, 0) a harmless axial load
    phi = margin_features(x, 1.0)
    assert np.isnan(phi[0, 1]).all() and np.isnan(phi[1, 2]).all()
    assert np.isfinite(np.delete(phi.reshape(8, -1), [1, 6], axis=0)).all()


def test_smooth_min_brackets_the_minimum() -> None:
    z = np.random.default_rng(1).normal(size=200)
    for tau in (1.0, 30.0, 1e4):
        s = smooth_min(z, tau)
        assert z.min() - math.log(z.size) / tau <= s <= z.min()
    assert smooth_min(z, math.inf) == z.min()


# ---------------------------------------------------------------- recovery


def test_recovers_known_coefficients(data: dict, fitted: MarginModel) -> None:
    lower, _ = _censor(data["y_train"])
    n_low, n_high = int(np.isinf(lower).sum()), int((lower == CAP).sum())
    assert n_low >= 2 and n_high >= 10           # both kinds of censoring are exercised
    assert fitted.feature_names_ == MARGIN_FEATURE_NAMES
    assert fitted.n_train_ == 150
    assert (fitted.coef_ >= 0).all()
    assert fitted.intercept_ == pytest.approx(B_TRUE, abs=0.01)
    np.testing.assert_allclose(fitted.coef_, W_TRUE, atol=0.02)
    # Held-out experiments: the exact-minimum margin within 1 % of the truth.
    pred = fitted.predict_min(data["test"], data["m_test"])
    rel = np.abs(pred / np.exp(data["y_test"]) - 1.0)
    assert rel.max() < 0.01, rel.max()
    # Training labels are met (up to the ridge's pull of ~1e-3 in log FOS).
    assert np.abs(fitted.train_residual_).max() < 0.01


def test_single_smooth_stage_predicts_on_the_unsafe_side(data: dict, fitted: MarginModel
                                                         ) -> None:
    # The smooth minimum is below the exact one; fitted at one τ = 30, the exact margin
    # it predicts lies above the truth. Annealing removes that bias.
    lower, upper = _censor(data["y_train"])
    single = MarginModel(anneal=0).fit(data["train"], data["m_train"], lower, upper)
    bias = np.log(single.predict_min(data["test"], data["m_test"])) - data["y_test"]
    annealed = np.log(fitted.predict_min(data["test"], data["m_test"])) - data["y_test"]
    assert bias.mean() > 0.01
    assert abs(annealed.mean()) < 0.002
    assert single.softness_ == 30.0 and fitted.softness_ > 30.0


def test_per_waypoint_prediction_is_the_log_linear_model(data: dict, fitted: MarginModel
                                                         ) -> None:
    f, m = data["test"][0], float(data["m_test"][0])
    fos = fitted.predict(f, m)
    assert fos.shape == (T, 4)
    want = np.exp(fitted.intercept_ - margin_features(f, m) @ fitted.coef_)
    np.testing.assert_allclose(fos, want, rtol=1e-13)
    assert fitted.predict_min([f], [m])[0] == pytest.approx(fos.min(), rel=1e-13)


def test_missing_rows_are_skipped(fitted: MarginModel, data: dict) -> None:
    f = np.array(data["test"][1], copy=True)
    m = float(data["m_test"][1])
    f[3, 2, 0] = np.nan
    fos = fitted.predict(f, m)
    assert np.isnan(fos[3, 2]) and np.isfinite(np.delete(fos.ravel(), 3 * 4 + 2)).all()
    assert fitted.predict_min([f], m)[0] == pytest.approx(np.nanmin(fos), rel=1e-13)


# ---------------------------------------------------------------- monotonicity


def _random_model(rng: np.random.Generator) -> MarginModel:
    params, arrays = MarginModel().fit(*_small_fit_data()).to_artifact()
    params["intercept"] = float(rng.normal())
    arrays["coef"] = rng.uniform(0.0, 3.0, len(MARGIN_FEATURE_NAMES))
    return MarginModel.from_artifact(params, arrays)


def _small_fit_data() -> tuple[list[np.ndarray], np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(3)
    f, m = _experiments(rng, 8)
    y = _true_log_margin(f, m)
    return f, m, y, y


@pytest.mark.parametrize("which", ["fitted", "random"])
def test_harmful_inputs_never_raise_the_fos(which: str, fitted: MarginModel) -> None:
    rng = np.random.default_rng(11)
    model = fitted if which == "fitted" else _random_model(rng)
    n = 4000
    axial = np.broadcast_to(rng.uniform(-30, 80, (n, 1)), (n, 4))  # one L_a per waypoint
    x = np.stack([rng.uniform(-0.3, 1.6, (n, 4)), rng.uniform(-0.05, 0.3, (n, 4)),
                  rng.uniform(-80, 80, (n, 4)), axial], axis=-1)
    mass = 1.3
    base = model.predict(x, mass)
    step = rng.uniform(0.0, 1.0, (n, 4))
    moves = {
        "theta up": (0, step),
        "amplitude up": (1, 0.2 * step),
        "|lateral| up": (2, 50.0 * step * np.sign(x[..., 2])),
        "axial up": (3, 50.0 * step[:, :1]),
    }
    for name, (k, delta) in moves.items():
        y = x.copy()
        y[..., k] += delta
        assert (model.predict(y, mass) <= base * (1 + 1e-12)).all(), name
    assert (model.predict(x, 2.0 * mass) <= base * (1 + 1e-12)).all(), "mass up"


# ---------------------------------------------------------------- objective


@pytest.mark.parametrize("softness", [30.0, 300.0])
def test_analytic_gradient_matches_finite_differences(softness: float) -> None:
    rng = np.random.default_rng(5)
    feats, masses = _experiments(rng, 20)
    phi = [margin_features(f, m).reshape(-1, len(MARGIN_FEATURE_NAMES))
           for f, m in zip(feats, masses, strict=True)]
    y = _true_log_margin(feats, masses)
    lower, upper = _censor(y + rng.normal(0.0, 0.3, y.size))
    lower[:3], upper[:3] = y[:3] - 0.05, y[:3] + 0.05  # some brackets of non-zero width
    params = np.concatenate([[1.5], rng.uniform(0.0, 2.0, len(MARGIN_FEATURE_NAMES))])
    value, grad = margin_loss(params, phi, lower, upper, softness=softness, ridge=1e-2)
    assert value > 0.1  # away from the optimum: every term of the gradient is active
    h = 1e-6
    fd = np.empty_like(params)
    for k in range(params.size):
        e = np.zeros_like(params)
        e[k] = h
        fd[k] = (margin_loss(params + e, phi, lower, upper, softness=softness, ridge=1e-2)[0]
                 - margin_loss(params - e, phi, lower, upper, softness=softness,
                               ridge=1e-2)[0]) / (2 * h)
    assert np.linalg.norm(grad - fd) / np.linalg.norm(grad) < 1e-5


def test_loss_is_zero_inside_the_intervals() -> None:
    phi = [np.array([[0.0, 1.0], [1.0, 0.0]]), np.array([[0.5, 0.5]])]
    params = np.array([1.0, 0.2, 0.4])      # exact minima: 0.6 and 0.7
    value, grad = margin_loss(params, phi, np.array([0.5, -np.inf]), np.array([0.6, np.inf]),
                              softness=math.inf)
    assert value == 0.0 and not grad.any()
    value, _ = margin_loss(params, phi, np.array([0.7, 0.8]), np.array([0.9, np.inf]),
                           softness=math.inf)
    assert value == pytest.approx(0.1**2 + 0.1**2)
    np.testing.assert_array_equal(interval_residual(np.array([0.0, 1.0, 2.0]),
                                                    np.array([0.5, 0.5, -np.inf]),
                                                    np.array([1.5, 1.5, 1.0])), [-0.5, 0, 1])


# ---------------------------------------------------------------- censoring


def test_interval_labels_only_keep_censored_experiments_on_their_side(data: dict) -> None:
    y = _true_log_margin(data["train"], data["m_train"], b=1.6)
    lower, upper = _derating(y)
    assert np.isfinite(lower).sum() + np.isfinite(upper).sum() > 150  # brackets, no points
    assert not (lower == upper).any()
    model = MarginModel().fit(data["train"], data["m_train"], lower, upper)
    pred = np.log(model.predict_min(data["train"], data["m_train"]))
    dropped, held = np.isinf(lower), np.isinf(upper)
    assert dropped.sum() >= 3 and held.sum() >= 5
    tol = 0.01  # the ridge may leave a label missed by ~1e-3 in log FOS
    assert (pred[dropped] <= tol).all()
    assert (pred[held] >= CAP - tol).all()
    assert np.abs(model.train_residual_).max() < tol
    # Held out: the margins fall in (or next to) their derating bracket.
    y_test = _true_log_margin(data["test"], data["m_test"], b=1.6)
    lo_t, hi_t = _derating(y_test)
    r = interval_residual(np.log(model.predict_min(data["test"], data["m_test"])), lo_t, hi_t)
    assert (np.abs(r) < 0.05).mean() >= 0.9
    # The side that matters: none is predicted much safer than its bracket.
    assert r.max() < 0.15


# ---------------------------------------------------------------- persistence


def test_artifact_round_trip_predicts_identically(tmp_path, data: dict,
                                                  fitted: MarginModel) -> None:
    params, arrays = fitted.to_artifact()
    params = json.loads(json.dumps(params, allow_nan=False))
    again = MarginModel.from_artifact(params, arrays)
    assert again.get_params() == fitted.get_params()
    assert again.intercept_ == fitted.intercept_
    np.testing.assert_array_equal(again.coef_, fitted.coef_)
    np.testing.assert_array_equal(again.train_residual_, fitted.train_residual_)
    f, m = data["test"][:5], data["m_test"][:5]
    np.testing.assert_array_equal(again.predict_min(f, m), fitted.predict_min(f, m))
    np.testing.assert_array_equal(again.predict(f[0], m[0]), fitted.predict(f[0], m[0]))
    fitted.save(tmp_path / "margin")
    loaded = MarginModel.load(tmp_path / "margin")
    np.testing.assert_array_equal(loaded.predict_min(f, m), fitted.predict_min(f, m))


def test_altered_artifacts_are_rejected(fitted: MarginModel) -> None:
    params, arrays = fitted.to_artifact()
    with pytest.raises(ArtifactError, match="must be >= 0"):
        MarginModel.from_artifact(params, {**arrays, "coef": -np.asarray(arrays["coef"]) - 1})
    with pytest.raises(ArtifactError, match="lacks array 'coef'"):
        MarginModel.from_artifact(params, {"train_residual": arrays["train_residual"]})
    with pytest.raises(ArtifactError, match="not a 'MarginModel'"):
        MarginModel.from_artifact({**params, "model": "FOSModel"}, arrays)
    with pytest.raises(ArtifactError, match="shape"):
        MarginModel.from_artifact({**params, "n_train": 3}, arrays)


# ---------------------------------------------------------------- conventions and errors


def test_estimator_conventions() -> None:
    from sklearn.base import clone

    model = MarginModel(softness=10.0, ridge=0.0)
    assert clone(model).get_params() == model.get_params()
    f, m, lo, hi = _small_fit_data()
    assert model.fit(f, m, lo, hi) is model
    assert MarginModel(softness="warm").softness == "warm"  # stored as given, checked in fit
    with pytest.raises(ValidationError, match="softness"):
        MarginModel(softness="warm").fit(f, m, lo, hi)
    with pytest.raises(ValidationError, match="unknown MarginModel parameter 'tau'"):
        model.set_params(tau=1.0)


def test_unfitted_model_raises() -> None:
    x = np.zeros((3, 4, 4))
    model = MarginModel()
    for call in (lambda: model.predict(x, 1.0), lambda: model.predict_min([x], [1.0]),
                 model.to_artifact):
        with pytest.raises(NotFittedError, match="not fitted"):
            call()


def test_bad_inputs_raise_clear_errors() -> None:
    f, m, lo, hi = _small_fit_data()
    model = MarginModel()
    bad = [*f[:3], np.zeros((10, 4, 3)), *f[4:]]
    with pytest.raises(ShapeError, match=r"features\[3\] has shape \(10, 4, 3\), "
                       r"expected \(T, 4, 4\)"):
        model.fit(bad, m, lo, hi)
    with pytest.raises(ShapeError, match="sequence"):
        model.fit(f[0], m, lo, hi)  # one experiment, not a sequence of them
    lo2, hi2 = lo.copy(), hi.copy()
    lo2[7], hi2[7] = 0.5, 0.2
    with pytest.raises(ValidationError, match="lower > upper for experiment 7"):
        model.fit(f, m, lo2, hi2)
    m2 = m.copy()
    m2[2] = 0.0
    with pytest.raises(ValidationError, match=r"mass_kg\[2\] = 0 kg must be finite and > 0"):
        model.fit(f, m2, lo, hi)
    with pytest.raises(ShapeError, match="mass_kg has shape"):
        model.fit(f, m[:5], lo, hi)
    with pytest.raises(ShapeError, match=r"lower has shape \(7,\)"):
        model.fit(f, m, lo[:7], hi)
    lo3 = lo.copy()
    lo3[1] = np.nan
    with pytest.raises(ValidationError, match=r"lower\[1\] = nan"):
        model.fit(f, m, lo3, hi)
    with pytest.raises(ValidationError, match=r"upper\[0\] = -inf"):
        model.fit(f, m, lo, np.full_like(hi, -np.inf))
    few_lo, few_hi = np.full_like(lo, -np.inf), np.full_like(hi, np.inf)
    few_lo[:2] = lo[:2]
    with pytest.raises(ValidationError, match="2 of 8 experiments have a finite log FOS "
                       "bound; MarginModel needs at least 3"):
        model.fit(f, m, few_lo, few_hi)
    empty = [np.full((5, 4, 4), np.nan), *f[1:]]
    with pytest.raises(ValidationError, match=r"features\[0\] holds no finite"):
        model.fit(empty, m, lo, hi)
    for name, value in (("max_iter", 0), ("anneal", -1), ("ridge", -1.0),
                        ("reference_force_n", 0.0)):
        with pytest.raises(ValidationError, match=name):
            MarginModel(**{name: value}).fit(f, m, lo, hi)
    model.fit(f, m, lo, hi)
    with pytest.raises(ValidationError, match="mass_kg = -1 kg must be > 0"):
        model.predict(f[0], -1.0)
    with pytest.raises(ShapeError, match=r"features has shape \(50, 4\)"):
        model.predict(f[0][:, :, 0], 1.0)
