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
- ``generated`` (Models 2-3): planner-style motions on paths that are *not* the
  shipped τ1-τ6 (those are the evaluation paths): :data:`N_GENERATED` transport tasks
  drawn from a fixed seed (:func:`generated_tasks`), each timed by TOPP-RA with the
  limits scaled by 1, 0.8, 0.625 and 0.4, plus a slow tilted hold (the path at 0.1:
  the package turns quasi-statically to the tilted goal and hangs there). Opt-in
  (``generated=True``, ``fosplan simulate --with-generated``).
- ``boundary`` (Model 3): per package and move, repeats at speeds bracketing the
  failure boundary found by the ``transport``, ``paths`` and ``generated`` families
  (where the outcome flips).

Every experiment's margin can also be measured by vacuum derating
(``run_campaign(..., derate=True)``, ``fosplan simulate --derate``): the recordings then
carry ``Recording.derating`` (:class:`fosplan.data.VacuumDerating`).
"""

from __future__ import annotations

import logging
import math
import multiprocessing
import os
import re
import threading
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING, Final

import numpy as np

from fosplan.core import GripperSpec, PackageSpec, Trajectory
from fosplan.core.moves import joint_quintic, quintic_duration
from fosplan.data.recording import Recording
from fosplan.errors import FosplanError, ValidationError
from fosplan.robot import Robot
from fosplan.testbed.catalogue import table_one
from fosplan.testbed.cell import VirtualCell
from fosplan.testbed.pickup import Pickup
from fosplan.testbed.priors import DEFAULT_CELL_PRIOR, cell_prior

if TYPE_CHECKING:  # planning (TOPP-RA, scipy) loads only for the families that time paths
    from fosplan.planning import TransportTask

__all__ = [
    "CAMPAIGNS",
    "GENERATED_SEED",
    "N_GENERATED",
    "ExperimentSpec",
    "build_campaign",
    "campaign_moves",
    "generated_task_names",
    "generated_tasks",
    "run_campaign",
    "run_experiments",
    "useful_workers",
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
#: Generated transport tasks of the ``generated`` family.
N_GENERATED = 12
#: Seed of the ``generated`` family's tasks: fixed, so the family is the same in every
#: campaign whatever its seed. Draw unseen evaluation paths with another seed.
GENERATED_SEED = 20_251_217
#: Slow-down factors of the ``generated`` family (limits scaled by 1, 0.8, 0.625, 0.4)
#: and its slow tilted hold (limits scaled by 0.1).
GENERATED_SPEEDS = (1.0, 1.25, 1.6, 2.5)
GENERATED_HOLD = 10.0
#: Workspace box of the generated tasks' start and goal TCP positions, m (that of the
#: shipped tasks τ1-τ6: x 0.5-0.65, y -0.4..0.4, z 0.25-0.4).
GENERATED_BOX_M = ((0.50, 0.65), (-0.40, 0.40), (0.25, 0.40))
#: Shortest start-to-goal distance of a generated task, m (a transport, not a nudge).
GENERATED_MIN_DISTANCE_M = 0.2
#: Largest tilt of the goal about a horizontal axis and largest turn about base z, deg.
GENERATED_MAX_TILT_DEG = 45.0
GENERATED_MAX_TURN_DEG = 90.0
#: Orientation of the package at the start of a generated task (level), rpy deg.
GENERATED_START_RPY_DEG = (180.0, 0.0, 180.0)
_GENERATED_NAME = re.compile(r"^gen(\d+)-(\d+)$")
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
    family : {"static", "transport", "paths", "generated", "boundary"}
    move : str
        Key of :func:`campaign_moves`, or ``"path-{task}"`` for a shipped or generated
        task timed by TOPP-RA.
    slowdown : float
        Duration factor over the full-speed quintic move (>= 1); for the TOPP-RA timed
        moves (``"path-..."``: the ``paths`` and ``generated`` families) every joint
        velocity and acceleration limit is scaled by ``1 / slowdown``.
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
    from fosplan.core import rotation

    robot = Robot() if robot is None else robot
    seed_q = np.deg2rad([0, 30, 0, -90, 0, 60, 0])
    level = rotation.from_euler("xyz", [180, 0, 0])
    rng = np.random.default_rng(0)

    def solve(pos, quat, q0, p_from=None, q_from=None, steps: int = 12):
        # Walk the pose from (p_from, q_from) to the target in small steps, seeding each
        # solve with the last: the goal stays on the start's IK branch, so the joint
        # move between them is short and its TCP path sensible.
        p_from = np.asarray(pos if p_from is None else p_from, dtype=np.float64)
        q_from = quat if q_from is None else q_from
        q = q0
        for u in np.linspace(0.0, 1.0, steps + 1)[1 if p_from is not None else 0:]:
            target = (1 - u) * p_from + u * np.asarray(pos)
            sol = robot.ik(target, rotation.as_matrix(rotation.slerp(q_from, quat, u)),
                           q0=q, rng=rng, restarts=0)
            if not sol.success:
                raise FosplanError(f"campaign pose {pos} is unreachable from the start: "
                                   f"{sol.reason}")
            q = sol.q
        return q

    out: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    home = robot.tcp_pose(seed_q)
    home_quat = rotation.from_matrix(home[1])
    for name, (p0, p1) in MOVES_M.items():
        q0 = solve(p0, level, seed_q, home[0], home_quat)
        for roll in ROLLS_DEG:
            goal = rotation.compose(level, rotation.from_euler("x", roll))
            out[f"{name}-roll{roll:g}"] = (q0, solve(p1, goal, q0, p0, level))
    p0 = MOVES_M["short"][0]
    q0 = solve(p0, level, seed_q, home[0], home_quat)
    for axis in "xy":
        for tilt in STATIC_TILTS_DEG:
            goal = rotation.compose(level, rotation.from_euler(axis, tilt))
            out[f"static-{axis}{tilt:g}"] = (q0, solve(p0, goal, q0, p0, level))
    return out


def build_campaign(name: str, outcomes: dict[str, bool] | None = None, *,
                   paths: bool = False, generated: bool = False) -> list[ExperimentSpec]:
    """The experiments of campaign ``name`` (``"training"`` or ``"evaluation"``).

    Parameters
    ----------
    name : {"training", "evaluation"}
    outcomes : dict, optional
        Drop outcome by experiment id of the ``transport``, ``paths`` and ``generated``
        families; when given, the ``boundary`` family is added around each (package,
        move) speed where the outcome flips.
    paths : bool, default False
        Add the ``paths`` family (τ1-τ6 timed by TOPP-RA at seven speeds).
    generated : bool, default False
        Add the ``generated`` family: the :data:`N_GENERATED` tasks of
        :func:`generated_tasks` with :data:`GENERATED_SEED`, timed by TOPP-RA at the
        :data:`GENERATED_SPEEDS` and the slow hold :data:`GENERATED_HOLD` (60
        experiments per package). Only the task names enter the ids, so building the
        list solves no inverse kinematics.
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
        for task in _list_tasks() if paths else ():
            move = f"{PATH_PREFIX}{task}"
            for k, s in enumerate(PATH_SPEEDS):
                specs.append(ExperimentSpec(f"{pkg}-{move}-s{s:g}", pkg, "paths", move, s,
                                            1 + k % 3))
        for task in generated_task_names(N_GENERATED) if generated else ():
            move = f"{PATH_PREFIX}{task}"
            for k, s in enumerate((*GENERATED_SPEEDS, GENERATED_HOLD)):
                specs.append(ExperimentSpec(f"{pkg}-{move}-s{s:g}", pkg, "generated", move,
                                            s, 1 + k % 3))
    if outcomes is not None:
        specs += _boundary(specs, outcomes)
    return specs


