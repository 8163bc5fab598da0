"""The virtual testbed: a physical reduced-order model of the paper's robot cell.

It stands in for the real cell (KUKA iiwa 7, six suction cups, depth camera, MoCap)
and produces the recordings a real cell would (:class:`fosplan.data.Recording`).
Nothing in the method layer imports it. The physics is written down, equation by
equation, in ``docs/testbed.md``.

- :mod:`~fosplan.testbed.sag`: gravity and the pseudo-rigid-body sag of an overhang.
- :mod:`~fosplan.testbed.hidden`: hidden package parameters, their prior, the
  calibrated package kinds.
- :mod:`~fosplan.testbed.package`: a physical package instance and its derived physics.
- :mod:`~fosplan.testbed.catalogue`: the paper's Table I packages and their rigid twins.
- :mod:`~fosplan.testbed.pendulum`: the content as a base-driven two-axis pendulum
  (parameters, tool drive, equations of motion).
- :mod:`~fosplan.testbed.swing`: integration of the swing (RK2, vectorised over a
  batch).
- :mod:`~fosplan.testbed.loads`: the content's position and wrench on the gripper.
- :mod:`~fosplan.testbed.interface`: dynamic curvature, cup loads, suction capacity,
  drop rule.
- :mod:`~fosplan.testbed.sensors`: depth camera, MoCap, mass and wrench estimates.
- :mod:`~fosplan.testbed.priors`: the named worlds of the cell (``"paper"``, the
  default, and ``"stress"``).
- :mod:`~fosplan.testbed.pickup`: a package on the gripper and what the cell observed.
- :mod:`~fosplan.testbed.execution`: the tool's motion at the frames, a run's result.
- :mod:`~fosplan.testbed.drop_test`: the drop rule applied to executed runs, vacuum
  derating.
- :mod:`~fosplan.testbed.cell`: :class:`VirtualCell` (pickup, execute, batches).
- :mod:`~fosplan.testbed.calibration`: fit of the swing to real MoCap recordings.
"""

from __future__ import annotations

from fosplan.testbed.catalogue import rigid_box, table_one
from fosplan.testbed.cell import DEFAULT_SETTLE_S, VirtualCell
from fosplan.testbed.execution import REST_TOLERANCE_RAD_S, Execution, RunTruth
from fosplan.testbed.hidden import (
    CALIBRATED_KINDS,
    HiddenParameters,
    PackagePrior,
    calibrated_defaults,
    package_kind,
)
from fosplan.testbed.interface import (
    DEFAULT_CUP_SD,
    DEFAULT_DWELL_S,
    DEFAULT_FRICTION,
    DEFAULT_RUN_SD,
    CupLoads,
    EdgeModel,
    EdgeState,
    InterfaceState,
    SuctionModel,
    edge_curvature,
)
from fosplan.testbed.loads import ContentLoads, content_loads
from fosplan.testbed.package import PackageInstance
from fosplan.testbed.pendulum import SwingParameters, ToolDrive, swing_energy
from fosplan.testbed.pickup import Pickup
from fosplan.testbed.priors import CELL_PRIORS, DEFAULT_CELL_PRIOR, CellPrior, cell_prior
from fosplan.testbed.sag import GRAVITY_M_S2, sag_angle
from fosplan.testbed.sensors import (
    MOCAP_RATE_HZ,
    DepthCamera,
    MassSensor,
    MotionCapture,
    WrenchSensor,
)
from fosplan.testbed.swing import (
    DEFAULT_SUBSTEPS,
    SwingTrajectory,
    simulate_swing,
    static_equilibrium,
)

__all__ = [
    "CALIBRATED_KINDS",
    "CELL_PRIORS",
    "DEFAULT_CELL_PRIOR",
    "DEFAULT_CUP_SD",
    "DEFAULT_DWELL_S",
    "DEFAULT_FRICTION",
    "DEFAULT_RUN_SD",
    "DEFAULT_SETTLE_S",
    "DEFAULT_SUBSTEPS",
    "FIT_BOUNDS",
    "GRAVITY_M_S2",
    "MOCAP_RATE_HZ",
    "REST_TOLERANCE_RAD_S",
    "CellPrior",
    "ContentLoads",
    "CupLoads",
    "DepthCamera",
    "EdgeModel",
    "EdgeState",
    "Execution",
    "HiddenParameters",
    "InterfaceState",
    "MassSensor",
    "MocapReplayData",
    "MocapSwingData",
    "MotionCapture",
    "PackageInstance",
    "PackagePrior",
    "Pickup",
    "ReplayParameters",
    "RunTruth",
    "SuctionModel",
    "SwingFit",
    "SwingParameters",
    "SwingTrajectory",
    "ToolDrive",
    "VirtualCell",
    "WrenchSensor",
    "calibrated_defaults",
    "cell_prior",
    "content_loads",
    "edge_curvature",
    "fit_swing",
    "mocap_drive",
    "package_kind",
    "replay_curvature",
    "replay_data",
    "rigid_box",
    "sag_angle",
    "simulate_swing",
    "static_equilibrium",
    "swing_energy",
    "table_one",
]

#: Names re-exported from :mod:`~fosplan.testbed.calibration`, which loads on first use
#: (it pulls the planning layer's curves and scipy's optimisers, which running the cell
#: does not need).
_CALIBRATION = frozenset({
    "FIT_BOUNDS", "MocapReplayData", "MocapSwingData", "ReplayParameters", "SwingFit",
    "fit_swing", "mocap_drive", "replay_curvature", "replay_data",
})


def __getattr__(name: str) -> object:
    if name in _CALIBRATION:
        from fosplan.testbed import calibration

        return getattr(calibration, name)
    raise AttributeError(f"module 'fosplan.testbed' has no attribute {name!r}")
