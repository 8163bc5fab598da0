"""The virtual testbed: a physical reduced-order model of the paper's robot cell.

It stands in for the real cell (KUKA iiwa 7, six suction cups, depth camera, MoCap)
and produces the recordings a real cell would (:class:`fosplan.data.Recording`).
Nothing in the method layer imports it. The physics is written down, equation by
equation, in ``docs/testbed.md``.

- :mod:`~fosplan.testbed.package`: hidden parameters, their prior, derived physics,
  the paper's Table I packages and their rigid twins.
- :mod:`~fosplan.testbed.swing`: the content as a base-driven two-axis pendulum (RK2,
  vectorised over a batch).
- :mod:`~fosplan.testbed.interface`: dynamic curvature, cup loads, suction capacity,
  drop.
- :mod:`~fosplan.testbed.sensors`: depth camera, MoCap, mass and wrench estimates.
- :mod:`~fosplan.testbed.priors`: the named worlds of the cell (``"paper"``, the
  default, and ``"stress"``).
- :mod:`~fosplan.testbed.cell`: :class:`VirtualCell` (pickup, execute, batches).
- :mod:`~fosplan.testbed.calibration`: fit of the swing to real MoCap recordings.
"""

from __future__ import annotations

from fosplan.testbed.calibration import (
    FIT_BOUNDS,
    MocapReplayData,
    MocapSwingData,
    ReplayParameters,
    SwingFit,
    fit_swing,
    mocap_drive,
    replay_curvature,
    replay_data,
)
from fosplan.testbed.cell import (
    DEFAULT_SETTLE_S,
    REST_TOLERANCE_RAD_S,
    Execution,
    Pickup,
    RunTruth,
    VirtualCell,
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
from fosplan.testbed.package import (
    CALIBRATED_KINDS,
    GRAVITY_M_S2,
    HiddenParameters,
    PackageInstance,
    PackagePrior,
    calibrated_defaults,
    package_kind,
    rigid_box,
    sag_angle,
    table_one,
)
from fosplan.testbed.priors import CELL_PRIORS, DEFAULT_CELL_PRIOR, CellPrior, cell_prior
from fosplan.testbed.sensors import (
    MOCAP_RATE_HZ,
    DepthCamera,
    MassSensor,
    MotionCapture,
    WrenchSensor,
)
from fosplan.testbed.swing import (
    DEFAULT_SUBSTEPS,
    ContentLoads,
    SwingParameters,
    SwingTrajectory,
    ToolDrive,
    content_loads,
    simulate_swing,
    static_equilibrium,
    swing_energy,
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
