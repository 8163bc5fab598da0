"""Files of the virtual cell: package files with hidden parameters, saved pickups.

* A **package file** (``PKG.json``) is an observable :class:`~fosplan.core.PackageSpec`
  (``PackageSpec.from_dict``: one number for ``edge_distances_m`` means all four) with
  an optional ``"testbed"`` section that pins the hidden parameters of the instance
  (:meth:`HiddenParameters.to_dict` keys); without it they are drawn from the prior.
* A **pickup folder** holds what a real cell would have (``observation.json`` and the
  point cloud, :mod:`fosplan.data.observation`) plus ``testbed-instance.json``: the
  physical instance, which only the testbed may read back (:func:`read_pickup`).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, Final

from fosplan.core import PackageSpec
from fosplan.core.io import atomic_write
from fosplan.data.observation import read_observation, write_observation
from fosplan.errors import FileFormatError, FosplanError
from fosplan.testbed.cell import VirtualCell
from fosplan.testbed.hidden import HiddenParameters
from fosplan.testbed.package import PackageInstance
from fosplan.testbed.pickup import Pickup
from fosplan.testbed.priors import DEFAULT_CELL_PRIOR, cell_prior

__all__ = ["INSTANCE_FILE", "OBSERVATION_FILE", "pickup_prior", "read_package_file",
           "read_pickup", "write_pickup"]

OBSERVATION_FILE: Final = "observation.json"
INSTANCE_FILE: Final = "testbed-instance.json"


def _load_json(p: Path) -> Any:
    try:
        return json.loads(p.read_text())
    except FileNotFoundError:
        raise FileFormatError(p, "file not found") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise FileFormatError(p, f"not readable as JSON ({exc})") from None


def read_package_file(path: str | os.PathLike[str]
                      ) -> tuple[PackageSpec, HiddenParameters | None]:
    """Read ``PKG.json``: the observable spec and, when pinned, the hidden parameters."""
    p = Path(path)
    doc = _load_json(p)
    if not isinstance(doc, dict):
        raise FileFormatError(p, "the top level must be a JSON object")
    doc = dict(doc)
    hidden_doc = doc.pop("testbed", None)
    try:
        spec = PackageSpec.from_dict(doc)
    except FosplanError as exc:
        raise FileFormatError(p, str(exc)) from None
    hidden = None
    if hidden_doc is not None:
        if not isinstance(hidden_doc, dict):
            raise FileFormatError(p, "'testbed' must be an object of hidden parameters")
        try:
            hidden = HiddenParameters.from_dict(hidden_doc)
        except (FosplanError, TypeError, KeyError) as exc:
            raise FileFormatError(p, f"testbed: {exc}") from None
    return spec, hidden


def write_pickup(directory: str | os.PathLike[str], pickup: Pickup, *,
                 seed: int | None = None, prior: str = DEFAULT_CELL_PRIOR) -> Path:
    """Write a pickup folder: observation.json, cloud.ply and testbed-instance.json.

    ``prior`` (the cell prior the package was picked up on) is recorded so that
    ``fosplan execute`` runs the same world (:func:`pickup_prior`).
    """
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    write_observation(d / OBSERVATION_FILE, pickup.observation)
    doc = {"format": "fosplan-testbed-instance", "version": 1, "seed": seed, "prior": prior,
           "package": pickup.spec.to_dict(), "hidden": pickup.instance.hidden.to_dict(),
           "note": "testbed only: the physical package; planning never reads this file"}
    with atomic_write(d / INSTANCE_FILE) as fh:
        fh.write(json.dumps(doc, indent=2) + "\n")
    return d


def pickup_prior(directory: str | os.PathLike[str]) -> str:
    """The cell prior a pickup folder was written with (``"paper"`` when not recorded)."""
    p = Path(directory) / INSTANCE_FILE
    doc = _load_json(p)
    name = doc.get("prior", DEFAULT_CELL_PRIOR) if isinstance(doc, dict) else None
    try:
        return cell_prior(name).name
    except FosplanError as exc:
        raise FileFormatError(p, str(exc)) from None


def read_pickup(directory: str | os.PathLike[str], cell: VirtualCell | None = None) -> Pickup:
    """Rebuild a :class:`Pickup` from a folder written by :func:`write_pickup`."""
    d = Path(directory)
    if not d.is_dir():
        raise FileFormatError(d, "pickup folder not found")
    obs = read_observation(d / OBSERVATION_FILE)
    p = d / INSTANCE_FILE
    doc = _load_json(p)
    try:
        hidden = HiddenParameters.from_dict(doc["hidden"])
        spec = PackageSpec.from_dict(doc["package"])
    except (FosplanError, TypeError, KeyError) as exc:
        raise FileFormatError(p, f"invalid testbed instance: {exc!r}") from None
    if spec != obs.spec:
        raise FileFormatError(p, f"package {spec.name!r} differs from the one in "
                                 f"{OBSERVATION_FILE}")
    gripper = (cell or VirtualCell()).gripper
    if obs.point_cloud is None:
        raise FileFormatError(d / OBSERVATION_FILE, "the pickup has no point cloud")
    return Pickup(PackageInstance(spec, hidden, gripper), obs.point_cloud,
                  obs.mass_estimate_kg)
