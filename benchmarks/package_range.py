"""Store the training packages' range in a saved predictor, as ``fosplan train`` does.

Usage::

    python benchmarks/package_range.py --data DATASET --model MODEL_DIR [--seed 0]
        [--holdout-fraction 0.2]

``fosplan train`` stores in the predictor the content heights and edge distances of
its training packages (:class:`fosplan.models.package_range.PackageRange`), which the
planner checks a package against. A predictor saved before it carries none and checks
nothing. This takes the range from the dataset the predictor was trained on, over the
same fitting split as ``fosplan train`` with the same seed and hold-out fraction, and
saves the predictor again with it; its models are not refitted (the saved arrays stay
bit for bit) and the folder's other files (``report.json``) are kept. The embedded
model's range comes from the first step of ``make default-model``::

    fosplan simulate --campaign training --seed 0 --workers 1 --with-generated --derate \\
        --out build/default-model-data
    python benchmarks/package_range.py --data build/default-model-data \\
        --model src/fosplan/models/default
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from pathlib import Path

from fosplan.data import read_dataset
from fosplan.models.package_range import PackageRange
from fosplan.models.pipeline import fit_split
from fosplan.models.predictor import FOSPredictor


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, required=True)
    ap.add_argument("--model", type=Path, required=True)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--holdout-fraction", type=float, default=0.2)
    args = ap.parse_args(argv)
    predictor = FOSPredictor.load(args.model)
    recs = list(read_dataset(args.data).recordings())
    fit, _ = fit_split(recs, args.holdout_fraction, args.seed)
    predictor.package_range = PackageRange.from_specs(r.observation.spec for r in fit)
    # the artifact's own files are replaced, the folder's others (report.json) kept
    with tempfile.TemporaryDirectory(dir=args.model.parent) as tmp:
        predictor.save(Path(tmp) / "model")
        for name in ("arrays.npz", "model.json"):  # the manifest last: it names the arrays
            os.replace(Path(tmp) / "model" / name, args.model / name)
    sys.stdout.write(json.dumps({"model": str(args.model), "fit_recordings": len(fit),
                                 "package_range": predictor.package_range.to_params()})
                     + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
