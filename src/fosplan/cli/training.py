"""The training workflow behind ``fosplan train``: dataset in, model folder out.

:func:`train_model` reads a dataset, fits Models 1-3 and the FOS threshold
(:func:`fosplan.models.pipeline.fit_predictor`), optionally scores a second dataset as
the paper's Table III, and writes the model folder with its ``report.json``.
"""

from __future__ import annotations

import json
import logging
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, Final

__all__ = ["REPORT_FILE", "train_model"]

logger = logging.getLogger(__name__)

#: The training report written beside the model artifact.
REPORT_FILE: Final = "report.json"


def train_model(
    data: Path,
    out: Path,
    *,
    seed: int = 0,
    conservative_z: float | None = None,
    fos_model: str = "paper",
    evaluation: Path | None = None,
    overwrite: bool = False,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Fit a predictor on a dataset and write it with its report.

    Parameters
    ----------
    data : Path
        Dataset folder of recorded experiments (``fosplan simulate`` or a real cell's).
    out : Path
        Model folder to write: the artifact and :data:`REPORT_FILE`.
    seed : int, default 0
        Seeds the hold-out split, subsampling and the Bayesian optimisation.
    conservative_z : float or None, default None
        Decision rule stored with the model: None for the GPR mean, else the number of
        standard deviations below it (dimensionless).
    fos_model : str, default "paper"
        The model that decides by default (``paper`` or ``margin``).
    evaluation : Path or None, default None
        A second dataset, never used in fitting, scored with both decision rules
        (mean and lower bound) at their chosen thresholds, as the paper's Table III.
    overwrite : bool, default False
        Replace an existing model folder.
    progress : callable or None, default None
        Called with the name of each stage as it starts.

    Returns
    -------
    dict
        The training report (as written to ``out / REPORT_FILE``), with ``data``, the
        optional ``evaluation`` block (without per-experiment rows) and
        ``seconds.total``, the wall time of the whole workflow, s.

    Raises
    ------
    FosplanError
        If a dataset cannot be read, the labels do not allow the requested model, or
        ``out`` exists and ``overwrite`` is False.
    OSError
        If the model folder cannot be written.
    """
    from fosplan.core.io import atomic_write
    from fosplan.data import read_dataset
    from fosplan.models.fos import LOWER_BOUND_Z
    from fosplan.models.pipeline import evaluate_rules, fit_predictor

    def stage(name: str) -> None:
        if progress is not None:
            progress(name)

    t0 = time.perf_counter()
    stage(f"reading {data}")
    recs = list(read_dataset(data).recordings())
    predictor, report = fit_predictor(recs, seed=seed, conservative_z=conservative_z,
                                      fos_model=fos_model, progress=stage)
    del recs
    if evaluation is not None:
        stage(f"Table III on {evaluation}")
        ev_recs = list(read_dataset(evaluation).recordings())
        rules = {rule: (z, report["thresholds"][rule])
                 for rule, z in (("mean", None), ("lower_bound", LOWER_BOUND_Z))}
        report["evaluation"] = {"dataset": str(evaluation)} | evaluate_rules(
            predictor, ev_recs, rules)
        for rule in ("mean", "lower_bound"):
            report["evaluation"][rule].pop("per_experiment")
        del ev_recs
    report["data"] = str(data)
    report["seconds"]["total"] = round(time.perf_counter() - t0, 1)
    predictor.report = report
    stage(f"writing {out}")
    predictor.save(out, overwrite=overwrite)
    with atomic_write(out / REPORT_FILE) as fh:
        fh.write(json.dumps(report, indent=2) + "\n")
    return report
