"""Files of the virtual cell: package files with hidden parameters, saved pickups.

* A **package file** (``PKG.json``, :class:`~fosplan.data.schemas.PackageFileDocument`)
  is an observable :class:`~fosplan.core.PackageSpec` (``PackageSpec.from_dict``: one
  number for ``edge_distances_m`` means all four) with an optional ``"testbed"``
  section that pins the hidden parameters of the instance
  (:meth:`HiddenParameters.to_dict` keys); without it they are drawn from the prior.
* A **pickup folder** holds what a real cell would have (``observation.json`` and the
  point cloud, :mod:`fosplan.data.observation`) plus ``testbed-instance.json``
  (:class:`~fosplan.data.schemas.PickupInstanceDocument`): the physical instance, which
  only the testbed may read back (:func:`read_pickup`).

A pickup folder is one unit. :func:`write_pickup` writes it complete into a temporary
folder beside its target and renames it into place (:func:`fosplan.core.io.replace_dir`),
so an interrupted or concurrent write never leaves files of two pickups side by side;
it first clears what a killed writer left (:func:`fosplan.core.io.remove_stale_temp_dirs`).
Its files are tied together: ``testbed-instance.json`` records a random pickup id, the
sha256 of ``observation.json`` and of the cloud, ``observation.json`` records the same
pickup id and the cloud's sha256, and :func:`read_pickup` checks all of them.
"""

from __future__ import annotations

import hashlib
import json
import os
import secrets
import shutil
from pathlib import Path
from typing import TYPE_CHECKING, Final

from fosplan.core import PackageSpec
from fosplan.core.io import (
    MAX_JSON_BYTES,
    atomic_write,
    file_error,
    make_temp_dir,
    parse_json,
    read_bounded_bytes,
    read_json_file,
    remove_stale_temp_dirs,
    replace_dir,
)
from fosplan.data.observation import read_observation_file, write_observation
from fosplan.data.pointcloud import MAX_POINT_CLOUD_BYTES
from fosplan.errors import FileFormatError, FosplanError
from fosplan.testbed.cell import VirtualCell
from fosplan.testbed.hidden import HiddenParameters
from fosplan.testbed.package import PackageInstance
from fosplan.testbed.pickup import Pickup
from fosplan.testbed.priors import DEFAULT_CELL_PRIOR, cell_prior

if TYPE_CHECKING:  # pydantic is imported on first use
    from fosplan.data.schemas import HiddenDocument, PackageDocument, PickupInstanceDocument

__all__ = ["CLOUD_FILE", "INSTANCE_FILE", "INSTANCE_FORMAT", "INSTANCE_VERSION",
           "OBSERVATION_FILE", "PICKUP_FILES", "pickup_prior", "read_package_file",
           "read_pickup", "write_pickup"]

OBSERVATION_FILE: Final = "observation.json"
INSTANCE_FILE: Final = "testbed-instance.json"
CLOUD_FILE: Final = "cloud.ply"
#: The files of a pickup folder; a folder holding others is not replaced.
PICKUP_FILES: Final = frozenset({OBSERVATION_FILE, INSTANCE_FILE, CLOUD_FILE})
INSTANCE_FORMAT: Final = "fosplan-testbed-instance"
#: Version written and read: 2 added the pickup id and the sha256 of the folder's files.
INSTANCE_VERSION: Final = 2


def _hidden(doc: HiddenDocument, where: Path, what: str) -> HiddenParameters:
    """Hidden parameters from a validated document; a value out of range names ``where``."""
    try:
        return HiddenParameters.from_dict(doc.model_dump())
    except (FosplanError, TypeError, ValueError) as exc:
        raise file_error(where, f"{what}: {exc}", field=what) from None


def _spec(doc: PackageDocument, where: Path, what: str = "") -> PackageSpec:
    """A package spec from a validated document; a value out of range names ``where``."""
    try:
        return PackageSpec.from_dict(doc.model_dump(exclude_none=True, exclude={"testbed"}))
    except FosplanError as exc:
        inner = getattr(exc, "field", None)
        key = ".".join(k for k in (what.rstrip(": "), inner) if k) or None
        raise file_error(where, f"{what}{exc}", field=key) from None


def read_package_file(path: str | os.PathLike[str]
                      ) -> tuple[PackageSpec, HiddenParameters | None]:
    """Read ``PKG.json``: the observable spec and, when pinned, the hidden parameters.

    Raises
    ------
    FileFormatError
        Not a regular file or larger than 1 MiB, unreadable or strictly invalid JSON,
        a mistyped, missing or unknown key, or a value out of its physical range.
    """
    from fosplan.data.schemas import PackageFileDocument, validate_document

    p = Path(path)
    doc = validate_document(PackageFileDocument, read_json_file(p, what="package"), p)
    spec = _spec(doc, p)
    hidden = None if doc.testbed is None else _hidden(doc.testbed, p, "testbed")
    return spec, hidden


def _sha256_of(path: Path, max_bytes: int) -> str:
    return hashlib.sha256(read_bounded_bytes(path, max_bytes, "pickup")).hexdigest()


