"""Model 3: the GPR, the pseudo FOS, the loss of Eq. 8, the confusion table and the
Bayesian calibration of E, against ground truth that can be derived."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from fosplan.errors import NotFittedError, ShapeError, ValidationError
from fosplan.models.fos import FOS_MAX, FOSModel
from fosplan.models.fos_calibration import (
    CalibrationResult,
    calibrate_proportional,
    calibration_loss,
    confusion,
    min_fos,
    threshold_sweep,
)
from fosplan.models.pseudo_labels import feature_scale, proportional, pseudo_fos

# A known FOS function: yield over a linear working stress, FOS = 2 / (w · x).
W = np.array([0.8, 4.0, 0.06, 0.05])  # 1/rad, 1/rad, 1/N, 1/N
LO = np.array([0.05, 0.0, 0.0, 8.0])  # rad, rad, N, N
HI = np.array([0.4, 0.15, 12.0, 20.0])


def _true_fos(x: np.ndarray) -> np.ndarray:
    return 2.0 / (x @ W)


@pytest.fixture(scope="module")
def fitted() -> FOSModel:
    rng = np.random.default_rng(7)
    x = LO + (HI - LO) * rng.random((400, 4))
    return FOSModel(random_state=0).fit(x, _true_fos(x))


# ------------------------------------------------------------------ FOSModel


def test_unfitted_model_raises_instead_of_predicting_its_prior() -> None:
    model = FOSModel()
    x = np.ones((3, 4))
    for call in (lambda: model.predict(x), lambda: model.predict(x, return_std=True),
                 lambda: model.lower_bound(x), model.to_artifact):
        with pytest.raises(NotFittedError, match="not fitted"):
            call()


def test_gpr_recovers_a_known_fos_function_on_held_out_points(fitted: FOSModel) -> None:
    rng = np.random.default_rng(8)
    q = LO + (HI - LO) * (0.05 + 0.9 * rng.random((500, 4)))  # inside the training box
    mean, std = fitted.predict(q, return_std=True)
    truth = _true_fos(q)
    # A smooth function sampled at 400 points in 4-D: interpolation within 2 % is a
    # reasonable expectation (0.5 % observed); FOS spans 0.8 ... 3 here.
    np.testing.assert_allclose(mean, truth, rtol=0.02)
    assert np.median(np.abs(mean - truth) / truth) < 0.002
    # The posterior std is a usable error scale: most errors are within 3 σ.
    assert np.mean(np.abs(mean - truth) <= 3 * std) > 0.9


def test_prediction_handles_any_leading_shape(fitted: FOSModel) -> None:
    rng = np.random.default_rng(9)
    x = LO + (HI - LO) * rng.random((7, 4, 4))  # (T waypoints, 4 edges, 4 features)
    mean, std = fitted.predict(x, return_std=True)
    assert mean.shape == (7, 4) and std.shape == (7, 4)
    flat = fitted.predict(x.reshape(-1, 4))
    np.testing.assert_array_equal(mean.ravel(), flat)
    assert fitted.predict(x[0, 0]).shape == ()
    lb = fitted.lower_bound(x)
    np.testing.assert_allclose(lb, mean - 1.645 * std, rtol=0, atol=1e-12)
    np.testing.assert_allclose(fitted.lower_bound(x, z=0.0), mean, rtol=0, atol=1e-12)
    assert (lb <= mean).all()


def test_prediction_matches_scikit_learn(fitted: FOSModel) -> None:
    from sklearn.gaussian_process import GaussianProcessRegressor

    gpr = GaussianProcessRegressor(kernel=fitted.kernel_, optimizer=None, alpha=1e-10)
    gpr.fit(fitted.X_train_, fitted.y_train_)
    rng = np.random.default_rng(10)
    q = LO + (HI - LO) * rng.random((300, 4))
    mean, std = fitted.predict(q, return_std=True)
    sk_mean, sk_std = gpr.predict((q - fitted.x_mean_) / fitted.x_scale_, return_std=True)
    # Same GP; only the order of floating-point operations differs (the distance is
    # expanded as |a|^2 + |b|^2 - 2 a·b here).
    np.testing.assert_allclose(mean, sk_mean, rtol=1e-7, atol=1e-9)
    # sklearn's std includes the white noise; ours is the latent FOS.
    np.testing.assert_allclose(std**2 + fitted.noise_level_, sk_std**2, rtol=1e-6, atol=1e-9)


def test_bad_queries_are_rejected(fitted: FOSModel) -> None:
    with pytest.raises(ShapeError, match=r"\(\.\.\., 4\)"):
        fitted.predict(np.ones((5, 3)))
    bad = np.ones((2, 4))
    bad[1, 2] = np.nan
    with pytest.raises(ValidationError, match=r"x\[1, 2\]"):
        fitted.predict(bad)
    with pytest.raises(ValidationError, match="z"):
        fitted.lower_bound(np.ones((1, 4)), z=-1.0)


def test_fit_validates_and_subsamples() -> None:
    rng = np.random.default_rng(11)
    x = LO + (HI - LO) * rng.random((90, 4))
    m = FOSModel(max_train=40, optimize=False, random_state=1).fit(x, _true_fos(x))
    assert m.n_train_ == 40 and m.X_train_.shape == (40, 4)
    with pytest.raises(ShapeError, match="y"):
        FOSModel().fit(x, _true_fos(x)[:-1])
    with pytest.raises(ValidationError, match="at least 2"):
        FOSModel().fit(x[:1], [1.0])
    with pytest.raises(ValidationError, match="max_train"):
        FOSModel(max_train=1).fit(x, _true_fos(x))
    with pytest.raises(ValidationError, match=r"rq_alpha .* outside the valid range"):
        FOSModel(rq_alpha=0.01).fit(x, _true_fos(x))
    assert FOSModel(length_scale=2.0).get_params()["length_scale"] == 2.0
    with pytest.raises(ValidationError, match="unknown FOSModel parameter"):
        FOSModel().set_params(kernel="rbf")


def test_far_from_the_data_the_fos_decays_to_the_zero_prior(fitted: FOSModel) -> None:
    # Zero-mean prior (Eq. 10): a state unlike anything seen is predicted unsafe.
    far = HI * 1e4
    assert abs(float(fitted.predict(far))) < 0.05


# ------------------------------------------------------------------ pseudo FOS


def test_pseudo_fos_is_the_ratio_to_the_nearest_critical_point() -> None:
    crit = np.array([[1.0, 1.0, 1.0, 1.0], [4.0, 4.0, 4.0, 4.0]])
    e, s = np.ones(4), np.ones(4)
    pts = np.array([
        [0.5, 0.5, 0.5, 0.5],  # nearest crit 1: P 4 / P 2 = 2
        [1.0, 1.0, 1.0, 1.0],  # on crit 1: 1
        [1.2, 1.2, 1.2, 1.2],  # beyond crit 1: 4 / 4.8
        [3.0, 3.0, 3.0, 3.0],  # nearest crit 2: 16 / 12
        [0.0, 0.0, 0.0, 0.0],  # P = 0: capped
    ])
    np.testing.assert_allclose(pseudo_fos(pts, crit, e, s),
                               [2.0, 1.0, 4 / 4.8, 16 / 12, FOS_MAX], rtol=1e-12)
    # E weights the features: only θ counts -> F' = θ_f / θ.
    f = pseudo_fos(np.array([[0.5, 9.0, 9.0, 9.0]]), crit[:1], [1.0, 1e-12, 1e-12, 1e-12], s)
    np.testing.assert_allclose(f, [1.0 / (0.5 + 27e-12)], rtol=1e-9)
    np.testing.assert_allclose(pseudo_fos(pts[:1] / 100, crit, e, s, fos_max=5.0), [5.0])


def test_feature_scale_and_proportional() -> None:
    crit = np.array([[0.2, 0.0, 4.0, 10.0], [0.4, 0.0, 6.0, 14.0]])
    s = feature_scale(crit)
    np.testing.assert_allclose(s, [0.3, 1.0, 5.0, 12.0])  # 0 -> 1: no division by 0
    np.testing.assert_allclose(proportional(crit, [1, 1, 1, 1], s),
                               [0.2 / 0.3 + 0.8 + 10 / 12, 0.4 / 0.3 + 1.2 + 14 / 12])
    with pytest.raises(ValidationError, match=r"E\[2\] \(lateral\)"):
        pseudo_fos(crit, crit, [1.0, 1.0, 0.0, 1.0], s)
    with pytest.raises(ShapeError):
        pseudo_fos(crit[:, :3], crit, np.ones(4), s)


# ------------------------------------------------------------------ loss, confusion


def test_confusion_on_hand_built_cases() -> None:
    fmin = np.array([1.2, 1.1, 0.9, 0.8, 1.05])
    dropped = np.array([False, True, False, True, False])
    c = confusion(fmin, dropped, threshold=1.0)
    assert c == {"safe_and_survived": 2, "safe_but_dropped": 1, "unsafe_but_survived": 1,
                 "unsafe_and_dropped": 1, "f1": pytest.approx(4 / 6)}
    c = confusion(fmin, dropped, threshold=1.06)  # 1.05 becomes unsafe
    assert (c["safe_and_survived"], c["unsafe_but_survived"]) == (1, 2)
    assert c["f1"] == pytest.approx(2 / 5)
    assert confusion(fmin, dropped, threshold=1.05)["safe_and_survived"] == 2  # >= is safe
    assert confusion([], [], 1.0)["f1"] == 0.0


def test_confusion_reproduces_table_iii_f1() -> None:
    # Table III: 53.9 % / 24.7 % / 0 % / 21.3 % of 89 critical trajectories -> F1 0.81.
    fmin = np.r_[np.full(48, 1.1), np.full(22, 1.03), np.full(19, 1.0)]
    dropped = np.r_[np.zeros(70, bool), np.ones(19, bool)]
    c = confusion(fmin, dropped, threshold=1.06)
    assert (c["safe_and_survived"], c["unsafe_but_survived"], c["safe_but_dropped"],
            c["unsafe_and_dropped"]) == (48, 22, 0, 19)
    assert round(c["f1"], 2) == 0.81


def test_threshold_sweep_rows() -> None:
    fmin = np.array([1.2, 1.1, 0.9, 0.8, 1.05])
    dropped = np.array([False, True, False, True, False])
    rows = threshold_sweep(fmin, dropped, [1.0, 1.06, 1.3])
    assert [r["threshold"] for r in rows] == [1.0, 1.06, 1.3]
    assert rows[1] == {"threshold": 1.06, **confusion(fmin, dropped, 1.06)}
    assert rows[2]["safe_and_survived"] == 0 and rows[2]["unsafe_and_dropped"] == 2


def test_calibration_loss_is_eq_8() -> None:
    def sig(v: float) -> float:
        return 1.0 / (1.0 + np.exp(-v))

    fmin = np.array([1.2, 1.1, 0.9, 0.8, 1.05])
    dropped = np.array([False, True, False, True, False])
    # TP: 1.2, 1.05; TN: 0.8; FP: 1.1; FN: 0.9.
    want = sig(0.8 - 1) - sig(0.2) - sig(0.05) + 0.5 * 2
    assert calibration_loss(fmin, dropped, lam=0.5) == pytest.approx(want, rel=1e-12)
    with pytest.raises(ShapeError, match="dropped"):
        calibration_loss(fmin, dropped[:3])
    with pytest.raises(ValidationError, match="lam"):
        calibration_loss(fmin, dropped, lam=-1.0)


def test_min_fos_skips_rows_without_features(fitted: FOSModel) -> None:
    x = np.tile((LO + HI) / 2, (3, 4, 1))  # (3, 4, 4)
    x[2, 1, 0] = 0.9 * HI[0] + 0.1 * LO[0]
    x[1] = np.nan  # after a drop: no curvature
    got = min_fos(fitted, [x, x[:1]])
    assert got.shape == (2,)
    assert got[0] == pytest.approx(float(fitted.predict(x[2, 1])))
    assert min_fos(fitted, [x], z=1.645)[0] <= got[0]
    with pytest.raises(ValidationError, match="no finite feature row"):
        min_fos(fitted, [np.full((2, 4, 4), np.nan)])


# ------------------------------------------------------------------ calibration

# A world whose failure criterion is known: a package drops when the proportional
# function with E_TRUE (on features scaled by S_TRUE) reaches KAPPA. Every
# transport is a ray from a rest state along a direction u up to a fraction of the
# distance to the boundary (> 1: it dropped). Critical points are the boundary
# crossings of a few failures of one kind (one cone of directions); successes and
# validation runs go in every direction, so that a wrong E mislabels them.
E_TRUE = np.array([0.28, 1.0, 0.73, 1.04])  # the paper's calibration, Sec. VI-B
S_TRUE = np.array([0.3, 0.1, 8.0, 15.0])
KAPPA = 3.0
U0 = np.array([0.3, 0.12, 10.0, 8.0])
EDGES = np.array([1.0, 0.6, 0.4, 0.6])  # edges 2-4 see a fraction of edge 1's load


def _ray(rng: np.random.Generator, u: np.ndarray, frac: float, n: int = 10
         ) -> tuple[np.ndarray, bool, np.ndarray]:
    base = np.array([rng.uniform(0.02, 0.1), 0.0, 0.0, rng.uniform(8, 12)])
    u = u / proportional(u, E_TRUE, S_TRUE)
    r_c = KAPPA - proportional(base, E_TRUE, S_TRUE)
    r = np.linspace(0, r_c * frac, n)
    f = np.empty((n, 4, 4))
    f[..., :3] = base[:3] + r[:, None, None] * u[:3] * EDGES[None, :, None]
    f[..., 3] = (base[3] + r * u[3])[:, None]
    return f, bool(frac >= 1), base + r_c * u


def _world(seed: int) -> tuple[np.ndarray, np.ndarray, list[tuple[np.ndarray, bool]]]:
    rng = np.random.default_rng(seed)
    cone = rng.uniform(0.3, 1.0, 4)
    crit = np.array([_ray(rng, U0 * cone * rng.uniform(0.9, 1.1, 4), 1.0)[2]
                     for _ in range(6)])
    pool = np.vstack([_ray(rng, U0 * rng.uniform(0.05, 1, 4), rng.uniform(0.6, 0.97))[0]
                      .reshape(-1, 4) for _ in range(40)])
    val = []
    for _ in range(150):
        frac = rng.uniform(0.7, 0.97) if rng.random() < 0.5 else rng.uniform(1.03, 1.3)
        f, d, _ = _ray(rng, U0 * rng.uniform(0.05, 1, 4), frac)
        val.append((f, d))
    return crit, pool, val


def test_bayesian_calibration_recovers_the_coefficients(caplog: pytest.LogCaptureFixture
                                                        ) -> None:
    crit, pool, val = _world(0)
    with caplog.at_level(logging.INFO, logger="fosplan.models.fos_calibration"):
        res = calibrate_proportional(crit, pool, val, n_iter=30, init_points=5,
                                     n_synthetic=150, random_state=1)
    assert isinstance(res, CalibrationResult)
    assert len(res.history) == 36 and res.loss == min(h.loss for h in res.history)
    assert any("calibration 36/36" in r.getMessage() for r in caplog.records)
    # What E should be on the scale the calibration uses (E[1] = 1).
    want = E_TRUE * res.scale / S_TRUE
    want /= want[1]
    assert res.E[1] == 1.0
    err = np.linalg.norm(res.E - want) / np.linalg.norm(want)
    start_err = np.linalg.norm(1.0 - want) / np.linalg.norm(want)  # the probe (1,1,1,1)
    # θ carries the smallest weight and is the least identified. The search must end
    # within 35 % of E_TRUE and closer than its start. Over worlds 0-7 the error was
    # 12-23 % in six and 42 / 50 % in two (one a search that stopped short, one where
    # Eq. 8 prefers another E): Eq. 8 identifies E only as well as the validation
    # runs discriminate, so this checks world 0 and not every world.
    assert err < 0.35 and err < start_err
    assert np.argmin(res.E) == np.argmin(want) == 0
    # The returned model is the one scored: its validation FOS gives the loss.
    dropped = np.array([d for _, d in val])
    np.testing.assert_array_equal(res.validation_dropped, dropped)
    np.testing.assert_allclose(min_fos(res.model, [f for f, _ in val]),
                               res.validation_fos_min, rtol=1e-12)
    assert calibration_loss(res.validation_fos_min, dropped) == pytest.approx(res.loss)


def test_calibration_rejects_bad_input() -> None:
    crit, pool, val = _world(1)
    with pytest.raises(ValidationError, match="validation_sets is empty"):
        calibrate_proportional(crit, pool, [], n_iter=0, init_points=1)
    with pytest.raises(ValidationError, match=r"validation_sets\[0\] must be a pair"):
        calibrate_proportional(crit, pool, [val[0][0]], n_iter=0, init_points=1)
    with pytest.raises(ValidationError, match="low < high"):
        calibrate_proportional(crit, pool, val, bounds=(2.0, 1.0))
    with pytest.raises(ValidationError, match="n_iter"):
        calibrate_proportional(crit, pool, val, n_iter=-1)
    with pytest.raises(ValidationError, match="nothing to evaluate"):
        calibrate_proportional(crit, pool, val, n_iter=0, init_points=0, probe=None)
    with pytest.raises(ValidationError, match=r"probe\[0\]"):
        calibrate_proportional(crit, pool, val, probe=[(1.0, 0.0, 1.0, 1.0)])
    with pytest.raises(ShapeError, match="critical"):
        calibrate_proportional(crit[:, :3], pool, val)
