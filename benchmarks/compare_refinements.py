"""Retime vs SQP refinement with the embedded FOS model on the virtual cell.

For every path and package (default τ1-τ6 × P11-P19) the transport is planned with
the planner's two FOS-constrained refinements, ``"retime"`` (TOPP-RA with FOS cutting
planes) and ``"sqp"`` (linearised QPs, GOMP-style), from the same observation, and
each feasible plan is executed ``--repeats`` times
(:func:`fosplan.evaluation.refinements.compare_refinements`). The model is the
embedded :meth:`FOSPredictor.default <fosplan.models.predictor.FOSPredictor.default>`
with the decision rule ``--rule``: the GPR mean (``mean``, the default) or its
lower confidence bound (``lower_bound``, the artifact's ``conservative_z``).

Both refinements are warmed up on a small analytic problem first, so that one-off
imports (the SQP's CVXPY) are not in the planning times. The SQP takes seconds to
tens of seconds per refined plan: the full run takes tens of minutes.

Usage::

    python benchmarks/compare_refinements.py [--rule mean|lower_bound] [--tasks tau1,tau2]
        [--packages P11,P19] [--repeats 10] [--seed 2] [--out benchmarks/refinements.md]
        [--json FILE]

Writes the Markdown table to ``--out`` (and the full result to ``--json``), each
atomically; progress goes to stderr.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import logging
import os
import platform
import shlex
import sys
import time
from pathlib import Path

from fosplan.core.io import atomic_write
from fosplan.errors import ValidationError
from fosplan.evaluation.refinements import compare_refinements, render_markdown
from fosplan.evaluation.table5 import EVALUATION_PACKAGES
from fosplan.models.predictor import FOSPredictor
from fosplan.planning import AccelerationFOS, joint_path, plan
from fosplan.robot import Robot

HERE = Path(__file__).resolve().parent
logger = logging.getLogger("benchmarks.compare_refinements")

#: Decision rules of ``--rule``: the predictor's ``conservative_z`` for each.
RULES = ("mean", "lower_bound")


def _names(text: str) -> list[str]:
    return [x.strip() for x in text.split(",") if x.strip()]


def _warm_up(strategies: list[str]) -> None:
    """Plan a short refined transport once per strategy (imports, solver set-up)."""
    robot = Robot()
    path = joint_path(robot, "tau2").path
    fos = AccelerationFOS.with_safe_limit(robot, 3.0)  # binds on tau2 (peak > 4 m/s^2)
    for s in strategies:
        plan(robot, path, fos, strategy=s)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rule", choices=RULES, default="mean",
                    help="decision rule: GPR mean or its lower confidence bound")
    ap.add_argument("--tasks", type=_names, default=None,
                    help="comma-separated task names (default: all shipped tasks)")
    ap.add_argument("--packages", type=_names, default=list(EVALUATION_PACKAGES),
                    help="comma-separated package names (default: P11-P19)")
    ap.add_argument("--repeats", type=int, default=10, help="executions per plan")
    ap.add_argument("--seed", type=int, default=2)
    ap.add_argument("--out", type=Path, default=HERE / "refinements.md",
                    help="Markdown output")
    ap.add_argument("--json", type=Path, default=None, help="JSON output (full result)")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(message)s", stream=sys.stderr)

    predictor = FOSPredictor.default()
    if args.rule == "mean":
        predictor = predictor.with_options(conservative_z=None)
    elif predictor.conservative_z is None:
        ap.error("the embedded model has no conservative_z; --rule lower_bound needs one")
    strategies = ["retime", "sqp"]
    started = time.perf_counter()

    def progress(msg: str) -> None:
        print(f"[{time.perf_counter() - started:7.1f} s] {msg}", file=sys.stderr, flush=True)

    progress("warming up the refinements")
    _warm_up(strategies)
    try:
        res = compare_refinements(predictor, tasks=args.tasks, packages=args.packages,
                                  repeats=args.repeats, seed=args.seed,
                                  strategies=strategies, progress=progress)
    except ValidationError as exc:
        ap.error(str(exc))
    wall = time.perf_counter() - started
    res["rule"] = args.rule
    res["conservative_z"] = predictor.conservative_z
    res["command"] = shlex.join([Path(sys.argv[0]).name, *(sys.argv[1:] if argv is None
                                                           else argv)])
    res["benchmark_wall_time_s"] = wall
    header = (
        f"# Retime vs SQP refinement ({args.rule} rule)\n\n"
        f"{_dt.datetime.now().isoformat(timespec='seconds')}, Python "
        f"{platform.python_version()}, {platform.machine()}, {os.cpu_count()} CPUs; "
        f"`{res['command']}`; wall time {wall:.0f} s.\n\n"
        f"Model: the embedded default, decision rule {args.rule} (conservative_z = "
        f"{predictor.conservative_z}).\n\n"
    )
    text = header + render_markdown(res)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_write(args.out) as fh:
        fh.write(text)
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        with atomic_write(args.json) as fh:
            json.dump(res, fh, indent=2, allow_nan=False)
            fh.write("\n")
    progress(f"wrote {args.out}" + (f" and {args.json}" if args.json else ""))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