def _boundary(specs: Sequence[ExperimentSpec], outcomes: dict[str, bool]) -> list[ExperimentSpec]:
    groups: dict[tuple[str, str], list[ExperimentSpec]] = {}
    for s in specs:
        if s.family in ("transport", "paths", "generated"):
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


def _list_tasks() -> list[str]:
    from fosplan.planning import list_tasks

    return list_tasks()


def _seed_key(text: str) -> list[int]:
    return list(text.encode())


def _trajectory(move: str, slowdown: float, robot: Robot) -> Trajectory:
    if move.startswith(PATH_PREFIX):
        from fosplan.planning import uniform

        timed = uniform(_task_path(move[len(PATH_PREFIX):], robot), robot.limits,
                        1.0 / slowdown)
        if timed.trajectory is None:
            raise FosplanError(f"campaign move {move!r} at slowdown {slowdown:g}: "
                               f"{timed.reason}")
        return timed.trajectory
    q0, q1 = campaign_moves(robot)[move]
    return joint_quintic(q0, q1, quintic_duration(q0, q1, robot.limits, slowdown=slowdown))


def generated_task_names(n: int, seed: int = GENERATED_SEED) -> list[str]:
    """Names of the first ``n`` tasks of :func:`generated_tasks` (no kinematics solved).

    ``"gen{seed}-{k:02d}"`` for k = 0 .. n - 1.
    """
    return [f"gen{seed}-{k:02d}" for k in range(n)]


