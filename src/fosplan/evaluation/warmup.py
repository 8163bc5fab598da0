"""Compile the numba kernels once, in parallel processes, before the work that needs them.

numba compiles a kernel at its first call, for the types of the arguments it is given,
and caches the machine code on disk (beside the module, in ``__pycache__``), so that a
later process loads it in milliseconds. On a fresh install nothing is cached: the first
``fosplan plan`` then compiles the planning kernels, about 45 s of one core of a 2-core
machine (2026-12-18), and the first campaign the testbed's, about 25 s.

:func:`compile_kernels` runs small real workloads, one per group of kernels
(:data:`GROUPS`), each in its own process: a short campaign on the virtual cell, and the
planning of one transport with each of the embedded model's FOS models. The kernels are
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

__all__ = ["GROUPS", "KernelWarmup", "compile_kernels"]

logger = logging.getLogger(__name__)


def _testbed() -> None:
    """The virtual cell: a pickup, the swing, loads and cup interface of a few
    transports, with and without the vacuum-derating bisection."""
    from fosplan.testbed.campaign import build_campaign, run_experiments

    specs = build_campaign("training")
    # the two shortest transports of the first package (any of them runs every kernel)
    run_experiments(specs[:2], 0, workers=1)
    run_experiments(specs[:1], 0, workers=1, derate=True)


def _planning(fos_model: str, task_index: int) -> None:
    """One transport planned (re-timing, scaling search, checks) with ``fos_model``, and
    with the paper's model also its posterior std (the lower-bound decision)."""
    from fosplan.evaluation.table5 import package_pickups
    from fosplan.models.predictor import FOSPredictor, PackageState
    from fosplan.planning import joint_path, list_tasks, plan
    from fosplan.robot import Robot
    from fosplan.testbed import VirtualCell, table_one

    robot = Robot()
    pickup = package_pickups(VirtualCell(robot), table_one()["P19"], 1, 0, "P19")[0]
    state = PackageState.from_observation(pickup.observation)
    predictor = FOSPredictor.default().with_options(fos_model=fos_model)
    path = joint_path(robot, list_tasks()[task_index]).path
    result = plan(robot, path, predictor.for_planning(state))
    if fos_model == "paper" and result.trajectory is not None:
        predictor.predict(state, result.trajectory, return_std=True)


def _margin() -> None:
    _planning("margin", 3)


def _paper() -> None:
    _planning("paper", 3)


#: The groups of kernels, by name: the workload that compiles them. The planning groups
#: share the path, limit-check, cut and kinematics kernels; the first to compile one
#: caches it for the other when it comes to it.
GROUPS: Final[dict[str, Callable[[], None]]] = {
    "planning-margin": _margin,
    "testbed": _testbed,
    "planning-paper": _paper,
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
        Names in :data:`GROUPS`; default all of them.
    workers : int, default 2
        Processes run at once (1: every group in turn, in new processes all the same,
        so that this process's state cannot leak into a workload).
    progress : callable, optional
        Called as ``progress(group, seconds)`` as each group finishes.

    Returns
    -------
    KernelWarmup

    Raises
    ------
    ValidationError
        numba is not installed (the numpy paths need no compilation), a group is
        unknown, or ``workers`` is not a positive integer.
    """
    if not NUMBA_AVAILABLE:
        raise ValidationError("numba is not installed: there are no kernels to compile "
                              "(every kernel has a numpy path)")
    names = list(GROUPS) if groups is None else list(groups)
    unknown = [g for g in names if g not in GROUPS]
    if unknown:
        raise ValidationError(f"unknown kernel group(s) {', '.join(map(repr, unknown))}; "
                              f"valid: {', '.join(GROUPS)}")
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValidationError(f"workers = {workers!r} must be a positive integer")
    t0 = time.perf_counter()
    seconds: dict[str, float] = {}
    # "spawn": each group starts from a clean interpreter, whatever this process holds
    with ProcessPoolExecutor(max_workers=min(workers, len(names)) or 1,
                             mp_context=get_context("spawn")) as pool:
        futures = {name: pool.submit(_run_group, name) for name in names}
        for name, future in futures.items():
            seconds[name] = future.result()
            logger.info("kernels of %s ready in %.1f s", name, seconds[name])
            if progress is not None:
                progress(name, seconds[name])
    return KernelWarmup(seconds, time.perf_counter() - t0, min(workers, len(names)))
