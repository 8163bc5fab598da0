"""Model 1 on the real recordings, and the demo's outputs."""

from __future__ import annotations

from pathlib import Path

import pytest

from fosplan.errors import FileFormatError
from fosplan.evaluation.demo import run_demo
from fosplan.evaluation.realdata import model1_on_runs


def test_model1_on_the_two_slow_runs(mocap_dir: Path) -> None:
    d = mocap_dir
    report = model1_on_runs([d / "HHHLM.npz", d / "HHLLL.npz"])
    m = report.model
    assert m.kappa_ci_[0] <= m.kappa_ <= m.kappa_ci_[1]
    # Referencing θ to the world horizontal instead of the suction face adds the tilt
    # itself: κ_world = κ + 1 exactly for a fit through the origin.
    assert report.kappa_world == pytest.approx(m.kappa_ + 1.0, abs=1e-12)
    # The envelope droops towards gravity when an edge rises: θ relative to the tool
    # falls as the tilt grows, so κ (tool-referenced) is negative and |κ| < 1 (a flap
    # stiffer than none at all, softer than rigid).
    assert -1.0 < m.kappa_ < 0.0
    rows = {r["run"]: r for r in report.runs}
    assert rows["HHHLM"]["quasi_static_frames"] > 1000
    assert rows["HHHLM"]["max_quasi_static_tilt_rad"] > 0.5


def test_quick_demo_without_real_data(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import json

    import fosplan.evaluation.demo as demo

    monkeypatch.setattr(demo, "_shared_mocap_dir", lambda: None)
    out = tmp_path / "demo"
    stages: list[str] = []
    res = run_demo(out, quick=True, stage=stages.append)
    report = (out / "report.md").read_text()
    for table in ("Table III", "Table V"):
        assert table in report
    assert "not found" in res.skipped[0] and "skipped" in report
    figs = json.loads((out / "evaluation.json").read_text())
    t5 = figs["table_v"]
    assert {r["task"] for r in t5["rows"]} == {"tau1", "tau6"}
    for r in t5["rows"]:  # every optimized plan meets the threshold, or says why not
        if r["optimized_s"] is not None:
            assert r["min_fos"] >= figs["threshold"], r
        else:
            assert r["min_fos"] is None and "infeasible" in r["status"].lower(), r
            assert r["infeasible_plans"] == r["plans"] and r["reason"], r
    assert (out / "transport-times.png").stat().st_size > 10_000
    assert stages[0].startswith("embedded default model")


def test_demo_with_an_empty_recordings_folder_is_an_error(tmp_path: Path) -> None:
    empty = tmp_path / "none"
    empty.mkdir()
    with pytest.raises(FileFormatError, match="holds no MoCap run"):
        run_demo(tmp_path / "out", mocap_dir=empty)


@pytest.mark.slow
def test_table_two_in_a_worker_equals_table_two_here() -> None:
    # the worker simulates the training campaign again from its seed: the same
    # recordings, so the same Table II as from the demo's own recordings. Both sides run
    # BLAS on one thread, as the demo's processes do: Model 2's fit sums in another
    # order on two threads (its errors then differ in the 16th digit).
    from threadpoolctl import threadpool_limits

    from fosplan.evaluation.report import BackgroundTableTwo, _table_two
    from fosplan.testbed.campaign import run_campaign

    with BackgroundTableTwo(0, quick=True) as bg, threadpool_limits(1):
        here = _table_two(run_campaign("training", 0, workers=2), quick=True)
        there = bg.result()
    for table in (here, there):  # a measured time, not a result
        assert table["sindy"].pop("fit_seconds") > 0
    assert there == here


def test_model1_on_real_runs_in_a_worker_equals_here(mocap_dir: Path) -> None:
    # the demo runs it in its own process from the start (BLAS on one thread there)
    import contextlib

    from fosplan.evaluation.demo import _model1_job, _submit

    paths = [mocap_dir / "HHHLM.npz", mocap_dir / "HHLLL.npz"]
    with contextlib.ExitStack() as stack:
        there = _submit(stack, _model1_job, [str(p) for p in paths]).result()
    here = model1_on_runs(paths).to_dict()
    for key in ("kappa", "rmse_rad"):
        assert there["model1"][key] == pytest.approx(here["model1"][key], rel=1e-9)
    assert there["kappa_world_referenced"] == pytest.approx(here["kappa_world_referenced"],
                                                            rel=1e-9)


def _niceness() -> int:
    import os

    return os.nice(0)


@pytest.mark.skipif(not hasattr(__import__("os"), "nice"), reason="no os.nice on this OS")
def test_side_jobs_run_at_a_lower_priority_than_the_demo():
    import multiprocessing
    import os
    from concurrent.futures import ProcessPoolExecutor

    from fosplan.evaluation.table5 import SIDE_JOB_NICENESS, lower_priority

    with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn"),
                             initializer=lower_priority) as pool:
        child = pool.submit(_niceness).result()
    assert child == min(os.nice(0) + SIDE_JOB_NICENESS, 19)