def generated_tasks(n: int, seed: int = GENERATED_SEED, *,
                    robot: Robot | None = None) -> list[TransportTask]:
    """``n`` random transport tasks in the workspace of the shipped ones, all reachable.

    Candidates are drawn one after the other from ``numpy.random.default_rng(seed)``,
    each from five draws: start and goal TCP positions uniform in
    :data:`GENERATED_BOX_M`; the package level at the start (rpy
    :data:`GENERATED_START_RPY_DEG`); the goal orientation the start's, tilted by
    U(0, 45) deg about a horizontal base axis of uniform direction, then turned by
    U(-90, 90) deg about base z. A candidate is kept when its start and goal lie at
    least :data:`GENERATED_MIN_DISTANCE_M` apart and its joint path
    (:func:`fosplan.planning.joint_path`) succeeds; otherwise it is redrawn, at most
    ``20 n + 20`` candidates in all. Every candidate consumes the same draws, so
    ``generated_tasks(m, seed)`` is the first m tasks of ``generated_tasks(n, seed)``
    for m <= n.

    Parameters
    ----------
    n : int
        Number of tasks (>= 1).
    seed : int, default :data:`GENERATED_SEED`
        The campaign's ``generated`` family uses :data:`GENERATED_SEED`; another seed
        draws other paths, unseen in training.
    robot : Robot, optional
        Kinematics for the reachability check (default ``Robot()``).

    Returns
    -------
    list of TransportTask
        Named ``"gen{seed}-{k:02d}"`` (:func:`generated_task_names`), two waypoints each.

    Raises
    ------
    ValidationError
        ``n`` or ``seed`` not a non-negative integer (``n >= 1``).
    FosplanError
        Fewer than ``n`` reachable candidates within the tries.
    """
    for what, value, low in (("n", n, 1), ("seed", seed, 0)):
        if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < low:
            raise ValidationError(f"{what} = {value!r} must be an integer >= {low}")
    return list(_generated_tasks(int(n), int(seed), Robot() if robot is None else robot))


