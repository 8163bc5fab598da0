"""Model 2 on real runs: leave-one-run-out of several configurations, side by side.

Usage::

    python benchmarks/model2_real.py [--mocap ../shared/data/mocap-rros] [--out FILE.md]
        [--configs paper inertial ...]

Each configuration is a Model 2 feature set with its SINDy settings (``CONFIGS``); for
each, every run is held out in turn, Models 1 and 2 and the three baselines (mean, ridge
with its penalty chosen on a group k-fold of the training runs, gradient boosting) are
fitted on the other runs, and the held-out errors are pooled
(:func:`fosplan.evaluation.amplitude.evaluate_on_mocap`). The table gives the pooled
MSE (rad^2) with its 95 % bootstrap interval over runs, SINDy's lead over each baseline
with its interval, the runs on which SINDy has the lowest MSE, and how stable the active
terms are across folds. Set ``OMP_NUM_THREADS=1`` on a 2-core machine: the fits are
many small solves, and BLAS threads only contend.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from pathlib import Path

import numpy as np

from fosplan.evaluation.amplitude import MODELS, evaluate_on_mocap, prepare_mocap_run

#: name -> (features, envelope, AmplitudeModel parameters on top of MODEL2_SETTINGS)
CONFIGS = {
    "paper": ("paper", "hilbert", {}),
    "inertial": ("inertial", "hilbert", {}),
    "inertial-ensemble": ("inertial", "hilbert", {"optimizer": "ensemble"}),
    "inertial-peaks": ("inertial", "peaks", {}),
    "inertial-stlsq-refit": ("inertial", "hilbert", {"unbias": True}),
}


def row(name: str, ev, seconds: float) -> tuple[str, dict]:
    b = ev.bootstrap
    t = ev.table
    wins = sum(min(MODELS, key=lambda m: r[m].mse) == "sindy" for r in ev.runs)
    cells = [f"{t[m]['test'].mse:.5f} [{b['mse'][m][0]:.5f}, {b['mse'][m][1]:.5f}]"
             for m in MODELS]
    lead = [f"{b['sindy_minus'][m]['mean']:+.5f} [{b['sindy_minus'][m]['ci'][0]:+.5f}, "
            f"{b['sindy_minus'][m]['ci'][1]:+.5f}] p={b['sindy_minus'][m]['p_sindy_better']:.2f}"
            for m in MODELS[1:]]
    st = ev.stability
    line = (f"| {name} | " + " | ".join(cells) + " | " + " | ".join(lead)
            + f" | {wins}/{len(ev.runs)} | {np.mean(st['active_per_fold']):.0f} "
            f"| {st['jaccard']:.2f} | {seconds:.0f} s |")
    return line, {"name": name, "report": ev.to_dict(), "seconds": seconds}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mocap", type=Path, default=Path("../shared/data/mocap-rros"))
    ap.add_argument("--configs", nargs="+", default=list(CONFIGS), choices=list(CONFIGS))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=None, help="Markdown table")
    ap.add_argument("--json", type=Path, default=None, help="full reports")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    if not args.mocap.is_dir():
        print(f"no MoCap runs at {args.mocap}", file=sys.stderr)
        return 2
    runs = [prepare_mocap_run(p) for p in sorted(args.mocap.glob("*.npz"))]
    head = ("| config | " + " | ".join(f"{m} MSE [95 % CI]" for m in MODELS)
            + " | " + " | ".join(f"SINDy - {m}" for m in MODELS[1:])
            + " | SINDy best on | terms | Jaccard | time |")
    lines = [f"Leave-one-run-out over {len(runs)} runs of {args.mocap}, seed {args.seed}.",
             "", head, "|" + "---|" * (head.count("|") - 1)]
    reports = []
    for name in args.configs:
        features, envelope, kw = CONFIGS[name]
        t0 = time.perf_counter()
        ev = evaluate_on_mocap(runs, seed=args.seed, features=features, envelope=envelope,
                               model_kwargs=kw)
        line, rep = row(name, ev, time.perf_counter() - t0)
        lines.append(line)
        reports.append(rep)
        print(line, flush=True)
    text = "\n".join(lines)
    if args.out is not None:
        args.out.write_text(text + "\n")
    if args.json is not None:
        args.json.write_text(json.dumps(reports, indent=1))
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
