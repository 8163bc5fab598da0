"""Commands of the robot and the virtual cell: ``robot``, ``pickup``, ``plan``, ``execute``.

A transport on the virtual cell is three commands: ``pickup`` writes the observed
package, ``plan`` times a path for it, ``execute`` runs the trajectory on the cell.
Exit codes (``docs/cli.md``): 0 done, 1 ``plan`` found no safe trajectory (the reason
is printed, nothing is written), 2 invalid input (a one-line message naming the option
or field, the value, the bound and the unit), 3 an internal error.
"""

from __future__ import annotations

import json
import logging
import warnings
from pathlib import Path
from typing import Annotated

import typer

from fosplan.cli.common import (
    INFEASIBLE_EXIT_CODE,
    ConfigOption,
    Decision,
    FosModel,
    JsonOption,
    PriorOption,
    Strategy,
    check_fos_model,
    check_output_file,
    check_output_folder,
    check_prior,
    check_repeats,
    decision_z,
    load_cell,
    reports_errors,
    seed_option,
)
from fosplan.errors import ValidationError

__all__ = ["execute", "pickup", "plan", "robot"]

logger = logging.getLogger(__name__)


@reports_errors()
def robot(config: ConfigOption = None, as_json: JsonOption = False) -> None:
    """Print the robot model: joint limits (deg, deg/s, deg/s^2, deg/s^3), the TCP offset (m)."""
    cell = load_cell(config)
    info = cell.build_robot().describe()
    info["cell"] = cell.name
    info["cell_config"] = cell.source
    if as_json:
        typer.echo(json.dumps(info, indent=2))
        return
    from rich.console import Console
    from rich.table import Table

    table = Table(title=f"{info['model']} (TCP {info['tcp_offset_m']:.3f} m beyond the flange)")
    for col in ("joint", "min deg", "max deg", "vel deg/s", "acc deg/s^2", "jerk deg/s^3"):
        table.add_column(col, justify="right")
    for j in info["joints"]:
        table.add_row(
            j["name"],
            f"{j['lower_deg']:.1f}",
            f"{j['upper_deg']:.1f}",
            f"{j['velocity_deg_s']:.1f}",
            f"{j['acceleration_deg_s2']:.1f}",
            f"{j['jerk_deg_s3']:.0f}",
        )
    Console().print(table)


@reports_errors()
def pickup(
    package: Annotated[Path, typer.Option(help="Package file (JSON): name, mass_kg, envelope_m, "
                                               "content_m, edge_distances_m [, testbed].")],
    out: Annotated[Path, typer.Option(help="Pickup folder to write.")],
    seed: Annotated[int, seed_option("Seeds the packing state, cloud and mass.")] = 0,
    prior: PriorOption = "paper",
    config: ConfigOption = None,
    overwrite: Annotated[bool, typer.Option(help="Replace an existing pickup folder.")] = False,
    as_json: JsonOption = False,
) -> None:
    """Pick a package up on the virtual cell: write the cloud (PLY) and observation.json."""
    from fosplan.testbed import VirtualCell
    from fosplan.testbed.files import OBSERVATION_FILE, read_package_file, write_pickup

    check_output_folder(out, overwrite)
    check_prior(prior)
    spec, hidden = read_package_file(package)
    cfg = load_cell(config)
    cell = VirtualCell(cfg.build_robot(), gripper=cfg.gripper, prior=prior)
    pick = cell.pickup(spec, seed, hidden=hidden)
    write_pickup(out, pick, seed=seed, prior=prior)
    info = {"package": spec.name, "mass_estimate_kg": pick.mass_estimate_kg,
            "points": int(pick.point_cloud.shape[0]), "observation": str(out / OBSERVATION_FILE),
            "seed": seed}
    if as_json:
        typer.echo(json.dumps(info))
    else:
        typer.echo(f"picked up {spec.name}: {pick.mass_estimate_kg:.3f} kg estimated, "
                   f"{info['points']} points; wrote {info['observation']}")


