"""A package on the gripper: the physical instance and what the cell observed at pickup.

:meth:`VirtualCell.pickup <fosplan.testbed.cell.VirtualCell.pickup>` draws the physical
package instance (its hidden parameters) and observes it as a real cell does, with the
depth camera and the mass estimate; :class:`Pickup` holds both. Only its
:attr:`~Pickup.observation` is meant for the method layer.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from fosplan.core import PackageSpec
from fosplan.core.checks import check_positive, readonly
from fosplan.data.recording import PackageObservation
from fosplan.errors import ShapeError, ValidationError
from fosplan.testbed.package import PackageInstance

__all__ = ["Pickup"]

logger = logging.getLogger(__name__)


@dataclass(frozen=True, eq=False)
class Pickup:
    """A package on the gripper: the physical instance and what the cell observed.

    Parameters
    ----------
    instance : PackageInstance
        The physical package with its hidden parameters (testbed only).
    point_cloud : ndarray, shape (N, 3)
        Depth points of the envelope top at pickup, TCP frame, m (read-only).
    mass_estimate_kg : float
        Mass estimated after pickup, kg.
    """

    instance: PackageInstance
    point_cloud: np.ndarray
    mass_estimate_kg: float

    def __post_init__(self) -> None:
        if not isinstance(self.instance, PackageInstance):
            raise ValidationError(
                f"instance must be a PackageInstance, got {type(self.instance).__name__}")
        pc = np.asarray(self.point_cloud, dtype=np.float64)
        if pc.ndim != 2 or pc.shape[1] != 3:
            raise ShapeError.expected("point_cloud", pc.shape, "(N, 3)")
        object.__setattr__(self, "point_cloud", readonly(pc))
        object.__setattr__(self, "mass_estimate_kg",
                           check_positive("mass_estimate_kg", self.mass_estimate_kg, unit="kg"))

    @property
    def spec(self) -> PackageSpec:
        """The observable package description."""
        return self.instance.spec

    @cached_property
    def observation(self) -> PackageObservation:
        """What the method layer may see: spec, mass estimate, point cloud (TCP frame).

        Built once per pickup (it is immutable): the recordings of the experiments that
        share a pickup share its observation and its cloud.
        """
        return PackageObservation(self.spec, self.mass_estimate_kg, self.point_cloud, "tcp")
