"""The swing integrator's back ends on the training campaign's transports, one process.

Usage::

    OMP_NUM_THREADS=1 python benchmarks/swing_kernel.py [--n 128] [--repeats 3]

Runs the first ``--n`` transports of the training campaign with ``kernel="numpy"`` and
``kernel="numba"`` (after one warm-up run of each, so that caches and compilation are
excluded), prints the median wall time and experiments per second of each, their ratio
and the largest curvature difference between the two (the kernel keeps the numpy
arithmetic, so it should be at round-off).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

import numpy as np

import fosplan.testbed.cell as cell_module
from fosplan.testbed.campaign import build_campaign, run_experiments
from fosplan.testbed.swing import simulate_swing


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=128)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    specs = [s for s in build_campaign("training") if s.family == "transport"][:args.n]
    times, recs = {}, {}
    for kernel in ("numpy", "numba"):
        def patched(*a, _k=kernel, **kw):
            return simulate_swing(*a, **{**kw, "kernel": _k})

        cell_module.simulate_swing = patched
        run_experiments(specs[:8], 0)  # warm-up: paths, timings, compilation
        runs = []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            recs[kernel] = run_experiments(specs, 0)
            runs.append(time.perf_counter() - t0)
        times[kernel] = statistics.median(runs)
        print(f"{kernel}: {times[kernel]:.3f} s median of {args.repeats}, "
              f"{len(specs) / times[kernel]:.1f} experiments/s", flush=True)
    cell_module.simulate_swing = simulate_swing
    diff = max(float(np.nanmax(np.abs(a.curvature - b.curvature)))
               for a, b in zip(recs["numpy"], recs["numba"], strict=True))
    same = all(a.dropped == b.dropped for a, b in zip(recs["numpy"], recs["numba"], strict=True))
    print(f"ratio numpy / numba: {times['numpy'] / times['numba']:.2f}; max |dtheta| "
          f"{diff:.3g} rad; same drops: {same}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
