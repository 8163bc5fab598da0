"""Plans for packages that are not Table I's, executed on the virtual cell.

Usage::

    python benchmarks/novel_packages.py [--model MODEL] [--packages 24] [--paths 4]
        [--repeats 3] [--seed 11] [--spread table|wide] [--only-out-of-range]
        [--out novel.json]

Table I's packages share one shape rule (:func:`fosplan.testbed.table_spec`: the same
edge distance l on all four edges, a content of 750 kg/m^3 filling the envelope less
10 mm a side). This draws ``--packages`` other ones from ``numpy.random.default_rng(seed)``,
every other one *in range* (mass and edge distances inside Table I's ranges) and the
others *out of range*:

- mass U(1.15, 1.8) kg in range, U(1.0, 2.4) kg out of range (Table I: 1.15-1.8 kg);
- edge distances l_x (edges 1, 3) and l_y (edges 2, 4), each U(0.065, 0.1025) m in
  range, U(0.05, 0.12) m out of range (Table I: 0.065-0.1025 m, equal on all edges);
  an out-of-range draw that falls inside both ranges is drawn again;
- the content's seam margin U(5, 20) mm a side and its density U(500, 1000) kg/m^3,
  which give its height.

``--spread wide`` draws the out-of-range packages farther out: mass U(0.4, 3.5) kg, l
U(0.03, 0.16) m, seam margin U(3, 30) mm and density U(200, 1500) kg/m^3 (contents up
to about 0.7 m high); ``--only-out-of-range`` draws every package out of range. Each is
picked up once; every FOS model plans τ1-τ6
and ``--paths`` generated transport tasks (``generated_tasks(n, 1000 + seed)``, not
the training campaign's) from the pickup's observation, as ``fosplan plan`` does,
and every feasible plan is executed ``--repeats`` times with fresh execution noise.
The counts of plans, refusals (with their reasons), executions and drops come out
per decision and range class: the paper's Model 3 as published (GPR mean), as
``fosplan plan`` runs it (the mean, the lower bound for a package beyond the training
range, a refusal for a content taller or an edge distance shorter than every training
package's: ``FOSPredictor.for_planning``), its lower bound, and the margin model, as
``fosplan plan`` runs it and with such packages planned all the same
(``--allow-outside-training``). The
planner's rule is to plan safely or to refuse with a reason, never to plan fast and
drop.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np

from fosplan.core import GripperSpec, PackageSpec
from fosplan.errors import ValidationError
from fosplan.models.predictor import FOSPredictor, PackageState, PlannerFOS
from fosplan.planning import joint_path, plan
from fosplan.planning.task import list_tasks, load_task
from fosplan.robot import Robot
from fosplan.testbed import VirtualCell
from fosplan.testbed.campaign import generated_tasks
from fosplan.testbed.catalogue import TABLE_ONE_EDGE_DISTANCES_M, TABLE_ONE_MASSES_KG

#: Table I's ranges: masses (training and evaluation) and edge distances.
MASS_RANGE_KG = (min(min(v) for v in TABLE_ONE_MASSES_KG.values()),
                 max(max(v) for v in TABLE_ONE_MASSES_KG.values()))
EDGE_RANGE_M = (min(TABLE_ONE_EDGE_DISTANCES_M), max(TABLE_ONE_EDGE_DISTANCES_M))
#: z of the lower-bound rule mean - z std (``fosplan plan --decision lower-bound``).
LOWER_BOUND_Z = 1.645


def _in_range(mass: float, lx: float, ly: float) -> bool:
    return (MASS_RANGE_KG[0] <= mass <= MASS_RANGE_KG[1]
            and all(EDGE_RANGE_M[0] <= v <= EDGE_RANGE_M[1] for v in (lx, ly)))


#: Out-of-range draws (mass kg, edge distance m, seam margin m, density kg/m^3) of the
#: two spreads: "table", near Table I's ranges, and "wide".
SPREADS = {"table": ((1.0, 2.4), (0.05, 0.12), (0.005, 0.020), (500.0, 1000.0)),
           "wide": ((0.4, 3.5), (0.03, 0.16), (0.003, 0.030), (200.0, 1500.0))}


def draw_package(name: str, rng: np.random.Generator, gripper: GripperSpec,
                 inside: bool, spread: str = "table") -> PackageSpec:
    """One package drawn as the module's docstring says, in range or out of it."""
    masses, edges, margins, densities = SPREADS[spread if not inside else "table"]
    while True:
        if inside:
            mass = float(rng.uniform(*MASS_RANGE_KG))
            lx, ly = rng.uniform(*EDGE_RANGE_M, size=2)
        else:
            mass = float(rng.uniform(*masses))
            lx, ly = rng.uniform(*edges, size=2)
        if _in_range(mass, lx, ly) is inside:
            break
    margin = float(rng.uniform(*margins))
    density = float(rng.uniform(*densities))
    half = np.abs(gripper.cup_positions_m[:, :2]).max(axis=0)
    env = 2.0 * (half + np.array([lx, ly]))
    foot = env - 2.0 * margin
    height = mass / (density * foot[0] * foot[1])
    try:
        return PackageSpec(name=name, mass_kg=mass, envelope_m=env,
                           content_m=np.array([foot[0], foot[1], height]),
                           edge_distances_m=np.array([lx, ly, lx, ly]))
    except ValidationError:  # e.g. a content higher than 0.8 m: not a package, draw again
        return draw_package(name, rng, gripper, inside, spread)


