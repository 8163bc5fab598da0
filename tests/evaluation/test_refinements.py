"""Retime vs SQP comparison: plans, executions, summary and its validation."""

from __future__ import annotations

import importlib.util
import json
import math
from pathlib import Path

import numpy as np
import pytest

from fosplan.errors import ValidationError
from fosplan.evaluation.refinements import (
    REFINING_STRATEGIES,
    PlanningPredictor,
    compare_refinements,
    render_markdown,
)
from fosplan.evaluation.table5 import package_pickups
from fosplan.models.predictor import FOSPredictor, PackageState
from fosplan.planning import AccelerationFOS, FOSFunction, joint_path, time_optimal
from fosplan.robot import Robot
from fosplan.testbed import VirtualCell, table_one

THRESHOLD = 1.06
TASK = "tau2"  # the shortest shipped path (0.53 s time-optimal, peak |a_TCP| > 4 m/s^2)
REPEATS, SEED = 2, 3
# P11: a_safe 20 m/s^2, far above the time-optimal tau2's peak: no refinement.
# P19: a_safe 3 m/s^2, below that peak: both strategies must refine.
# P15: FOS 1.0 at rest, below the threshold: no strategy has a plan.
SAFE, REFINED, UNHOLDABLE = "P11", "P19", "P15"
PACKAGES = (SAFE, REFINED, UNHOLDABLE)


class AnalyticPredictor:
    """The predictor duck type over analytic FOS functions, one per package name."""

    def __init__(self, models: dict[str, FOSFunction], threshold: float = THRESHOLD) -> None:
        self.models, self.threshold = models, threshold
        self.states: list[PackageState] = []

    def for_planning(self, state: PackageState) -> FOSFunction:
        self.states.append(state)
        return self.models[state.name]


@pytest.fixture(scope="module")
def robot() -> Robot:
    return Robot()


@pytest.fixture(scope="module")
def predictor(robot: Robot) -> AnalyticPredictor:
    return AnalyticPredictor({
        SAFE: AccelerationFOS.with_safe_limit(robot, 20.0, threshold=THRESHOLD),
        REFINED: AccelerationFOS.with_safe_limit(robot, 3.0, threshold=THRESHOLD),
        UNHOLDABLE: AccelerationFOS(robot, 1.0, fos_rest=1.0),
    })


@pytest.fixture(scope="module")
def result(predictor: AnalyticPredictor) -> dict:
    return compare_refinements(predictor, tasks=(TASK,), packages=PACKAGES,
                               repeats=REPEATS, seed=SEED)


@pytest.fixture(scope="module")
def fast_s(robot: Robot) -> float:
    return time_optimal(joint_path(robot, TASK).path, robot.limits).trajectory.duration


def _row(result: dict, package: str) -> dict:
    (row,) = [r for r in result["rows"] if r["package"] == package]
    return row


def test_the_duck_type_is_the_protocol(predictor: AnalyticPredictor) -> None:
    assert isinstance(predictor, PlanningPredictor)
    assert isinstance(FOSPredictor.default(), PlanningPredictor)


def test_each_package_is_planned_from_its_first_pickup(
        predictor: AnalyticPredictor, result: dict) -> None:
    cell = VirtualCell(Robot())
    seen = {s.name: s for s in predictor.states}
    assert set(seen) == set(PACKAGES)
    for name in PACKAGES:
        first = package_pickups(cell, table_one()[name], REPEATS, SEED, name)[0]
        want = PackageState.from_observation(first.observation)
        np.testing.assert_array_equal(seen[name].theta0, want.theta0)
        assert seen[name].mass_kg == want.mass_kg


def test_feasible_plans_meet_the_threshold_and_are_no_faster_than_time_optimal(
        result: dict, fast_s: float) -> None:
    assert [(r["task"], r["package"]) for r in result["rows"]] == [(TASK, p) for p in PACKAGES]
    assert result["strategies"] == ["retime", "sqp"] and result["reference"] == "retime"
    for row in result["rows"]:
        assert row["fast_s"] == pytest.approx(fast_s, abs=1e-12)
        for s, e in row["strategies"].items():
            if e["status"] != "ok":
                continue
            assert e["min_fos"] >= THRESHOLD, (row["package"], s)
            assert e["meets_threshold"]
            # Not a law for "sqp" (it may leave the path within its tube, and did beat the
            # time-optimal tau6 by 1 % with the embedded model); here the FOS binds far
            # below the time-optimal peak, or the plan is the time-optimal one itself.
            assert e["duration_s"] >= fast_s - 1e-9, (row["package"], s)
            assert e["executions"] == REPEATS and 0 <= e["drops"] <= REPEATS


