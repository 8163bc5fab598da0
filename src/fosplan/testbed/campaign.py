"""Experiment campaigns on the virtual cell: the paper's experiment families.

A campaign is a list of :class:`ExperimentSpec` (which package, which move, how fast,
which pickup, which repeat) built deterministically from a seed, and run in chunks
on local worker processes or a Dask cluster. Every pickup and every execution draws
from its own ``numpy.random.SeedSequence`` child keyed by the experiment, never by
the worker, so the same seed gives the same dataset whatever the number of workers.

Families (Sec. VI of the paper):

- ``static`` (Model 1): the tool turns slowly by 15, 30 and 45 deg about its x and y
  axes and holds, so the package hangs quasi-statically at each tilt.
- ``transport`` (Model 2): two moves (long and short) to four final orientations
  (0-45 deg roll) at seven speeds, from full speed to 4x slower.
- ``paths`` (Models 2-3): the cell's own transport paths τ1-τ6, timed as the planner
  times them (TOPP-RA, every joint velocity and acceleration limit scaled by one
  factor) at seven speeds: bang-bang accelerations, tilts about the tool's y axis,
  turns about z and a curved lift, which the quintic ``transport`` moves do not hold.
  A cell records these with its training packages before it plans for new ones.
  Opt-in (``paths=True``, ``fosplan simulate --with-paths``): measured in
  ``docs/planning.md``, it trades drops for refused plans and is not the default.
- ``boundary`` (Model 3): per package and move, repeats at speeds bracketing the
  failure boundary found by the ``transport`` and ``paths`` families (where the
  outcome flips).
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from fosplan.core import PackageSpec, Trajectory
from fosplan.core.moves import joint_quintic, quintic_duration
from fosplan.data.recording import Recording
from fosplan.errors import FosplanError, ValidationError
from fosplan.planning import joint_path, list_tasks, load_task, uniform
from fosplan.robot import Robot
from fosplan.testbed.cell import VirtualCell
from fosplan.testbed.package import table_one
from fosplan.testbed.priors import DEFAULT_CELL_PRIOR, cell_prior

__all__ = [
    "CAMPAIGNS",
    "ExperimentSpec",
    "build_campaign",
    "campaign_moves",
    "run_campaign",
    "run_experiments",
]

logger = logging.getLogger(__name__)

CAMPAIGNS = ("training", "evaluation")
TRAINING_PACKAGES = tuple(f"P{i}" for i in range(1, 11))
EVALUATION_PACKAGES = tuple(f"P{i}" for i in range(11, 20))
#: Slow-down factors of the transport family: 1 = full speed (7 speeds as in Sec. VI-B).
SPEEDS = (1.0, 1.25, 1.5, 2.0, 2.5, 3.0, 4.0)
#: Final roll of the tool about its x axis, deg (four orientations as in Sec. VI-B).
ROLLS_DEG = (0.0, 15.0, 30.0, 45.0)
STATIC_TILTS_DEG = (15.0, 30.0, 45.0)
#: Slow-down factors of the paths family: the limits are scaled by 1 / slowdown.
PATH_SPEEDS = (1.0, 1.25, 1.5, 2.0, 3.0, 5.0, 8.0)
#: Prefix of the paths family's move names (``"path-tau1"`` ...).
PATH_PREFIX = "path-"
STATIC_SLOWDOWN = 8.0
#: Speeds tried between two transport speeds whose outcomes differ, and fresh pickups
#: at each (Sec. VI-B: trajectories "where minor adjustments in speed could alter the
#: outcome").
BOUNDARY_SPEEDS = 3
BOUNDARY_PICKUPS = 4
CHUNK = 64

#: Transport start and goal TCP positions in the base frame, m (tool level, [180, 0, 0]).
MOVES_M = {
    "long": ((0.55, -0.30, 0.25), (0.55, 0.30, 0.25)),
    "short": ((0.60, -0.10, 0.30), (0.60, 0.15, 0.35)),
}


@dataclass(frozen=True)
class ExperimentSpec:
    """One experiment of a campaign.

    Attributes
    ----------
    experiment_id : str
        Unique, stable name (it keys the random streams).
    package : str
        Table I package name.
    family : {"static", "transport", "paths", "boundary"}
    move : str
        Key of :func:`campaign_moves`.
    slowdown : float
        Duration factor over the full-speed quintic move (>= 1).
    pickup : int
        Pickup index: experiments with equal (package, pickup) share one physical
        instance, as repeats on a real cell reuse the package.
    """

    experiment_id: str
    package: str
    family: str
    move: str
    slowdown: float
    pickup: int


@lru_cache(maxsize=4)
def campaign_moves(robot: Robot | None = None) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Joint start and goal of every campaign move, by inverse kinematics (seeded).

    Keys: ``"{path}-roll{deg}"`` for the transports and ``"static-{axis}{deg}"`` for
    the slow tilts in place.
    """
    robot = Robot() if robot is None else robot
    seed_q = np.deg2rad([0, 30, 0, -90, 0, 60, 0])
    level = Rotation.from_euler("xyz", [180, 0, 0], degrees=True)
    rng = np.random.default_rng(0)

    def solve(pos, rot, q0, p_from=None, r_from=None, steps: int = 12):
        # Walk the pose from (p_from, r_from) to the target in small steps, seeding each
        # solve with the last: the goal stays on the start's IK branch, so the joint
        # move between them is short and its TCP path sensible.
        p_from = np.asarray(pos if p_from is None else p_from, dtype=np.float64)
        r_from = rot if r_from is None else r_from
        slerp = Slerp([0.0, 1.0], Rotation.concatenate([r_from, rot]))
        q = q0
        for u in np.linspace(0.0, 1.0, steps + 1)[1 if p_from is not None else 0:]:
            target = (1 - u) * p_from + u * np.asarray(pos)
            sol = robot.ik(target, slerp([u])[0].as_matrix(), q0=q, rng=rng, restarts=0)
            if not sol.success:
                raise FosplanError(f"campaign pose {pos} is unreachable from the start: "
                                   f"{sol.reason}")
            q = sol.q
        return q

    out: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    home = robot.tcp_pose(seed_q)
    for name, (p0, p1) in MOVES_M.items():
        q0 = solve(p0, level, seed_q, home[0], Rotation.from_matrix(home[1]))
        for roll in ROLLS_DEG:
            goal = level * Rotation.from_euler("x", roll, degrees=True)
            out[f"{name}-roll{roll:g}"] = (q0, solve(p1, goal, q0, p0, level))
    p0 = MOVES_M["short"][0]
    q0 = solve(p0, level, seed_q, home[0], Rotation.from_matrix(home[1]))
    for axis in "xy":
        for tilt in STATIC_TILTS_DEG:
            goal = level * Rotation.from_euler(axis, tilt, degrees=True)
            out[f"static-{axis}{tilt:g}"] = (q0, solve(p0, goal, q0, p0, level))
    return out


