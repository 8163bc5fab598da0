"""``cell.toml``: the robot cell a plan is made for, as one validated file.

A cell is the arm (its URDF, the flange frame the TCP is offset from, the TCP offset
and the joint limits, jerk included), the suction gripper (cup layout, lip radius,
vacuum, supply pressure, mass), the joint names of its ROS 2 controller, the planning
defaults (FOS threshold, model folder) and the camera's hand-eye calibration. Every
command that uses the robot takes ``--config cell.toml``; without it the shipped cell,
``fosplan/data/cells/iiwa7.toml`` (the KUKA LBR iiwa 7 R800 and the paper's six-cup
gripper), is used.

Format (TOML, read with :mod:`tomllib`, validated strictly by
:class:`CellConfigDocument`: unknown keys are refused, numbers must be finite; every
section and key is optional, and a missing one takes the shipped cell's value)::

    format = "fosplan-cell"
    version = 1
    name = "iiwa7-long-tool"

    [robot]
    urdf = "robot.urdf"            # relative to this file; default the shipped iiwa 7
    flange_frame = "iiwa_flange"
    tcp_offset_m = 0.15
    joint_names = "lbr"            # iiwa | lbr | ["j1", ..., "j7"] (ROS 2 export)
    velocity_limits_deg_s = [...]      # n values; default the URDF's
    acceleration_limits_deg_s2 = [...] # default velocity / 0.25 s (iiwa: the shipped)
    jerk_limits_deg_s3 = [...]         # default acceleration / 0.1 s

    [gripper]
    cup_positions_m = [[-0.04, -0.02, 0.0], ...]   # TCP frame
    cup_radius_m = 0.012
    vacuum_kpa = 45.0
    supply_pressure_kpa = 172.4
    mass_kg = 1.0

    [planning]
    threshold = 1.06               # default: the model's own
    model = "models/cell-a"        # relative to this file; default the embedded model

    [camera]       # hand-eye calibration: the camera frame -> TCP frame (the default of
                   # camera-frame observations that do not record their own)
    translation_m = [0.0, 0.05, -0.3]
    quaternion_xyzw = [1.0, 0.0, 0.0, 0.0]

Paths in the file are relative to the file; the URDF is read bounded
(:data:`~fosplan.robot.robot.MAX_URDF_BYTES`) when the robot is built, and a model
folder is only named here, loaded by the command that plans.
"""

from __future__ import annotations

import logging
import math
import os
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Final, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from fosplan.core import GripperSpec
from fosplan.core.io import check_regular_file, read_bounded_bytes
from fosplan.data.camera import CameraExtrinsics
from fosplan.data.ros2 import JOINT_NAME_SETS, joint_names_of
from fosplan.data.schemas import validate_document
from fosplan.errors import FileFormatError, ValidationError
from fosplan.robot import Robot
from fosplan.robot.robot import DEFAULT_TCP_OFFSET_M, IIWA7_FLANGE_FRAME

__all__ = [
    "CELL_CONFIG_FORMAT",
    "CELL_CONFIG_VERSION",
    "DEFAULT_CELL_RESOURCE",
    "MAX_CELL_CONFIG_BYTES",
    "CellConfig",
    "CellConfigDocument",
    "read_cell_config",
]

logger = logging.getLogger(__name__)

#: ``format`` of a cell.toml.
CELL_CONFIG_FORMAT: Final = "fosplan-cell"
#: Version written and read.
CELL_CONFIG_VERSION: Final = 1
#: Largest cell.toml read, bytes: 256 kB (the shipped one is under 2 kB).
MAX_CELL_CONFIG_BYTES: Final = 256 * 1024
#: The shipped cell (package resource).
DEFAULT_CELL_RESOURCE: Final = "cells/iiwa7.toml"
#: Most joints a configured arm may have.
MAX_JOINTS: Final = 16

_CONFIG: Final = ConfigDict(strict=True, extra="forbid", frozen=True, allow_inf_nan=False,
                            use_attribute_docstrings=True)
_Limits = Annotated[list[float], Field(min_length=1, max_length=MAX_JOINTS)]


