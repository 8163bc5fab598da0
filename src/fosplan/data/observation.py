"""``observation.json``: what a cell knows of a package after pickup, as a file.

A real cell writes it after imaging and weighing a picked package; ``fosplan pickup``
writes it for the virtual cell. ``fosplan plan --observation`` reads it.

Format (JSON object; unknown keys are rejected)::

    {
      "format": "fosplan-observation", "version": 1,
      "package": {PackageSpec.to_dict(): name, mass_kg, envelope_m, content_m,
                  edge_distances_m, grasp_point_m, edge_directions},
      "mass_estimate_kg": 1.43,
      "point_cloud": "cloud.ply",        # PLY or PCD, relative to this file; optional
      "point_cloud_frame": "tcp"         # frame of the cloud
    }
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, Final

import numpy as np

from fosplan.core import PackageSpec
from fosplan.core.io import atomic_write
from fosplan.data.pointcloud import read_point_cloud, write_point_cloud
from fosplan.data.recording import PackageObservation
from fosplan.errors import FileFormatError, FosplanError

__all__ = ["OBSERVATION_FORMAT", "read_observation", "write_observation"]

OBSERVATION_FORMAT: Final = "fosplan-observation"
OBSERVATION_VERSION: Final = 1
_KEYS: Final = {"format", "version", "package", "mass_estimate_kg", "point_cloud",
                "point_cloud_frame"}


def write_observation(path: str | os.PathLike[str], observation: PackageObservation, *,
                      cloud_name: str = "cloud.ply") -> Path:
    """Write ``observation`` to ``path`` (JSON) and its cloud beside it (both atomically).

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
    if observation.point_cloud is not None:
        cloud = np.asarray(observation.point_cloud)
        write_point_cloud(p.parent / cloud_name, cloud[np.isfinite(cloud).all(axis=1)])
        doc["point_cloud"] = cloud_name
    with atomic_write(p) as fh:
        fh.write(json.dumps(doc, indent=2) + "\n")
    return p


def read_observation(path: str | os.PathLike[str]) -> PackageObservation:
    """Read an ``observation.json`` (and its point cloud), validating every field.

    Raises
    ------
    FileFormatError
        Naming the file and the offending key: unreadable JSON, another format or
        version, unknown or missing keys, an invalid package, a missing cloud file.
    """
    p = Path(path)
    try:
        doc = json.loads(p.read_text())
    except FileNotFoundError:
        raise FileFormatError(p, "file not found") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise FileFormatError(p, f"not readable as JSON ({exc})") from None
    if not isinstance(doc, dict):
        raise FileFormatError(p, "the top level must be a JSON object")
    if doc.get("format") != OBSERVATION_FORMAT:
        raise FileFormatError(p, f"format = {doc.get('format')!r}, expected "
                                 f"{OBSERVATION_FORMAT!r}")
    if doc.get("version") != OBSERVATION_VERSION:
        raise FileFormatError(p, f"version = {doc.get('version')!r}; this fosplan reads "
                                 f"version {OBSERVATION_VERSION}")
    unknown = sorted(set(doc) - _KEYS)
    if unknown:
        raise FileFormatError(p, f"unknown key(s) {unknown}; valid: {sorted(_KEYS)}")
    for key in ("package", "mass_estimate_kg"):
        if key not in doc:
            raise FileFormatError(p, f"missing key {key!r}")
    try:
        spec = PackageSpec.from_dict(doc["package"])
    except FosplanError as exc:
        raise FileFormatError(p, f"package: {exc}") from None
    cloud = None
    if doc.get("point_cloud") is not None:
        if not isinstance(doc["point_cloud"], str):
            raise FileFormatError(p, "point_cloud must be a file name (string)")
        cloud_path = p.parent / doc["point_cloud"]
        if not cloud_path.is_file():
            raise FileFormatError(p, f"point_cloud {doc['point_cloud']!r} not found next to it "
                                     f"({cloud_path})")
        cloud = read_point_cloud(cloud_path)
    try:
        return PackageObservation(spec, doc["mass_estimate_kg"], point_cloud=cloud,
                                  point_cloud_frame=doc.get("point_cloud_frame", "tcp"),
                                  point_cloud_ref=doc.get("point_cloud"))
    except FosplanError as exc:
        raise FileFormatError(p, str(exc)) from None
