"""Run every ``benchmarks/bench_*.py`` and write one Markdown table.

Each module exposes ``run(repeats: int) -> list[dict]`` whose rows carry at least
``benchmark``, ``median_s``, ``min_s`` and ``repeats``; extra keys become a notes
column. All rows of one table come from the same run, so ratios between them are
meaningful; absolute times on a shared 2-core machine are not. A module that defines
``SECTION_TITLE`` (and optionally ``SECTION_TEXT``, Markdown) gets its own section and
table after the main one. The header records the command, the CPU and its BLAS, and at
the start and at the end of the run the load averages (``os.getloadavg``) and a speed
probe (:func:`_speed`): the same two figures on an idle and a loaded, or a faster and a
slower, machine tell the runs apart.

Usage: ``python benchmarks/run.py [--out FILE] [--repeats N] [--only NAME]``
"""

from __future__ import annotations

import argparse
import datetime as _dt
import importlib.util
import logging
import os
import platform
import re
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
logger = logging.getLogger("benchmarks")


def _load(path: Path):
    spec = importlib.util.spec_from_file_location(path.stem, path)
    mod = importlib.util.module_from_spec(spec)
    assert spec.loader is not None
    sys.modules[path.stem] = mod  # dataclasses look their module up by name
    spec.loader.exec_module(mod)
    return mod


def _fmt(x: object) -> str:
    if isinstance(x, float):
        return f"{x:.4g}"
    return str(x)


def _loadavg() -> str:
    try:
        return " / ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:  # not available on this platform
        return "n/a"


def _cpu() -> str:
    """The CPU's model name and the BLAS that numpy calls (library, version, kernels)."""
    model = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:  # not Linux
        pass
    import numpy  # noqa: F401  (loads the BLAS that threadpoolctl reports)

    try:
        from threadpoolctl import threadpool_info

        blas = [i for i in threadpool_info() if i.get("user_api") == "blas"]
    except ImportError:  # threadpoolctl comes with scikit-learn
        blas = []
    # numpy's own (the posterior's products run there), not the first one loaded: by
    # the end of a run scipy, pinocchio and others have loaded theirs too
    mine = [i for i in blas if "numpy" in str(i.get("filepath", ""))] or blas
    if not mine:
        return model
    b = mine[0]
    return (f"{model}; numpy's BLAS {b.get('internal_api')} {b.get('version')}, "
            f"{b.get('architecture')} kernels, {b.get('num_threads')} threads")


def _speed() -> str:
    """A speed probe: a matrix product of the posterior's size and a Python loop.

    The product is (800, 336) @ (336, 336) in float64, as the Model 3 posterior's
    triangular product on its 336 training points, in GFLOP/s (median of 21); the
    loop is ``sum(range(100_000))`` in ns per iteration (median of 21).
    """
    import statistics
    import time

    import numpy as np

    a = np.random.default_rng(0).random((800, 336))
    b = np.random.default_rng(1).random((336, 336))
    gemm, loop = [], []
    for _ in range(21):
        t = time.perf_counter()
        a @ b
        gemm.append(time.perf_counter() - t)
        t = time.perf_counter()
        sum(range(100_000))
        loop.append(time.perf_counter() - t)
    gflops = 2.0 * 800 * 336 * 336 / statistics.median(gemm) / 1e9
    return f"{gflops:.0f} GFLOP/s, {statistics.median(loop) / 100_000 * 1e9:.1f} ns"


#: The start of the name of Table V's planning row (bench_table5_planning.py).
TABLE5_ROW = "Table V planning: 540 plans"
#: The performance targets (docs/performance.md), checked against this run's rows:
#: (what, a pattern the row's name starts with (a regular expression), the figure
#: (``median_s`` or a notes key), the bound, ``"max"`` or ``"min"``, the unit's scale
#: and name).
TARGETS: tuple[tuple[str, str, str, float, str, float, str], ...] = (
    ("Table V planning p95 (540 plans)", TABLE5_ROW, "p95_s", 0.150, "max", 1e3, "ms"),
    ("FOS prediction, 200 waypoints x 4 edges, margin model (default)",
     r"FOSPredictor\.default\(\) for_planning, margin model \(shipped\), 200 waypoints",
     "median_s", 0.001, "max", 1e3, "ms"),
    ("FOS prediction, 200 waypoints x 4 edges, Model 3 GPR mean",
     r"FOSPredictor\.default\(\) for_planning, Model 3 GPR mean, 200 waypoints", "median_s",
     0.001, "max", 1e3, "ms"),
    ("Model 3 posterior mean + std, 800 inputs",
     r"FOSPredictor\.default\(\) Model 3 posterior mean \+ std alone", "median_s", 0.002, "max",
     1e3, "ms"),
    ("`fosplan simulate --campaign training`, end to end",
     r"testbed: fosplan simulate --campaign training \(680 experiments\), fresh process",
     "experiments_per_s", 1000.0, "min", 1.0, "experiments/s"),
)

#: Ratios to the independent anchors: (what, the row's pattern, its notes key).
ANCHOR_RATIOS: tuple[tuple[str, str, str], ...] = (
    ("swing: MuJoCo RK4 time over the testbed kernel's",
     r"anchor swing: MuJoCo [\d.]+ RK4, mj_step", "ratio_to_kernel"),
    ("FOS: embedded GPR mean over scikit-learn's predict",
     "anchor FOS: embedded Model 3 GPR mean, 800", "ratio_to_sklearn"),
    ("FOS: embedded GPR mean + std over scikit-learn's predict",
     r"anchor FOS: embedded Model 3 GPR mean \+ std", "ratio_to_sklearn"),
    ("TOPP-RA: compiled solve over toppra's Seidel solve",
     "anchor TOPP-RA: compiled reachability kernel", "ratio_to_toppra_seidel"),
)