def _check_plan_options(strategy: str, scale: float | None, threshold: float | None,
                        fos_model: str | None, out: Path, *, observation: Path,
                        overwrite: bool, allow_below_one: bool) -> None:
    """Check the options of ``fosplan plan`` before anything is read.

    Raises
    ------
    ValidationError
        Naming the option, its value and the valid choices or range: an unknown
        strategy or FOS model, a scale outside (0, 1], a threshold <= 0 (or below 1
        without ``--allow-threshold-below-one``), an ``--out`` that is not a .csv,
        .json or .yaml file or a .mcap or .db3 bag folder, that exists (without
        ``--overwrite``) or that is the observation.
    """
    from fosplan.planning import STRATEGIES

    if strategy not in STRATEGIES:
        raise ValidationError(f"--strategy {strategy!r}: choose one of {', '.join(STRATEGIES)}",
                              field="--strategy")
    if strategy == "uniform" and scale is None:
        raise ValidationError("--strategy uniform needs --scale F, 0 < F <= 1", field="--scale")
    if scale is not None and not 0 < scale <= 1:
        raise ValidationError(f"--scale {scale:g} is outside (0, 1]", field="--scale")
    if threshold is not None and not threshold > 0:
        raise ValidationError(f"--threshold {threshold:g} must be > 0", field="--threshold")
    if threshold is not None and threshold < 1.0 and not allow_below_one:
        raise ValidationError(
            f"--threshold {threshold:g} is below 1: a predicted FOS below 1 predicts a "
            "drop, so such a plan is not safe; pass --allow-threshold-below-one to plan "
            "with it anyway", field="--threshold")
    if fos_model is not None:
        check_fos_model(fos_model)
    if out.suffix.lower() in BAG_SUFFIXES:
        if out.exists() and not (out / "metadata.yaml").is_file():
            raise ValidationError(f"--out {out} exists and is not a rosbag2 bag; it is not "
                                  "replaced", field="--out")
        if not out.parent.is_dir():
            raise ValidationError(f"--out {out}: its folder {out.parent} does not exist",
                                  field="--out")
    else:
        check_output_file(out, "--out", suffixes=(".csv", ".json", ".yaml", ".mcap", ".db3"))
    if out.resolve() == observation.resolve() or (
            out.exists() and observation.exists() and out.samefile(observation)):
        raise ValidationError(f"--out {out} is the observation file --observation "
                              f"{observation}; write the trajectory elsewhere", field="--out")
    if out.exists() and not overwrite:
        raise ValidationError(f"--out {out} exists; pass --overwrite to replace it",
                              field="--out")


def _joint_names(names: str, n_joints: int) -> tuple[str, ...]:
    """``--joint-names``: a set name or comma-separated names, checked."""
    from fosplan.data.ros2 import joint_names_of

    try:
        return joint_names_of(names, n_joints)
    except ValidationError as exc:
        raise ValidationError(f"--joint-names: {exc}", field="--joint-names") from None


#: ``--out`` suffixes written as rosbag2 bag folders.
BAG_SUFFIXES = (".mcap", ".db3")


def _write_plan(trajectory, out: Path, joint_names: str | tuple[str, ...],
                overwrite: bool) -> None:
    """Write the planned trajectory in the format named by ``out``'s suffix."""
    suffix = out.suffix.lower()
    if suffix in BAG_SUFFIXES:
        from fosplan.data.ros2 import write_trajectory_bag

        write_trajectory_bag(trajectory, out, joint_names=joint_names, overwrite=overwrite)
    elif suffix == ".yaml":
        from fosplan.core.io import atomic_write
        from fosplan.data.ros2 import goal_yaml

        with atomic_write(out) as fh:
            fh.write(goal_yaml(trajectory, joint_names))
    else:
        trajectory.write(out)


