"""Table V of a trained model on several seeds, with its paper or margin FOS model.

Usage::

    python benchmarks/table5_models.py --model MODEL --fos-model margin --seeds 1 2 3 \
        [--prior paper|stress] [--threshold F] [--workers 2] [--out table5.json]

Prints, per seed, the optimized drops and executions, the mean gain over the
path-specific conservative scaling, the gap to the oracle, infeasible plans and the
planning latency, and writes them as JSON (``--out``). Every pickup is planned from its
own observation and executed with it (``fosplan.evaluation.table5``).
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from pathlib import Path

from fosplan.evaluation.table5 import table_five
from fosplan.models.predictor import FOS_MODELS, FOSPredictor


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", type=Path, default=None, help="model folder (default: embedded)")
    ap.add_argument("--fos-model", choices=FOS_MODELS, default=None)
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--prior", default="paper", help="cell prior (paper or stress)")
    ap.add_argument("--threshold", type=float, default=None,
                    help="planning threshold (default: the model's own)")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    predictor = FOSPredictor.load(args.model) if args.model else FOSPredictor.default()
    if args.fos_model or args.threshold is not None:
        predictor = predictor.with_options(fos_model=args.fos_model, threshold=args.threshold)
    rows = []
    for seed in args.seeds:
        t0 = time.perf_counter()
        r = table_five(predictor, seed=seed, workers=args.workers, prior=args.prior)
        row = {"seed": seed, "prior": args.prior, "fos_model": predictor.fos_model,
               "threshold": predictor.active_threshold,
               "optimized_drops": r["optimized_drops"],
               "optimized_executions": r["optimized_executions"],
               "improvement_percent": r["improvement_percent"],
               "oracle_gap_percent": r["oracle_gap_percent"], "infeasible": r["infeasible"],
               "improvement_ceiling_percent": r["improvement_ceiling_percent"],
               "plans": r["plans"], "planning_latency_s": r["planning_latency_s"],
               "tasks": r["tasks"], "seconds": round(time.perf_counter() - t0, 1),
               "drops_by_row": {f"{x['task']} {x['package']}": x["optimized_drops"]
                                for x in r["rows"] if x["optimized_drops"]},
               "infeasible_by_row": {f"{x['task']} {x['package']}": x["infeasible_plans"]
                                     for x in r["rows"] if x["infeasible_plans"]}}
        rows.append(row)
        imp = r["improvement_percent"]
        lat = r["planning_latency_s"]
        sys.stdout.write(
            f"seed {seed} ({predictor.fos_model}, threshold {predictor.active_threshold:g}): "
            f"drops {r['optimized_drops']}/{r['optimized_executions']}, gain "
            f"{imp['mean'] if imp['mean'] is None else round(imp['mean'], 1)} % "
            f"(n {imp['n']}; ceiling {r['improvement_ceiling_percent']['fast']:.1f} % "
            f"time-optimal, {r['improvement_ceiling_percent']['oracle']:.1f} % oracle), "
            f"oracle gap {r['oracle_gap_percent']['mean']}, infeasible "
            f"{r['infeasible']}/{r['plans']}, planning median {1e3 * lat['median']:.1f} ms, "
            f"p95 {1e3 * lat['p95']:.1f} ms, {row['seconds']} s\n")
        sys.stdout.flush()
    if args.out:
        args.out.write_text(json.dumps(rows, indent=2, default=float) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