def _find(rows: list[dict], pattern: str) -> dict | None:
    """The first row whose name starts with ``pattern`` (a regular expression)."""
    return next((r for r in rows if re.match(pattern, str(r["benchmark"]))), None)


def _targets(rows: list[dict]) -> str:
    """The targets section: every target's figure in this run, met or missed, and the
    ratios to the anchors (among them Table V's p95 over the bare toppra solve)."""
    t5 = _find(rows, TABLE5_ROW)
    lines = ["## Targets\n", "The performance targets (docs/performance.md), read off the rows of "
             "this run below (a missing row: that module was not run).\n",
             "| target | bound | this run | verdict |", "|---|---|---|---|"]
    for what, start, key, bound, sense, scale, unit in TARGETS:
        r = _find(rows, start)
        value = None if r is None else r.get(key)
        if value is None:
            lines.append(f"| {what} | {'<=' if sense == 'max' else '>='} {bound * scale:g} "
                         f"{unit} | not run | - |")
            continue
        ok = value <= bound if sense == "max" else value >= bound
        lines.append(f"| {what} | {'<=' if sense == 'max' else '>='} {bound * scale:g} {unit} "
                     f"| {value * scale:.4g} {unit} | {'met' if ok else '**missed**'} |")
    if t5 is not None and "mean_duration_s" in t5:
        lines += ["", f"Table V's plans in this run: mean transport time "
                  f"{float(t5['mean_duration_s']):.4f} s, {t5.get('infeasible', '?')} "
                  f"infeasible, refined: {t5.get('refined', '?')} (the planning target "
                  "holds only without a loss of transport time)."]
    lines += ["", "The fifth target, `make demo` on a fresh clone in 3 minutes, "
              "install included, is not a row: it is timed on a fresh clone "
              "(docs/performance.md)."]
    lines += ["", "| ratio in this run | value |", "|---|---|"]
    for what, start, key in ANCHOR_RATIOS:
        r = _find(rows, start)
        if r is not None and key in r:
            lines.append(f"| {what} | {_fmt(float(r[key]))} |")
    bare = _find(rows, "anchor planning: bare toppra")
    if t5 is not None and bare is not None:
        lines.append(f"| Table V planning p95 over one bare toppra solve of tau1 "
                     f"({_fmt(bare['median_s'] * 1e3)} ms) | "
                     f"{_fmt(float(t5['p95_s']) / bare['median_s'])} |")
    return "\n".join(lines) + "\n\n"


def _table(rows: list[dict]) -> str:
    lines = ["| benchmark | median (s) | min (s) | repeats | notes |", "|---|---|---|---|---|"]
    for r in rows:
        notes = ", ".join(f"{k}={_fmt(v)}" for k, v in r.items()
                          if k not in ("benchmark", "median_s", "min_s", "repeats"))
        lines.append(f"| {r['benchmark']} | {_fmt(r['median_s'])} | {_fmt(r['min_s'])} | "
                     f"{r['repeats']} | {notes} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=HERE / "results.md")
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--only", default="", help="run only modules whose name contains this")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    sys.path.insert(0, str(HERE))  # the modules share benchmarks/timing.py
    command = " ".join(["python benchmarks/run.py", *(sys.argv[1:] if argv is None else argv)])
    started, load_start, speed_start = _dt.datetime.now(), _loadavg(), _speed()
    rows: list[dict] = []
    every: list[dict] = []   # the rows of every table, for the targets section
    sections: list[str] = []
    for path in sorted(HERE.glob("bench_*.py")):
        if args.only and args.only not in path.stem:
            continue
        logger.info("running %s", path.name)
        mod = _load(path)
        got = mod.run(repeats=args.repeats)
        every.extend(got)
        title = getattr(mod, "SECTION_TITLE", None)
        if title is None:
            rows.extend(got)
        else:
            text = getattr(mod, "SECTION_TEXT", "").strip()
            sections.append(f"## {title}\n\n" + (f"{text}\n\n" if text else "") + _table(got))
    elapsed = (_dt.datetime.now() - started).total_seconds()
    header = (
        f"# fosplan benchmarks\n\n{started.isoformat(timespec='seconds')}, "
        f"Python {platform.python_version()}, {platform.machine()}, "
        f"{os.cpu_count()} CPUs ({platform.platform()}; {_cpu()}). Command: `{command}` "
        f"({elapsed:.0f} s). Load average (1 / 5 / 15 min) at the start {load_start}, "
        f"at the end {_loadavg()}. Speed probe (a (800, 336) @ (336, 336) product; a "
        f"Python loop, per iteration) at the start {speed_start}, at the end {_speed()}. "
        "The machine is shared: other jobs may have run during "
        "the measurement, so absolute times vary between runs; ratios between rows of "
        f"one run hold better. Medians of {args.repeats} repeats unless a row says "
        "otherwise.\n\n"
    )
    text = header + _targets(every) + "\n".join(([_table(rows)] if rows else []) + sections)
    tmp = args.out.with_suffix(".tmp")
    tmp.write_text(text)
    tmp.replace(args.out)
    sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
