"""The schemas of fosplan's JSON input files, as strict pydantic models.

Each reader validates the parsed JSON against one of these before it builds a value
type: types are strict (``"1.4"`` and ``true`` are not numbers, ``1`` is not a bool),
unknown keys are refused (``extra="forbid"``) and every number is finite. The physical
ranges are those of the value types the readers build (:class:`~fosplan.core.PackageSpec`,
:class:`~fosplan.testbed.hidden.HiddenParameters`,
:class:`~fosplan.data.recording.PackageObservation`), which check them with messages
that name the unit; the JSON Schemas carry them as documentation.

* :class:`PackageDocument`: a package (``PackageSpec.to_dict``);
* :class:`PackageFileDocument`: a package file of the virtual cell (a package with an
  optional ``testbed`` section, :class:`HiddenDocument`);
* :class:`ObservationDocument`: ``observation.json`` (with :class:`PoseDocument` and
  :class:`CameraIntrinsicsDocument` for its camera);
* :class:`PickupInstanceDocument`: ``testbed-instance.json`` of a pickup folder.

:func:`validate_document` turns a pydantic error into a
:class:`~fosplan.errors.FileFormatError` naming the key. The JSON Schemas in
``docs/schemas`` are generated from these models (``python -m fosplan.data.schemas
docs/schemas``; a test checks that the committed files are current).
"""

from __future__ import annotations

import json
import os
import sys
import types
import typing
from collections.abc import Sequence
from pathlib import Path
from typing import Annotated, Any, Final, Literal, TypeVar

from pydantic import BaseModel, ConfigDict, Field
from pydantic import ValidationError as PydanticValidationError

from fosplan.core.io import atomic_write, file_error
from fosplan.core.package import (
    MAX_CONTENT_DENSITY_KG_M3,
    MAX_NAME_LENGTH,
    MAX_PACKAGE_EDGE_M,
    MAX_PACKAGE_MASS_KG,
    MIN_CONTENT_SIZE_M,
    MIN_ENVELOPE_EDGE_M,
    MIN_PACKAGE_MASS_KG,
    NAME_PATTERN,
)
from fosplan.data.camera import (
    DEPTH_IMAGE_PATH_PATTERN,
    DEPTH_SCALE_RANGE_M,
    MAX_DEPTH_IMAGE_PIXELS,
    MAX_FOCAL_LENGTH_PX,
    MAX_FRAME_OFFSET_M,
    QUATERNION_NORM_TOL,
    ROTATION_TOL,
)
from fosplan.data.pointcloud import POINT_CLOUD_PATH_PATTERN
from fosplan.errors import FileFormatError

__all__ = [
    "DEPTH_IMAGE_PATH_PATTERN",
    "OBSERVATION_FORMAT",
    "PICKUP_ID_PATTERN",
    "POINT_CLOUD_PATH_PATTERN",
    "SCHEMA_FILES",
    "SHA256_PATTERN",
    "TESTBED_INSTANCE_FORMAT",
    "CameraIntrinsicsDocument",
    "HiddenDocument",
    "ObservationDocument",
    "PackageDocument",
    "PackageFileDocument",
    "PickupInstanceDocument",
    "PoseDocument",
    "json_schemas",
    "validate_document",
    "write_json_schemas",
]

#: ``format`` of an observation.json.
OBSERVATION_FORMAT: Final = "fosplan-observation"
#: ``format`` of a testbed-instance.json.
TESTBED_INSTANCE_FORMAT: Final = "fosplan-testbed-instance"
#: A sha256 digest: 64 lowercase hex digits.
SHA256_PATTERN: Final = r"^[0-9a-f]{64}$"
#: A pickup id: 32 lowercase hex digits (128 random bits).
PICKUP_ID_PATTERN: Final = r"^[0-9a-f]{32}$"
_CONFIG: Final = ConfigDict(strict=True, extra="forbid", frozen=True, allow_inf_nan=False,
                            use_attribute_docstrings=True)


