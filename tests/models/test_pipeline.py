"""Fitting the whole predictor from recordings, and scoring it on unseen experiments."""

from __future__ import annotations

import json

import numpy as np
import pytest

from fosplan.errors import ValidationError
from fosplan.models.pipeline import THRESHOLD_GRID, evaluate_predictor, fit_predictor
from fosplan.models.predictor import FOSPredictor
from fosplan.testbed.campaign import build_campaign, run_experiments

#: Small λ grid, row budget and optimisation keep the fit to seconds.
FAST = {"thresholds": (0.002, 0.01), "max_samples": 3000}


@pytest.fixture(scope="module")
def recordings():
    # the heavy, long-overhang packages of the training campaign on the rolling moves
    # (where it drops), plus the slow tilts that Model 1 needs; on the harsher stress
    # prior, whose looser packings give the pipeline enough failures in few experiments
    specs = [s for s in build_campaign("training") if s.package in ("P6", "P9", "P10")
             and (s.family == "static" or "roll" in s.move)]
    recs = run_experiments(specs, seed=0, prior="stress")
    assert sum(r.dropped for r in recs) >= 6
    return recs


@pytest.fixture(scope="module")
def fitted(recordings):
    return fit_predictor(recordings, seed=0, n_iter=3, amplitude_params=FAST,
                         conservative_z=1.645)


def test_report_and_threshold_rule(fitted) -> None:
    predictor, report = fitted
    json.dumps(report)
    assert isinstance(predictor, FOSPredictor)
    ex = report["experiments"]
    assert ex["fit"] + ex["held_out"] == ex["total"] and ex["dropped_held_out"] >= 1
    held = report["held_out"]["lower_bound"]
    assert report["decision"] == "lower_bound" and predictor.conservative_z == 1.645
    cells = ("safe_and_survived", "safe_but_dropped", "unsafe_but_survived",
             "unsafe_and_dropped")
    assert sum(held[c] for c in cells) == ex["held_out"]
    assert held["safe_but_dropped"] + held["unsafe_and_dropped"] == ex["dropped_held_out"]
    # the chosen threshold is the smallest of the grid at which no dropped calibration
    # experiment is predicted safe
    sweep = {r["threshold"]: r for r in report["calibration_sweep"]["lower_bound"]}
    thr = report["threshold"]
    assert sweep[thr]["safe_but_dropped"] == 0
    assert thr >= 1.06
    assert all(sweep[t]["safe_but_dropped"] > 0 for t in THRESHOLD_GRID if 1.06 <= t < thr)
    assert report["model3"]["E"][1] == 1.0 and report["model3"]["critical_points"] >= 2


def test_evaluation_matches_a_direct_prediction(fitted, recordings) -> None:
    predictor, _ = fitted
    recs = recordings[:6]
    ev = evaluate_predictor(predictor, recs, stride=1)
    from fosplan.models.pipeline import _state

    for rec, row in zip(recs, ev["per_experiment"], strict=True):
        p = predictor.predict_motion(_state(rec), rec.t, rec.tcp)
        assert row["min_fos"] == pytest.approx(float(np.min(p.fos)), rel=1e-12)
    assert sum(ev["percent"].values()) == pytest.approx(100.0)


def test_several_rules_at_once_equal_one_rule_at_a_time(fitted, recordings) -> None:
    from fosplan.models.pipeline import evaluate_rules

    predictor, _ = fitted
    recs = recordings[:8]
    rules = {"mean": (None, 1.06), "lb": (1.645, 1.1), "wide": (3.0, 1.0)}
    both = evaluate_rules(predictor, recs, rules)
    for name, (z, thr) in rules.items():
        one = evaluate_predictor(predictor.with_options(conservative_z=z, threshold=thr), recs)
        assert both[name]["confusion"] == one["confusion"]
        np.testing.assert_allclose([r["min_fos"] for r in both[name]["per_experiment"]],
                                   [r["min_fos"] for r in one["per_experiment"]], rtol=1e-12)
    # a wider bound is lower everywhere
    assert all(a["min_fos"] > b["min_fos"] for a, b in zip(
        both["lb"]["per_experiment"], both["wide"]["per_experiment"], strict=True))
    with pytest.raises(ValidationError, match="rules is empty"):
        evaluate_rules(predictor, recs, {})


def test_too_few_failures_is_a_clear_error(recordings) -> None:
    held = [r for r in recordings if not r.dropped][:20]
    with pytest.raises(ValidationError, match="Model 3 needs at least 4 failures"):
        fit_predictor(held)