def test_refinement_runs_exactly_where_the_time_optimal_trajectory_is_unsafe(
        result: dict, fast_s: float) -> None:
    for s in ("retime", "sqp"):
        safe = _row(result, SAFE)["strategies"][s]
        assert safe["status"] == "ok" and not safe["refined"] and safe["iterations"] == 0
        assert safe["duration_s"] == pytest.approx(fast_s, abs=1e-12)
        refined = _row(result, REFINED)["strategies"][s]
        assert refined["status"] == "ok" and refined["refined"]
        assert refined["refined_with"] == s and refined["iterations"] >= 1
        # the time-optimal trajectory violates a_safe = 3 m/s^2: slower than it
        assert refined["duration_s"] > fast_s + 1e-3
        gone = _row(result, UNHOLDABLE)["strategies"][s]
        assert gone["status"] == "infeasible" and "at rest" in gone["reason"]
        assert gone["duration_s"] is None and gone["min_fos"] is None
        assert gone["drops"] is None and gone["executions"] == 0


def test_unrefined_plans_are_identical_across_strategies(result: dict) -> None:
    retime, sqp = (_row(result, SAFE)["strategies"][s] for s in ("retime", "sqp"))
    for key in ("status", "duration_s", "min_fos", "min_fos_time_s", "min_fos_edge",
                "iterations", "refined_with"):
        assert retime[key] == sqp[key], key


def test_summary_counts_equal_the_rows(result: dict) -> None:
    rows = result["rows"]
    assert result["common_feasible"] == 2 and result["common_refined"] == 1
    for s in ("retime", "sqp"):
        m = result["summary"][s]
        es = [r["strategies"][s] for r in rows]
        ok = [e for e in es if e["status"] == "ok"]
        assert m["plans"] == len(rows) == 3
        assert (m["ok"], m["infeasible"]) == (len(ok), len(es) - len(ok)) == (2, 1)
        assert m["refined"] == m["refined_ok"] == sum(e["refined"] for e in es) == 1
        assert m["drops"] == sum(e["drops"] for e in ok)
        assert m["executions"] == REPEATS * len(ok)
        assert m["iterations"] == sum(e["iterations"] for e in es)
        assert m["min_fos"] == min(e["min_fos"] for e in ok) >= THRESHOLD
        assert m["mean_duration_s"] == pytest.approx(
            np.mean([_row(result, p)["strategies"][s]["duration_s"] for p in (SAFE, REFINED)]))
        lat = [e["planning_time_s"] for e in es]
        assert m["planning_time_s"]["median"] == pytest.approx(np.median(lat))
        assert m["planning_time_s"]["max"] == max(lat) >= m["planning_time_s"]["p95"]
    refined = _row(result, REFINED)["strategies"]
    assert result["summary"]["retime"]["duration_ratio"] == 1.0
    assert result["summary"]["sqp"]["duration_ratio"] == pytest.approx(
        refined["sqp"]["duration_s"] / refined["retime"]["duration_s"])
    assert result["summary"]["sqp"]["planning_time_ratio"] == pytest.approx(
        refined["sqp"]["planning_time_s"] / refined["retime"]["planning_time_s"])


def test_a_strategy_does_not_depend_on_the_others(predictor: AnalyticPredictor,
                                                  result: dict) -> None:
    alone = compare_refinements(predictor, tasks=(TASK,), packages=PACKAGES,
                                repeats=REPEATS, seed=SEED, strategies=("retime", "optimized"))
    assert alone["reference"] == "retime"
    for a, b in zip(alone["rows"], result["rows"], strict=True):
        x, y = a["strategies"]["retime"], b["strategies"]["retime"]
        for key in ("status", "duration_s", "min_fos", "iterations", "drops"):
            assert x[key] == y[key], (a["package"], key)
        # "optimized" is "retime" whenever retime converges
        opt = a["strategies"]["optimized"]
        if x["status"] == "ok":
            assert opt["duration_s"] == x["duration_s"]