@lru_cache(maxsize=8)
def _generated_tasks(n: int, seed: int, robot: Robot) -> tuple[TransportTask, ...]:
    from scipy.spatial.transform import Rotation

    from fosplan.planning import TransportTask, joint_path

    rng = np.random.default_rng(seed)
    box = np.array(GENERATED_BOX_M)
    start_rot = Rotation.from_euler("xyz", GENERATED_START_RPY_DEG, degrees=True)
    names = generated_task_names(n, seed)
    tasks: list[TransportTask] = []
    max_tries, tries = 20 * n + 20, 0
    while len(tasks) < n:
        if tries == max_tries:
            raise FosplanError(f"generated_tasks: only {len(tasks)} of {n} reachable tasks "
                               f"in {max_tries} candidates (seed {seed})")
        tries += 1
        p0 = rng.uniform(box[:, 0], box[:, 1])
        p1 = rng.uniform(box[:, 0], box[:, 1])
        phi = rng.uniform(0.0, 2.0 * math.pi)
        tilt = math.radians(rng.uniform(0.0, GENERATED_MAX_TILT_DEG))
        turn = math.radians(rng.uniform(-GENERATED_MAX_TURN_DEG, GENERATED_MAX_TURN_DEG))
        if np.linalg.norm(p1 - p0) < GENERATED_MIN_DISTANCE_M:
            continue
        axis = np.array([math.cos(phi), math.sin(phi), 0.0])
        goal = Rotation.from_euler("z", turn) * Rotation.from_rotvec(tilt * axis) * start_rot
        task = TransportTask(names[len(tasks)], np.stack([p0, p1]),
                             np.stack([start_rot.as_matrix(), goal.as_matrix()]),
                             f"generated (seed {seed}): tilt {math.degrees(tilt):.1f} deg "
                             f"about base ({axis[0]:.3f}, {axis[1]:.3f}, 0), turn "
                             f"{math.degrees(turn):.1f} deg about base z")
        jp = joint_path(robot, task)
        if jp.success:
            tasks.append(task)
        else:
            logger.debug("generated candidate %d redrawn: %s", tries, jp.reason)
    logger.info("generated %d task(s) with seed %d from %d candidates", n, seed, tries)
    return tuple(tasks)


def _campaign_task(name: str, robot: Robot) -> TransportTask:
    """A shipped task or a generated one (``"gen{seed}-{k:02d}"``) by name."""
    m = _GENERATED_NAME.match(name)
    if m is None:
        from fosplan.planning import load_task

        return load_task(name)
    seed, k = int(m.group(1)), int(m.group(2))
    # one cached draw serves the whole family (the first tasks of a longer draw)
    return generated_tasks(max(k + 1, N_GENERATED), seed, robot=robot)[k]


@lru_cache(maxsize=64)
def _task_path(task: str, robot: Robot):
    from fosplan.planning import joint_path

    jp = joint_path(robot, _campaign_task(task, robot))
    if jp.path is None:
        raise FosplanError(f"campaign path {task!r}: {jp.reason}")
    return jp.path


def _duration_estimate(spec: ExperimentSpec, robot: Robot) -> float:
    """Rough trajectory duration of an experiment, s: only to chunk similar lengths.

    Exact for the quintic moves; for the TOPP-RA timed ``path-`` moves, whose
    duration lies between ``T sqrt(slowdown)`` and ``T slowdown`` (T: the full-speed
    duration, about 0.5-1 s here), ``0.8 slowdown^0.75`` without timing the path.
    """
    return _move_duration_estimate(spec.move, float(spec.slowdown), robot)


@lru_cache(maxsize=1024)
def _move_duration_estimate(move: str, slowdown: float, robot: Robot) -> float:
    """:func:`_duration_estimate` of a (move, slowdown), computed once per robot."""
    if move.startswith(PATH_PREFIX):
        return 0.8 * slowdown ** 0.75
    q0, q1 = campaign_moves(robot)[move]
    return quintic_duration(q0, q1, robot.limits, slowdown=slowdown)


_THREAD = threading.local()