def write_pickup(directory: str | os.PathLike[str], pickup: Pickup, *,
                 seed: int | None = None, prior: str = DEFAULT_CELL_PRIOR) -> Path:
    """Write a pickup folder as one unit: observation.json, cloud.ply, testbed-instance.json.

    ``prior`` (the cell prior the package was picked up on) is recorded so that
    ``fosplan execute`` runs the same world (:func:`pickup_prior`). An existing folder
    is replaced whole, or not at all when the write fails; a folder holding files other
    than :data:`PICKUP_FILES` is refused rather than replaced.

    Returns
    -------
    Path
        ``directory``.

    Raises
    ------
    FileFormatError
        ``directory`` is a file, or a folder holding other files.
    ValidationError
        The package is heavier than the gripper can lift, or ``prior`` is unknown.
    """
    d = Path(directory)
    if d.exists() and not d.is_dir():
        raise FileFormatError(d, "exists and is not a folder")
    if d.is_dir():
        foreign = sorted(set(os.listdir(d)) - PICKUP_FILES)
        if foreign:
            raise FileFormatError(d, f"holds files that are not part of a pickup "
                                     f"({', '.join(foreign[:5])}); refusing to replace it")
    prior = cell_prior(prior).name
    pickup.instance.gripper.check_payload(pickup.spec.mass_kg)
    d.parent.mkdir(parents=True, exist_ok=True)
    remove_stale_temp_dirs(d)
    pickup_id = secrets.token_hex(16)
    tmp = make_temp_dir(d)
    try:
        write_observation(tmp / OBSERVATION_FILE, pickup.observation, cloud_name=CLOUD_FILE,
                          pickup_id=pickup_id)
        doc = {"format": INSTANCE_FORMAT, "version": INSTANCE_VERSION, "pickup_id": pickup_id,
               "observation_sha256": _sha256_of(tmp / OBSERVATION_FILE, MAX_JSON_BYTES),
               "point_cloud_sha256": _sha256_of(tmp / CLOUD_FILE, MAX_POINT_CLOUD_BYTES),
               "seed": seed, "prior": prior,
               "package": pickup.spec.to_dict(), "hidden": pickup.instance.hidden.to_dict(),
               "note": "testbed only: the physical package; planning never reads this file"}
        with atomic_write(tmp / INSTANCE_FILE) as fh:
            fh.write(json.dumps(doc, indent=2) + "\n")
        replace_dir(tmp, d)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return d


def _read_instance(directory: Path) -> PickupInstanceDocument:
    """The validated ``testbed-instance.json`` of a pickup folder."""
    from fosplan.data.schemas import PickupInstanceDocument, validate_document

    p = directory / INSTANCE_FILE
    if not directory.is_dir():
        raise FileFormatError(directory, "pickup folder not found")
    raw = parse_json(read_bounded_bytes(p, MAX_JSON_BYTES, "testbed-instance"), p)
    if not isinstance(raw, dict) or raw.get("format") != INSTANCE_FORMAT:
        raise FileFormatError(p, f"is not a {INSTANCE_FORMAT} file")
    version = raw.get("version")
    if isinstance(version, bool) or version != INSTANCE_VERSION:
        raise FileFormatError(p, f"version = {str(version)[:20]}; this fosplan reads version "
                              f"{INSTANCE_VERSION} (a pickup folder written by an older fosplan "
                              "has no checksums: pick the package up again)")
    doc = validate_document(PickupInstanceDocument, raw, p)
    try:
        cell_prior(doc.prior)
    except FosplanError as exc:
        raise FileFormatError(p, str(exc)) from None
    return doc


def pickup_prior(directory: str | os.PathLike[str]) -> str:
    """The cell prior a pickup folder was written with."""
    return cell_prior(_read_instance(Path(directory)).prior).name


def read_pickup(directory: str | os.PathLike[str], cell: VirtualCell | None = None) -> Pickup:
    """Rebuild a :class:`Pickup` from a folder written by :func:`write_pickup`.

    Raises
    ------
    FileFormatError
        A missing or malformed file, or files that do not belong together: another
        pickup id, an ``observation.json`` or a cloud whose sha256 differs from the one
        recorded in ``testbed-instance.json`` (a folder mixed by an interrupted or
        concurrent write, or edited), or another package in the two files.
    ValidationError
        The package is heavier than the cell's gripper can lift.
    """
    d = Path(directory)
    doc = _read_instance(d)
    p = d / INSTANCE_FILE
    obs_file = read_observation_file(d / OBSERVATION_FILE)
    mixed = "the folder mixes files of two pickups (an interrupted or concurrent write) or " \
            "was edited: pick the package up again"
    if obs_file.sha256 != doc.observation_sha256:
        raise FileFormatError(d / OBSERVATION_FILE, f"sha256 {obs_file.sha256[:16]}... differs "
                              f"from the {doc.observation_sha256[:16]}... recorded in "
                              f"{INSTANCE_FILE}: {mixed}")
    if obs_file.pickup_id != doc.pickup_id:
        raise FileFormatError(d / OBSERVATION_FILE, f"pickup_id {obs_file.pickup_id!r} differs "
                              f"from {doc.pickup_id!r} in {INSTANCE_FILE}: {mixed}")
    if obs_file.point_cloud_sha256 != doc.point_cloud_sha256:
        raise FileFormatError(d / OBSERVATION_FILE, f"the cloud's sha256 differs from the one "
                              f"recorded in {INSTANCE_FILE}: {mixed}")
    obs = obs_file.observation
    hidden = _hidden(doc.hidden, p, "hidden")
    spec = _spec(doc.package, p, "package: ")
    if spec != obs.spec:
        raise FileFormatError(p, f"package {spec.name!r} differs from the one in "
                                 f"{OBSERVATION_FILE}")
    if obs.point_cloud is None:
        raise FileFormatError(d / OBSERVATION_FILE, "the pickup has no point cloud")
    gripper = (cell or VirtualCell()).gripper
    gripper.check_payload(spec.mass_kg)
    return Pickup(PackageInstance(spec, hidden, gripper), obs.point_cloud,
                  obs.mass_estimate_kg)
