"""Table V protocol: conservative and oracle searches, plans per pickup."""

from __future__ import annotations

import numpy as np
import pytest

from fosplan.errors import ValidationError
from fosplan.evaluation.table5 import FACTORS, BackgroundPlanning, package_pickups, table_five
from fosplan.models.predictor import FOSPredictor, PackageState
from fosplan.planning import joint_path, load_task, plan
from fosplan.robot import Robot
from fosplan.testbed import VirtualCell, table_one


@pytest.fixture(scope="module")
def predictor() -> FOSPredictor:
    # the GPR mean: the cheaper rule, same protocol
    # the paper's Model 3 (its lower bound is exercised below)
    return FOSPredictor.default().with_options(conservative_z=None, fos_model="paper")


def test_every_pickup_is_planned_from_its_own_observation(predictor: FOSPredictor) -> None:
    packages, repeats, seed = ("P11", "P19"), 2, 5
    res = table_five(predictor, tasks=("tau3",), packages=packages, repeats=repeats, seed=seed)
    assert res["plan_per_pickup"] and res["plans"] == len(packages) * repeats
    assert res["planning_latency_s"]["n"] == res["plans"]
    # replay the plans: same pickups (same seeds), each planned on its own observation
    robot = Robot()
    cell = VirtualCell(robot)
    path = joint_path(robot, load_task("tau3")).path
    for row in res["rows"]:
        picks = package_pickups(cell, table_one()[row["package"]], repeats, seed, row["package"])
        durations = []
        for pk in picks:
            r = plan(robot, path, predictor.for_planning(
                PackageState.from_observation(pk.observation)),
                threshold=predictor.active_threshold)
            if r.trajectory is not None:
                durations.append(r.trajectory.duration)
        assert row["optimized_executions"] == len(durations)
        assert row["infeasible_plans"] == repeats - len(durations)
        # both packages can be carried along tau3 (its conservative scaling holds them)
        assert durations, row
        assert row["optimized_s"] == pytest.approx(np.mean(durations), rel=1e-12)
        assert row["min_fos"] >= predictor.active_threshold
        assert 0 <= row["optimized_drops"] <= len(durations)
        # the oracle is a factor of the search at which this package never dropped, and
        # the path's conservative factor is no faster than any package's oracle
        cons = res["tasks"]["tau3"]["conservative_factor"]
        assert row["oracle_factor"] in FACTORS and cons in FACTORS
        assert cons <= row["oracle_factor"]
    imp = res["improvement_percent"]
    expect = [100 * (r["conservative_s"] - r["optimized_s"]) / r["conservative_s"]
              for r in res["rows"] if r["optimized_s"] and r["conservative_s"]]
    assert imp["n"] == len(expect) == len(packages)
    assert imp["mean"] == pytest.approx(np.mean(expect))
    # the ceilings: every plan time-optimal, every plan at its oracle's scaling; no plan
    # beats the time-optimal one, so no improvement exceeds the first
    ceil = res["improvement_ceiling_percent"]
    rows = [r for r in res["rows"] if r["conservative_s"]]
    assert ceil["fast"] == pytest.approx(np.mean(
        [100 * (r["conservative_s"] - r["fast_s"]) / r["conservative_s"] for r in rows]))
    with_oracle = [r for r in rows if r["oracle_s"]]
    assert with_oracle, "tau3 has a safe scaling for P11 and P19"
    assert ceil["oracle"] == pytest.approx(np.mean(
        [100 * (r["conservative_s"] - r["oracle_s"]) / r["conservative_s"]
         for r in with_oracle]))
    for r in rows:
        assert r["oracle_s"] is None or r["oracle_s"] >= r["fast_s"] - 1e-9
        assert r["optimized_s"] is None or r["optimized_s"] >= r["fast_s"] - 1e-9


def test_one_plan_per_package_executed_with_every_pickup(predictor: FOSPredictor) -> None:
    res = table_five(predictor, tasks=("tau2",), packages=("P12",), repeats=3, seed=5,
                     plan_per_pickup=False)
    (row,) = res["rows"]
    assert row["plans"] == 1 and not res["plan_per_pickup"]
    assert row["optimized_executions"] == (3 if row["optimized_s"] else 0)


def test_planning_in_processes_gives_the_same_table(predictor: FOSPredictor) -> None:
    kw = {"tasks": ("tau3",), "packages": ("P13", "P19"), "repeats": 2, "seed": 4}
    one = table_five(predictor, **kw)
    with BackgroundPlanning(predictor, workers=2, **kw) as bg:
        # started before the call, as the report does, handed to it afterwards
        two = table_five(predictor, background=bg, **kw)
    keys = ("status", "optimized_s", "optimized_drops", "optimized_executions",
            "conservative_s", "oracle_s", "infeasible_plans", "refined_plans")
    assert [{k: r[k] for k in keys} for r in one["rows"]] == \
        [{k: r[k] for k in keys} for r in two["rows"]]
    # the workers run BLAS on one thread: sums in another order, FOS equal to round-off
    assert [r["min_fos"] for r in two["rows"]] == pytest.approx(
        [r["min_fos"] for r in one["rows"]], rel=1e-9)
    with BackgroundPlanning(predictor, workers=1, **kw) as bg, \
            pytest.raises(ValidationError, match="other arguments"):
        table_five(predictor, background=bg, **dict(kw, seed=5))


def test_bad_arguments_are_refused(predictor: FOSPredictor) -> None:
    with pytest.raises(ValidationError, match="repeats = 0"):
        table_five(predictor, repeats=0)
    with pytest.raises(ValidationError, match="workers = 0"):
        table_five(predictor, workers=0)
    with pytest.raises(ValidationError, match="P99"):
        table_five(predictor, packages=("P99",))


def test_factor_predictions_with_and_without_the_bound(predictor: FOSPredictor) -> None:
    from fosplan.evaluation.fos import predict_factors

    robot = Robot()
    obs = VirtualCell(robot).pickup(table_one()["P15"], np.random.default_rng(1)).observation
    state = PackageState.from_observation(obs)
    factors = (0.3, 0.6, 1.0)
    both = predict_factors(predictor, state, "tau2", robot, factors=factors)
    mean_only = predict_factors(predictor, state, "tau2", robot, factors=factors, z=None)
    np.testing.assert_array_equal(both.min_mean, mean_only.min_mean)
    assert np.isnan(mean_only.min_lower).all() and (both.min_lower < both.min_mean).all()
    assert np.all(np.diff(both.durations_s) < 0)   # faster factors, shorter trajectories