def _number(description: str, *, minimum: float | None = None, maximum: float | None = None,
            exclusive_minimum: float | None = None) -> Any:
    """A finite float field; the range is documented in the schema, checked by the value type."""
    extra: dict[str, float] = {}
    if minimum is not None:
        extra["minimum"] = minimum
    if maximum is not None:
        extra["maximum"] = maximum
    if exclusive_minimum is not None:
        extra["exclusiveMinimum"] = exclusive_minimum
    return Field(description=description, json_schema_extra=extra or None)


def _vector(n: int, description: str, *, minimum: float | None = None,
            maximum: float | None = None) -> Any:
    items: dict[str, Any] = {"type": "number"}
    if minimum is not None:
        items["minimum"] = minimum
    if maximum is not None:
        items["maximum"] = maximum
    return Field(min_length=n, max_length=n, description=description,
                 json_schema_extra={"items": items})


Sha256 = Annotated[str, Field(pattern=SHA256_PATTERN)]


class PackageDocument(BaseModel):
    """An observable package (:class:`fosplan.core.PackageSpec`), as in a package file."""

    model_config = _CONFIG

    name: Annotated[str, Field(max_length=MAX_NAME_LENGTH, json_schema_extra={
        "pattern": NAME_PATTERN})]
    """Identifier, e.g. "P11": letters, digits and _ . + -, starting with a letter or digit."""
    mass_kg: Annotated[float, _number(
        f"Total mass, kg; at most {MAX_CONTENT_DENSITY_KG_M3:g} kg/m^3 of content volume.",
        minimum=MIN_PACKAGE_MASS_KG, maximum=MAX_PACKAGE_MASS_KG)]
    envelope_m: Annotated[list[float], _vector(
        2, "Envelope length along TCP x and width along TCP y, m.",
        minimum=MIN_ENVELOPE_EDGE_M, maximum=MAX_PACKAGE_EDGE_M)]
    content_m: Annotated[list[float], _vector(
        3, "Length, width and height of the rigid content, m; fits in the envelope.",
        minimum=MIN_CONTENT_SIZE_M, maximum=MAX_PACKAGE_EDGE_M)]
    edge_distances_m: Annotated[float | list[float], Field(
        description="l_j: distance from the cup nearest edge j to that edge, m (> 0); one "
                    "number for all four edges or four numbers.",
        json_schema_extra={"anyOf": [
            {"type": "number", "exclusiveMinimum": 0},
            {"type": "array", "items": {"type": "number", "exclusiveMinimum": 0},
             "minItems": 4, "maxItems": 4}]})]
    grasp_point_m: Annotated[list[float] | None, Field(
        default=None, min_length=2, max_length=2,
        description="Grasp centre relative to the envelope centre, TCP x-y plane, m "
                    "(default [0, 0]).")]


class HiddenDocument(BaseModel):
    """Hidden parameters of a virtual package (``HiddenParameters.to_dict``)."""

    model_config = _CONFIG

    bending_rigidity_nm: Annotated[float, _number(
        "Flexural rigidity per unit width of the envelope sheet, N·m.", exclusive_minimum=0)]
    tightness: Annotated[float | list[float], Field(
        description="Packing tightness per edge in [0, 1): one number for all four edges or "
                    "four numbers.")]
    damping_ratio: Annotated[float, _number("Damping ratio of the content swing.",
                                            exclusive_minimum=0)]
    seal_quality: Annotated[float, _number("Fraction of the nominal cup force reached, (0, 1].",
                                           exclusive_minimum=0, maximum=1)]
    inertia_factor: Annotated[float, _number(
        "Content inertia relative to a uniform block (default 1).", exclusive_minimum=0)] = 1.0
    rigid: bool = False
    """A rigid box: no sag, no swing, full seal."""


