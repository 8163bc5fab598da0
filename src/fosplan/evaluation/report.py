"""``fosplan evaluate``: every table of the FOS predictor's evaluation for a trained model.

Writes ``OUT/evaluation.json`` (all figures) and ``OUT/report.md`` (the tables next to
the paper's). Tables:

* III: predicted safe / unsafe against survived / dropped on a freshly simulated
  evaluation campaign (P11-P19), for the GPR mean and its lower confidence bound;
* IV: success counts of trajectories chosen in each predicted-FOS band
  (:func:`~fosplan.evaluation.fos.table_four`);
* beyond the paper: mean versus lower bound on packages outside the training range
  (:func:`~fosplan.evaluation.fos.conservative_study`).
"""

from __future__ import annotations

import json
import logging
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, Final

from fosplan.core.io import atomic_write
from fosplan.evaluation.fos import conservative_study, table_four
from fosplan.models.pipeline import evaluate_predictor
from fosplan.models.predictor import FOSPredictor

__all__ = ["PAPER_TABLE_III", "evaluate_model", "render_markdown"]

logger = logging.getLogger(__name__)

#: Table III of the paper (percent of 627 evaluation experiments at threshold 1.06).
PAPER_TABLE_III: Final = {"safe_and_survived": 53.9, "safe_but_dropped": 0.0,
                          "unsafe_but_survived": 24.7, "unsafe_and_dropped": 21.3,
                          "f1": 0.81, "threshold": 1.06}
CELLS: Final = ("safe_and_survived", "safe_but_dropped", "unsafe_but_survived",
                "unsafe_and_dropped")


def evaluate_model(
    model_dir: str | Path,
    out: str | Path,
    *,
    seed: int = 1,
    repeats: int = 10,
    workers: int | None = None,
    stage: Callable[[str], None] = lambda name: None,
) -> dict[str, Any]:
    """Regenerate the evaluation tables of a trained model; write OUT/evaluation.json, report.md.

    Parameters
    ----------
    model_dir : path
        Artifact written by ``fosplan train``.
    out : path
        Output folder (created).
    seed : int
        Seeds the evaluation campaign and every testbed execution (use another seed
        than the training campaign's).
    repeats : int
        Executions per trajectory in Tables IV and the conservative study.
    """
    from fosplan.testbed.campaign import run_campaign

    t0 = time.perf_counter()
    predictor = FOSPredictor.load(model_dir)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    thresholds = predictor.report.get("thresholds", {})
    res: dict[str, Any] = {"model": str(model_dir), "seed": seed, "repeats": repeats,
                           "decision": "mean" if predictor.conservative_z is None
                           else "lower_bound", "conservative_z": predictor.conservative_z,
                           "training": {k: predictor.report.get(k) for k in
                                        ("model1", "model2", "model3", "thresholds")}}
    stage("Table III: evaluation campaign on the virtual cell")
    recs = run_campaign("evaluation", seed, workers=workers)
    res["table_iii"] = {}
    for rule, z in (("mean", None), ("lower_bound", predictor.conservative_z or 1.645)):
        thr = float(thresholds.get(rule, predictor.threshold))
        ev = evaluate_predictor(predictor.with_options(conservative_z=z, threshold=thr), recs)
        ev.pop("per_experiment")
        res["table_iii"][rule] = ev
    del recs
    stage("Table IV: trajectories per predicted-FOS band")
    mean_pred = predictor.with_options(conservative_z=None,
                                       threshold=float(thresholds.get("mean", 1.06)))
    res["table_iv"] = table_four(mean_pred, repeats=repeats, seed=seed)
    stage("Beyond the paper: mean vs lower bound outside the training range")
    res["conservative"] = conservative_study(
        mean_pred, repeats=repeats, seed=seed, z=predictor.conservative_z or 1.645)
    res["seconds"] = round(time.perf_counter() - t0, 1)
    with atomic_write(out / "evaluation.json") as fh:
        fh.write(json.dumps(res, indent=2) + "\n")
    with atomic_write(out / "report.md") as fh:
        fh.write(render_markdown(res))
    return res