@reports_errors()
def plan(
    observation: Annotated[Path, typer.Option(help="observation.json of the held package.")],
    path: Annotated[str, typer.Option(help="Transport task: a shipped name (tau1..tau6) or a "
                                           "task JSON file.")],
    out: Annotated[Path, typer.Option(help="Trajectory to write: CSV or JSON (with per-edge "
                                           "FOS), a ROS 2 bag folder (.mcap or .db3, one "
                                           "JointTrajectory message), or a FollowJointTrajectory "
                                           "goal (.yaml).")],
    model: Annotated[Path | None, typer.Option(
        help="Model folder ('fosplan train'); default: the embedded model.")] = None,
    strategy: Annotated[Strategy, typer.Option(
        help="optimized (FOS-constrained), fast (robot limits), uniform (limits x --scale), "
             "or one refinement: retime, sqp.")] = Strategy.optimized,
    scale: Annotated[float | None, typer.Option(
        help="Limit scaling in (0, 1] for --strategy uniform.")] = None,
    threshold: Annotated[float | None, typer.Option(
        help="FOS threshold (dimensionless, >= 1 unless --allow-threshold-below-one); "
             "default: the cell config's, else the model's own (1.06 or the trained one "
             "for the paper's model, 1.0 for the calibrated margin model).")] = None,
    fos_model: Annotated[FosModel | None, typer.Option(
        help="paper (Model 3) or margin (measured-margin model with its calibrated "
             "offset); default: the model's own.")] = None,
    decision: Annotated[Decision | None, typer.Option(
        help="FOS used against the threshold: mean (the GPR mean, the paper's rule) or "
             "lower-bound (mean - 1.645 std: safer, slower); default: the model's own. "
             "The mean of the paper's model gives way to the lower bound for a package "
             "above the training data (the reason says so).")] = None,
    allow_threshold_below_one: Annotated[bool, typer.Option(
        "--allow-threshold-below-one",
        help="Accept a --threshold below 1 (a predicted FOS below 1 predicts a drop).")
    ] = False,
    allow_outside_training: Annotated[bool, typer.Option(
        "--allow-outside-training",
        help="Plan a package whose content is higher, or an edge distance shorter, than "
             "any training package's on the model anyway (a warning says so) instead of "
             "refusing it.")] = False,
    overwrite: Annotated[bool, typer.Option(
        help="Replace an existing --out file (never the --observation file).")] = False,
    joint_names: Annotated[str | None, typer.Option(
        help="Joint names in a ROS 2 export: iiwa (iiwa_joint_1..7), lbr (lbr_A1..A7) or "
             "seven names separated by commas; default the cell config's (iiwa).")] = None,
    jerk_limit: Annotated[bool, typer.Option(
        "--jerk-limit", help="Follow the plan under the cell's joint jerk limits (Ruckig), "
                             "re-check its FOS (slowing down if needed) and write that.")
    ] = False,
    config: ConfigOption = None,
    as_json: JsonOption = False,
) -> None:
    """Plan a transport: the fastest trajectory whose predicted FOS stays >= THRESHOLD.

    Exit code 0: planned (file written); 1: infeasible (reason printed, nothing
    written), including a package unlike every training package (a content higher, or
    an edge distance shorter, than theirs; ``--allow-outside-training`` plans it
    anyway); 2: invalid input. ``min_fos_edge`` in the JSON output is the edge (1-4)
    of the smallest FOS; ``warnings`` lists what the plan was made despite (a mass
    estimate far from the label, Model 3's lower bound taken for a package beyond its
    training data, a package planned with ``--allow-outside-training``). With
    ``--jerk-limit`` the JSON output has ``jerk_limit``: the planned and the written
    duration, the peak jerk per joint before and after (rad/s^3) against the limits,
    the slow-down applied and the path deviation.
    """
    from fosplan.data.observation import read_observation
    from fosplan.models.predictor import FOSPredictor, PackageState
    from fosplan.planning import plan as plan_transport
    from fosplan.planning import resolve_task

    _check_plan_options(strategy, scale, threshold, fos_model, out, observation=observation,
                        overwrite=overwrite, allow_below_one=allow_threshold_below_one)
    z = decision_z(decision) if decision is not None else "keep"
    cfg = load_cell(config)
    robot_model = cfg.build_robot()
    names = (cfg.ros_joint_names(robot_model.n_joints) if joint_names is None
             else _joint_names(joint_names, robot_model.n_joints))
    model = model if model is not None else cfg.model
    if model is None:
        cfg.require_paper_gripper()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        obs = read_observation(observation, camera_to_tcp=cfg.camera_to_tcp)
        state = PackageState.from_observation(obs, gripper=cfg.gripper)
    notes = [str(w.message) for w in caught]   # e.g. a mass estimate far from the label
    for note in notes:
        logger.warning("%s", note)
    threshold = threshold if threshold is not None else cfg.threshold
    predictor = FOSPredictor.load(model) if model is not None else FOSPredictor.default()
    predictor = predictor.with_options(threshold=threshold, conservative_z=z,
                                       fos_model=fos_model,
                                       allow_outside_training=allow_outside_training)
    bound = predictor.for_planning(state)
    if bound.note:  # e.g. the decision changed for a package beyond the training data
        notes.append(bound.note)
    task = resolve_task(path)
    # the predictor carries its threshold (its own, or --threshold); the planner reads it
    res = plan_transport(robot_model, task, bound, strategy=strategy, scale=scale,
                         jerk_limited=jerk_limit)
    if res.trajectory is not None:
        _write_plan(res.trajectory, out, names, overwrite)
    info = res.to_dict()
    info["fos_model"] = predictor.fos_model
    info["warnings"] = notes
    info["cell"] = cfg.name
    if res.trajectory is not None:
        info["out"] = str(out)
    if as_json:
        typer.echo(json.dumps(info))
    elif res.trajectory is not None:
        typer.echo(f"{task.name}, {obs.spec.name}: {info['duration_s']:.3f} s, minimum FOS "
                   f"{info['min_fos']:.3f} (threshold {res.threshold:g}), planned in "
                   f"{1e3 * info['planning_time_s']:.0f} ms ({strategy}); wrote {out}")
        if res.jerk is not None:
            jl = res.jerk
            typer.echo(f"jerk limit: {jl.input_duration_s:.3f} s -> {jl.duration_s:.3f} s "
                       f"(+{jl.added_s:.3f} s); peak jerk {max(jl.peak_jerk / jl.jerk_limits):.3f}"
                       f" x the limit (planned: {max(jl.peak_jerk_in / jl.jerk_limits):.1f} x)")
    else:
        typer.secho(f"infeasible: {info['reason']}", err=True, fg=typer.colors.YELLOW)
    if res.trajectory is None:
        raise typer.Exit(code=INFEASIBLE_EXIT_CODE)