class PackageFileDocument(PackageDocument):
    """A package file of the virtual cell: a package and, optionally, its hidden parameters."""

    testbed: HiddenDocument | None = None
    """Pins the hidden parameters of the instance; without it they are drawn from the prior."""


class PoseDocument(BaseModel):
    """A rigid transform as a translation and a unit quaternion (scalar last)."""

    model_config = _CONFIG

    translation_m: Annotated[list[float], _vector(
        3, f"Translation, m; at most {MAX_FRAME_OFFSET_M:g} m long.")]
    quaternion_xyzw: Annotated[list[float], _vector(
        4, f"Rotation as a Hamilton quaternion x, y, z, w; norm 1 within "
           f"{QUATERNION_NORM_TOL:g} (normalised on reading).")]


_MatrixRow = Annotated[list[float], Field(min_length=4, max_length=4)]
_Matrix = Annotated[list[_MatrixRow], Field(min_length=4, max_length=4)]
_Transform = Annotated[_Matrix | PoseDocument, Field(
    description="A rigid transform p_target = R p_source + t: a 4 x 4 homogeneous matrix "
                "[[R, t], [0, 0, 0, 1]] (t in m; R orthonormal with det +1 within "
                f"{ROTATION_TOL:g}) or {{translation_m, quaternion_xyzw}}.")]


class CameraIntrinsicsDocument(BaseModel):
    """Pinhole intrinsics of the depth camera (:class:`fosplan.data.camera.CameraIntrinsics`)."""

    model_config = _CONFIG

    fx: Annotated[float, _number("Focal length along image x, px.", exclusive_minimum=0,
                                 maximum=MAX_FOCAL_LENGTH_PX)]
    fy: Annotated[float, _number("Focal length along image y, px.", exclusive_minimum=0,
                                 maximum=MAX_FOCAL_LENGTH_PX)]
    cx: Annotated[float, _number("Principal point, column, px; in [0, width].", minimum=0)]
    cy: Annotated[float, _number("Principal point, row, px; in [0, height].", minimum=0)]
    width: Annotated[int, Field(ge=1, description="Image width, px.")]
    height: Annotated[int, Field(ge=1, description=(
        f"Image height, px; width x height at most {MAX_DEPTH_IMAGE_PIXELS} pixels."))]
    depth_scale: Annotated[float, _number(
        "Metres per stored depth unit: 0.001 for a PNG in millimetres, 1 for an .npy in "
        "metres.", minimum=DEPTH_SCALE_RANGE_M[0], maximum=DEPTH_SCALE_RANGE_M[1])]


class ObservationDocument(BaseModel):
    """``observation.json``: what a cell knows of a package after pickup."""

    model_config = _CONFIG

    format: Literal["fosplan-observation"]
    version: Annotated[int, Field(ge=1, le=3)]
    """1: without checksums; 2: adds point_cloud_sha256 and pickup_id; 3: adds the camera
    (camera_to_tcp, tcp_to_base, depth_image, depth_image_sha256, camera_intrinsics)."""
    package: PackageDocument
    mass_estimate_kg: Annotated[float, _number(
        "Mass estimated by the robot after pickup, kg; within a factor 2 of the package's "
        "mass_kg (both plus 0.05 kg).", minimum=0.001, maximum=MAX_PACKAGE_MASS_KG)]
    point_cloud: Annotated[str | None, Field(
        default=None, max_length=255, json_schema_extra={"pattern": POINT_CLOUD_PATH_PATTERN},
        description="PLY or PCD file relative to this file, without '..'.")]
    point_cloud_sha256: Sha256 | None = None
    """sha256 of the point-cloud file (version 2; required with point_cloud)."""
    point_cloud_frame: Literal["tcp", "base", "camera"] = "tcp"
    """Frame of the point cloud: "camera" needs camera_to_tcp, "base" needs tcp_to_base;
    a depth image is in the camera frame."""
    pickup_id: Annotated[str | None, Field(default=None, pattern=PICKUP_ID_PATTERN)]
    """Id shared by the files of one pickup folder (version 2)."""
    camera_to_tcp: _Transform | None = None
    """Hand-eye calibration: camera-frame points to the TCP frame (version 3; with a
    camera-frame cloud or a depth image only)."""
    tcp_to_base: _Transform | None = None
    """TCP pose in the robot base frame when the cloud was imaged (version 3; with a
    base-frame cloud only)."""
    depth_image: Annotated[str | None, Field(
        default=None, max_length=255, json_schema_extra={"pattern": DEPTH_IMAGE_PATH_PATTERN},
        description="Depth image relative to this file, without '..': a 16-bit greyscale PNG "
                    "or an .npy, in units of camera_intrinsics.depth_scale (version 3; "
                    "instead of point_cloud).")]
    depth_image_sha256: Sha256 | None = None
    """sha256 of the depth-image file (version 3; required with depth_image)."""
    camera_intrinsics: CameraIntrinsicsDocument | None = None
    """Pinhole intrinsics of the depth image (version 3; required with depth_image)."""