def _chunk_cell(cell: str | None = None) -> tuple[Robot, GripperSpec]:
    """The robot and gripper of every chunk a thread runs, so that its caches hold.

    One robot per thread and cell file: a Robot's kinematics scratch data (pinocchio's
    ``Data``) must not be shared by threads running chunks at once (a Dask worker with
    several threads). ``cell`` is a ``cell.toml`` path (None: the shipped cell).
    """
    cells = getattr(_THREAD, "cells", None)
    if cells is None:
        cells = _THREAD.cells = {}
    if cell not in cells:
        if cell is None:
            cells[cell] = (Robot(), GripperSpec.paper_cell())
        else:
            from fosplan.data.cell_config import read_cell_config

            cfg = read_cell_config(cell)
            cells[cell] = (cfg.build_robot(), cfg.gripper)
    return cells[cell]


def _chunk_virtual_cell(cell: str | None, prior: str) -> VirtualCell:
    """The virtual cell of every chunk a thread runs on (cell file, prior).

    A cell holds no state between executions, so one per thread serves all its chunks
    (on the robot of :func:`_chunk_cell`), and the caches keyed by its suction model
    (:func:`fosplan.testbed.drop_test.drop_test`'s per-package rows) hold across chunks.
    """
    cells = getattr(_THREAD, "virtual_cells", None)
    if cells is None:
        cells = _THREAD.virtual_cells = {}
    if (cell, prior) not in cells:
        robot, gripper = _chunk_cell(cell)
        cells[cell, prior] = VirtualCell(robot, gripper=gripper, prior=prior)
    return cells[cell, prior]


@lru_cache(maxsize=1)
def _table_one() -> dict[str, PackageSpec]:
    """:func:`~fosplan.testbed.catalogue.table_one`, built once per process (read only)."""
    return table_one()


@lru_cache(maxsize=512)
def _cached_trajectory(move: str, slowdown: float, robot: Robot) -> Trajectory:
    return _trajectory(move, slowdown, robot)


#: Pickups kept per process (:func:`_chunk_pickup`): a campaign draws one per (package,
#: pickup index), about 10 x 8 for the training campaign; a Table I cloud is ~0.3 MB.
PICKUP_CACHE_SIZE: Final = 256
_PICKUPS: dict[tuple[object, ...], tuple[PackageSpec, Pickup]] = {}
_PICKUPS_LOCK = threading.Lock()


def _chunk_pickup(cell: VirtualCell, spec: PackageSpec, pickup: int, seed: int,
                  key: tuple[object, ...]) -> Pickup:
    """The pickup ``(spec.name, pickup)`` of a campaign with ``seed``, drawn once.

    Every experiment with the same (package, pickup) draws its pickup from the same
    random stream (keyed by ``"pickup:{package}:{pickup}"`` and the seed), so the
    pickups are equal: one drawn pickup serves all of them (a real cell's repeats
    reuse the package). ``key`` holds what else the pickup depends on (cell prior and
    cell file), with the gripper's cups. The cache is shared by the threads of the
    process (a pickup is immutable; two threads drawing the same one at once draw equal
    pickups) and bounded by :data:`PICKUP_CACHE_SIZE` (oldest out first).

    Parameters
    ----------
    cell : VirtualCell
        The chunk's cell (camera, mass sensor and prior).
    spec : PackageSpec
        The package.
    pickup : int
        Pickup index of the experiment.
    seed : int
        Root seed of the campaign.
    key : tuple
        ``(prior, cell_config)`` of the chunk.

    Returns
    -------
    Pickup
    """
    g = cell.gripper
    k = (*key, g.cup_positions_m.tobytes(), g.cup_radius_m, g.vacuum_kpa, seed, spec.name,
         pickup)
    with _PICKUPS_LOCK:
        got = _PICKUPS.get(k)
    if got is None or (got[0] is not spec and got[0] != spec):
        root = np.random.SeedSequence(seed)
        p_rng = np.random.default_rng(np.random.SeedSequence(
            root.entropy, spawn_key=(*_seed_key(f"pickup:{spec.name}:{pickup}"),)))
        got = (spec, cell.pickup(spec, p_rng))
        with _PICKUPS_LOCK:
            _PICKUPS.pop(k, None)
            _PICKUPS[k] = got
            while len(_PICKUPS) > PICKUP_CACHE_SIZE:
                _PICKUPS.pop(next(iter(_PICKUPS)))
    return got[1]