def build_campaign(name: str, outcomes: dict[str, bool] | None = None, *,
                   paths: bool = False) -> list[ExperimentSpec]:
    """The experiments of campaign ``name`` (``"training"`` or ``"evaluation"``).

    Parameters
    ----------
    name : {"training", "evaluation"}
    outcomes : dict, optional
        Drop outcome by experiment id of the ``transport`` and ``paths`` families;
        when given, the ``boundary`` family is added around each (package, move) speed
        where the outcome flips.
    paths : bool, default False
        Add the ``paths`` family (τ1-τ6 timed by TOPP-RA at seven speeds).
    """
    if name not in CAMPAIGNS:
        raise ValidationError(f"campaign = {name!r}; valid: {', '.join(CAMPAIGNS)}")
    packages = TRAINING_PACKAGES if name == "training" else EVALUATION_PACKAGES
    specs: list[ExperimentSpec] = []
    for pkg in packages:
        if name == "training":
            for axis in "xy":
                for tilt in STATIC_TILTS_DEG:
                    specs.append(ExperimentSpec(f"{pkg}-static-{axis}{tilt:g}", pkg, "static",
                                                f"static-{axis}{tilt:g}", STATIC_SLOWDOWN, 0))
        for path in MOVES_M:
            for roll in ROLLS_DEG:
                move = f"{path}-roll{roll:g}"
                for k, s in enumerate(SPEEDS):
                    specs.append(ExperimentSpec(f"{pkg}-{move}-s{s:g}", pkg, "transport", move,
                                                s, 1 + k % 3))
        for task in list_tasks() if paths else ():
            move = f"{PATH_PREFIX}{task}"
            for k, s in enumerate(PATH_SPEEDS):
                specs.append(ExperimentSpec(f"{pkg}-{move}-s{s:g}", pkg, "paths", move, s,
                                            1 + k % 3))
    if outcomes is not None:
        specs += _boundary(specs, outcomes)
    return specs