class PickupInstanceDocument(BaseModel):
    """``testbed-instance.json``: the physical package of a pickup, read by the testbed only."""

    model_config = _CONFIG

    format: Literal["fosplan-testbed-instance"]
    version: Annotated[int, Field(ge=2, le=2)]
    pickup_id: Annotated[str, Field(pattern=PICKUP_ID_PATTERN)]
    """Id shared with the folder's observation.json."""
    observation_sha256: Sha256
    """sha256 of the folder's observation.json."""
    point_cloud_sha256: Sha256
    """sha256 of the folder's point-cloud file."""
    seed: int | None
    """Seed of the pickup."""
    prior: Annotated[str, Field(max_length=64)]
    """Cell prior the package was picked up on ("paper" or "stress")."""
    package: PackageDocument
    hidden: HiddenDocument
    note: Annotated[str, Field(max_length=1000)] = ""


_Doc = TypeVar("_Doc", bound=BaseModel)


def _submodel(annotation: Any) -> type[BaseModel] | None:
    """The model class inside ``X``, ``X | None`` or ``Annotated[X, ...]``, else None."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    origin = typing.get_origin(annotation)
    if origin is Annotated:
        return _submodel(typing.get_args(annotation)[0])
    if origin in (typing.Union, types.UnionType):
        for arg in typing.get_args(annotation):
            found = _submodel(arg)
            if found is not None:
                return found
    return None


def _locate(model: type[BaseModel], loc: Sequence[Any],
            extra: bool) -> tuple[str, type[BaseModel] | None]:
    """The readable key path of a pydantic error location, and the model holding its end.

    Strings that are not fields are pydantic's tags of union branches (``'float'``,
    ``'list[float]'``) and are dropped, except the last one of an unknown-key error.
    """
    parts: list[str] = []
    current: type[BaseModel] | None = model
    holder: type[BaseModel] | None = model
    last = max((i for i, x in enumerate(loc) if isinstance(x, str)), default=-1)
    for i, item in enumerate(loc):
        if isinstance(item, int):
            parts.append(f"{parts.pop() if parts else ''}[{item}]")
        elif current is not None and item in current.model_fields:
            parts.append(item)
            holder = current
            current = _submodel(current.model_fields[item].annotation)
        elif extra and i == last:
            parts.append(str(item))
            holder = current
    return ".".join(parts), holder


def _describe(model: type[BaseModel], exc: PydanticValidationError) -> tuple[str, str | None]:
    """One line per offending key (at most three) and the first key, for a FileFormatError."""
    lines: dict[str, str] = {}
    unknown: dict[str, list[str]] = {}
    for err in exc.errors(include_url=False):
        key, holder = _locate(model, err["loc"], err["type"] == "extra_forbidden")
        if err["type"] == "extra_forbidden":
            parent, _, name = key.rpartition(".")
            unknown.setdefault(parent, []).append(name)
            valid = sorted(holder.model_fields) if holder is not None else []
            lines.setdefault(f"unknown:{parent}", f"{parent + ': ' if parent else ''}unknown "
                             "key(s) {names}; valid: " + str(valid))
            continue
        if key in lines:
            continue
        if err["type"] == "missing":
            lines[key] = f"missing key {key!r}"
        else:
            shown = repr(err.get("input"))
            shown = shown if len(shown) <= 60 else shown[:57] + "..."
            lines[key] = f"{key} = {shown}: {err['msg']}"
    out = [text.replace("{names}", str(sorted(unknown[k[len("unknown:"):]])))
           for k, text in lines.items() if k.startswith("unknown:")]
    out += [text for k, text in lines.items() if not k.startswith("unknown:")]
    more = f" (and {len(out) - 3} more)" if len(out) > 3 else ""
    first = next(iter(lines), None)
    if first is not None and first.startswith("unknown:"):
        parent = first[len("unknown:"):]
        first = f"{parent}.{unknown[parent][0]}" if parent else unknown[parent][0]
    return "; ".join(out[:3]) + more, first


def validate_document(model: type[_Doc], doc: Any, path: str | os.PathLike[str], *,
                      error: type[FileFormatError] = FileFormatError,
                      prefix: str = "") -> _Doc:
    """Validate parsed JSON against ``model`` strictly.

    Parameters
    ----------
    model : type of pydantic.BaseModel
        One of the document models of this module.
    doc : Any
        The parsed JSON (:func:`fosplan.core.io.parse_json`).
    path : str or os.PathLike
        The file, for the message.
    error : type of FileFormatError
        The error raised.
    prefix : str
        Prepended to the message (e.g. ``"package: "``).

    Returns
    -------
    The validated document.

    Raises
    ------
    FileFormatError
        ``missing key 'mass_kg'``, ``unknown key(s) ['colour']; valid: [...]`` or
        ``mass_kg = '1.4': Input should be a valid number``.
    """
    if not isinstance(doc, dict):
        raise error(Path(path), f"{prefix}the top level must be a JSON object, got "
                    f"{type(doc).__name__}")
    try:
        return model.model_validate(doc)
    except PydanticValidationError as exc:
        problem, key = _describe(model, exc)
        raise file_error(path, prefix + problem, field=key, error=error) from None


#: File name in ``docs/schemas`` of each document model's JSON Schema.
SCHEMA_FILES: Final[dict[str, type[BaseModel]]] = {
    "package.schema.json": PackageDocument,
    "package-file.schema.json": PackageFileDocument,
    "observation.schema.json": ObservationDocument,
    "testbed-instance.schema.json": PickupInstanceDocument,
}


def json_schemas() -> dict[str, dict[str, Any]]:
    """The JSON Schema (draft 2020-12) of every document model, by file name."""
    out = {}
    for name, model in SCHEMA_FILES.items():
        schema = model.model_json_schema(mode="validation")
        out[name] = {"$schema": "https://json-schema.org/draft/2020-12/schema",
                     "$id": f"https://fosplan.invalid/schemas/{name}", **schema}
    return out


def write_json_schemas(directory: str | os.PathLike[str]) -> list[Path]:
    """Write :func:`json_schemas` into ``directory`` (atomically, one file each).

    Returns
    -------
    list of Path
        The files written.
    """
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    written = []
    for name, schema in json_schemas().items():
        with atomic_write(d / name) as fh:
            fh.write(json.dumps(schema, indent=2, sort_keys=True, ensure_ascii=False) + "\n")
        written.append(d / name)
    return written


if __name__ == "__main__":  # python -m fosplan.data.schemas docs/schemas
    for p in write_json_schemas(sys.argv[1] if len(sys.argv) > 1 else "docs/schemas"):
        print(p)
