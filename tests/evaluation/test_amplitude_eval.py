"""Model 2 evaluation: splits by experiment, baselines, real runs, the command."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from fosplan.cli import app
from fosplan.errors import ValidationError
from fosplan.evaluation.amplitude import (
    MODELS,
    Errors,
    evaluate_on_mocap,
    evaluate_on_recordings,
    prepare_mocap_run,
    split_experiments,
)
from fosplan.models.training import static_samples
from fosplan.testbed.campaign import build_campaign, run_experiments

runner = CliRunner()
#: A small λ grid and row budget keep these fits to a few seconds.
FAST = {"thresholds": (0.002, 0.01), "max_samples": 3000}


def test_split_is_by_experiment_and_complete() -> None:
    ids = [f"e{i}" for i in range(20)]
    s = split_experiments(ids + ids[:5], seed=3)  # repeated ids: one experiment each
    assert sorted(s["train"] + s["validation"] + s["test"]) == sorted(ids)
    assert (len(s["train"]), len(s["validation"]), len(s["test"])) == (12, 4, 4)
    assert split_experiments(ids, seed=3) == s
    with pytest.raises(ValidationError, match="needs >= 3"):
        split_experiments(["a", "b"])


def test_errors_ignore_undefined_rows() -> None:
    e = Errors.of(np.array([1.0, 2.0, 5.0]), np.array([0.0, np.nan, 3.0]))
    assert (e.mse, e.mae, e.n) == (2.5, 1.5, 2)


@pytest.fixture(scope="module")
def campaign_subset():
    specs = build_campaign("training")
    transports = [s for s in specs if s.family == "transport"]
    return run_experiments(transports[::8], seed=0)  # 70 experiments, all packages


def test_table_two_on_the_testbed(campaign_subset) -> None:
    ev = evaluate_on_recordings(campaign_subset, seed=0, model_kwargs=FAST)
    split = ev.split
    assert not set(split["train"]) & set(split["test"])
    # the testbed's package swings in response to the motion, so a model of the motion
    # must beat the mean amplitude on held-out experiments
    t = ev.table
    assert t["sindy"]["test"].mse < t["mean"]["test"].mse
    assert t["ridge"]["test"].mse < t["mean"]["test"].mse
    # the mean baseline is the training mean: on the training rows its MSE is their variance
    rows_train = ev.n_rows["train"]
    assert rows_train > 1000 and t["mean"]["train"].n == rows_train
    d = ev.to_dict()
    assert set(d["test"]) == set(MODELS)
    json.dumps(d)
    # κ is Model 1's least-squares slope through the origin, Δθ = κ Δα (Eq. 2), over the
    # quasi-static samples of the training experiments only: recomputed here by lstsq.
    by_id = {r.experiment_id: r for r in campaign_subset}
    train = static_samples(by_id[i] for i in split["train"])
    kappa, *_ = np.linalg.lstsq(train.tilt[:, None], train.theta - train.theta0, rcond=None)
    assert d["kappa"] == d["model1"]["kappa"] == ev.model1.kappa_
    assert d["kappa"] == pytest.approx(float(kappa[0]), rel=1e-9)
    assert d["model1"]["n_samples"] == len(train)
    # an edge that goes down sags more (the testbed's swing follows the tilt): κ > 0,
    # and the held-out experiments would give another κ (the fit does not see them)
    assert d["kappa"] > 0
    test = static_samples(by_id[i] for i in split["test"])
    k_test = float(test.tilt @ (test.theta - test.theta0) / (test.tilt @ test.tilt))
    assert abs(k_test - d["kappa"]) > 1e-6


def test_model1_needs_a_tilted_quasi_static_run(mocap_dir: Path) -> None:
    runs = [prepare_mocap_run(mocap_dir / f"{n}.npz") for n in ("HHLHL", "HHLHM", "HHMML")]
    with pytest.raises(ValidationError, match="tilt"):
        evaluate_on_mocap(runs[:2], runs[2:], model_kwargs=FAST)


def test_leave_one_run_out_on_real_runs(mocap_dir: Path) -> None:
    runs = [prepare_mocap_run(mocap_dir / f"{n}.npz") for n in ("HHLLL", "HHLHL", "HHMML")]
    ev = evaluate_on_mocap(runs, model_kwargs=FAST)
    assert [r["run"] for r in ev.runs] == ["HHLLL", "HHLHL", "HHMML"]
    for m in MODELS:
        pooled = ev.table[m]["test"]
        per = [r[m] for r in ev.runs]
        # pooled errors are the row-weighted means of the per-run errors
        n = np.array([e.n for e in per])
        assert pooled.n == n.sum()
        assert pooled.mse == pytest.approx(np.sum(n * [e.mse for e in per]) / n.sum(), rel=1e-9)
    # the mean baseline predicts one constant per fold; no constant beats the held-out
    # run's own mean, whose MSE is that run's variance
    for r in ev.runs:
        rows, _ = ev.predictions[r["run"]]
        assert r["mean"].mse >= np.var(rows.A) - 1e-15


def test_amplitude_command_errors(tmp_path: Path) -> None:
    result = runner.invoke(app, ["amplitude"])
    assert result.exit_code == 2 and "exactly one of --train" in result.output
    result = runner.invoke(app, ["amplitude", "--train", str(tmp_path), "--plot", "x.svg"])
    assert result.exit_code == 2 and ".png" in result.output
    result = runner.invoke(app, ["amplitude", "--train", str(tmp_path / "missing")])
    assert result.exit_code == 2 and "missing" in result.output


def test_amplitude_command_on_real_runs(mocap_dir: Path, tmp_path: Path,
                                        monkeypatch: pytest.MonkeyPatch) -> None:
    import fosplan.evaluation.amplitude as amp

    for name in ("HHLLL", "HHLHL", "HHMML"):
        for ext in ("npz", "json"):
            (tmp_path / "train").mkdir(exist_ok=True)
            (tmp_path / "train" / f"{name}.{ext}").symlink_to(mocap_dir / f"{name}.{ext}")
    (tmp_path / "test").mkdir()
    for ext in ("npz", "json"):
        (tmp_path / "test" / f"HHMMH.{ext}").symlink_to(mocap_dir / f"HHMMH.{ext}")
    real_fit = amp._fit_all
    monkeypatch.setattr(amp, "_fit_all",
                        lambda tr, va, kw, seed=0: real_fit(tr, va, {**kw, **FAST}, seed))
    png = tmp_path / "env.png"
    result = runner.invoke(app, ["amplitude", "--train", str(tmp_path / "train"), "--test",
                                 str(tmp_path / "test"), "--plot", str(png), "--json"])
    assert result.exit_code == 0, result.output
    d = json.loads(result.stdout)
    assert {"sindy", "mean", "ridge"} <= set(d["test"])  # the keys held-out checks read
    assert [r["run"] for r in d["runs"]] == ["HHMMH"]
    assert d["runs"][0]["sindy"]["mse"] == pytest.approx(d["test"]["sindy"]["mse"])
    # κ is the least-squares slope Δθ = κ Δα over the quasi-static, valid frames of the
    # three training runs (Model 1, Eq. 2), recomputed here from the runs themselves
    dth, tilt = [], []
    for name in ("HHLLL", "HHLHL", "HHMML"):
        run = prepare_mocap_run(mocap_dir / f"{name}.npz")
        for j in range(4):
            m = run.quasi_static & np.isfinite(run.theta[:, j])
            if np.isfinite(run.theta0[j]):
                dth.append(run.theta[m, j] - run.theta0[j])
                tilt.append(run.tilt[m, j])
    dth, tilt = np.concatenate(dth), np.concatenate(tilt)
    kappa, *_ = np.linalg.lstsq(tilt[:, None], dth, rcond=None)
    assert d["kappa"] == d["model1"]["kappa"]
    assert d["kappa"] == pytest.approx(float(kappa[0]), rel=1e-9)
    assert d["model1"]["n_samples"] == tilt.size
    assert d["model1"]["rmse_rad"] == pytest.approx(
        np.sqrt(np.mean((dth - kappa[0] * tilt) ** 2)), rel=1e-9)
    assert png.stat().st_size > 10_000 and d["plot"]["run"] == "HHMMH"


def _errors(values: dict[str, tuple[float, int]]) -> dict:
    from fosplan.evaluation.amplitude import Errors

    return {m: Errors(mse, 0.0, n) for m, (mse, n) in values.items()}


def test_run_bootstrap_interval_and_lead() -> None:
    from fosplan.evaluation.amplitude import run_bootstrap

    # SINDy better than every baseline on every run: every resample says so
    runs = [{"run": f"r{i}", **_errors({"sindy": (0.001 * (i + 1), 100),
                                        "mean": (0.002 * (i + 1), 100),
                                        "ridge": (0.0015 * (i + 1), 100),
                                        "gboost": (0.003 * (i + 1), 100)})}
            for i in range(6)]
    b = run_bootstrap(runs, n_bootstrap=500, seed=0)
    assert b["n_runs"] == 6
    # pooled SINDy MSE = mean of 0.001..0.006 = 0.0035; its interval holds it
    lo, hi = b["mse"]["sindy"]
    assert 0.001 <= lo < 0.0035 < hi <= 0.006
    for m in ("mean", "ridge", "gboost"):
        assert b["sindy_minus"][m]["p_sindy_better"] == 1.0
        assert b["sindy_minus"][m]["ci"][1] < 0
    assert b["sindy_minus"]["mean"]["mean"] == pytest.approx(0.0035 - 0.007)
    # identical errors: a zero lead and no resample in which SINDy is better
    same = [{"run": "a", **_errors({m: (0.002, 50) for m in MODELS})},
            {"run": "b", **_errors({m: (0.004, 70) for m in MODELS})}]
    b = run_bootstrap(same, n_bootstrap=200, seed=1)
    assert b["sindy_minus"]["ridge"]["mean"] == pytest.approx(0.0, abs=1e-15)
    assert b["sindy_minus"]["ridge"]["p_sindy_better"] == 0.0


def test_term_stability_counts_and_jaccard() -> None:
    from fosplan.evaluation.amplitude import term_stability

    s = term_stability([["a", "b"], ["a", "c"], ["a", "b"]])
    assert s["folds"] == 3 and s["active_per_fold"] == [2, 2, 2]
    assert s["terms"][0] == ["a", 1.0] and s["terms"][1] == ["b", pytest.approx(2 / 3)]
    # pairs: {a,b}&{a,c} = 1/3, {a,b}&{a,b} = 1, {a,c}&{a,b} = 1/3
    assert s["jaccard"] == pytest.approx((1 / 3 + 1 + 1 / 3) / 3)


def test_gradient_boosting_baseline_learns_a_nonlinear_map() -> None:
    from fosplan.evaluation.amplitude import GradientBoostingBaseline, MeanBaseline
    from fosplan.models.training import AmplitudeRows

    rng = np.random.default_rng(0)
    n = 2000
    x = rng.uniform(0, 1, (n, 3))
    u = rng.uniform(-1, 1, (n, 4))
    a = 0.1 * np.abs(u[:, 0]) + 0.05 * x[:, 0] ** 2
    rows = AmplitudeRows(x, u, a, np.full(n, "g"), np.zeros(n, dtype=int),
                         np.arange(n, dtype=float), np.zeros(n))
    gb = GradientBoostingBaseline().fit(rows)
    mean = MeanBaseline().fit(rows)
    err = np.mean((gb.predict(rows) - a) ** 2)
    assert err < 0.1 * np.mean((mean.predict(rows) - a) ** 2)


def test_ridge_baseline_chooses_its_penalty_on_held_out_runs() -> None:
    from fosplan.evaluation.amplitude import RidgeBaseline
    from fosplan.models.training import AmplitudeRows

    rng = np.random.default_rng(2)
    n, groups = 1200, np.repeat([f"run{i}" for i in range(6)], 200)

    def rows(a: np.ndarray, u: np.ndarray) -> AmplitudeRows:
        return AmplitudeRows(np.ones((n, 3)), u, a, groups, np.zeros(n, dtype=int),
                             np.arange(n, dtype=float), np.zeros(n))

    u = rng.normal(size=(n, 5))
    exact = RidgeBaseline().fit(rows(0.1 * u[:, 0] - 0.05 * u[:, 3], u))
    assert exact.alpha_ == min(exact.alphas)          # signal without noise: no shrinkage
    # the target is noise plus a run-specific offset the features cannot know:
    # only the strongest penalty avoids fitting it
    offset = np.repeat(rng.normal(0, 0.05, 6), 200)
    noise = RidgeBaseline().fit(rows(offset + rng.normal(0, 0.02, n), rng.normal(size=(n, 40))))
    assert noise.alpha_ >= 1e4


def test_the_command_defaults_are_the_evaluation_defaults() -> None:
    import fosplan.cli.realdata as cli
    import fosplan.evaluation.amplitude as amp

    assert cli.DEFAULT_FEATURES == amp.DEFAULT_FEATURES
    assert cli.DEFAULT_OPTIMIZER == amp.DEFAULT_OPTIMIZER
    assert set(amp.MODEL2_SETTINGS) == {"paper", "inertial"}


def _baseline_rows(n: int = 1500, seed: int = 4):
    from fosplan.models.training import AmplitudeRows

    rng = np.random.default_rng(seed)
    x, u = rng.uniform(0, 1, (n, 3)), rng.normal(size=(n, 12))
    a = 0.1 * np.abs(u[:, 0]) + 0.05 * x[:, 0] ** 2 + rng.normal(0, 0.01, n)
    a[::41] = np.nan
    return AmplitudeRows(x, u, a, np.repeat([f"run{i}" for i in range(5)], n // 5),
                         np.zeros(n, dtype=int), np.arange(n, dtype=float), np.zeros(n))


def test_baselines_equal_their_scikit_learn_fits_on_the_row_major_inputs() -> None:
    """The trees read column-major inputs and the ridge scales its rows once for every
    penalty: both give bit for bit what scikit-learn gives on np.hstack([X, U])."""
    from sklearn.ensemble import HistGradientBoostingRegressor

    from fosplan.evaluation.amplitude import GradientBoostingBaseline, RidgeBaseline

    rows = _baseline_rows()
    train, val = rows.select(rows.t >= 600), rows.select(rows.t < 600)
    fin = train.finite()
    z, z_all = np.hstack([fin.X, fin.U]), np.hstack([rows.X, rows.U])
    ref = HistGradientBoostingRegressor(
        max_iter=200, learning_rate=0.05, max_leaf_nodes=15, min_samples_leaf=40,
        early_stopping=False, random_state=3).fit(z, fin.A)
    gb = GradientBoostingBaseline(random_state=3).fit(train)
    np.testing.assert_array_equal(gb.predict(rows), ref.predict(z_all))
    for held in (val, None):        # penalty chosen on held-out rows, or on group folds
        ridge = RidgeBaseline().fit(train, held)
        pipe = RidgeBaseline._pipe(ridge.alpha_).fit(z, fin.A)
        np.testing.assert_array_equal(ridge.predict(rows), pipe.predict(z_all))
    v = val.finite()
    zv = np.hstack([v.X, v.U])
    mse = {a: np.mean((RidgeBaseline._pipe(a).fit(z, fin.A).predict(zv) - v.A) ** 2)
           for a in RidgeBaseline().alphas}
    assert RidgeBaseline().fit(train, val).alpha_ == min(mse, key=mse.__getitem__)
