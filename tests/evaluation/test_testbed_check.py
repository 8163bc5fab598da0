"""fosplan testbed-check: its figures are consistent with the runs they summarise."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest
from typer.testing import CliRunner

from fosplan.cli import app
from fosplan.errors import ValidationError
from fosplan.evaluation.testbed_check import CHECK_FACTORS, PAPER_TESTBED
from fosplan.evaluation.testbed_check import testbed_check as run_check


@pytest.fixture(scope="module")
def small() -> dict:
    # one translation path with a rise (drops at full speed on the paper prior), few
    # pickups: the structure and the consistency rules, not the paper's figures
    return run_check(tasks=["tau2"], repeats=3, hold_poses=3, spread_pickups=6, seed=3)


def test_paths_report_a_consistent_factor_search(small: dict) -> None:
    row = small["paths"]["tau2"]
    curve = row["curve"]
    factors = [c["factor"] for c in curve]
    assert factors == list(CHECK_FACTORS[: len(factors)])        # fastest first, no gaps
    assert curve[0]["factor"] == 1.0 and row["fast_drops"] == curve[0]["drops"]
    assert row["fast_s"] == pytest.approx(curve[0]["duration_s"])
    durations = [c["duration_s"] for c in curve]
    assert all(a < b for a, b in itertools.pairwise(durations))  # slower
    for c in curve:
        assert c["drops"] == sum(c["drops_by_package"].values())
        assert 0 <= c["drops"] <= 9 * 3
    # the conservative factor: every factor from it down held, the one above dropped
    f = row["conservative_factor"]
    assert f is not None
    k = factors.index(f)
    assert all(c["drops"] == 0 for c in curve[k:])
    assert k == 0 or curve[k - 1]["drops"] > 0
    assert row["conservative_s"] == pytest.approx(curve[k]["duration_s"])
    # the search ends after three holding factors in a row
    assert len(curve) - k >= 3 or factors[-1] == CHECK_FACTORS[-1]
    assert row["fast_unsafe"] == (row["fast_drops"] > 0 or row["fast_min_margin"] < 1.06)
    # the rest check covers every Table I package
    assert row["rest_pickups"] == 19 * 3
    assert row["unholdable_share"] == pytest.approx(row["unholdable_pickups"] / (19 * 3))
    assert (row["unholdable_pickups"] > 0) == (row["min_static_margin"] < 1.0)


def test_spread_and_paper_figures(small: dict) -> None:
    spread = small["packing_spread_rad"]
    assert set(spread) == {f"P{k}" for k in range(1, 20)}
    for name, row in spread.items():
        assert row["pickups"] == 6
        assert 0 < row["median_rad"] < 1.0 and row["sd_rad"] > 0, name
        # the cloud estimate (Eq. 1) tracks the true sag within the camera's noise
        assert abs(row["observed_median_rad"] - row["median_rad"]) < 0.05, name
    # heavier and longer overhangs sag more (Eq. P3): P19 over P11 at the median
    assert spread["P19"]["median_rad"] > spread["P11"]["median_rad"]
    paper = small["paper"]["packing_spread_rad"]
    # pooled s.d. of Table VI's two equal groups, by hand for P19:
    # sqrt(mean(0.018², 0.013²) + var(0.34, 0.42)) = sqrt(0.0002465 + 0.0016)
    assert paper["P19"] == pytest.approx(np.sqrt(0.0002465 + 0.0016), abs=1e-3)
    assert small["paper"]["table5"] == PAPER_TESTBED["table5"]
    assert small["prior"]["name"] == "paper"


def test_the_stress_prior_is_harsher_at_rest() -> None:
    # the same pickups held still on tau5 (45 deg tilt): the stress world demands more
    kw = dict(tasks=["tau5"], repeats=2, hold_poses=4, spread_pickups=3, seed=5)
    paper = run_check(prior="paper", **kw)["paths"]["tau5"]
    stress = run_check(prior="stress", **kw)["paths"]["tau5"]
    assert stress["min_static_margin"] < paper["min_static_margin"]


def test_bad_arguments_are_refused() -> None:
    with pytest.raises(ValidationError, match="valid: paper, stress"):
        run_check(prior="gentle")
    with pytest.raises(ValidationError, match="repeats"):
        run_check(repeats=0)
    with pytest.raises(ValidationError, match="unknown task"):
        run_check(tasks=["tau9"], spread_pickups=2, repeats=1)
    res = CliRunner().invoke(app, ["testbed-check", "--prior", "gentle"])
    words = " ".join(res.output.replace("│", " ").split())  # typer's wrapped usage box
    assert res.exit_code == 2 and "is not one of 'paper', 'stress'" in words


def test_json_output_of_the_command(monkeypatch: pytest.MonkeyPatch) -> None:
    import fosplan.evaluation.testbed_check as tc

    calls = {}

    def fake(**kw):
        calls.update(kw)
        return {"prior": {"name": kw["prior"]}, "paths": {}, "packing_spread_rad": {},
                "ablation": {}, "paper": {}, "elapsed_s": 0.0}

    monkeypatch.setattr(tc, "testbed_check", fake)
    res = CliRunner().invoke(app, ["testbed-check", "--json", "--seed", "4", "--prior",
                                   "stress", "--repeats", "2"])
    assert res.exit_code == 0, res.output
    assert json.loads(res.output)["prior"]["name"] == "stress"
    assert calls["seed"] == 4 and calls["repeats"] == 2
