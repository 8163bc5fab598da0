"""The virtual robot cell: pick up a package, execute a trajectory, record what happens.

:class:`VirtualCell` stands in for the paper's cell (KUKA iiwa 7, six suction cups,
depth camera, MoCap). :meth:`VirtualCell.pickup` draws the physical package instance
(its hidden parameters) and returns what the cell observes at pickup: the depth point
cloud and the mass estimate (:class:`~fosplan.testbed.pickup.Pickup`).
:meth:`VirtualCell.execute` runs a joint trajectory with that package and returns a
:class:`~fosplan.data.Recording`, exactly what a real cell would record;
:meth:`VirtualCell.run` also returns the testbed's ground truth (:class:`RunTruth`,
:mod:`fosplan.testbed.execution`). The ``*_batch`` methods integrate many experiments
in one vectorised pass; the interface of every run is then evaluated against the drop
rule (:mod:`fosplan.testbed.drop_test`).

What the cell executes: the quintic Hermite interpolant through a trajectory's samples
(:meth:`~fosplan.core.Trajectory.sample`), as a robot interpolates its setpoints. A
trajectory whose interpolant exceeds a joint limit by more than 1 %, or whose stored
velocities or accelerations are not those of its positions, is refused with a
:class:`~fosplan.errors.ValidationError` before anything runs
(:func:`fosplan.robot.executable.require_executable`); so are trajectories longer than
:data:`MAX_EXECUTION_DURATION_S` and batches of more than :data:`MAX_BATCH_FRAMES`
MoCap frames.

Vacuum derating (``derate=True``): every run's margin is also *measured* as a real cell
measures it, by repeating the transport at reduced supply vacuum and bisecting for the
critical fraction v* at which it still holds (:func:`fosplan.testbed.drop_test.derate`);
the result is ``Recording.derating``.

Randomness: the pickup's generator draws the packing state and the pickup sensors;
the execution's generator draws only the run-to-run capacity factors and the MoCap and
wrench noise. Repeating a pickup and a trajectory with another generator therefore
changes nothing but that noise.
"""

from __future__ import annotations

import logging
import math
import operator
import time
from collections.abc import Mapping, Sequence
from typing import Any, Final, cast

import numpy as np

from fosplan.core import GripperSpec, PackageSpec, Trajectory
from fosplan.core.checks import check_positive, readonly
from fosplan.core.trajectory import MAX_TRAJECTORY_SAMPLES
from fosplan.data.derating import (
    DEFAULT_DERATE_BOUNDS,
    DEFAULT_DERATE_TOL,
    VacuumDerating,
    check_derate_settings,
)
from fosplan.data.recording import Recording
from fosplan.errors import ShapeError, ValidationError
from fosplan.robot import Robot
from fosplan.robot.executable import require_executable
from fosplan.testbed.drop_test import derate, drop_test
from fosplan.testbed.execution import (
    GRAVITY_BASE,
    REST_TOLERANCE_RAD_S,
    Execution,
    FrameMotion,
    RunTruth,
    frame_motion,
    stack_drive,
)
from fosplan.testbed.hidden import HiddenParameters, PackagePrior
from fosplan.testbed.interface import SuctionModel
from fosplan.testbed.loads import content_loads, use_kernel
from fosplan.testbed.package import PackageInstance
from fosplan.testbed.pendulum import SwingParameters, ToolDrive
from fosplan.testbed.pickup import Pickup
from fosplan.testbed.priors import DEFAULT_CELL_PRIOR, CellPrior, cell_prior
from fosplan.testbed.sensors import (
    DepthCamera,
    MassSensor,
    MotionCapture,
    WrenchSensor,
)
from fosplan.testbed.swing import DEFAULT_SUBSTEPS, SwingTrajectory, simulate_swing

__all__ = [
    "DEFAULT_SETTLE_S",
    "GRAVITY_BASE",
    "MAX_BATCH_FRAMES",
    "MAX_EXECUTION_DURATION_S",
    "REST_TOLERANCE_RAD_S",
    "Execution",
    "Pickup",
    "RunTruth",
    "VirtualCell",
]

