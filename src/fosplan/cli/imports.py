"""``fosplan import c3d|rosbag``: recordings from MoCap systems and ROS bags as MoCap runs.

Each command writes ``NAME.npz`` + ``NAME.json`` (and, from a bag with a pickup cloud,
``NAME.pickup.ply``) into ``--out DIR``, a folder of runs that ``fosplan model1
--mocap-dir``, ``fosplan amplitude --train`` and ``fosplan curvature --mocap`` read.
What the recording does not hold (masses, dimensions, factor levels) comes from
``--info FILE`` (JSON) and the options that override it. ``docs/import.md`` describes
the formats and what is derived.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from fosplan.cli.common import JsonOption, check_folder_path, reports_errors
from fosplan.errors import ValidationError

if TYPE_CHECKING:
    from fosplan.data.mocap import MocapRun
    from fosplan.data.mocap.build import RunInfo

__all__ = ["LEVEL_LETTERS", "app", "c3d", "rosbag"]

logger = logging.getLogger(__name__)

app = typer.Typer(help="Import a recording (C3D file, ROS bag) as a MoCap run.",
                  no_args_is_help=True)

#: ``--levels``: one letter per factor, in the order of the run names (``HHMHL``).
LEVEL_LETTERS = {"L": "low", "M": "medium", "H": "high"}
_FACTORS = ("package_size", "object_size", "object_mass", "velocity", "final_orientation")

OutOption = Annotated[Path, typer.Option(
    "--out", help="Folder of runs to write NAME.npz + NAME.json into (created if missing).")]
InfoOption = Annotated[Path | None, typer.Option(
    help="JSON with what the recording lacks: envelope_mass_kg, inner_object_mass_kg, "
         "envelope_dims_m, inner_object_diameter_m, levels (a run's NAME.json works).")]
NameOption = Annotated[str | None, typer.Option(help="Run name (default: the file's stem).")]
EnvMassOption = Annotated[float | None, typer.Option(
    "--envelope-mass", help="Mass of the empty envelope, kg.")]
ObjMassOption = Annotated[float | None, typer.Option(
    "--object-mass", help="Mass of the inner object with its weight, kg.")]
DimsOption = Annotated[tuple[float, float] | None, typer.Option(
    "--envelope-dims", help="The envelope's two side lengths, m.")]
DiameterOption = Annotated[float | None, typer.Option(
    "--object-diameter", help="Diameter of the inner object, m.")]
LevelsOption = Annotated[str | None, typer.Option(
    help="Factor levels as five letters L/M/H: package size, object size, mass, velocity, "
         "final orientation (e.g. HHMHL).")]
CupOffsetOption = Annotated[tuple[float, float, float] | None, typer.Option(
    "--cup-offset", help="Suction cup in the tool frame, m (default 0 0 0: the tool origin).")]
CutoffOption = Annotated[float, typer.Option(
    "--cutoff", help="Low-pass cut-off of the derived velocities, Hz; 0: no filter.")]
OverwriteOption = Annotated[bool, typer.Option(help="Replace the run's files if they exist.")]


def _levels(text: str) -> dict[str, str]:
    """``HHMHL`` -> the five factor levels."""
    letters = text.strip().upper()
    if len(letters) != len(_FACTORS) or any(c not in LEVEL_LETTERS for c in letters):
        raise ValidationError(f"--levels {text!r}: give {len(_FACTORS)} letters of L, M, H "
                              f"({', '.join(_FACTORS)})", field="--levels")
    return {f: LEVEL_LETTERS[c] for f, c in zip(_FACTORS, letters, strict=True)}


def _run_info(source: Path, info: Path | None, *, name: str | None, envelope_mass: float | None,
              object_mass: float | None, envelope_dims: tuple[float, float] | None,
              object_diameter: float | None, levels: str | None) -> RunInfo:
    """The run information: ``--info`` with the options laid over it."""
    from fosplan.core.io import read_json_file
    from fosplan.data.mocap.build import RunInfo

    doc: dict[str, Any] = dict(read_json_file(info, what="run information")) if info else {}
    if not isinstance(doc, dict):
        raise ValidationError(f"--info {info}: expected a JSON object", field="--info")
    given = {"envelope_mass_kg": envelope_mass, "inner_object_mass_kg": object_mass,
             "envelope_dims_m": envelope_dims, "inner_object_diameter_m": object_diameter,
             "levels": _levels(levels) if levels else None}
    doc.update({k: v for k, v in given.items() if v is not None})
    in_file = doc.pop("run", None) or doc.pop("name", None)
    run_name = name or in_file or _stem(source)
    return RunInfo.from_mapping(doc, name=run_name)


def _stem(path: Path) -> str:
    name = path.name
    for suffix in (".c3d", ".mcap", ".db3", ".bag"):
        if name.lower().endswith(suffix):
            return name[: -len(suffix)]
    return name


def _check_out(out: Path, name: str, overwrite: bool, extra: tuple[str, ...] = ()) -> None:
    """Refuse, before reading the recording, to replace a run's files without --overwrite."""
    check_folder_path(out, "--out")
    if overwrite:
        return
    for f in (f"{name}.npz", f"{name}.json", *extra):
        if (out / f).exists():
            raise ValidationError(f"{out / f} exists; pass --overwrite to replace it",
                                  field="--out")