def _boundary(specs: Sequence[ExperimentSpec], outcomes: dict[str, bool]) -> list[ExperimentSpec]:
    groups: dict[tuple[str, str], list[ExperimentSpec]] = {}
    for s in specs:
        if s.family in ("transport", "paths"):
            groups.setdefault((s.package, s.move), []).append(s)
    out = []
    for (pkg, move), items in groups.items():
        items = sorted(items, key=lambda s: s.slowdown)
        dropped = [outcomes.get(s.experiment_id) for s in items]
        for a, b, da, db in zip(items, items[1:], dropped, dropped[1:], strict=False):
            if da is None or db is None or da == db:
                continue
            for s in np.linspace(a.slowdown, b.slowdown, BOUNDARY_SPEEDS + 2)[1:-1]:
                for k in range(BOUNDARY_PICKUPS):
                    out.append(ExperimentSpec(f"{pkg}-{move}-b{s:.4g}-p{k}", pkg, "boundary",
                                              move, float(s), 4 + k))
    return out


def _seed_key(text: str) -> list[int]:
    return list(text.encode())


def _trajectory(move: str, slowdown: float, robot: Robot) -> Trajectory:
    if move.startswith(PATH_PREFIX):
        timed = uniform(_task_path(move[len(PATH_PREFIX):], robot), robot.limits,
                        1.0 / slowdown)
        if timed.trajectory is None:
            raise FosplanError(f"campaign move {move!r} at slowdown {slowdown:g}: "
                               f"{timed.reason}")
        return timed.trajectory
    q0, q1 = campaign_moves(robot)[move]
    return joint_quintic(q0, q1, quintic_duration(q0, q1, robot.limits, slowdown=slowdown))


@lru_cache(maxsize=16)
def _task_path(task: str, robot: Robot):
    jp = joint_path(robot, load_task(task))
    if jp.path is None:
        raise FosplanError(f"campaign path {task!r}: {jp.reason}")
    return jp.path


def _run_chunk(specs: Sequence[ExperimentSpec], seed: int,
               prior: str = DEFAULT_CELL_PRIOR) -> list[Recording]:
    """Run experiments in one batch (a worker's unit of work) on the cell prior ``prior``."""
    cell = VirtualCell(prior=prior)
    packages = table_one()
    trajs: dict[tuple[str, float], Trajectory] = {}
    pickups, trajectories, rngs = [], [], []
    for s in specs:
        spec: PackageSpec = packages[s.package]
        root = np.random.SeedSequence(seed)
        p_rng = np.random.default_rng(np.random.SeedSequence(
            root.entropy, spawn_key=(*_seed_key(f"pickup:{s.package}:{s.pickup}"),)))
        pickups.append(cell.pickup(spec, p_rng))
        key = (s.move, s.slowdown)
        if key not in trajs:
            trajs[key] = _trajectory(s.move, s.slowdown, cell.robot)
        trajectories.append(trajs[key])
        rngs.append(np.random.default_rng(np.random.SeedSequence(
            root.entropy, spawn_key=(*_seed_key(f"run:{s.experiment_id}"),))))
    recs = cell.execute_batch(pickups, trajectories, rngs, ids=[s.experiment_id for s in specs])
    out = []
    for s, r in zip(specs, recs, strict=True):
        meta = {**dict(r.metadata), "family": s.family, "move": s.move, "slowdown": s.slowdown,
                "pickup": s.pickup, "seed": seed}
        out.append(Recording(r.t, r.curvature, r.tcp, r.trajectory, r.dropped, r.drop_time_s,
                             r.observation, r.wrench, r.frame_rate_hz, r.experiment_id, meta))
    return out


