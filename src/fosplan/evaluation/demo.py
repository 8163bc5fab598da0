"""The end-to-end demo: simulate, train, plan, execute, and report against the paper.

``fosplan demo`` (and ``make demo``) with no arguments:

1. simulates the training campaign on the virtual cell (P1-P10, seed 0);
2. trains Models 1-3 and the threshold from those recordings only;
3. builds the evaluation report (:func:`~fosplan.evaluation.report.build_report`):
   Tables II-VI next to the paper's, planning τ1-τ6 for every pickup of P11-P19 (in
   background processes while Tables III-IV are computed; Table II, which needs the
   recordings only, starts in its own process as soon as the campaign is simulated,
   while the models are fitted) and executing the plans on
   the virtual cell, with figures; the study beyond the paper on packages outside the
   training range is left to ``fosplan evaluate``, to keep the demo within minutes;
4. when the real MoCap recordings are found beside the repository, adds Model 1 on
   them (computed in its own process from the start when ``workers > 1``).

``--quick`` skips the training (it uses the embedded default model, trained the same
way) and builds reduced tables, for a first look in under a minute.
"""

from __future__ import annotations

import contextlib
import json
import logging
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from fosplan.core.io import atomic_write
from fosplan.data.mocap import find_mocap_dir, list_mocap_runs

__all__ = ["DemoResult", "run_demo"]

logger = logging.getLogger(__name__)


@dataclass
class DemoResult:
    """What the demo measured, and the files it wrote."""

    figures: dict[str, Any] = field(default_factory=dict)
    files: list[Path] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)


def _shared_mocap_dir() -> Path | None:
    found = find_mocap_dir()
    return found if found is not None and found.is_dir() else None


def _model1_job(paths: list[str]) -> dict[str, Any]:
    """Model 1 on the real runs at ``paths`` (in a worker: BLAS on one thread)."""
    from threadpoolctl import threadpool_limits

    from fosplan.evaluation.realdata import model1_on_runs

    with threadpool_limits(1):
        return model1_on_runs([Path(p) for p in paths]).to_dict()