def _report(run: MocapRun, npz: Path, as_json: bool) -> None:
    from fosplan.perception.mocap import mocap_curvature_series

    series = mocap_curvature_series(run)
    out = {"run": run.name, "path": str(npz), "frames": run.n_frames,
           "frame_rate_hz": run.frame_rate_hz, "duration_s": run.duration_s,
           "markers": run.n_markers, "frames_with_curvature": int(series.ok.any(axis=1).sum()),
           "import": json.loads(json.dumps(_plain(run.metadata["import"])))}
    if as_json:
        typer.echo(json.dumps(out))
        return
    typer.echo(f"wrote {npz} ({run.n_frames} frames at {run.frame_rate_hz:g} Hz, "
               f"{run.duration_s:.3f} s, {run.n_markers} marker observations; edge curvature "
               f"estimable in {out['frames_with_curvature']} frames)")


def _plain(value: Any) -> Any:
    if isinstance(value, dict) or hasattr(value, "items"):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    return value


@app.command("c3d")
@reports_errors()
def c3d(
    file: Annotated[Path, typer.Argument(help="The C3D file (POINT:UNITS mm, cm or m).")],
    out: OutOption,
    info: InfoOption = None,
    name: NameOption = None,
    envelope_mass: EnvMassOption = None,
    object_mass: ObjMassOption = None,
    envelope_dims: DimsOption = None,
    object_diameter: DiameterOption = None,
    levels: LevelsOption = None,
    tool_origin: Annotated[str, typer.Option(help="Label of the tool-origin marker.")]
    = "TOOL_O",
    tool_x: Annotated[str, typer.Option(help="Label of a marker on the tool's +x axis.")]
    = "TOOL_X",
    tool_y: Annotated[str, typer.Option(help="Label of a marker towards the tool's +y axis.")]
    = "TOOL_Y",
    tool_markers: Annotated[str | None, typer.Option(
        help="Instead of origin/x/y: 3+ comma-separated labels of a rigid body fitted per "
             "frame (Kabsch) to its first full frame; --tool-origin names its origin marker "
             "if it is one of them, else the centroid is.")] = None,
    envelope: Annotated[list[str] | None, typer.Option(
        help="Label pattern of envelope markers (shell-style, case-insensitive; repeat for "
             "more). Default '*': every other point, unlabelled ones included.")] = None,
    object_label: Annotated[str | None, typer.Option(
        "--object", help="Label of a marker on the inner object.")] = None,
    cup: Annotated[str | None, typer.Option(help="Label of a marker on the suction cup.")]
    = None,
    cup_offset: CupOffsetOption = None,
    cutoff: CutoffOption = 25.0,
    max_gap: Annotated[float, typer.Option(
        help="Longest tool occlusion bridged by interpolation, s.")] = 0.1,
    overwrite: OverwriteOption = False,
    as_json: JsonOption = False,
) -> None:
    """Import a C3D file (labelled markers per frame) as a MoCap run."""
    from fosplan.data.c3d import (
        AxisMarkers,
        C3DImport,
        RigidBodyMarkers,
        import_c3d,
    )
    from fosplan.data.mocap.build import write_mocap_run

    run_info = _run_info(file, info, name=name, envelope_mass=envelope_mass,
                         object_mass=object_mass, envelope_dims=envelope_dims,
                         object_diameter=object_diameter, levels=levels)
    _check_out(out, run_info.name, overwrite)
    if not max_gap >= 0:
        raise ValidationError.out_of_range("--max-gap", max_gap, lower=0.0, unit="s")
    if tool_markers:
        labels = tuple(s.strip() for s in tool_markers.split(",") if s.strip())
        tool: AxisMarkers | RigidBodyMarkers = RigidBodyMarkers(
            labels, origin=tool_origin if tool_origin in labels else None)
    else:
        tool = AxisMarkers(tool_origin, tool_x, tool_y)
    options = C3DImport(tool=tool, envelope=tuple(envelope or ("*",)), object_label=object_label,
                        cup_label=cup, cup_offset_m=cup_offset or (0.0, 0.0, 0.0),
                        cutoff_hz=cutoff or None, max_gap_s=max_gap)
    run = import_c3d(file, run_info, options)
    npz = write_mocap_run(run, out, overwrite=overwrite)
    _report(run, npz, as_json)


