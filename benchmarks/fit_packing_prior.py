"""Fit the packing prior's concentration to the curvature spread of the paper's Table VI.

Usage: ``python benchmarks/fit_packing_prior.py [--pickups N]``

Table VI gives, per package, the mean ± s.d. of the minimum initial curvature over the
edges of its successful and failed runs. Their pooled s.d. (groups of equal size) is
the spread of repeated pickups of that package. The testbed's spread of a package is
the s.d. of ``min_j θ_j^s(0)`` over pickups drawn from the prior. The fit chooses the
Beta concentration α + β of the packing tightness (mean and edge jitter held) that
minimises the squared spread error over the Table VI packages whose median curvature
the testbed reproduces within 15 % (P8, P19): for P7 the cantilever scaling gives
0.19 rad against the paper's 0.36, and a spread is only comparable at the same
operating point (docs/testbed.md, "Cell priors").
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from fosplan.core import GripperSpec
from fosplan.testbed import PackageInstance, PackagePrior, table_one

#: Table VI of the paper: (mean, s.d.) of the success and failure groups, rad.
TABLE_VI = {"P8": ((0.29, 0.049), (0.40, 0.007)), "P7": ((0.30, 0.027), (0.41, 0.07)),
            "P19": ((0.34, 0.018), (0.42, 0.013))}
GRID = (30, 40, 60, 80, 100, 110, 120, 140, 160, 200, 250)
#: Runs behind each Table VI row (Sec. VI-E).
RUNS = 20


def pooled(groups) -> tuple[float, float]:
    """Mean and s.d. of two equal-size groups pooled together."""
    m = np.array([g[0] for g in groups])
    v = np.array([g[1] ** 2 for g in groups])
    return float(m.mean()), float(np.sqrt(v.mean() + m.var()))


def spread(prior: PackagePrior, name: str, n: int, seed: int) -> tuple[float, float]:
    spec = table_one()[name]
    gripper = GripperSpec.paper_cell()
    rng = np.random.default_rng(seed)
    theta = np.array([PackageInstance(spec, prior.draw(spec, rng), gripper).sag0_rad.min()
                      for _ in range(n)])
    return float(np.median(theta)), float(theta.std(ddof=1))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pickups", type=int, default=2000, help="pickups per package and value")
    args = ap.parse_args(argv)
    paper = {k: pooled(v) for k, v in TABLE_VI.items()}
    fitted = ("P8", "P19")
    sys.stdout.write("| α + β | " + " | ".join(f"{k} median ± s.d. (paper {paper[k][0]:.2f} "
                                               f"± {paper[k][1]:.3f})" for k in TABLE_VI)
                     + " | χ² (P8, P19) |\n|---|" + "---|" * (len(TABLE_VI) + 1) + "\n")
    chi2 = {}
    for c in GRID:
        prior = PackagePrior(tightness_concentration=float(c))
        res = {k: spread(prior, k, args.pickups, seed=7) for k in TABLE_VI}
        chi2[c] = sum(((res[k][1] - paper[k][1]) / (paper[k][1] / np.sqrt(2 * (RUNS - 1))))
                      ** 2 for k in fitted)
        sys.stdout.write(f"| {c} | " + " | ".join(f"{res[k][0]:.3f} ± {res[k][1]:.3f}"
                                                  for k in TABLE_VI)
                         + f" | {chi2[c]:.2f} |\n")
    best = min(chi2, key=chi2.get)
    ok = [c for c in GRID if chi2[c] <= chi2[best] + 1.0]
    sys.stdout.write(f"\nbest α + β on this grid: {best} (χ² {chi2[best]:.2f} over "
                     f"{', '.join(fitted)}); within Δχ² ≤ 1: {ok[0]}-{ok[-1]}\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
