"""``observation.json``: what a cell knows of a package after pickup, as a file.

A real cell writes it after imaging and weighing a picked package; ``fosplan pickup``
writes it for the virtual cell. ``fosplan plan --observation`` reads it.

Format (JSON object, :class:`~fosplan.data.schemas.ObservationDocument`, schema in
``docs/schemas/observation.schema.json``; unknown keys are rejected)::

    {
      "format": "fosplan-observation", "version": 2,
      "package": {PackageSpec.to_dict(): name, mass_kg, envelope_m, content_m,
                  edge_distances_m, grasp_point_m},
      "mass_estimate_kg": 1.43,
      "point_cloud": "cloud.ply",        # PLY or PCD, relative to this file; optional
      "point_cloud_sha256": "9f2c...",   # sha256 of that file (version 2)
      "point_cloud_frame": "tcp",        # frame of the cloud
      "pickup_id": "5be1..."             # shared by the files of a pickup folder; optional
    }

Version 1 (without ``point_cloud_sha256`` and ``pickup_id``) is still read. The cloud
is named relative to this file without ``..`` and must resolve inside its folder; its
sha256 ties it to this file, so that a cloud of another pickup is refused.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np

from fosplan.core import PackageSpec
from fosplan.core.io import (
    MAX_JSON_BYTES,
    atomic_write,
    file_error,
    parse_json,
    read_bounded_bytes,
)
from fosplan.data.pointcloud import (
    POINT_CLOUD_PATH_PATTERN,
    POINT_CLOUD_SUFFIXES,
    read_point_cloud,
    write_point_cloud,
)
from fosplan.data.recording import PackageObservation
from fosplan.errors import FileFormatError, FosplanError

__all__ = ["OBSERVATION_FORMAT", "OBSERVATION_VERSION", "READABLE_OBSERVATION_VERSIONS",
           "ObservationFile", "read_observation", "read_observation_file",
           "write_observation"]

OBSERVATION_FORMAT: Final = "fosplan-observation"
#: Version written: 2 added ``point_cloud_sha256`` and ``pickup_id``.
OBSERVATION_VERSION: Final = 2
#: Versions read.
READABLE_OBSERVATION_VERSIONS: Final = (1, 2)


@dataclass(frozen=True)
class ObservationFile:
    """An ``observation.json`` as read: the observation and what ties it to its folder.

    Attributes
    ----------
    observation : PackageObservation
    path : Path
        The file.
    sha256 : str
        sha256 of the file's bytes as read and parsed.
    version : int
        Its format version.
    pickup_id : str or None
        The pickup id it records (version 2), else None.
    point_cloud_sha256 : str or None
        The sha256 of the cloud it names (checked against the cloud), else None.
    """

    observation: PackageObservation
    path: Path
    sha256: str
    version: int
    pickup_id: str | None
    point_cloud_sha256: str | None


def write_observation(path: str | os.PathLike[str], observation: PackageObservation, *,
                      cloud_name: str = "cloud.ply", pickup_id: str | None = None) -> Path:
    """Write ``observation`` to ``path`` (JSON) and its cloud beside it (both atomically).

    The JSON records the cloud's sha256, so a reader refuses a cloud that was replaced
    on its own. Parameters: ``cloud_name`` is the cloud's file name beside ``path``;
    ``pickup_id`` (32 hex digits) ties the file to the other files of a pickup folder.

    Returns
    -------
    Path
        The JSON file.
    """
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    doc: dict[str, Any] = {"format": OBSERVATION_FORMAT, "version": OBSERVATION_VERSION,
                           "package": observation.spec.to_dict(),
                           "mass_estimate_kg": observation.mass_estimate_kg,
                           "point_cloud_frame": observation.point_cloud_frame}
    if pickup_id is not None:
        doc["pickup_id"] = pickup_id
    if observation.point_cloud is not None:
        _check_cloud_name(p, cloud_name)
        cloud = np.asarray(observation.point_cloud)
        doc["point_cloud"] = cloud_name
        doc["point_cloud_sha256"] = write_point_cloud(p.parent / cloud_name,
                                                      cloud[np.isfinite(cloud).all(axis=1)])
    with atomic_write(p) as fh:
        fh.write(json.dumps(doc, indent=2) + "\n")
    return p


def _check_cloud_name(p: Path, name: object) -> Path:
    """The cloud file ``name`` beside ``p``, refusing absolute paths, '..' and escapes."""
    if not isinstance(name, str) or not re.fullmatch(POINT_CLOUD_PATH_PATTERN, name):
        raise file_error(
            p, f"point_cloud = {str(name)[:80]!r} must name a "
            f"{' or '.join(POINT_CLOUD_SUFFIXES)} file relative to this file: path segments "
            "of [A-Za-z0-9_.-] not starting with a dot, no absolute path, no '..'",
            field="point_cloud")
    folder = p.parent.resolve()
    target = (folder / name).resolve()
    if not target.is_relative_to(folder):
        raise file_error(p, f"point_cloud {name!r} resolves to {target}, outside the folder "
                         f"{folder} of this file", field="point_cloud")
    return p.parent / name


def read_observation_file(path: str | os.PathLike[str]) -> ObservationFile:
    """Read an ``observation.json`` (and its point cloud), validating every field.

    Raises
    ------
    FileFormatError
        Naming the file and the offending key: not a regular file or too large,
        unreadable JSON, another format or version, unknown, missing or mistyped keys,
        an invalid package, a mass estimate out of range or far from the package's
        mass, a cloud path outside the folder, a missing cloud, a cloud whose sha256
        differs from the recorded one.
    """
    p = Path(path)
    data = read_bounded_bytes(p, MAX_JSON_BYTES, "observation")
    raw = parse_json(data, p)
    if not isinstance(raw, dict):
        raise FileFormatError(p, "the top level must be a JSON object")
    if raw.get("format") != OBSERVATION_FORMAT:
        raise FileFormatError(p, f"format = {str(raw.get('format'))[:80]!r}, expected "
                                 f"{OBSERVATION_FORMAT!r}")
    version = raw.get("version")
    if isinstance(version, bool) or version not in READABLE_OBSERVATION_VERSIONS:
        raise FileFormatError(p, f"version = {str(version)[:20]}; this fosplan reads versions "
                                 f"{', '.join(map(str, READABLE_OBSERVATION_VERSIONS))}")
    from fosplan.data.schemas import ObservationDocument, validate_document

    doc = validate_document(ObservationDocument, raw, p)
    if version == 1 and (doc.pickup_id is not None or doc.point_cloud_sha256 is not None):
        raise FileFormatError(p, "pickup_id and point_cloud_sha256 need version 2")
    try:
        spec = PackageSpec.from_dict(doc.package.model_dump(exclude_none=True))
    except FosplanError as exc:
        raise file_error(p, f"package: {exc}", field=_field("package", exc)) from None
    cloud = None
    if doc.point_cloud is not None:
        cloud_path = _check_cloud_name(p, doc.point_cloud)
        if not cloud_path.exists():
            raise FileFormatError(p, f"point_cloud {doc.point_cloud!r} not found next to it "
                                     f"({cloud_path})")
        if version >= 2 and doc.point_cloud_sha256 is None:
            raise FileFormatError(p, "missing key 'point_cloud_sha256' (required with "
                                     "point_cloud in version 2)")
        cloud = read_point_cloud(cloud_path, sha256=doc.point_cloud_sha256)
    elif doc.point_cloud_sha256 is not None:
        raise FileFormatError(p, "point_cloud_sha256 without point_cloud")
    try:
        obs = PackageObservation(spec, doc.mass_estimate_kg, point_cloud=cloud,
                                 point_cloud_frame=doc.point_cloud_frame,
                                 point_cloud_ref=doc.point_cloud)
    except FosplanError as exc:
        raise file_error(p, str(exc), field=getattr(exc, "field", None)) from None
    return ObservationFile(obs, p, hashlib.sha256(data).hexdigest(), int(version),
                           doc.pickup_id, doc.point_cloud_sha256)


def _field(prefix: str, exc: Exception) -> str:
    """``prefix.field`` of an error about a part of a document (``package.mass_kg``)."""
    inner = getattr(exc, "field", None)
    return f"{prefix}.{inner}" if inner else prefix


def read_observation(path: str | os.PathLike[str]) -> PackageObservation:
    """Read an ``observation.json`` (and its point cloud), validating every field.

    See :func:`read_observation_file`, of which this is the observation.

    Raises
    ------
    FileFormatError
        Naming the file and the offending key.
    """
    return read_observation_file(path).observation