def _run_chunk(specs: Sequence[ExperimentSpec], seed: int,
               prior: str = DEFAULT_CELL_PRIOR, derate: bool = False,
               cell_config: str | None = None,
               trajectories: Mapping[tuple[str, float], Trajectory] | None = None
               ) -> list[Recording]:
    """Run experiments in one batch (a worker's unit of work) on the cell prior ``prior``.

    ``derate`` measures every experiment's margin by vacuum derating
    (:meth:`VirtualCell.run_batch`); ``cell_config`` names the ``cell.toml`` of the
    robot and gripper (None: the shipped cell). The joint paths and timed trajectories
    are cached per process: TOPP-RA runs once per (move, speed) and worker, not once per
    chunk; so are the pickups (:func:`_chunk_pickup`), drawn once per (package, pickup).
    ``trajectories`` gives the timed trajectories by (move, slowdown) instead (a chunk
    run in a thread takes those timed by the calling thread's robot).
    """
    cell = _chunk_virtual_cell(cell_config, prior)
    packages = _table_one()
    pickups, trajs, rngs, metadata = [], [], [], []
    root = np.random.SeedSequence(seed)
    for s in specs:
        spec: PackageSpec = packages[s.package]
        pickups.append(_chunk_pickup(cell, spec, s.pickup, seed, (prior, cell_config)))
        trajs.append(_cached_trajectory(s.move, float(s.slowdown), cell.robot)
                     if trajectories is None else trajectories[s.move, float(s.slowdown)])
        rngs.append(np.random.default_rng(np.random.SeedSequence(
            root.entropy, spawn_key=(*_seed_key(f"run:{s.experiment_id}"),))))
        metadata.append({"family": s.family, "move": s.move, "slowdown": s.slowdown,
                         "pickup": s.pickup, "seed": seed})
    return cell.execute_batch(pickups, trajs, rngs,
                              ids=[s.experiment_id for s in specs], derate=derate,
                              metadata=metadata)


def _dask():
    """Dask's ``Client`` and ``as_completed``, or a ValidationError naming the extra."""
    try:
        from dask.distributed import Client, as_completed
    except ImportError:
        raise ValidationError("a Dask scheduler needs the cluster extra: pip install "
                              "'fosplan[cluster]'", field="scheduler") from None
    return Client, as_completed


#: Recorded time after a transport ends, s (the cell's settle time), in the estimates.
SETTLE_ESTIMATE_S: Final = 0.5
#: Execution cost of the virtual cell per second of transport, s: 0.8 ms (CPU time of
#: the training campaign, 1563 transport-seconds with settling, in one warm process on
#: a shared 2-core machine: 1.24 s; 1.1 ms with vacuum derating). Only used to decide
#: whether worker processes pay for their start.
EXECUTION_S_PER_TRANSPORT_S: Final = 0.0008
#: What a spawned worker process costs before its first result, s: importing fosplan
#: (about 3.5 s when two start at once on two cores), loading the compiled kernels and
#: solving the campaign moves' inverse kinematics (measured about 5 s in all).
WORKER_STARTUP_S: Final = 5.0


def useful_workers(workers: int, work_s: float) -> int:
    """How many local worker processes pay for their start on ``work_s`` of execution.

    ``P`` processes finish in about ``WORKER_STARTUP_S + work_s / P``, one process in
    ``work_s``; the largest ``P <= workers`` that saves more than the start-up time is
    returned, else 1 (run in this process).

    Parameters
    ----------
    workers : int
        Processes asked for (>= 1).
    work_s : float
        Estimated execution time in one process, s.

    Returns
    -------
    int
    """
    for p in range(int(workers), 1, -1):
        if work_s - work_s / p > WORKER_STARTUP_S:
            return p
    return 1


