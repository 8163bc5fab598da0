"""Compile the numba kernels once, in parallel processes, before the work that needs them.

numba compiles a kernel at its first call, for the types of the arguments it is given,
and caches the machine code on disk (beside the module, in ``__pycache__``), so that a
later process loads it in milliseconds. On a fresh install nothing is cached: the first
``fosplan plan`` then compiles the planning kernels, about 45 s of one core of a 2-core
machine (2026-12-18), and the first campaign the testbed's, about 25 s.

:func:`compile_kernels` runs small real workloads, one per group of kernels
(:data:`GROUPS`), each in its own process: a short campaign on the virtual cell, and a
prediction and a plan with each of the embedded model's FOS models (the demo runs the
latter, :func:`planning_kernels`, beside its training campaign). The kernels are
then compiled for exactly the argument types the library passes them, and cached. A
group whose kernels are all cached takes about its imports and its workload (a few
seconds). ``fosplan compile-kernels`` is the command: for an install whose first plan
must not wait (an image build, a cell's controller before its first shift).

It does not shorten ``make demo`` on a fresh clone: in four alternated runs (2026-12-18,
16:25-16:44) the install followed by the warm-up and the demo took 265 and 277 s, without
the warm-up 263 and 272 s; the demo compiles its kernels while its other process works.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from multiprocessing import get_context
from typing import Final

from fosplan.core.compiled import NUMBA_AVAILABLE
from fosplan.errors import ValidationError

__all__ = ["GROUPS", "KernelWarmup", "compile_kernels", "planning_kernels"]

logger = logging.getLogger(__name__)


def _testbed() -> None:
    """The virtual cell: a pickup, the swing, loads and cup interface of a few
    transports, with and without the vacuum-derating bisection."""
    from fosplan.testbed.campaign import build_campaign, run_experiments

    specs = build_campaign("training")
    # the campaign's first two transports: every transport runs every testbed kernel
    run_experiments(specs[:2], 0, workers=1)
    run_experiments(specs[:1], 0, workers=1, derate=True)


def planning_kernels() -> None:
    """Predict FOS, then plan one refined transport with both FOS models of the embedded
    model: numba compiles (or loads) the prediction and planning kernels and caches them.
    The prediction kernels come first: the demo runs this beside its training campaign,
    and Model 3's training reaches them before Table V reaches the planning ones."""
    import numpy as np
    from threadpoolctl import threadpool_limits

    from fosplan.core.moves import joint_quintic
    from fosplan.models.predictor import FOSPredictor, PackageState
    from fosplan.planning import joint_path, plan
    from fosplan.robot import Robot
    from fosplan.testbed import table_one

    with threadpool_limits(1):
        robot = Robot()
        base = FOSPredictor.default()
        # heavy and curved: the margin model plans by the scaling search, the paper's
        # Model 3 by the re-timing with cuts
        state = PackageState.from_spec(table_one()["P19"], [0.35, 0.35, 0.35, 0.35])
        move = joint_quintic(np.deg2rad([0, 30, 0, -90, 0, 60, 0]),
                             np.deg2rad([20, 40, 0, -80, 0, 60, 0]), 1.0)
        for model in ("margin", "paper"):
            base.with_options(fos_model=model).predict_joint(
                state, move.t, move.q, move.qd, move.qdd, return_std=model == "paper")
        path = joint_path(robot, "tau1").path
        for model in ("margin", "paper"):
            plan(robot, path, base.with_options(fos_model=model).for_planning(state))


#: The groups of kernels, by name: the workload that compiles them. Both reach the
#: kinematics and the trajectory checks; the first to compile one caches it for the
#: other when it comes to it.
GROUPS: Final[dict[str, Callable[[], None]]] = {
    "planning": planning_kernels,
    "testbed": _testbed,
}


def _run_group(name: str) -> float:
    """Run group ``name`` in this process; its wall time, s."""
    t = time.perf_counter()
    GROUPS[name]()
    return time.perf_counter() - t


@dataclass(frozen=True)
class KernelWarmup:
    """What :func:`compile_kernels` did.

    Attributes
    ----------
    seconds : dict of str to float
        Wall time of every group in its process (compilation, loading and the
        workload), s.
    total_s : float
        Wall time of the whole warm-up, s.
    workers : int
        Processes used.
    """

    seconds: dict[str, float]
    total_s: float
    workers: int


def compile_kernels(groups: Sequence[str] | None = None, *, workers: int = 2,
                    progress: Callable[[str, float], None] | None = None) -> KernelWarmup:
    """Compile (or load from numba's cache) every kernel of ``groups``.

    Parameters
    ----------
    groups : sequence of str, optional
        Names in :data:`GROUPS` (a name given twice runs once); default all of them.
    workers : int, default 2
        Processes run at once (1: every group in turn, in new processes all the same,
        so that this process's state cannot leak into a workload).
    progress : callable, optional
        Called as ``progress(group, seconds)`` for every group once it has finished,
        in the order of ``groups``.

    Returns
    -------
    KernelWarmup

    Raises
    ------
    ValidationError
        numba is not installed (the numpy paths need no compilation), no group is
        given, a group is unknown, or ``workers`` is not a positive integer.
    """
    if not NUMBA_AVAILABLE:
        raise ValidationError("numba is not installed: there are no kernels to compile "
                              "(every kernel has a numpy path)")
    # each group once, in the order first given
    names = list(GROUPS) if groups is None else list(dict.fromkeys(groups))
    if not names:
        raise ValidationError(f"no kernel group given; valid: {', '.join(GROUPS)}")
    unknown = [g for g in names if g not in GROUPS]
    if unknown:
        raise ValidationError(f"unknown kernel group(s) {', '.join(map(repr, unknown))}; "
                              f"valid: {', '.join(GROUPS)}")
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValidationError(f"workers = {workers!r} must be a positive integer")
    t0 = time.perf_counter()
    seconds: dict[str, float] = {}
    # "spawn": each group starts from a clean interpreter, whatever this process holds
    with ProcessPoolExecutor(max_workers=min(workers, len(names)),
                             mp_context=get_context("spawn")) as pool:
        futures = {name: pool.submit(_run_group, name) for name in names}
        for name, future in futures.items():
            seconds[name] = future.result()
            logger.info("kernels of %s ready in %.1f s", name, seconds[name])
            if progress is not None:
                progress(name, seconds[name])
    return KernelWarmup(seconds, time.perf_counter() - t0, min(workers, len(names)))
