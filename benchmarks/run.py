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

        blas = [i for i in threadpool_info() if i.get("user_api") == "blas"][:1]
    except ImportError:  # threadpoolctl comes with scikit-learn
        blas = []
    if not blas:
        return model
    b = blas[0]
    return (f"{model}; BLAS {b.get('internal_api')} {b.get('version')}, "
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
    sections: list[str] = []
    for path in sorted(HERE.glob("bench_*.py")):
        if args.only and args.only not in path.stem:
            continue
        logger.info("running %s", path.name)
        mod = _load(path)
        got = mod.run(repeats=args.repeats)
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
    text = header + "\n".join(([_table(rows)] if rows else []) + sections)
    tmp = args.out.with_suffix(".tmp")
    tmp.write_text(text)
    tmp.replace(args.out)
    sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