def run_experiments(
    specs: Sequence[ExperimentSpec],
    seed: int,
    *,
    workers: int = 1,
    scheduler: str | None = None,
    progress: Callable[[int, int], None] = lambda done, total: None,
    chunk: int = CHUNK,
    prior: str = DEFAULT_CELL_PRIOR,
    derate: bool = False,
    cell_config: str | os.PathLike[str] | None = None,
) -> list[Recording]:
    """Run experiments in chunks of ``chunk``, locally or on a Dask cluster.

    ``workers`` is the most local processes used: fewer (down to running in this
    process) when the estimated work would not pay for their start
    (:func:`useful_workers`); in this process the chunks then run in ``workers``
    threads (the compiled kernels release the GIL). The result does not depend on
    ``workers``, ``scheduler`` or ``chunk``: every experiment's random streams are keyed
    by its id and the seed. The recordings come back in the order of ``specs``; the
    chunks group experiments of similar duration (a chunk integrates for its longest
    trajectory), the longest first. ``prior`` names the cell prior
    (:mod:`fosplan.testbed.priors`); ``derate`` measures every experiment's margin by
    vacuum derating (``Recording.derating``; it draws no random number, so the
    recordings are otherwise the same). ``cell_config`` is a ``cell.toml``
    (:mod:`fosplan.data.cell_config`) whose robot and gripper the cell runs (None: the
    shipped cell); on a Dask cluster every worker must be able to read it and its URDF.
    """
    if not isinstance(derate, bool):
        raise ValidationError(f"derate = {derate!r} must be a bool")
    cell_prior(prior)
    given = list(specs)
    # A chunk integrates for its longest trajectory: chunk experiments of similar
    # length together, longest first (the last chunks to finish are then short).
    cfg = None if cell_config is None else str(Path(cell_config).resolve())
    if cfg is not None:
        from fosplan.data.cell_config import read_cell_config

        read_cell_config(cfg).build_robot()  # refuse a bad file before any worker starts
    robot = _chunk_cell(cfg)[0]
    order = sorted(range(len(given)), key=lambda i: -_duration_estimate(given[i], robot))
    specs = [given[i] for i in order]
    chunks = [specs[i:i + chunk] for i in range(0, len(specs), chunk)]
    done = 0
    results: list[list[Recording]] = [[] for _ in chunks]
    if scheduler is not None:
        Client, as_completed = _dask()

        with Client(scheduler) as client:
            futures = {client.submit(_run_chunk, c, seed, prior, derate, cfg, pure=False): i
                       for i, c in enumerate(chunks)}
            for fut in as_completed(futures):
                results[futures[fut]] = fut.result()
                done += len(chunks[futures[fut]])
                progress(done, len(specs))
    elif (procs := useful_workers(
            workers, EXECUTION_S_PER_TRANSPORT_S * sum(
                _duration_estimate(s, robot) + SETTLE_ESTIMATE_S for s in specs))) <= 1:
        threads = min(workers, len(chunks))
        if workers > 1:
            logger.info("%d experiments: too little work for %d worker processes to pay for "
                        "their start; running them here in %d thread(s)", len(specs), workers,
                        threads)
        if threads <= 1:
            for i, c in enumerate(chunks):
                results[i] = _run_chunk(c, seed, prior, derate, cfg)
                done += len(c)
                progress(done, len(specs))
        else:
            # The compiled kernels release the GIL, so chunks in threads overlap. Each
            # thread has its own robot (_chunk_cell); the trajectories are timed here,
            # once, by this thread's robot, as the serial path times them.
            timed = {(s.move, float(s.slowdown)): _cached_trajectory(s.move, float(s.slowdown),
                                                                    robot) for s in specs}
            with ThreadPoolExecutor(max_workers=threads) as tpool:
                futs = [tpool.submit(_run_chunk, c, seed, prior, derate, cfg, timed)
                        for c in chunks]
                for i, f in enumerate(futs):
                    results[i] = f.result()
                    done += len(chunks[i])
                    progress(done, len(specs))
    else:
        # Spawned, not forked: the calling process may run threads (a Dask client, a
        # service, a test runner), and a fork taken while one of them holds a lock
        # deadlocks the child.
        with ProcessPoolExecutor(max_workers=procs,
                                 mp_context=multiprocessing.get_context("spawn")) as pool:
            futs = [pool.submit(_run_chunk, c, seed, prior, derate, cfg) for c in chunks]
            for i, f in enumerate(futs):
                results[i] = f.result()
                done += len(chunks[i])
                progress(done, len(specs))
    flat = [r for c in results for r in c]
    where = {i: k for k, i in enumerate(order)}   # position in ``specs`` of given[i]
    return [flat[where[i]] for i in range(len(given))]


