"""The planning workers: a quick lane and a refinement lane, each of ``--workers`` workers.

CPU-bound planning never runs on the event loop. Every plan goes first to the quick
lane, which answers the unrefined ones (a few milliseconds: the time-optimal timing is
cached, one FOS prediction); a plan that needs a refinement (0.5-2 s on Table V) goes on
to the refinement lane. The refinement workers run at a lower priority (niceness +10),
so on a machine with fewer cores than workers a running refinement yields the CPU to a
quick plan instead of queueing it behind itself: one slow refinement does not block the
others. Each worker process builds its own :class:`~fosplan.service.context.CellContext`
(robot, predictor, paths) in its initializer; the processes are started with ``spawn``,
so no state of the service process (threads, sockets) is inherited.

Admission is bounded: a lane takes at most ``max_pending`` requests per worker (running
and queued); beyond, :class:`ServiceBusyError` (503) at once. A request that outlives its
deadline ends with a :class:`ServiceBusyError` (504); a refinement already running
finishes in its worker (it is bounded by its own iteration limits) and its result is
dropped.
"""

from __future__ import annotations

import asyncio
import concurrent.futures as cf
import logging
import multiprocessing
import time
from collections.abc import Callable
from concurrent.futures.process import BrokenProcessPool
from typing import Any, Final

from fosplan.errors import ServiceBusyError
from fosplan.service import jobs
from fosplan.service.context import CellContext
from fosplan.service.settings import ServiceSettings

__all__ = ["REFINE_NICENESS", "Lane", "PlanningPool"]

logger = logging.getLogger(__name__)

#: Niceness added to refinement workers (Linux: 0 normal, 19 lowest).
REFINE_NICENESS: Final = 10


class Lane:
    """One executor of planning workers with bounded admission.

    Parameters
    ----------
    name : str
        "quick" or "refine" (for messages and logs).
    make : callable
        Builds the executor (called again after a worker process died).
    size : int
        Workers.
    max_pending : int
        Requests admitted per worker.
    """

    def __init__(self, name: str, make: Callable[[], cf.Executor], size: int,
                 max_pending: int) -> None:
        self.name = name
        self.size = size
        self.limit = size * max_pending
        self._make = make
        self._executor = make()
        self._pending = 0

    @property
    def pending(self) -> int:
        """Requests admitted and not yet answered."""
        return self._pending

    def submit_all(self, fn: Callable[[], Any]) -> list[Any]:
        """Run ``fn`` once per worker slot (starting every process) and return the results."""
        futures = [self._executor.submit(fn) for _ in range(self.size)]
        return [f.result() for f in futures]

    async def run(self, fn: Callable[..., jobs.JobOutcome], *args: Any,
                  timeout_s: float) -> jobs.JobOutcome:
        """Run ``fn(*args)`` in a worker within ``timeout_s`` seconds.

        Raises
        ------
        ServiceBusyError
            503 when the lane is full or its worker died; 504 past the deadline.
        """
        if self._pending >= self.limit:
            raise ServiceBusyError(f"the {self.name} planning lane is full ({self._pending} "
                                   f"requests for {self.size} workers, limit {self.limit}); "
                                   "retry later", 503)
        self._pending += 1
        future: cf.Future[jobs.JobOutcome] | None = None
        try:
            future = self._executor.submit(fn, *args)
            return await asyncio.wait_for(asyncio.wrap_future(future), timeout=timeout_s)
        except TimeoutError:
            if future is not None:
                future.cancel()  # a queued job is dropped; a running one finishes unseen
            raise ServiceBusyError("planning did not finish within the request timeout "
                                   f"({timeout_s:.3g} s left of the deadline)", 504) from None
        except BrokenProcessPool:
            logger.error("a %s planning worker died; restarting the lane", self.name)
            self._executor.shutdown(wait=False, cancel_futures=True)
            self._executor = self._make()
            raise ServiceBusyError(f"a {self.name} planning worker died while planning; "
                                   "retry", 503) from None
        finally:
            self._pending -= 1

    def shutdown(self) -> None:
        """Stop the workers (queued jobs are dropped)."""
        self._executor.shutdown(wait=True, cancel_futures=True)


