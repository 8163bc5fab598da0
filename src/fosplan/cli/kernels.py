"""``fosplan compile-kernels``: compile (or load) every numba kernel once, in parallel.

The work is :func:`fosplan.evaluation.warmup.compile_kernels`: after an install, so that
the first plan or campaign does not compile them.
"""

from __future__ import annotations

import json
import logging
from typing import Annotated

import typer

from fosplan.cli.common import JsonOption, reports_errors

__all__ = ["compile_kernels"]

logger = logging.getLogger(__name__)

#: Processes of the warm-up: one per group of kernels.
MAX_KERNEL_WORKERS = 2


@reports_errors()
def compile_kernels(
    workers: Annotated[int, typer.Option(
        help=f"Processes at once, 1 to {MAX_KERNEL_WORKERS}.")] = 2,
    group: Annotated[list[str] | None, typer.Option(
        help="A group of kernels (repeatable; default both): planning, testbed.")] = None,
    as_json: JsonOption = False,
) -> None:
    """Compile the numba kernels once, so that the first plan or campaign does not.

    numba compiles each kernel at its first call and caches it on disk; this runs a
    short campaign, and a prediction and a plan per FOS model, in parallel processes to
    fill the cache (about 40 s on a fresh install of a 2-core machine).
    """
    from fosplan.errors import ValidationError
    from fosplan.evaluation.warmup import compile_kernels as warm

    if not 1 <= workers <= MAX_KERNEL_WORKERS:
        raise ValidationError(f"--workers {workers} is outside the valid range "
                              f"[1, {MAX_KERNEL_WORKERS}] (processes)", field="--workers")
    res = warm(group or None, workers=workers,
               progress=None if as_json else
               lambda name, s: typer.echo(f"  {name}: {s:.1f} s", err=True))
    if as_json:
        typer.echo(json.dumps({"seconds": res.seconds, "total_s": res.total_s,
                               "workers": res.workers}, indent=2))
        return
    typer.echo(f"kernels ready in {res.total_s:.1f} s ({res.workers} processes)")
