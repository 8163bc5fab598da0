"""Data layer: input files (point clouds, MoCap recordings), recordings and datasets.

- :mod:`fosplan.data.pointcloud`: read and write PLY / PCD point clouds.
- :mod:`fosplan.data.mocap`: read recorded MoCap runs (``NAME.npz`` + ``NAME.json``).
- :mod:`fosplan.data.recording`: one recorded transport experiment (:class:`Recording`).
- :mod:`fosplan.data.derating`: its measured margin (:class:`VacuumDerating`, the
  critical vacuum fraction) and the bisection protocol (:func:`bisect_vacuum`).
- :mod:`fosplan.data.dataset`: recordings as a versioned Parquet dataset folder.
- :mod:`fosplan.data.artifact`: versioned model artifacts (JSON + NPZ, never pickle).
- :mod:`fosplan.data.observation`: ``observation.json``, what a cell knows after pickup.
- :mod:`fosplan.data.camera`: the pickup camera (:class:`CameraExtrinsics`, the hand-eye
  transform; :class:`CameraIntrinsics`, the pinhole model) and its depth images.
- :mod:`fosplan.data.schemas`: the strict schemas of the JSON input files.
- :mod:`fosplan.data.npz`: bounded reading of ``.npz`` archives.

File formats and the limits every reader enforces are described in
``docs/data-format.md``.
"""

from __future__ import annotations

from fosplan.data.artifact import ARTIFACT_VERSION, read_artifact, write_artifact
from fosplan.data.camera import CameraExtrinsics, CameraIntrinsics
from fosplan.data.derating import DERATING_STATUSES, VacuumDerating, bisect_vacuum
from fosplan.data.mocap import (
    MOCAP_DIR_ENV,
    MocapRun,
    default_mocap_dir,
    iter_mocap_runs,
    list_mocap_runs,
    read_mocap_run,
)
from fosplan.data.pointcloud import POINT_CLOUD_SUFFIXES, read_point_cloud, write_point_cloud
from fosplan.data.recording import PackageObservation, Recording

__all__ = [
    "ARTIFACT_VERSION",
    "DERATING_STATUSES",
    "MOCAP_DIR_ENV",
    "POINT_CLOUD_SUFFIXES",
    "CameraExtrinsics",
    "CameraIntrinsics",
    "Dataset",
    "MocapRun",
    "PackageObservation",
    "Recording",
    "VacuumDerating",
    "bisect_vacuum",
    "default_mocap_dir",
    "iter_mocap_runs",
    "list_mocap_runs",
    "read_artifact",
    "read_dataset",
    "read_mocap_run",
    "read_point_cloud",
    "write_artifact",
    "write_dataset",
    "write_point_cloud",
]


_LAZY = {"Dataset", "read_dataset", "write_dataset"}  # pandas and pyarrow load on first use


def __getattr__(name: str) -> object:
    if name in _LAZY:
        from fosplan.data import dataset

        return getattr(dataset, name)
    raise AttributeError(f"module 'fosplan.data' has no attribute {name!r}")