class RobotSection(BaseModel):
    """The arm: kinematics, TCP and joint limits."""

    model_config = _CONFIG

    urdf: str | None = None
    """URDF file, relative to the cell file; default the shipped iiwa 7 R800."""
    flange_frame: str = IIWA7_FLANGE_FRAME
    """URDF frame the TCP is offset from."""
    tcp_offset_m: float = DEFAULT_TCP_OFFSET_M
    """Flange face to suction-cup face along flange z, m."""
    joint_names: str | Annotated[list[str], Field(min_length=1, max_length=MAX_JOINTS)] = "iiwa"
    """Joint names of the ROS 2 controller: a set name (iiwa, lbr) or one name per joint."""
    velocity_limits_deg_s: _Limits | None = None
    """Joint velocity limits, deg/s; default the URDF's."""
    acceleration_limits_deg_s2: _Limits | None = None
    """Joint acceleration limits, deg/s^2; default velocity limit / 0.25 s."""
    jerk_limits_deg_s3: _Limits | None = None
    """Joint jerk limits, deg/s^3; default acceleration limit / 0.1 s."""


class GripperSection(BaseModel):
    """The suction gripper (:class:`~fosplan.core.GripperSpec`)."""

    model_config = _CONFIG

    cup_positions_m: Annotated[list[Annotated[list[float], Field(min_length=3, max_length=3)]],
                               Field(min_length=1, max_length=64)] | None = None
    """Cup centres in the TCP frame, m."""
    cup_radius_m: float | None = None
    """Lip radius of each cup, m."""
    vacuum_kpa: float | None = None
    """Pressure difference across a sealed cup, kPa."""
    supply_pressure_kpa: float | None = None
    """Gauge pressure feeding the ejector, kPa."""
    mass_kg: float | None = None
    """Gripper mass, kg."""


class PlanningSection(BaseModel):
    """Planning defaults; the command line overrides them."""

    model_config = _CONFIG

    threshold: float | None = None
    """FOS threshold (dimensionless); default the model's own."""
    model: str | None = None
    """Model folder ('fosplan train'), relative to the cell file; default the embedded."""


class CameraSection(BaseModel):
    """Hand-eye calibration: the camera frame's pose in the TCP frame."""

    model_config = _CONFIG

    translation_m: Annotated[list[float], Field(min_length=3, max_length=3)]
    """Camera origin in the TCP frame, m."""
    quaternion_xyzw: Annotated[list[float], Field(min_length=4, max_length=4)]
    """Camera orientation in the TCP frame, quaternion x, y, z, w."""


class CellConfigDocument(BaseModel):
    """A ``cell.toml``."""

    model_config = _CONFIG

    format: Literal["fosplan-cell"] = CELL_CONFIG_FORMAT
    """Always "fosplan-cell"."""
    version: Literal[1] = CELL_CONFIG_VERSION
    """Format version."""
    name: Annotated[str, Field(min_length=1, max_length=64)] = "cell"
    """The cell's name (messages, reports)."""
    robot: RobotSection = RobotSection()
    gripper: GripperSection = GripperSection()
    planning: PlanningSection = PlanningSection()
    camera: CameraSection | None = None


def _camera(section: CameraSection, where: str) -> CameraExtrinsics:
    """The camera-to-TCP transform of a ``[camera]`` section, validated."""
    try:
        return CameraExtrinsics.from_pose(section.translation_m, section.quaternion_xyzw,
                                          field="camera")
    except ValidationError as exc:
        raise FileFormatError(where, str(exc)) from None


def _deg(values: list[float] | None) -> np.ndarray | None:
    return None if values is None else np.deg2rad(np.asarray(values, dtype=np.float64))