def _submit(stack: contextlib.ExitStack, fn: Callable[..., Any], *args: Any) -> Any:
    """``fn(*args)`` in a one-process pool that ``stack`` shuts down; its future."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    from fosplan.evaluation.table5 import lower_priority, stop_pool

    pool = ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn"),
                               initializer=lower_priority)

    def stop(exc_type: object, *exc: object) -> bool:
        # a failed demo does not wait for work whose result it will not use
        stop_pool(pool, kill=exc_type is not None)
        return False

    stack.push(stop)
    return pool.submit(fn, *args)


def run_demo(
    out_dir: Path,
    *,
    quick: bool = False,
    mocap_dir: Path | None = None,
    seed: int = 0,
    workers: int = 1,
    stage: Callable[[str], None] = lambda name: None,
) -> DemoResult:
    """Run the demo and write ``out_dir/report.md`` with its figures.

    Parameters
    ----------
    out_dir : Path
        Output folder (created).
    quick : bool
        Use the embedded model and reduced tables (under a minute).
    mocap_dir : Path, optional
        Folder of real recordings; found beside the repository when omitted.
    seed : int
        Training campaign and training seed; the evaluation uses ``seed + 1``.
    workers : int
        Processes for the campaign simulation and the Table V planning.
    stage : callable
        Called with the name of each stage as it starts (progress display).
    """
    from fosplan.evaluation.report import BackgroundTableTwo, build_report
    from fosplan.models.predictor import FOSPredictor

    out_dir = Path(out_dir)
    # Check the real recordings before hours of work: an empty folder is an error.
    mocap_dir = mocap_dir or _shared_mocap_dir()
    runs = list_mocap_runs(mocap_dir) if mocap_dir is not None else None
    out_dir.mkdir(parents=True, exist_ok=True)
    res = DemoResult()
    training = None
    table_two = None
    chosen = (None if runs is None else
              [p for p in runs if p.stem in ("HHHLM", "HHLLL")] if quick else runs)
    side = contextlib.ExitStack()  # background work that outlives the report
    model1_real = None
    if chosen is not None and workers > 1:
        # Model 1 on the real recordings needs nothing else: in its own process from now
        model1_real = _submit(side, _model1_job, [str(p) for p in chosen])
    if not quick and workers > 1:
        from fosplan.evaluation.warmup import planning_kernels

        # the kernels of the later stages, compiled once: on a fresh checkout each
        # process would compile them again
        _submit(side, planning_kernels)
    stack = contextlib.ExitStack()
    with side, stack:  # the background work ends with them, also on an error
        # One BLAS and OpenMP thread here, as in every side process: the processes
        # already fill the cores (two threads each only spin against one another: about
        # 16 CPU-s more and 7 s longer on 2 cores), and the trained models do not depend on
        # the machine's core count (the sums keep one order, as for the embedded model).
        from threadpoolctl import threadpool_limits

        stack.enter_context(threadpool_limits(1))
        if quick:
            stage("embedded default model (quick: no training)")
            predictor = FOSPredictor.default()
            name = "embedded default (fosplan/models/default)"
        else:
            from fosplan.models.pipeline import fit_predictor
            from fosplan.testbed.campaign import run_campaign

            stage("training campaign on the virtual cell (P1-P10)")
            training = run_campaign("training", seed, workers=workers)
            if workers > 1:
                # Table II needs the recordings only: on the second core while the models fit
                stage("Table II: started in a background process")
                table_two = stack.enter_context(BackgroundTableTwo(seed))
            stage("training Models 1-3 and the threshold")
            predictor, _ = fit_predictor(training, seed=seed, progress=stage)
            predictor.save(out_dir / "model", overwrite=True)
            res.files.append(out_dir / "model")
            name = str(out_dir / "model")
        report = build_report(predictor, out_dir, training=training, seed=seed + 1,
                              repeats=3 if quick else 10, quick=quick, model_name=name,
                              workers=workers, out_of_range=False, table_two=table_two,
                              stage=stage)
        del training
        res.figures.update(report)
        res.files += [out_dir / "report.md", out_dir / "evaluation.json"]
        res.files += [Path(p) for p in report.get("figures", {}).values()]
        if chosen is not None:
            stage("Model 1 on the real MoCap runs" + (" (background process)"
                                                      if model1_real is not None else ""))
            if model1_real is not None:
                m1 = model1_real.result()
            else:
                from fosplan.evaluation.realdata import model1_on_runs

                m1 = model1_on_runs(chosen).to_dict()
    if chosen is None:
        res.skipped.append("real MoCap recordings not found: Model 1 on real runs skipped")
    else:
        res.figures["model1_real"] = {**m1["model1"],
                                      "kappa_world_referenced": m1["kappa_world_referenced"],
                                      "runs": len(chosen), "paper": m1["paper"]}
        m = res.figures["model1_real"]
        with (out_dir / "report.md").open("a") as fh:
            fh.write(f"\n## Model 1 on {len(chosen)} real MoCap runs\n\n"
                     "| | fosplan | paper |\n|---|---|---|\n"
                     f"| κ (θ against the suction face) | {m['kappa']:.3f} "
                     f"[{m['kappa_ci'][0]:.3f}, {m['kappa_ci'][1]:.3f}] | - |\n"
                     f"| κ (θ against the world horizontal) | "
                     f"{m['kappa_world_referenced']:.3f} | {m['paper']['kappa']} |\n"
                     f"| RMSE (rad) | {m['rmse_rad']:.4f} | {m['paper']['rmse_rad']} |\n")
    for s in res.skipped:
        with (out_dir / "report.md").open("a") as fh:
            fh.write(f"\n- skipped: {s}\n")
    with atomic_write(out_dir / "evaluation.json") as fh:
        fh.write(json.dumps(res.figures, indent=2, default=float) + "\n")
    return res