def test_train_command_writes_artifact_and_report(recordings, tmp_path, monkeypatch) -> None:
    from typer.testing import CliRunner

    import fosplan.models.pipeline as pipeline
    from fosplan.cli import app
    from fosplan.data import write_dataset

    write_dataset(tmp_path / "ds", recordings)
    real = pipeline.fit_predictor
    monkeypatch.setattr(pipeline, "fit_predictor",
                        lambda recs, **kw: real(recs, **kw, n_iter=3, amplitude_params=FAST))
    runner = CliRunner()
    res = runner.invoke(app, ["train", "--data", str(tmp_path / "ds"), "--out",
                              str(tmp_path / "m"), "--json"])
    assert res.exit_code == 0, res.output
    report = json.loads(res.stdout)
    on_disk = json.loads((tmp_path / "m" / "report.json").read_text())
    assert on_disk["threshold"] == report["threshold"] and on_disk["data"] == str(tmp_path / "ds")
    back = FOSPredictor.load(tmp_path / "m")
    # the default decision is the GPR mean (the paper's rule); --decision picks the bound
    assert back.threshold == report["threshold"] and back.conservative_z is None
    assert report["decision"] == "mean"
    res = runner.invoke(app, ["train", "--data", str(tmp_path / "ds"), "--out",
                              str(tmp_path / "lb"), "--decision", "lower-bound"])
    assert res.exit_code == 0, res.output
    assert FOSPredictor.load(tmp_path / "lb").conservative_z == 1.645
    res = runner.invoke(app, ["train", "--data", str(tmp_path / "ds"), "--out",
                              str(tmp_path / "x"), "--decision", "median"])
    assert res.exit_code == 2 and "--decision 'median'" in res.output
    assert not (tmp_path / "x").exists()
    # an existing model folder is not overwritten without --overwrite
    res = runner.invoke(app, ["train", "--data", str(tmp_path / "ds"), "--out",
                              str(tmp_path / "m")])
    assert res.exit_code == 2 and "--overwrite" in res.output
    res = runner.invoke(app, ["train", "--data", str(tmp_path / "none"), "--out",
                              str(tmp_path / "m2")])
    assert res.exit_code == 2 and "none" in res.output and not (tmp_path / "m2").exists()


def test_an_inertial_model_2_flows_through_training_saving_and_prediction(
        recordings, tmp_path) -> None:
    from fosplan.models.amplitude_inputs import INERTIAL_HISTORY
    from fosplan.models.pipeline import _state

    predictor, _ = fit_predictor(recordings, seed=0, n_iter=3,
                                amplitude_params={**FAST, "features": "inertial"})
    assert predictor.amplitude.features == "inertial"
    assert (predictor.n_waypoints, predictor.step_s) == INERTIAL_HISTORY
    assert predictor.amplitude.n_features_u_ == 12 * INERTIAL_HISTORY[0]
    predictor.save(tmp_path / "m")
    back = FOSPredictor.load(tmp_path / "m")
    rec = recordings[0]
    a = predictor.predict_motion(_state(rec), rec.t, rec.tcp).fos
    b = back.predict_motion(_state(rec), rec.t, rec.tcp).fos
    np.testing.assert_array_equal(a, b)
    assert np.isfinite(a).all()


def test_the_fitted_predictor_carries_the_range_of_its_fitting_packages(
        fitted, recordings) -> None:
    from fosplan.models.package_range import PackageRange
    from fosplan.models.pipeline import fit_split

    predictor, report = fitted
    fit, held = fit_split(recordings, 0.2, 0)       # fit_predictor's defaults, seed 0
    assert len(fit) == report["experiments"]["fit"] and len(held) == report["experiments"][
        "held_out"]
    specs = [r.observation.spec for r in fit]
    heights = [s.content_m[2] for s in specs]
    assert predictor.package_range == PackageRange(
        (min(heights), max(heights)),
        (min(min(s.edge_distances_m) for s in specs), max(max(s.edge_distances_m)
                                                           for s in specs)))
    # P6, P9 and P10 (Table I): l of 6.5 and 10.25 cm, P10's 1.8 kg the highest content
    assert predictor.package_range.edge_distance_m == (0.065, 0.1025)
    assert report["package_range"] == predictor.package_range.to_params()


def test_the_training_summary_names_the_package_range(fitted, capsys) -> None:
    from pathlib import Path

    from fosplan.cli.campaign import _print_training_report

    predictor, report = fitted
    _print_training_report({**report, "seconds": {**report["seconds"], "total": 1.0}},
                           Path("model"))
    (h0, h1), (l0, l1) = (predictor.package_range.content_height_m,
                          predictor.package_range.edge_distance_m)
    assert (f"training packages: content height {h0:.4g}-{h1:.4g} m, edge distance "
            f"{l0:.4g}-{l1:.4g} m") in capsys.readouterr().out
