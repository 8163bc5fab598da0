"""Value types shared by every layer: joint limits, gripper, package, trajectory."""

from fosplan.core.constants import N_EDGES, PAPER_FOS_THRESHOLD
from fosplan.core.gripper import ATMOSPHERE_KPA, PSI_TO_KPA, GripperSpec
from fosplan.core.io import atomic_write
from fosplan.core.limits import JointLimits
from fosplan.core.motion import TcpMotion
from fosplan.core.package import DEFAULT_EDGE_DIRECTIONS, PackageSpec
from fosplan.core.trajectory import KinematicModel, Trajectory

__all__ = [
    "ATMOSPHERE_KPA",
    "DEFAULT_EDGE_DIRECTIONS",
    "N_EDGES",
    "PAPER_FOS_THRESHOLD",
    "PSI_TO_KPA",
    "GripperSpec",
    "JointLimits",
    "KinematicModel",
    "PackageSpec",
    "TcpMotion",
    "Trajectory",
    "atomic_write",
]
