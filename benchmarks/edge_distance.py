"""Short edge distances on the virtual cell: symmetric, and beside a long pair of edges.

Usage::

    python benchmarks/edge_distance.py [--masses 1.2 1.6] [--pickups 2] [--repeats 3]
        [--seed 7]

Packages in Table I's shape rule (750 kg/m^3 in the envelope less 10 mm a side, the
content at most 0.084 m high, the training packages' highest) with l_x and l_y of
6.5 / 6.5, 5 / 5, 4 / 4, 3 / 3 cm and 10.25 / 5, 10.25 / 4, 10.25 / 3, 11 / 3.4 cm, planned
on τ1-τ6 and six generated paths (``generated_tasks(6, 2031)``) by the embedded model as
``fosplan plan --allow-outside-training`` plans them (the training packages' edge
distances are 6.5-10.25 cm, equal on all four edges), every plan executed ``--repeats``
times. Printed per package: executions, drops, the smallest true margin and the paths
that dropped (``docs/fos.md``, "Packages unlike every training package").
"""

from __future__ import annotations

import argparse
import json
import logging
import sys

import numpy as np
from shape_sweep import Sweep  # benchmarks/shape_sweep.py

from fosplan.core import PackageSpec
from fosplan.planning.task import list_tasks, load_task
from fosplan.robot import Robot
from fosplan.testbed.campaign import generated_tasks

#: (l_x, l_y) pairs, m.
EDGE_PAIRS = ((0.065, 0.065), (0.05, 0.05), (0.04, 0.04), (0.03, 0.03),
              (0.1025, 0.05), (0.1025, 0.04), (0.1025, 0.03), (0.11, 0.034))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--masses", type=float, nargs="+", default=[1.2, 1.6])
    ap.add_argument("--pickups", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--seed", type=int, default=7)
    args = ap.parse_args(argv)
    if args.pickups < 1 or args.repeats < 1:
        ap.error("--pickups and --repeats must be >= 1")
    logging.basicConfig(level=logging.ERROR)
    sweep = Sweep([load_task(t) for t in list_tasks()]
                  + list(generated_tasks(6, 2031, robot=Robot())))
    for mass in args.masses:
        for lx, ly in EDGE_PAIRS:
            env = 2.0 * (sweep.half + np.array([lx, ly]))
            foot = env - 0.02
            height = min(mass / (750.0 * foot[0] * foot[1]), 0.084)
            spec = PackageSpec(name="L", mass_kg=mass, envelope_m=env,
                               content_m=np.array([foot[0], foot[1], height]),
                               edge_distances_m=np.array([lx, ly, lx, ly]))
            row = sweep.row(spec, args.pickups, args.repeats, args.seed, 3)
            sys.stdout.write(json.dumps({"mass_kg": mass, "l_x_m": lx, "l_y_m": ly,
                                         "content_height_m": round(height, 4), **row})
                             + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