def test_result_is_json_and_renders(result: dict) -> None:
    back = json.loads(json.dumps(result, allow_nan=False))
    text = render_markdown(back)
    assert text == render_markdown(result) and text.endswith("\n")
    table = [ln for ln in text.splitlines() if ln.startswith(f"| {TASK} |")]
    assert len(table) == len(PACKAGES)
    cells = {ln.split(" | ")[1]: ln.strip("| ").split(" | ") for ln in table}
    # path, package, time-optimal s, then 4 columns per strategy
    assert all(len(c) == 3 + 4 * 2 for c in cells.values())
    assert cells[UNHOLDABLE][3] == "infeasible" and cells[UNHOLDABLE][7] == "infeasible"
    assert cells[REFINED][3].endswith("*") and not cells[SAFE][3].endswith("*")
    assert cells[SAFE][6] == f"{_row(result, SAFE)['strategies']['retime']['drops']}/{REPEATS}"
    assert "| path | package | time-optimal s | retime s |" in text
    assert sum(ln.startswith("- **") for ln in text.splitlines()) == 2
    assert "ratio to retime over the 1 common refined rows" in text


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"strategies": ("retime", "fast")}, r"strategies: 'fast' is not one of \['retime'"),
    ({"strategies": "retime"}, "strategies = 'retime' must be a sequence of names"),
    ({"strategies": ()}, "strategies is empty"),
    ({"packages": ("P11", "P99")}, r"packages: 'P99' is not one of \['P1'"),
    ({"packages": ("P11", "P11")}, r"packages: \['P11'\] given more than once"),
    ({"tasks": ("tau9",)}, r"tasks: 'tau9' is not one of \['tau1'"),
    ({"repeats": 0}, r"repeats = 0 is outside the valid range \[1, inf\]"),
    ({"repeats": 1.5}, "repeats = 1.5 must be an integer >= 1"),
    ({"seed": -1}, r"seed = -1 is outside the valid range \[0, inf\]"),
    ({"sqp_options": [1]}, r"sqp_options = \[1\] must be a mapping"),
])
def test_invalid_arguments_raise(predictor: AnalyticPredictor, kwargs: dict,
                                 match: str) -> None:
    with pytest.raises(ValidationError, match=match):
        compare_refinements(predictor, **{"tasks": (TASK,), "packages": (SAFE,), **kwargs})


def test_invalid_predictors_raise(robot: Robot) -> None:
    with pytest.raises(ValidationError, match="has no for_planning"):
        compare_refinements(object(), tasks=(TASK,))  # type: ignore[arg-type]
    bad = AnalyticPredictor({}, threshold=math.nan)
    with pytest.raises(ValidationError, match="predictor.threshold = nan must be a finite"):
        compare_refinements(bad, tasks=(TASK,))
    with pytest.raises(ValidationError, match="result lacks"):
        render_markdown({"rows": []})


# ------------------------------------------------------------------ the real model


@pytest.mark.slow
def test_real_model_refinements_meet_the_threshold(fast_s: float) -> None:
    predictor = FOSPredictor.default().with_options(conservative_z=None)
    res = compare_refinements(predictor, tasks=(TASK,), packages=("P19",), repeats=1)
    for e in res["rows"][0]["strategies"].values():
        if e["status"] == "ok":
            assert e["min_fos"] >= predictor.active_threshold
            assert e["duration_s"] >= fast_s - 1e-9


@pytest.mark.slow
def test_benchmark_script_writes_both_files(tmp_path: Path) -> None:
    script = Path(__file__).resolve().parents[2] / "benchmarks" / "compare_refinements.py"
    spec = importlib.util.spec_from_file_location("compare_refinements_script", script)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    md, js = tmp_path / "r.md", tmp_path / "r.json"
    assert mod.main(["--tasks", "tau1", "--packages", "P11", "--repeats", "1",
                     "--out", str(md), "--json", str(js)]) == 0
    res = json.loads(js.read_text())
    assert res["rule"] == "mean" and res["conservative_z"] is None
    assert [(r["task"], r["package"]) for r in res["rows"]] == [("tau1", "P11")]
    assert "| tau1 | P11 |" in md.read_text()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.json", "r.md"]  # no temp files


def test_refining_strategies_are_planner_strategies() -> None:
    from fosplan.planning import STRATEGIES

    assert set(REFINING_STRATEGIES) <= set(STRATEGIES)