class PlanningPool:
    """The quick and the refinement lane of the service.

    Parameters
    ----------
    settings : ServiceSettings
        ``workers`` per lane, ``pool`` ("process" or "thread"), ``max_pending``,
        ``model`` and ``config``.
    context : CellContext, optional
        With ``pool="thread"``: the context the threads share (built when omitted).
    """

    def __init__(self, settings: ServiceSettings, context: CellContext | None = None) -> None:
        self.settings = settings
        self.kind = settings.pool
        n = settings.workers
        if self.kind == "thread":
            jobs.set_context(context if context is not None
                             else CellContext.build(settings.model, settings.config))

            def threads(name: str) -> Callable[[], cf.Executor]:
                return lambda: cf.ThreadPoolExecutor(n, thread_name_prefix=f"fosplan-{name}")

            self.quick = Lane("quick", threads("quick"), n, settings.max_pending)
            self.refine = Lane("refine", threads("refine"), n, settings.max_pending)
        else:
            spawn = multiprocessing.get_context("spawn")
            model = None if settings.model is None else str(settings.model)
            config = None if settings.config is None else str(settings.config)

            def processes(niceness: int) -> Callable[[], cf.Executor]:
                return lambda: cf.ProcessPoolExecutor(
                    n, mp_context=spawn, initializer=jobs.init_worker,
                    initargs=(model, config, niceness))

            self.quick = Lane("quick", processes(0), n, settings.max_pending)
            self.refine = Lane("refine", processes(REFINE_NICENESS), n, settings.max_pending)
        self.info: dict[str, Any] = {}
        self.pids: list[int] = []

    def start(self) -> dict[str, Any]:
        """Start every worker, wait until each has built and warmed its context.

        Returns
        -------
        dict
            What :func:`fosplan.service.jobs.worker_ready` reports (paths, model).

        Raises
        ------
        FosplanError
            A worker could not build its context (an invalid model or cell config).
        """
        t0 = time.perf_counter()
        try:
            ready = self.quick.submit_all(jobs.worker_ready) + self.refine.submit_all(
                jobs.worker_ready)
        except BrokenProcessPool:
            raise ServiceBusyError("a planning worker failed to start (see its log above): "
                                   "check --model and --config") from None
        self.info = ready[0]
        self.pids = sorted({r["pid"] for r in ready})
        logger.info("%d %s workers ready in %.1f s (quick lane %d, refinement lane %d)",
                    len(self.pids), self.kind, time.perf_counter() - t0, self.quick.size,
                    self.refine.size)
        return self.info

    async def plan(self, request: dict[str, Any], upload: tuple[bytes, str] | None,
                   timeout_s: float) -> jobs.JobOutcome:
        """Plan one request: the quick lane, then the refinement lane if it needs one."""
        deadline = time.monotonic() + timeout_s
        out = await self.quick.run(jobs.plan_quick, request, upload, timeout_s=timeout_s)
        if out.kind == "refine":
            left = deadline - time.monotonic()
            if left <= 0:
                raise ServiceBusyError("planning did not finish within the request timeout", 504)
            out = await self.refine.run(jobs.plan_full, request, upload, timeout_s=left)
        return out

    async def fos(self, request: dict[str, Any], timeout_s: float) -> jobs.JobOutcome:
        """Predict the FOS profile of a request's trajectory (quick lane)."""
        return await self.quick.run(jobs.fos_profile, request, timeout_s=timeout_s)

    def shutdown(self) -> None:
        """Stop both lanes."""
        self.quick.shutdown()
        self.refine.shutdown()
        if self.kind == "thread":
            jobs.set_context(None)