@reports_errors()
def execute(
    pickup_dir: Annotated[Path, typer.Option("--pickup", help="Pickup folder ('fosplan pickup').")],
    trajectory: Annotated[Path, typer.Option(help="Joint trajectory (CSV or JSON).")],
    repeats: Annotated[int, typer.Option(help="Executions of the trajectory.")] = 1,
    seed: Annotated[int, seed_option("Seeds the executions.")] = 0,
    config: ConfigOption = None,
    as_json: JsonOption = False,
) -> None:
    """Execute a trajectory on the virtual cell with the picked package, REPEATS times.

    The cell runs the cell prior the package was picked up on (``fosplan pickup
    --prior``). ``margins`` in the JSON output are the runs' true Factors of Safety
    (noise-free, evaluation only). A trajectory the robot cannot execute is refused
    (exit code 2): one whose motion between the samples (the quintic interpolant the
    cell runs) exceeds a joint limit by more than 1 %, whose velocities or
    accelerations are not those of its positions, that lasts longer than 120 s, or
    whose REPEATS executions exceed the cell's batch (2.5 million MoCap frames).
    """
    import numpy as np

    from fosplan.core import Trajectory
    from fosplan.testbed import VirtualCell
    from fosplan.testbed.files import pickup_prior, read_pickup

    check_repeats(repeats)
    cfg = load_cell(config)
    cell = VirtualCell(cfg.build_robot(), gripper=cfg.gripper, prior=pickup_prior(pickup_dir))
    pick = read_pickup(pickup_dir, cell)
    traj = Trajectory.read(trajectory, limits=cell.robot.limits)
    rngs = [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(repeats)]
    runs = cell.run_batch([pick] * repeats, traj, rngs)
    drops = [e.recording.drop_time_s for e in runs if e.recording.dropped]
    info = {"successes": repeats - len(drops), "drops": len(drops),
            "drop_times_s": [round(float(t), 4) for t in drops],
            "duration_s": traj.duration, "package": pick.spec.name,
            "prior": cell.prior_name,
            "margins": [round(float(e.truth.margin), 4) for e in runs]}
    if as_json:
        typer.echo(json.dumps(info))
    else:
        times = ", ".join(f"{t:.3f} s" for t in info["drop_times_s"]) or "-"
        typer.echo(f"{pick.spec.name}: {info['successes']} of {repeats} held, "
                   f"{info['drops']} dropped (at {times}); trajectory {traj.duration:.3f} s")