def _reason_kind(reason: str) -> str:
    """The reason of a refusal without its numbers (the text before the first colon
    after the task name)."""
    text = reason.split(": ", 1)[-1]
    return "".join(c for c in text.split(":")[0] if not c.isdigit()).strip()[:80]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", type=Path, default=None)
    ap.add_argument("--packages", type=int, default=24)
    ap.add_argument("--paths", type=int, default=4)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--seed", type=int, default=11)
    ap.add_argument("--spread", choices=sorted(SPREADS), default="table")
    ap.add_argument("--only-out-of-range", action="store_true",
                    help="draw every package out of range, none in range")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    if args.packages < 1 or args.paths < 0 or args.repeats < 1:
        ap.error("--packages and --repeats must be >= 1, --paths >= 0")
    logging.basicConfig(level=logging.WARNING)
    t0 = time.perf_counter()
    robot = Robot()
    cell = VirtualCell(robot)
    base = FOSPredictor.load(args.model) if args.model else FOSPredictor.default()
    tasks = [load_task(t) for t in list_tasks()]
    tasks += list(generated_tasks(args.paths, 1000 + args.seed, robot=robot))
    paths = [joint_path(robot, t).path for t in tasks]
    rng = np.random.default_rng(args.seed)
    inside = [k % 2 == 0 and not args.only_out_of_range for k in range(args.packages)]
    drawn = [(draw_package(f"N{k}", rng, cell.gripper, i, args.spread), i)
             for k, i in enumerate(inside)]
    picks = [cell.pickup(spec, np.random.default_rng([args.seed, k]))
             for k, (spec, _) in enumerate(drawn)]
    # a cloud with too few points in an edge's strip gives no θ^s(0): the cell would
    # re-image the package; here it is left out and counted
    states, unimaged = [], []
    for (spec, _), pick in zip(drawn, picks, strict=True):
        try:
            states.append(PackageState.from_observation(pick.observation))
        except ValidationError as exc:
            states.append(None)
            unimaged.append(f"{spec.name}: {exc}")
    summary: dict[str, dict[str, object]] = {}
    # (name, FOS model, z, guarded, allowed): the paper's method as published, without
    # the switch to the lower bound beyond the training range nor the refusal of a
    # package unlike the training packages, runs beside the others; the margin model
    # also with such packages planned (allow_outside_training)
    configs = [("paper as published", "paper", None, False, False),
               ("paper", "paper", None, True, False),
               ("paper lower bound", "paper", LOWER_BOUND_Z, True, False),
               ("margin", "margin", None, True, False),
               ("margin, outside training allowed", "margin", None, True, True)]
    for name, fos_model, z, guarded, allowed in configs:
        predictor = base.with_options(fos_model=fos_model, conservative_z=z,
                                      allow_outside_training=allowed)
        bind = predictor.for_planning if guarded else (
            lambda s, p=predictor: PlannerFOS(p, s))
        runs, trajs, rows = [], [], []
        for (spec, inside), pick, state in zip(drawn, picks, states, strict=True):
            if state is None:
                continue
            for task, path in zip(tasks, paths, strict=True):
                res = plan(robot, path, bind(state))
                rows.append({"package": spec.name, "in_range": inside, "task": task.name,
                             "ok": res.ok, "reason": res.reason,
                             "duration_s": res.duration_s if res.ok else None})
                if res.ok:
                    for _ in range(args.repeats):
                        runs.append((pick, len(rows) - 1))
                        trajs.append(res.trajectory)
        ex = cell.run_batch([p for p, _ in runs], trajs, args.seed) if runs else []
        for (_, row), e in zip(runs, ex, strict=True):
            r = rows[row]
            r.setdefault("drops", 0)
            r.setdefault("margins", [])
            r["drops"] += int(e.recording.dropped)
            r["margins"].append(float(e.truth.margin))
        for label, inside in (("in range", True), ("out of range", False)):
            sel = [r for r in rows if r["in_range"] is inside]
            ok = [r for r in sel if r["ok"]]
            margins = [m for r in ok for m in r["margins"]]
            summary[f"{name}, {label}"] = {
                "packages": sum(1 for (_, i), st in zip(drawn, states, strict=True)
                                if i is inside and st is not None),
                "plans": len(sel), "feasible": len(ok), "refused": len(sel) - len(ok),
                "executions": len(margins), "drops": sum(r["drops"] for r in ok),
                "smallest_true_margin": min(margins) if margins else None,
                "mean_duration_s": float(np.mean([r["duration_s"] for r in ok])) if ok
                else None,
                "refusals": dict(Counter(_reason_kind(r["reason"]) for r in sel
                                         if not r["ok"]).most_common(4)),
            }
        if args.out:
            for r in rows:
                r["fos_model"] = name
            summary.setdefault("_rows", []).extend(rows)  # type: ignore[union-attr]
    detail = summary.pop("_rows", None)
    sys.stdout.write(json.dumps({"seed": args.seed, "spread": args.spread,
                                 "unimaged": unimaged, "paths": len(tasks),
                                 "repeats": args.repeats, "results": summary,
                                 "seconds": round(time.perf_counter() - t0, 1)}, indent=1)
                     + "\n")
    if args.out:
        args.out.write_text(json.dumps({"summary": summary, "rows": detail}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