def run_campaign(
    name: str,
    seed: int,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: Callable[[int, int], None] = lambda done, total: None,
    paths: bool = False,
    prior: str = DEFAULT_CELL_PRIOR,
    generated: bool = False,
    derate: bool = False,
    cell_config: str | os.PathLike[str] | None = None,
) -> list[Recording]:
    """Run campaign ``name`` on the virtual cell.

    Parameters
    ----------
    name : {"training", "evaluation"}
    seed : int
        Root of every random stream of the campaign.
    workers : int, optional
        Most local worker processes (default: the CPU count; fewer when the campaign is
        too small for them to pay for their start, :func:`useful_workers`, and then as
        many threads in this process); ignored with ``scheduler``.
    scheduler : str, optional
        Address of a Dask distributed scheduler (``tcp://host:8786``), or a
        ``dask.distributed`` cluster's address.
    progress : callable
        Called as ``progress(done, total)`` after every chunk.
    paths : bool, default False
        Include the ``paths`` family (:func:`build_campaign`).
    prior : str, default "paper"
        Cell prior of the virtual cell (:mod:`fosplan.testbed.priors`).
    generated : bool, default False
        Include the ``generated`` family (:func:`build_campaign`).
    derate : bool, default False
        Measure every experiment's margin by vacuum derating: each recording's
        ``derating`` is then a :class:`~fosplan.data.VacuumDerating` (None otherwise).
    cell_config : path-like, optional
        ``cell.toml`` of the robot and gripper (default: the shipped cell).

    Returns
    -------
    list of Recording
        In campaign order: the ``static``, ``transport``, ``paths`` and ``generated``
        families first, then the ``boundary`` family built from their outcomes.
    """
    if int(seed) != seed or seed < 0:
        raise ValidationError(f"seed = {seed!r} must be a non-negative integer")
    workers = (os.cpu_count() or 1) if workers is None else int(workers)
    if workers < 1:
        raise ValidationError(f"workers = {workers} must be >= 1")
    first = build_campaign(name, paths=paths, generated=generated)
    recs = run_experiments(first, int(seed), workers=workers, scheduler=scheduler,
                           progress=progress, prior=prior, derate=derate,
                           cell_config=cell_config)
    outcomes = {r.experiment_id: r.dropped for r in recs}
    boundary = [s for s in build_campaign(name, outcomes, paths=paths, generated=generated)
                if s.family == "boundary"]
    if boundary:
        recs += run_experiments(boundary, int(seed), workers=workers, scheduler=scheduler,
                                progress=progress, prior=prior, derate=derate,
                                cell_config=cell_config)
    logger.info("campaign %s: %d experiments, %d dropped", name, len(recs),
                sum(r.dropped for r in recs))
    return recs
