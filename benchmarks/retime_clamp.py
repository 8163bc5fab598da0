"""How often Table V's re-timing sees Model 2's amplitude at its clamp, and how it ends.

Usage::

    python benchmarks/retime_clamp.py [--model DIR] [--fos-model paper|margin] [--seed 1]

Plans Table V's 540 pickups (τ1-τ6 × P11-P19 × 10, strategy "optimized") with a
predictor (default: the embedded one) and counts, over every FOS evaluation the planner
makes, those in which Model 2's predicted amplitude reaches the largest value the
predictor lets it take (its training maximum, ``amp_max``) on some sample and edge. It
prints how the plans ended (the strategy that won and the re-timing's status) and,
per ending, the share of such evaluations. The FOS function is wrapped, not changed:
the plans are the planner's own.
"""

from __future__ import annotations

import argparse
import collections
import sys
from pathlib import Path

import numpy as np

from fosplan.evaluation.table5 import EVALUATION_PACKAGES, package_pickups
from fosplan.models.predictor import FOSPredictor, PackageState, PlannerFOS
from fosplan.planning import joint_path, list_tasks, plan
from fosplan.robot import Robot
from fosplan.testbed import VirtualCell, table_one


class CountingFOS:
    """A planner FOS function that counts its calls and those with a clamped amplitude."""

    def __init__(self, inner: PlannerFOS, amp_max: float) -> None:
        self.inner, self.amp_max = inner, amp_max
        self.threshold, self.history_s = inner.threshold, inner.history_s
        self.note, self.refusal = inner.note, inner.refusal
        self.calls = self.clamped = 0

    def __call__(self, t: np.ndarray, q: np.ndarray, qd: np.ndarray,
                 qdd: np.ndarray) -> np.ndarray:
        p = self.inner.predictor.predict_joint(self.inner.state, t, q, qd, qdd)
        self.calls += 1
        self.clamped += bool((p.features[..., 1] >= self.amp_max * (1 - 1e-9)).any())
        return p.fos

    def at_rest(self, q: np.ndarray, q_reference: np.ndarray | None = None) -> np.ndarray:
        return self.inner.at_rest(q, q_reference)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", type=Path, default=None,
                    help="predictor folder (default: the embedded model)")
    ap.add_argument("--fos-model", choices=("paper", "margin"), default=None)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args(argv)
    pred = FOSPredictor.default() if args.model is None else FOSPredictor.load(args.model)
    if args.fos_model is not None:
        pred = pred.with_options(fos_model=args.fos_model)
    amp_max = float(pred.amplitude.amplitude_max_)
    robot, specs = Robot(), table_one()
    cell = VirtualCell(robot)
    ends: dict[tuple[str, str], list[int]] = collections.defaultdict(lambda: [0, 0, 0])
    for task in list_tasks():
        path = joint_path(robot, task).path
        for name in EVALUATION_PACKAGES:
            for pk in package_pickups(cell, specs[name], 10, args.seed, name):
                fos = CountingFOS(pred.for_planning(PackageState.from_observation(
                    pk.observation)), amp_max)
                res = plan(robot, path, fos)
                key = (res.refined_with or "unrefined",
                       "-" if res.refinement is None else res.refinement.status.name)
                row = ends[key]
                row[0] += 1
                row[1] += fos.calls
                row[2] += fos.clamped
    print(f"model {args.model or 'embedded'}, fos_model {pred.fos_model}, seed {args.seed}, "
          f"amplitude clamp {amp_max:.4g} rad")
    print("| plan from | re-timing | plans | FOS evaluations | with the amplitude clamped |")
    print("|---|---|---|---|---|")
    for (won, status), (n, calls, clamped) in sorted(ends.items(), key=lambda kv: -kv[1][0]):
        share = f"{100 * clamped / calls:.0f} %" if calls else "-"
        print(f"| {won} | {status} | {n} | {calls} | {clamped} ({share}) |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