@app.command("rosbag")
@reports_errors()
def rosbag(
    bag: Annotated[Path, typer.Argument(
        help="A rosbag2 folder (.mcap or .db3 storage) or a ROS 1 .bag file.")],
    out: OutOption,
    info: InfoOption = None,
    name: NameOption = None,
    envelope_mass: EnvMassOption = None,
    object_mass: ObjMassOption = None,
    envelope_dims: DimsOption = None,
    object_diameter: DiameterOption = None,
    levels: LevelsOption = None,
    pose_topic: Annotated[str, typer.Option(
        help="Tool pose: PoseStamped / TransformStamped, or TFMessage with --tf-parent and "
             "--tf-child.")] = "/tool/pose",
    tf_parent: Annotated[str | None, typer.Option(help="Parent frame of the tool's TF.")]
    = None,
    tf_child: Annotated[str | None, typer.Option(help="Child frame of the tool's TF.")] = None,
    markers_topic: Annotated[str, typer.Option(
        help="Envelope markers: MarkerArray, Marker or PointCloud2.")] = "/envelope/markers",
    object_topic: Annotated[str | None, typer.Option(
        help="Inner object pose (PoseStamped, TransformStamped, or TFMessage with "
             "--object-frame).")] = None,
    object_frame: Annotated[str | None, typer.Option(
        help="Child frame of the object's TF (parent: --tf-parent).")] = None,
    joint_states: Annotated[str | None, typer.Option(help="JointState topic to keep.")] = None,
    pickup_cloud: Annotated[str | None, typer.Option(
        help="PointCloud2 topic of the package at pickup, saved as NAME.pickup.ply.")] = None,
    cup_offset: CupOffsetOption = None,
    cutoff: CutoffOption = 25.0,
    overwrite: OverwriteOption = False,
    as_json: JsonOption = False,
) -> None:
    """Import a ROS bag (tool pose, envelope markers, ...) as a MoCap run."""
    from fosplan.data.mocap.build import write_mocap_run
    from fosplan.data.rosbag_import import BagTopics, import_rosbag

    run_info = _run_info(bag, info, name=name, envelope_mass=envelope_mass,
                         object_mass=object_mass, envelope_dims=envelope_dims,
                         object_diameter=object_diameter, levels=levels)
    extra = (f"{run_info.name}.pickup.ply",) if pickup_cloud else ()
    _check_out(out, run_info.name, overwrite, extra)
    topics = BagTopics(pose=pose_topic, markers=markers_topic, tf_parent=tf_parent,
                       tf_child=tf_child, object=object_topic, object_child=object_frame,
                       joint_states=joint_states, pickup_cloud=pickup_cloud)
    got = import_rosbag(bag, run_info, topics, cup_offset_m=cup_offset or (0.0, 0.0, 0.0),
                        cutoff_hz=cutoff or None)
    npz = write_mocap_run(got.run, out, overwrite=overwrite, extra_arrays=got.extra_arrays,
                          point_clouds=got.point_clouds)
    _report(got.run, npz, as_json)
