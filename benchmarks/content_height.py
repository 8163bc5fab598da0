"""How the content height alone changes what the models' plans do on the virtual cell.

Usage::

    python benchmarks/content_height.py [--heights 0.084 0.16 0.3 0.45 0.6]
        [--mass 1.6] [--edge 0.065] [--pickups 2] [--repeats 4] [--seed 1]

One package of ``--mass`` kg with ``--edge`` m on all four edges in its Table I
envelope (P17's for the defaults: 1.6 kg, 6.5 cm, whose content is 0.075 m high), its
content made higher and higher. Each height is picked up ``--pickups`` times and planned
on τ1-τ6 by the embedded model as ``fosplan plan --allow-outside-training`` plans it
(the FOS models have no input for the height: the same package of another height gets
nearly the same plan), and each plan executed ``--repeats`` times. Printed per height:
plans, drops in executions, the smallest true margin and the paths that dropped. The
models were trained on contents of 0.026-0.084 m (Table I's shape rule), which is why
``fosplan plan`` refuses a content higher than that (``docs/fos.md``).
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


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--heights", type=float, nargs="+", default=[0.084, 0.16, 0.3, 0.45, 0.6])
    ap.add_argument("--mass", type=float, default=1.6)
    ap.add_argument("--edge", type=float, default=0.065)
    ap.add_argument("--pickups", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=4)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args(argv)
    if args.pickups < 1 or args.repeats < 1:
        ap.error("--pickups and --repeats must be >= 1")
    logging.basicConfig(level=logging.ERROR)
    sweep = Sweep([load_task(t) for t in list_tasks()])
    env = 2.0 * (sweep.half + args.edge)
    for h in args.heights:
        spec = PackageSpec(name="H", mass_kg=args.mass, envelope_m=env,
                           content_m=np.array([env[0] - 0.02, env[1] - 0.02, h]),
                           edge_distances_m=np.full(4, args.edge))
        row = sweep.row(spec, args.pickups, args.repeats, args.seed, args.seed)
        sys.stdout.write(json.dumps({"content_height_m": h, **row}) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