@dataclass(frozen=True, eq=False)
class CellConfig:
    """A robot cell as configured: builds its :class:`~fosplan.robot.Robot` and gripper.

    Attributes
    ----------
    name : str
    source : str
        The file read (or the shipped resource).
    document : CellConfigDocument
        The validated file.
    urdf : Path or None
        The URDF, resolved against the file's folder; None for the shipped iiwa 7.
    model : Path or None
        The model folder, resolved likewise; None for the embedded model.
    camera_to_tcp : CameraExtrinsics or None
        Hand-eye calibration: camera-frame points into the TCP frame; the default
        ``read_observation(..., camera_to_tcp=)`` gets for camera-frame observations.
    gripper : GripperSpec
    joint_names : tuple of str or None
        Names for a ROS 2 export; resolved against the robot by :meth:`ros_joint_names`.
    """

    name: str
    source: str
    document: CellConfigDocument
    urdf: Path | None
    model: Path | None
    camera_to_tcp: CameraExtrinsics | None
    gripper: GripperSpec

    @property
    def threshold(self) -> float | None:
        """The configured FOS threshold, or None (the model's own)."""
        return self.document.planning.threshold

    @property
    def is_default(self) -> bool:
        """True for the shipped cell."""
        return self.source == f"fosplan.data/{DEFAULT_CELL_RESOURCE}"

    def build_robot(self) -> Robot:
        """The configured arm (URDF read bounded and validated).

        Raises
        ------
        FileFormatError
            An unreadable or invalid URDF, a missing flange frame.
        ValidationError
            Limits of the wrong count or not positive (naming the joint and unit).
        """
        r = self.document.robot
        robot = Robot(urdf=self.urdf, flange_frame=r.flange_frame, tcp_offset_m=r.tcp_offset_m,
                      velocity_limits=_deg(r.velocity_limits_deg_s),
                      acceleration_limits=_deg(r.acceleration_limits_deg_s2),
                      jerk_limits=_deg(r.jerk_limits_deg_s3),
                      name=None if self.urdf is None else self.name)
        logger.debug("cell %s: %r", self.name, robot)
        return robot

    @property
    def has_paper_gripper(self) -> bool:
        """True when the gripper is the paper cell's (:meth:`GripperSpec.paper_cell`)."""
        g, paper = self.gripper, GripperSpec.paper_cell()
        return (g.cup_positions_m.shape == paper.cup_positions_m.shape
                and bool(np.allclose(g.cup_positions_m, paper.cup_positions_m, rtol=0,
                                     atol=1e-9))
                and abs(g.cup_radius_m - paper.cup_radius_m) < 1e-12
                and abs(g.vacuum_kpa - paper.vacuum_kpa) < 1e-9)

    def require_paper_gripper(self, *, field: str = "--config") -> None:
        """Refuse the embedded model for a gripper other than the one it was trained on.

        The embedded model is fitted on recordings of one gripper (the paper cell's six
        cups at 45 kPa); planning for another would apply it outside what it was
        trained on. A model trained on recordings of the configured gripper is taken as
        given, so callers check this only when they plan with the embedded model.

        Raises
        ------
        ValidationError
            Naming the configured and the paper cell's gripper and what to do.
        """
        if self.has_paper_gripper:
            return
        g, paper = self.gripper, GripperSpec.paper_cell()
        raise ValidationError(
            f"cell {self.name!r}: its gripper ({g.n_cups} cups of {g.cup_radius_m:g} m at "
            f"{g.vacuum_kpa:g} kPa) is not the one the embedded model was trained on (the "
            f"paper cell's {paper.n_cups} cups of {paper.cup_radius_m:g} m at "
            f"{paper.vacuum_kpa:g} kPa); planning with it would be outside its training "
            "range. Record transports with this gripper (on the cell, or 'fosplan simulate "
            "--config' on the virtual one), train a model on them ('fosplan train') and "
            "pass it with --model or [planning] model", field=field)

    def ros_joint_names(self, n_joints: int) -> tuple[str, ...]:
        """The controller's joint names for ``n_joints`` joints (``[robot] joint_names``)."""
        names = self.document.robot.joint_names
        return joint_names_of(names if isinstance(names, str) else tuple(names), n_joints)

    def describe(self) -> dict[str, Any]:
        """JSON-ready summary of what the file sets (paths as given, resolved)."""
        doc = self.document.model_dump()
        doc["source"] = self.source
        doc["urdf_resolved"] = None if self.urdf is None else str(self.urdf)
        doc["model_resolved"] = None if self.model is None else str(self.model)
        return doc

    @classmethod
    def default(cls) -> CellConfig:
        """The shipped cell: the iiwa 7 R800 and the paper's gripper."""
        source = resources.files("fosplan.data").joinpath(DEFAULT_CELL_RESOURCE)
        where = f"fosplan.data/{DEFAULT_CELL_RESOURCE}"
        try:
            text = source.read_text(encoding="utf-8")
        except OSError as exc:  # a broken installation
            raise FileFormatError(where, f"cannot read the shipped cell: {exc}") from None
        return cls._from_text(text, where, None)

    @classmethod
    def _from_text(cls, text: str, where: str, folder: Path | None) -> CellConfig:
        try:
            raw = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise FileFormatError(where, f"is not valid TOML: {exc}") from None
        doc = validate_document(CellConfigDocument, raw, where)

        def resolve(key: str, value: str | None) -> Path | None:
            if value is None:
                return None
            if folder is None:
                raise FileFormatError(where, f"the shipped cell cannot name a file ({key})")
            p = Path(value)
            return p if p.is_absolute() else folder / p

        paper = GripperSpec.paper_cell()
        g = doc.gripper
        try:
            gripper = GripperSpec(
                paper.cup_positions_m if g.cup_positions_m is None
                else np.asarray(g.cup_positions_m, dtype=np.float64),
                cup_radius_m=paper.cup_radius_m if g.cup_radius_m is None else g.cup_radius_m,
                vacuum_kpa=paper.vacuum_kpa if g.vacuum_kpa is None else g.vacuum_kpa,
                supply_pressure_kpa=(paper.supply_pressure_kpa if g.supply_pressure_kpa is None
                                     else g.supply_pressure_kpa),
                mass_kg=paper.mass_kg if g.mass_kg is None else g.mass_kg)
        except ValidationError as exc:
            raise FileFormatError(where, f"gripper: {exc}") from None
        threshold = doc.planning.threshold
        if threshold is not None and not (math.isfinite(threshold) and threshold > 0):
            raise FileFormatError(where, f"planning.threshold = {threshold:g} must be > 0")
        names = doc.robot.joint_names
        if isinstance(names, str) and names not in JOINT_NAME_SETS and "," not in names:
            raise FileFormatError(where, f"robot.joint_names = {names!r}: give one of "
                                         f"{', '.join(JOINT_NAME_SETS)} or a list of names")
        if doc.robot.tcp_offset_m < 0:
            raise FileFormatError(where, f"robot.tcp_offset_m = {doc.robot.tcp_offset_m:g} m "
                                         "must be >= 0 m")
        camera = None if doc.camera is None else _camera(doc.camera, where)
        return cls(name=doc.name, source=where, document=doc,
                   urdf=resolve("robot.urdf", doc.robot.urdf),
                   model=resolve("planning.model", doc.planning.model),
                   camera_to_tcp=camera, gripper=gripper)


def read_cell_config(path: str | os.PathLike[str] | None) -> CellConfig:
    """Read and validate a ``cell.toml``; None gives the shipped cell.

    Parameters
    ----------
    path : path-like or None
        The file (at most :data:`MAX_CELL_CONFIG_BYTES`, a regular file).

    Returns
    -------
    CellConfig

    Raises
    ------
    FileFormatError
        Not a regular file, too large, not UTF-8 TOML, an unknown or mistyped key (named),
        a gripper or camera transform out of its physical range.
    """
    if path is None:
        return CellConfig.default()
    p = Path(path)
    check_regular_file(p, "cell config")
    raw = read_bounded_bytes(p, MAX_CELL_CONFIG_BYTES, "cell config")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise FileFormatError(p, f"is not UTF-8 text: {exc}") from None
    cfg = CellConfig._from_text(text, str(p), p.resolve().parent)
    logger.info("cell %s from %s", cfg.name, p)
    return cfg
