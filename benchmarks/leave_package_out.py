"""Would a threshold chosen on the training data have caught drops of unseen packages?

Refits Model 3 (the calibration of E and the GPR) once per training package with that
package left out, Models 1-2 taken from the embedded model, and prints, for the
left-out package, its drops and the largest predicted minimum FOS (GPR mean and lower
bound) among them: the threshold the left-out package would have needed. Everything
else follows :func:`fosplan.models.pipeline.fit_predictor` (the same hold-out split,
critical points, near-failure calibration experiments and synthetic pool).

Usage: ``python benchmarks/leave_package_out.py --data DATASET [--n-iter 8]`` with a
``fosplan simulate --campaign training`` dataset.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from fosplan.data import read_dataset
from fosplan.models import pipeline
from fosplan.models.critical import critical_point, near_failure
from fosplan.models.fos import LOWER_BOUND_Z
from fosplan.models.fos_calibration import calibrate_proportional, min_fos
from fosplan.models.predictor import FOSPredictor


def _critical(fsets: list) -> list[np.ndarray]:
    out = []
    for f in fsets:
        if f.dropped:
            try:
                out.append(critical_point(f.t, f.features[..., 0], f.features[..., 1],
                                          f.features[..., 2], f.features[:, 0, 3],
                                          f.drop_time_s, 0.25))
            except ValueError:
                continue
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", required=True, help="training-campaign dataset folder")
    ap.add_argument("--n-iter", type=int, default=8, help="Bayesian optimisation steps")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    recs = list(read_dataset(args.data).recordings())
    base = FOSPredictor.default()
    fit_idx, _ = pipeline._split(recs, 0.2, args.seed)
    fsets = [pipeline.recording_features(recs[i], base.static, base.amplitude)
             for i in fit_idx]
    print(f"{'left out':8} {'exp.':>5} {'drops':>5}  max FOS of a drop: mean / lower bound")
    for pkg in sorted({f.group[0] for f in fsets}, key=lambda p: int(p[1:])):
        train = [f for f in fsets if f.group[0] != pkg]
        test = [f for f in fsets if f.group[0] == pkg]
        nf = near_failure([f.group for f in train], np.array([f.speed for f in train]),
                          np.array([f.dropped for f in train]), per_group=2)
        calib = sorted(set(nf.failed.tolist()) | set(nf.survived.tolist()))
        pool = np.concatenate([f.features.reshape(-1, 4) for f in train if not f.dropped])
        cal = calibrate_proportional(np.asarray(_critical(train)), pool,
                                     [(train[i].features, train[i].dropped) for i in calib],
                                     n_iter=args.n_iter, probe=(pipeline.PAPER_E,),
                                     random_state=args.seed)
        drop = np.array([f.dropped for f in test])
        mean = np.array([float(np.min(cal.model.predict(f.features))) for f in test])
        lower = min_fos(cal.model, [f.features for f in test], z=LOWER_BOUND_Z)
        worst = (f"{mean[drop].max():.3f} / {lower[drop].max():.3f}" if drop.any() else "-")
        print(f"{pkg:8} {len(test):>5} {int(drop.sum()):>5}  {worst}", flush=True)
    print(f"{time.perf_counter() - t0:.0f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
