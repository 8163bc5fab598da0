"""Table III for the paper's Model 3 and the margin model on evaluation campaigns.

Usage: ``python benchmarks/table3_models.py [--model MODEL] [--seeds 1 2]``

For every seed, runs the evaluation campaign on the virtual cell (P11-P19, never seen in
training) and counts, for each model at its own threshold, the experiments predicted
safe that survived / dropped and predicted unsafe that survived / dropped, with F1.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path

import numpy as np

from fosplan.models.fos_calibration import confusion
from fosplan.models.pipeline import evaluate_predictor
from fosplan.models.predictor import FOSPredictor, PackageState
from fosplan.testbed.campaign import run_campaign


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", type=Path, default=None)
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2])
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    predictor = FOSPredictor.load(args.model) if args.model else FOSPredictor.default()
    paper = predictor.with_options(fos_model="paper")
    margin = predictor.with_options(fos_model="margin")
    out = []
    for seed in args.seeds:
        recs = run_campaign("evaluation", seed)
        ev = evaluate_predictor(paper, recs)
        mins = np.array([margin.predict_motion(PackageState.from_observation(r.observation),
                                               r.t, r.tcp).min_fos for r in recs])
        drops = np.array([r.dropped for r in recs])
        row = {"seed": seed, "experiments": len(recs), "dropped": int(drops.sum()),
               "paper": {"threshold": paper.active_threshold, **ev["confusion"]},
               "margin": {"threshold": margin.active_threshold,
                          **confusion(mins, drops, margin.active_threshold)}}
        out.append(row)
        sys.stdout.write(json.dumps(row) + "\n")
        sys.stdout.flush()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