logger = logging.getLogger(__name__)

#: Time the cell keeps recording after the trajectory ends (the robot holds its last
#: pose while the package swings out), s.
DEFAULT_SETTLE_S: Final = 0.5
# Experiments post-processed together (bounds the memory of the (B, N, cups) arrays).
_POST_CHUNK: Final = 40
#: Longest trajectory the cell executes, s. A transport lasts seconds (the slowest
#: refined time law is capped at 60 s, ``fosplan.planning.retime``).
MAX_EXECUTION_DURATION_S: Final = 120.0
#: Largest batch, in MoCap frames summed over its experiments (settling included). The
#: integration holds the whole batch: about 0.6 kB and 35 us per experiment and frame
#: on one core, so the largest batch takes about 1.5 GB and a minute and a half (1000
#: repeats of a 10 s trajectory are 2.5 million frames).
MAX_BATCH_FRAMES: Final = 2_500_000


def _generator(rng: object, what: str = "rng") -> np.random.Generator:
    if isinstance(rng, np.random.Generator):
        return rng
    if isinstance(rng, bool) or rng is None:
        raise ValidationError(f"{what} = {rng!r}: pass a numpy.random.Generator or an int seed")
    try:
        return np.random.default_rng(operator.index(rng))  # type: ignore[arg-type]
    except TypeError:
        raise ValidationError(
            f"{what} = {rng!r}: pass a numpy.random.Generator or an int seed") from None