def run_experiments(
    specs: Sequence[ExperimentSpec],
    seed: int,
    *,
    workers: int = 1,
    scheduler: str | None = None,
    progress: Callable[[int, int], None] = lambda done, total: None,
    chunk: int = CHUNK,
    prior: str = DEFAULT_CELL_PRIOR,
) -> list[Recording]:
    """Run experiments in chunks of ``chunk``, locally or on a Dask cluster.

    The result does not depend on ``workers``, ``scheduler`` or ``chunk``: every
    experiment's random streams are keyed by its id and the seed. ``prior`` names the
    cell prior (:mod:`fosplan.testbed.priors`).
    """
    cell_prior(prior)
    specs = list(specs)
    chunks = [specs[i:i + chunk] for i in range(0, len(specs), chunk)]
    done = 0
    results: list[list[Recording]] = [[] for _ in chunks]
    if scheduler is not None:
        from dask.distributed import Client, as_completed

        with Client(scheduler) as client:
            futures = {client.submit(_run_chunk, c, seed, prior, pure=False): i
                       for i, c in enumerate(chunks)}
            for fut in as_completed(futures):
                results[futures[fut]] = fut.result()
                done += len(chunks[futures[fut]])
                progress(done, len(specs))
    elif workers <= 1:
        for i, c in enumerate(chunks):
            results[i] = _run_chunk(c, seed, prior)
            done += len(c)
            progress(done, len(specs))
    else:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            futs = [pool.submit(_run_chunk, c, seed, prior) for c in chunks]
            for i, f in enumerate(futs):
                results[i] = f.result()
                done += len(chunks[i])
                progress(done, len(specs))
    return [r for chunk in results for r in chunk]


def run_campaign(
    name: str,
    seed: int,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: Callable[[int, int], None] = lambda done, total: None,
    paths: bool = False,
    prior: str = DEFAULT_CELL_PRIOR,
) -> list[Recording]:
    """Run campaign ``name`` on the virtual cell.

    Parameters
    ----------
    name : {"training", "evaluation"}
    seed : int
        Root of every random stream of the campaign.
    workers : int, optional
        Local worker processes (default: the CPU count); ignored with ``scheduler``.
    scheduler : str, optional
        Address of a Dask distributed scheduler (``tcp://host:8786``), or a
        ``dask.distributed`` cluster's address.
    progress : callable
        Called as ``progress(done, total)`` after every chunk.
    paths : bool, default False
        Include the ``paths`` family (:func:`build_campaign`).
    prior : str, default "paper"
        Cell prior of the virtual cell (:mod:`fosplan.testbed.priors`).

    Returns
    -------
    list of Recording
        In campaign order: the ``static``, ``transport`` and ``paths`` families
        first, then the ``boundary`` family built from their outcomes.
    """
    if int(seed) != seed or seed < 0:
        raise ValidationError(f"seed = {seed!r} must be a non-negative integer")
    workers = os.cpu_count() or 1 if workers is None else int(workers)
    if workers < 1:
        raise ValidationError(f"workers = {workers} must be >= 1")
    first = build_campaign(name, paths=paths)
    recs = run_experiments(first, int(seed), workers=workers, scheduler=scheduler,
                           progress=progress, prior=prior)
    outcomes = {r.experiment_id: r.dropped for r in recs}
    boundary = [s for s in build_campaign(name, outcomes, paths=paths)
                if s.family == "boundary"]
    if boundary:
        recs += run_experiments(boundary, int(seed), workers=workers, scheduler=scheduler,
                                progress=progress, prior=prior)
    logger.info("campaign %s: %d experiments, %d dropped", name, len(recs),
                sum(r.dropped for r in recs))
    return recs