def _pct(conf: dict[str, Any], n: int) -> str:
    return " | ".join(f"{100.0 * conf[c] / n:.1f} % ({conf[c]})" for c in CELLS)


def render_markdown(res: dict[str, Any]) -> str:
    """The evaluation tables as Markdown, each next to the paper's figures."""
    lines = ["# FOS predictor evaluation", "",
             f"Model `{res['model']}`, seed {res['seed']}, {res['repeats']} executions per "
             "trajectory. Regenerate with `fosplan evaluate --model MODEL --out DIR "
             f"--seed {res['seed']}`.", ""]
    m3 = (res.get("training") or {}).get("model3") or {}
    if m3:
        lines += [f"Calibrated E = [{', '.join(f'{e:.2f}' for e in m3['E'])}] for "
                  "[θ, A, L_l, L_a]; the paper: [0.28, 1, 0.73, 1.04].", ""]
    lines += ["## Table III: predicted safe vs outcome (evaluation campaign)", "",
              "| decision | threshold | safe & survived | safe but dropped | unsafe but survived "
              "| unsafe & dropped | F1 |", "|---|---|---|---|---|---|---|"]
    for rule, ev in res["table_iii"].items():
        c = ev["confusion"]
        lines.append(f"| {rule} | {ev['threshold']:.2f} | {_pct(c, ev['experiments'])} | "
                     f"{c['f1']:.2f} |")
    p = PAPER_TABLE_III
    lines += [f"| paper (mean) | {p['threshold']:.2f} | " + " | ".join(
        f"{p[c]:.1f} %" for c in CELLS) + f" | {p['f1']:.2f} |", ""]
    t4 = res["table_iv"]
    lines += ["## Table IV: successes per predicted-FOS band", "",
              f"Threshold {t4['threshold']:.2f}; each cell: successes / executions (limit "
              "scaling, predicted minimum FOS).", "",
              "| package | path | FOS < 1 | 1 <= FOS < threshold | FOS >= threshold |",
              "|---|---|---|---|---|"]
    for c in t4["cells"]:
        def cell(v: dict[str, Any] | None) -> str:
            if v is None:
                return "n/a"
            return (f"{v['successes']}/{v['repeats']} (×{v['factor']:.2f}, "
                    f"{v['predicted_min_fos']:.2f})")
        lines.append(f"| {c['package']} | {c['task']} | {cell(c['below_1'])} | "
                     f"{cell(c['between'])} | {cell(c['above_threshold'])} |")
    s = t4["summary"]
    lines += ["| **all** | | " + " | ".join(
        f"{s[b]['successes']}/{s[b]['executions']}" for b in
        ("below_1", "between", "above_threshold")) + " |", ""]
    cs = res["conservative"]
    lines += ["## Beyond the paper: mean vs lower confidence bound outside the training range",
              "", f"Fastest uniform scaling predicted safe (threshold {cs['threshold']:.2f}) "
              f"by the GPR mean and by mean − {cs['z']}·std; drops / executions.", "",
              "| package | path | mean: drops (×scale, s) | lower bound: drops (×scale, s) |",
              "|---|---|---|---|"]
    for r in cs["rows"]:
        def cc(v: dict[str, Any] | None) -> str:
            if v is None:
                return "no safe scaling"
            return f"{v['drops']}/{v['repeats']} (×{v['factor']:.2f}, {v['duration_s']:.2f} s)"
        lines.append(f"| {r['package']} | {r['task']} | {cc(r['mean'])} | "
                     f"{cc(r['lower_bound'])} |")
    sm = cs["summary"]
    lines += ["| **all** | | " + " | ".join(
        f"{sm[k]['drops']}/{sm[k]['executions']}" for k in ("mean", "lower_bound")) + " |", ""]
    return "\n".join(lines) + "\n"