class VirtualCell:
    """The paper's robot cell as a physical reduced-order model.

    Parameters
    ----------
    robot : Robot, optional
        Kinematics of the arm (default: ``Robot()``, the iiwa 7 with a 0.10 m TCP).
    gripper : GripperSpec, optional
        Cup layout and vacuum (default: ``GripperSpec.paper_cell()``).
    prior : str, CellPrior or PackagePrior, optional
        The world of the cell: a cell prior by name (``"paper"``, the default, or
        ``"stress"``; :mod:`fosplan.testbed.priors`), which sets both the package prior
        and the suction model, or a :class:`PackagePrior` alone (the suction model is
        then the default one).
    suction : SuctionModel, optional
        Capacity and drop rule; its gripper must be ``gripper``. Overrides the suction
        model of a named prior.
    camera, mocap, mass_sensor, wrench_sensor : optional
        Sensor models (defaults of :mod:`fosplan.testbed.sensors`).
    substeps : int, default 5
        Integrator steps per MoCap frame (5 x 240 Hz = 1.2 kHz).
    settle_s : float, default 0.5
        Recording time after the trajectory ends, s.
    kernel : {"auto", "numba", "numpy"}, default "auto"
        Back end of the swing integration, the content loads and the interface
        (:func:`~fosplan.testbed.swing.simulate_swing`,
        :func:`~fosplan.testbed.loads.content_loads`,
        :func:`~fosplan.testbed.drop_test.drop_test`): the compiled kernels (same
        equations, equal to round-off) or the numpy reference; "auto" takes the kernels
        when numba is installed.
    """

    def __init__(
        self,
        robot: Robot | None = None,
        gripper: GripperSpec | None = None,
        *,
        prior: str | CellPrior | PackagePrior | None = None,
        suction: SuctionModel | None = None,
        camera: DepthCamera | None = None,
        mocap: MotionCapture | None = None,
        mass_sensor: MassSensor | None = None,
        wrench_sensor: WrenchSensor | None = None,
        substeps: int = DEFAULT_SUBSTEPS,
        settle_s: float = DEFAULT_SETTLE_S,
        kernel: str = "auto",
    ) -> None:
        use_kernel(kernel)  # refuse an unknown back end before anything runs
        self._kernel = kernel
        self._robot = Robot() if robot is None else robot
        if gripper is None:
            gripper = suction.gripper if suction is not None else GripperSpec.paper_cell()
        if not isinstance(gripper, GripperSpec):
            raise ValidationError(f"gripper must be a GripperSpec, got {type(gripper).__name__}")
        self._gripper = gripper
        world: CellPrior | None = None
        explicit_suction = suction is not None
        if prior is None or isinstance(prior, str | CellPrior):
            world = cell_prior(DEFAULT_CELL_PRIOR if prior is None else prior)
            prior = world.package
        elif not isinstance(prior, PackagePrior):
            raise ValidationError(f"prior must be a cell prior name, a CellPrior or a "
                                  f"PackagePrior, got {type(prior).__name__}")
        if suction is None:
            suction = world.suction_model(gripper) if world is not None else SuctionModel(
                gripper)
        elif not (np.array_equal(suction.gripper.cup_positions_m, gripper.cup_positions_m)
                  and suction.gripper.cup_radius_m == gripper.cup_radius_m
                  and suction.gripper.vacuum_kpa == gripper.vacuum_kpa):
            raise ValidationError("suction.gripper differs from gripper; give one gripper")
        self._suction = suction
        self._prior = prior
        self._prior_name = ("custom" if world is None or explicit_suction else world.name)
        self._camera = DepthCamera() if camera is None else camera
        self._mocap = MotionCapture() if mocap is None else mocap
        self._mass = MassSensor() if mass_sensor is None else mass_sensor
        self._wrench = WrenchSensor() if wrench_sensor is None else wrench_sensor
        if isinstance(substeps, bool) or int(substeps) != substeps or substeps < 1:
            raise ValidationError(f"substeps = {substeps!r} must be a positive integer")
        if 1.0 / (self._mocap.rate_hz * substeps) > 1e-3 + 1e-12:
            raise ValidationError(
                f"substeps = {substeps} at {self._mocap.rate_hz:g} Hz gives a step above 1 ms")
        self._substeps = int(substeps)
        self._settle = check_positive("settle_s", settle_s, unit="s", strict=False)

    # ------------------------------------------------------------------ properties

    @property
    def robot(self) -> Robot:
        """The arm's kinematics."""
        return self._robot

    @property
    def gripper(self) -> GripperSpec:
        """The suction gripper."""
        return self._gripper

    @property
    def suction(self) -> SuctionModel:
        """Capacity and drop model."""
        return self._suction

    @property
    def prior(self) -> PackagePrior:
        """Prior of the hidden package parameters."""
        return self._prior

    @property
    def prior_name(self) -> str:
        """Name of the cell prior (``"paper"``, ``"stress"``), or ``"custom"``."""
        return self._prior_name

    @property
    def dt_s(self) -> float:
        """Integrator step, s."""
        return 1.0 / (self._mocap.rate_hz * self._substeps)

    @property
    def frame_rate_hz(self) -> float:
        """MoCap frame rate, Hz."""
        return self._mocap.rate_hz

    def __repr__(self) -> str:
        return (f"VirtualCell({self._gripper.n_cups} cups at {self._gripper.vacuum_kpa:g} kPa, "
                f"dt = {self.dt_s * 1e3:.3g} ms, settle {self._settle:g} s)")

    # ------------------------------------------------------------------ pickup

    def pickup(self, package: PackageSpec, rng: np.random.Generator | int, *,
               hidden: HiddenParameters | None = None, rigid: bool = False) -> Pickup:
        """Pick a package up: draw its physical instance and observe it.

        Parameters
        ----------
        package : PackageSpec
            The observable package.
        rng : numpy.random.Generator or int
            Draws the packing state (unless ``hidden`` is given), the point cloud noise
            and the mass estimate.
        hidden : HiddenParameters, optional
            Use these hidden parameters instead of drawing them from the prior.
        rigid : bool, default False
            Pick the package up as a rigid box (ignored when ``hidden`` is given).

        Returns
        -------
        Pickup
        """
        if not isinstance(package, PackageSpec):
            raise ValidationError(f"package must be a PackageSpec, got {type(package).__name__}")
        self._gripper.check_payload(package.mass_kg)   # the robot could not lift it
        g = _generator(rng)
        if hidden is None:
            hidden = self._prior.draw(package, g, rigid=rigid)
        instance = PackageInstance(package, hidden, self._gripper)
        cloud = self._camera.capture(instance, g)
        mass = self._mass.measure(package.mass_kg, g)
        logger.debug("picked up %s: sag %s rad", package.name, np.round(instance.sag0_rad, 3))
        return Pickup(instance, cloud, mass)

    def rigid_twin(self, pickup: Pickup, rng: np.random.Generator | int) -> Pickup:
        """Pick up the rigid box of the same mass and size as ``pickup``'s package."""
        twin = pickup.instance.rigid_twin()
        g = _generator(rng)
        return Pickup(twin, self._camera.capture(twin, g), self._mass.measure(twin.mass_kg, g))

    # ------------------------------------------------------------------ execution

    def execute(self, pickup: Pickup, trajectory: Trajectory,
                rng: np.random.Generator | int) -> Recording:
        """Execute one trajectory with a package on the gripper; return the recording."""
        return self.run(pickup, trajectory, rng).recording

    def run(self, pickup: Pickup, trajectory: Trajectory,
            rng: np.random.Generator | int) -> Execution:
        """Execute one trajectory; return the recording and the ground truth."""
        return self.run_batch([pickup], [trajectory], [_generator(rng)])[0]

    def execute_batch(self, pickups: Sequence[Pickup],
                      trajectories: Sequence[Trajectory] | Trajectory,
                      rng: np.random.Generator | int | Sequence[np.random.Generator | int],
                      *, ids: Sequence[str] | None = None, derate: bool = False,
                      derate_bounds: tuple[float, float] = DEFAULT_DERATE_BOUNDS,
                      derate_tol: float = DEFAULT_DERATE_TOL,
                      metadata: Sequence[Mapping[str, Any]] | None = None) -> list[Recording]:
        """Execute B experiments in one vectorised integration; return their recordings.

        See :meth:`run_batch` for the parameters. The recordings are those of
        :meth:`run_batch`; the ground truth is not assembled.
        """
        return [rec for rec, _ in self._batch(
            pickups, trajectories, rng, ids=ids, derate=derate, derate_bounds=derate_bounds,
            derate_tol=derate_tol, metadata=metadata, truth=False)]

    def run_batch(self, pickups: Sequence[Pickup],
                  trajectories: Sequence[Trajectory] | Trajectory,
                  rng: np.random.Generator | int | Sequence[np.random.Generator | int],
                  *, ids: Sequence[str] | None = None, derate: bool = False,
                  derate_bounds: tuple[float, float] = DEFAULT_DERATE_BOUNDS,
                  derate_tol: float = DEFAULT_DERATE_TOL,
                  metadata: Sequence[Mapping[str, Any]] | None = None) -> list[Execution]:
        """Execute B experiments in one vectorised integration.

        Parameters
        ----------
        pickups : sequence of Pickup, length B
        trajectories : Trajectory or sequence of Trajectory, length B
            Joint trajectories of the cell's robot, starting and ending at rest, that
            the robot can execute (the module docstring). Repeated objects are checked
            and evaluated once (their TCP motion is shared).
        rng : Generator, int, or sequence of B of them
            A single generator (or seed) is split into B independent children
            (``Generator.spawn``); a sequence gives each experiment its own.
        ids : sequence of str, optional
            Experiment identifiers for the recordings (default: package names).
        derate : bool, default False
            Also measure every run's margin by vacuum derating and record it as
            ``Recording.derating`` (:class:`~fosplan.data.VacuumDerating`): the
            transport is repeated, with the same pickup and the run's own capacity
            factors, at fractions v of the supply vacuum chosen by bisection
            (:func:`~fosplan.data.bisect_vacuum`); v*, the centre of the final bracket,
            estimates the lowest fraction at which it holds. The swing does not depend
            on the vacuum, so a repeat costs one evaluation of the interface, not an
            integration: ``1 + bisect_steps`` extra evaluations per post-processing
            chunk (8 for the defaults; 9 when the upper bound is below 1). A real
            cell's repeats would also redraw the run-to-run and cup-to-cup vacuum
            variation and could let the packing settle; here the pickup and the factors
            are reused, which a cell approximates by not re-gripping between repeats
            (``docs/campaigns.md``).
        derate_bounds : (float, float), default (0.3, 1.0)
            Bisection bounds ``(lower, upper)``, fractions of the supply vacuum,
            ``0 < lower < upper <= 1``.
        derate_tol : float, default 0.01
            Largest width of the final bracket, fraction of the supply vacuum.
        metadata : sequence of mapping, length B, optional
            Entries added to each recording's metadata after the cell's own (an
            experiment's campaign facts: family, move, speed).

        Returns
        -------
        list of Execution

        Raises
        ------
        ValidationError
            A trajectory the robot cannot execute (its interpolant exceeds a joint
            limit by more than 1 %, its derivatives disagree with its positions), one
            that does not start or end at rest or lasts longer than
            :data:`MAX_EXECUTION_DURATION_S`, a batch of more than
            :data:`MAX_BATCH_FRAMES` frames, or bad settings.
        """
        pickups = list(pickups)
        runs = self._batch(pickups, trajectories, rng, ids=ids, derate=derate,
                           derate_bounds=derate_bounds, derate_tol=derate_tol,
                           metadata=metadata, truth=True)
        return [Execution(rec, cast(RunTruth, truth), pickup)
                for (rec, truth), pickup in zip(runs, pickups, strict=True)]

    # ------------------------------------------------------------------ internals

    def _batch(self, pickups: Sequence[Pickup], trajectories: Sequence[Trajectory] | Trajectory,
               rng: np.random.Generator | int | Sequence[np.random.Generator | int], *,
               ids: Sequence[str] | None, derate: bool, derate_bounds: tuple[float, float],
               derate_tol: float, metadata: Sequence[Mapping[str, Any]] | None,
               truth: bool) -> list[tuple[Recording, RunTruth | None]]:
        """:meth:`run_batch`: the recordings and, when ``truth``, the ground truths."""
        started = time.perf_counter()
        if not isinstance(derate, bool | np.bool_):
            raise ValidationError(f"derate = {derate!r} must be a bool")
        derating = check_derate_settings(derate_bounds, derate_tol) if derate else None
        pickups = list(pickups)
        B = len(pickups)
        if B == 0:
            raise ShapeError("no pickup given; a batch needs at least one experiment")
        for i, p in enumerate(pickups):
            if not isinstance(p, Pickup):
                raise ValidationError(f"pickups[{i}] is a {type(p).__name__}, not a Pickup")
            if p.instance.gripper is not self._gripper and not np.array_equal(
                    p.instance.gripper.cup_positions_m, self._gripper.cup_positions_m):
                raise ValidationError(f"pickups[{i}] was made on another gripper")
        trajs = [trajectories] * B if isinstance(trajectories, Trajectory) else list(trajectories)
        if len(trajs) != B:
            raise ShapeError(f"{len(trajs)} trajectories for {B} pickups")
        rngs = self._generators(rng, B)
        if ids is None:
            names = [p.spec.name for p in pickups]
        else:
            names = [str(s) for s in ids]
            if len(names) != B:
                raise ShapeError(f"{len(names)} ids for {B} pickups")
        base = self._metadata()
        if metadata is None:
            metas = [base] * B
        else:
            metadata = list(metadata)
            if len(metadata) != B:
                raise ShapeError(f"{len(metadata)} metadata entries for {B} pickups")
            for i, m in enumerate(metadata):
                if not isinstance(m, Mapping):
                    raise ValidationError(f"metadata[{i}] is a {type(m).__name__}, not a "
                                          "mapping")
            metas = [{**base, **m} for m in metadata]

        for i, tr in enumerate(trajs):
            if not isinstance(tr, Trajectory):
                raise ValidationError(f"trajectories[{i}] is a {type(tr).__name__}, "
                                      "not a Trajectory")
        self._check_size(trajs)
        motions: dict[int, FrameMotion] = {}
        for i, tr in enumerate(trajs):
            if id(tr) not in motions:
                # the motion the cell runs is the trajectory's interpolant: refuse one the
                # robot cannot execute (limits exceeded between the samples, velocities
                # or accelerations that are not those of the positions)
                require_executable(tr, self._robot.limits, name=f"trajectories[{i}]")
                motions[id(tr)] = frame_motion(self._robot, tr, self._mocap.rate_hz,
                                               self._settle, i)
        per = [motions[id(tr)] for tr in trajs]
        frames = np.array([len(m.t) for m in per])
        drive = stack_drive(per, self._mocap.rate_hz)
        instances = [p.instance for p in pickups]
        params = SwingParameters.from_instances(instances)
        factors = np.array([self._suction.draw_factors(g) for g in rngs])
        swing = simulate_swing(params, drive, substeps=self._substeps, store_every=self._substeps,
                               kernel=self._kernel)
        out: list[tuple[Recording, RunTruth | None]] = []
        for lo in range(0, B, _POST_CHUNK):
            idx = np.arange(lo, min(lo + _POST_CHUNK, B))
            out.extend(self._post(idx, instances, pickups, trajs, per, frames, params, drive,
                                  swing, factors, rngs, names, metas, derating, truth))
        n_drop = sum(rec.dropped for rec, _ in out)
        logger.info("executed %d experiment(s) (%d trajectories): %d dropped%s, %.3f s", B,
                    len(motions), n_drop, ", derated" if derating else "",
                    time.perf_counter() - started)
        return out

    def _check_size(self, trajs: list[Trajectory]) -> None:
        """Refuse trajectories or a batch too large to execute (before any work).

        Raises
        ------
        ValidationError
            A trajectory longer than :data:`MAX_EXECUTION_DURATION_S` or with more than
            ``MAX_TRAJECTORY_SAMPLES`` samples, or a batch of more than
            :data:`MAX_BATCH_FRAMES` frames.
        """
        frames = 0
        for i, tr in enumerate(trajs):
            if tr.duration > MAX_EXECUTION_DURATION_S:
                raise ValidationError(
                    f"trajectories[{i}] lasts {tr.duration:.6g} s, longer than the "
                    f"{MAX_EXECUTION_DURATION_S:g} s the cell executes")
            if len(tr) > MAX_TRAJECTORY_SAMPLES:
                raise ValidationError(
                    f"trajectories[{i}] has {len(tr)} samples, more than the "
                    f"{MAX_TRAJECTORY_SAMPLES} the cell executes")
            frames += math.floor((tr.duration + self._settle) * self._mocap.rate_hz + 1e-9) + 1
        if frames > MAX_BATCH_FRAMES:
            raise ValidationError(
                f"the batch of {len(trajs)} experiment(s) has {frames} MoCap frames "
                f"({self._mocap.rate_hz:g} Hz, {self._settle:g} s settling included), more "
                f"than the {MAX_BATCH_FRAMES} the cell integrates at once; execute fewer "
                "repeats or shorter trajectories")

    @staticmethod
    def _generators(rng: object, n: int) -> list[np.random.Generator]:
        if isinstance(rng, np.random.Generator) or isinstance(rng, int | np.integer):
            return list(_generator(rng).spawn(n))
        if isinstance(rng, Sequence):
            if len(rng) != n:
                raise ShapeError(f"{len(rng)} generators for {n} experiments")
            return [_generator(g, f"rng[{i}]") for i, g in enumerate(rng)]
        raise ValidationError(f"rng = {rng!r}: pass a Generator, an int seed or a sequence of "
                              "them")

    def _post(self, idx: np.ndarray, instances: list[PackageInstance], pickups: list[Pickup],
              trajs: list[Trajectory], per: list[FrameMotion], frames: np.ndarray,
              params: SwingParameters, drive: ToolDrive, swing: SwingTrajectory,
              factors: np.ndarray, rngs: list[np.random.Generator],
              names: list[str], metas: list[dict[str, Any]],
              derating: tuple[float, float, float] | None = None, truth: bool = True
              ) -> list[tuple[Recording, RunTruth | None]]:
        """Loads, curvature, capacity, drop and recordings of experiments ``idx`` (and
        their ground truths when ``truth``)."""
        p = SwingParameters(params.mass_kg[idx], params.pivot_m[idx], params.length_m[idx],
                            params.inertia_kgm2[idx], params.stiffness_nm_rad[idx],
                            params.damping_nms_rad[idx], params.locked[idx])
        d = ToolDrive(drive.rate_hz, drive.gravity[idx], drive.linear_acceleration[idx],
                      drive.angular_velocity[idx], drive.angular_acceleration[idx])
        s = SwingTrajectory(swing.dt_s, swing.angle[idx], swing.rate[idx],
                            swing.acceleration[idx])
        loads = content_loads(p, d, s, kernel=self._kernel)
        test = drop_test(self._suction, [instances[i] for i in idx], loads, factors[idx],
                         frames[idx], swing.dt_s, kernel=self._kernel)
        derated: list[VacuumDerating | None] = [None] * len(idx)
        if derating is not None:
            derated = derate(self._suction, test, factors[idx], *derating)
        state, first, held = test.state, test.first_drop, test.held_demand
        out = []
        for c, i in enumerate(idx):
            m = per[i]
            Kf = len(m.t)
            dropped = bool(first[c] >= 0)
            drop_t = float(m.t[first[c]]) if dropped else None
            attached = int(first[c]) + 1 if dropped else Kf
            th_f = test.curvature[c, :Kf]
            meas = self._mocap.measure(th_f, rngs[i])
            wr_f = np.concatenate([loads.force_n[c, :Kf], loads.moment_nm[c, :Kf]], axis=1)
            gone = np.zeros(Kf, dtype=bool) if drop_t is None else np.arange(Kf) >= first[c]
            meas[gone] = np.nan
            wr_meas = self._wrench.measure(np.where(gone[:, None], 0.0, wr_f), rngs[i])
            rec = Recording(
                t=m.t, curvature=meas, tcp=m.tcp, trajectory=trajs[i], dropped=dropped,
                drop_time_s=drop_t, observation=pickups[i].observation, wrench=wr_meas,
                frame_rate_hz=self._mocap.rate_hz, experiment_id=names[i],
                metadata=metas[i], derating=derated[c])
            if not truth:
                out.append((rec, None))
                continue
            dem = test.demand[c, :Kf]
            k_peak = int(np.argmax(dem[:attached]))
            run_truth = RunTruth(
                t=m.t, curvature=readonly(th_f), swing=readonly(s.angle[c, :Kf]),
                demand=readonly(dem), wrench=readonly(wr_f),
                cup_peak_ratio=readonly(state.cup_ratio[c, :attached].max(axis=0)),
                friction_peak_ratio=float(state.friction_ratio[c, :attached].max()),
                peak_demand=float(dem[k_peak]), peak_time_s=float(m.t[k_peak]),
                capacity_factors=readonly(factors[i]), drop_cause=test.drop_cause(c),
                nominal_demand=readonly(test.nominal_demand[c, :Kf]),
                held_peak_demand=float(held[c]),
                margin=float(1.0 / held[c]) if held[c] > 0 else math.inf)
            out.append((rec, run_truth))
        return out

    def _metadata(self) -> dict[str, Any]:
        return {"source": "fosplan.testbed.VirtualCell", "prior": self._prior_name,
                "integrator": "rk2",
                "dt_s": self.dt_s, "settle_s": self._settle,
                "dwell_s": self._suction.dwell_s}

